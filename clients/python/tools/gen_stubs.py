#!/usr/bin/env python3
"""Generate the gRPC stubs of ``tig_client`` from the repository's ``proto/``.

The one command (from the repository root, with ``grpcio-tools`` installed)::

    python clients/python/tools/gen_stubs.py           # regenerate in place
    python clients/python/tools/gen_stubs.py --check   # exit 1 if the committed stubs drifted

The stubs are committed (``src/tig_client/_gen/``) rather than generated at
install time: ``pip install ./clients/python`` copies only this directory into
an isolated build, where ``proto/`` at the repository root is out of reach, and
users then need neither grpcio-tools nor the proto files. CI runs ``--check``
so the committed files cannot drift from ``proto/``.

protoc emits absolute imports (``from tig.v1 import planner_pb2``) that would
need a top-level ``tig`` package; this script rewrites them to relative
imports inside ``tig_client._gen``. The output is deterministic, so the check
is a byte-for-byte comparison.
"""

from __future__ import annotations

import argparse
import filecmp
import re
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
PACKAGE_DIR = HERE.parent / "src" / "tig_client" / "_gen"
REPO_ROOT = HERE.parent.parent.parent
PROTO_ROOT = REPO_ROOT / "proto"
PROTOS = ["tig/v1/planner.proto"]
GENERATED = ["planner_pb2.py", "planner_pb2.pyi", "planner_pb2_grpc.py"]

_ABSOLUTE_IMPORT = re.compile(r"^from tig\.v1 import (\w+)", re.MULTILINE)


def generate(out_dir: Path) -> None:
    """Run protoc (grpcio-tools) into ``out_dir`` and flatten the output."""
    import grpc_tools  # grpcio-tools: a generation-time dependency only
    from grpc_tools import protoc

    # `python -m grpc_tools.protoc` adds the bundled well-known types itself;
    # calling protoc.main does not.
    well_known = Path(grpc_tools.__file__).parent / "_proto"

    with tempfile.TemporaryDirectory() as raw:
        args = [
            "grpc_tools.protoc",
            f"-I{PROTO_ROOT}",
            f"-I{well_known}",
            f"--python_out={raw}",
            f"--pyi_out={raw}",
            f"--grpc_python_out={raw}",
            *(str(PROTO_ROOT / p) for p in PROTOS),
        ]
        if protoc.main(args) != 0:
            raise SystemExit("protoc failed")
        out_dir.mkdir(parents=True, exist_ok=True)
        for name in GENERATED:
            text = (Path(raw) / "tig" / "v1" / name).read_text()
            text = _ABSOLUTE_IMPORT.sub(r"from . import \1", text)
            (out_dir / name).write_text(text)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    args = parser.parse_args()
    if not args.check:
        generate(PACKAGE_DIR)
        print(f"wrote {', '.join(GENERATED)} to {PACKAGE_DIR}")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        generate(Path(tmp))
        drifted = [n for n in GENERATED if not (PACKAGE_DIR / n).exists()
                   or not filecmp.cmp(Path(tmp) / n, PACKAGE_DIR / n, shallow=False)]
    if drifted:
        print(f"stubs drifted from proto/: {', '.join(drifted)}; "
              "run: python clients/python/tools/gen_stubs.py", file=sys.stderr)
        return 1
    print("stubs match proto/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
