#!/usr/bin/env python3
"""Static checks of the deployment files, for machines without a Docker engine.

    python3 deploy/check_dockerfile.py deploy/Dockerfile [more Dockerfiles...]
    python3 deploy/check_dockerfile.py --compose deploy/docker-compose.yml

Dockerfiles: every instruction is a known one, continuation lines end, each
``FROM`` has an image and an optional ``AS name``, ``COPY --from=`` and
``FROM <stage>`` name an earlier stage, JSON-form instructions are valid JSON
arrays, and the sources of every plain ``COPY`` exist in the repository
(except ``deploy/dist/tig``, which deploy/build-static.sh produces). This is
not a Docker parser, but it catches the mistakes that break a build.

Compose (only used when neither ``docker compose`` nor ``docker-compose`` is
installed; they validate the file properly): the YAML parses and every
service has an image or a build, and the planner a healthcheck.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
INSTRUCTIONS = {
    "FROM", "RUN", "CMD", "LABEL", "MAINTAINER", "EXPOSE", "ENV", "ADD", "COPY", "ENTRYPOINT",
    "VOLUME", "USER", "WORKDIR", "ARG", "ONBUILD", "STOPSIGNAL", "HEALTHCHECK", "SHELL",
}
JSON_FORM = {"CMD", "ENTRYPOINT", "RUN", "SHELL", "HEALTHCHECK"}
GENERATED = {"deploy/dist/tig"}


def logical_lines(text: str) -> list[tuple[int, str]]:
    out, buf, start = [], "", 0
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not buf and (not line or line.startswith("#")):
            continue
        if buf and line.startswith("#"):
            continue
        if not buf:
            start = n
        if line.endswith("\\"):
            buf += line[:-1] + " "
            continue
        out.append((start, buf + line))
        buf = ""
    if buf:
        raise ValueError(f"line {start}: continuation never ends")
    return out


def check_dockerfile(path: Path) -> list[str]:
    errors: list[str] = []
    stages: list[str] = []
    args: set[str] = set()
    seen_from = False
    for n, line in logical_lines(path.read_text()):
        word, _, rest = line.partition(" ")
        inst = word.upper()
        where = f"{path}:{n}"
        if inst not in INSTRUCTIONS:
            errors.append(f"{where}: unknown instruction {word!r}")
            continue
        if not seen_from and inst not in {"ARG", "FROM"}:
            errors.append(f"{where}: {inst} before the first FROM")
        if inst == "ARG":
            args.add(rest.split("=", 1)[0].strip())
        elif inst == "FROM":
            seen_from = True
            parts = rest.split()
            parts = [p for p in parts if not p.startswith("--platform")]
            if len(parts) not in (1, 3) or (len(parts) == 3 and parts[1].upper() != "AS"):
                errors.append(f"{where}: FROM wants 'image [AS name]', got {rest!r}")
                continue
            image = parts[0]
            for var in re.findall(r"\$\{?(\w+)", image):
                if var not in args:
                    errors.append(f"{where}: FROM uses ${var}, not declared by an ARG before it")
            if len(parts) == 3:
                stages.append(parts[2].lower())
        elif inst == "COPY" or inst == "ADD":
            tokens = rest.split()
            flags = [t for t in tokens if t.startswith("--")]
            srcs = [t for t in tokens if not t.startswith("--")][:-1]
            if not srcs:
                errors.append(f"{where}: {inst} needs a source and a destination")
            from_flag = next((f.split("=", 1)[1] for f in flags if f.startswith("--from=")), None)
            if from_flag is not None:
                if from_flag.lower() not in stages:
                    errors.append(f"{where}: COPY --from={from_flag} names no earlier stage")
                continue
            for src in srcs:
                if src not in GENERATED and not (REPO / src).exists():
                    errors.append(f"{where}: COPY source {src!r} does not exist in the repository")
        if inst in JSON_FORM:
            body = rest
            if inst == "HEALTHCHECK":
                m = re.search(r"\bCMD\s+(.*)$", rest)
                body = m.group(1) if m else ""
                if rest.strip().upper() != "NONE" and not m:
                    errors.append(f"{where}: HEALTHCHECK without CMD")
            if body.startswith("["):
                try:
                    value = json.loads(body)
                    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                        raise ValueError
                except ValueError:
                    errors.append(f"{where}: {inst} JSON form is not a JSON array of strings")
    if not seen_from:
        errors.append(f"{path}: no FROM")
    return errors


def check_compose(path: Path) -> list[str]:
    import yaml  # PyYAML

    doc = yaml.safe_load(path.read_text())
    errors = []
    services = (doc or {}).get("services") or {}
    if not services:
        errors.append(f"{path}: no services")
    for name, svc in services.items():
        if "image" not in svc and "build" not in svc:
            errors.append(f"{path}: service {name} has neither image nor build")
    if "healthcheck" not in services.get("planner", {}):
        errors.append(f"{path}: the planner has no healthcheck")
    return errors


def main(argv: list[str]) -> int:
    errors: list[str] = []
    if argv[:1] == ["--compose"]:
        for p in argv[1:]:
            errors += check_compose(Path(p))
    else:
        for p in argv:
            try:
                errors += check_dockerfile(Path(p))
            except ValueError as e:
                errors.append(f"{p}: {e}")
    for e in errors:
        print(e, file=sys.stderr)
    if not errors:
        print(f"ok: {' '.join(argv)}")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
