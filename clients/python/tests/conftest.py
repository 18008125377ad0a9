"""Fixtures: the real ``tig`` server binary on an ephemeral port.

The binary is ``$TIG_BIN`` if set; otherwise ``cargo build --bin tig`` builds it (a no-op
when it is up to date) in the repository's target directory (``$CARGO_TARGET_DIR`` or
``target/``). The server listens on port 0 and logs the address it got; the fixture reads it
from the JSON log line "listening" and waits until health says SERVING.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from tig_client import Bounds, MapSpec, Obstacle, PlannerClient, TlsConfig

REPO_ROOT = Path(__file__).resolve().parents[3]


def _tig_binary() -> Path:
    env = os.environ.get("TIG_BIN")
    if env:
        return Path(env)
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO_ROOT / "target"))
    binary = target / "debug" / "tig"
    if shutil.which("cargo"):
        subprocess.run(
            ["cargo", "build", "--quiet", "--bin", "tig"], cwd=REPO_ROOT, check=True, stdout=sys.stderr
        )
    if not binary.exists():
        pytest.exit(f"no tig binary at {binary}: set TIG_BIN or install cargo", returncode=2)
    return binary


@dataclass
class Server:
    """A running ``tig serve``: its address, process and captured log lines."""

    address: str
    process: subprocess.Popen
    log: list[str] = field(default_factory=list)

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def _listening_addr(line: str) -> str | None:
    try:
        record = json.loads(line)
    except ValueError:
        m = re.search(r"listening.*addr=(\S+)", line)
        return m.group(1) if m else None
    fields = record.get("fields", record)
    if fields.get("message") == "listening" and "addr" in fields:
        return str(fields["addr"])
    return None


def start_server(
    binary: Path,
    *extra_args: str,
    timeout_s: float = 30.0,
    tls: TlsConfig | None = None,
    addr: str = "127.0.0.1:0",
    data_dir: Path | None = None,
) -> Server:
    """Starts ``tig serve EXTRA_ARGS`` on ``addr``; ``tls`` is how to reach it when the arguments turn TLS on.
    The store is in memory, or durable in ``data_dir`` when one is given."""
    store = ["--store", "memory"] if data_dir is None else ["--store", "redb", "--data-dir", str(data_dir)]
    proc = subprocess.Popen(
        [str(binary), "serve", *store, "--addr", addr, "--log-format", "json", *extra_args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    log: list[str] = []
    found = threading.Event()
    address: list[str] = []

    def pump() -> None:  # keeps reading so the server never blocks on a full pipe
        assert proc.stderr is not None
        for line in proc.stderr:
            log.append(line.rstrip())
            if not found.is_set():
                addr = _listening_addr(line)
                if addr:
                    address.append(addr)
                    found.set()

    threading.Thread(target=pump, daemon=True).start()
    if not found.wait(timeout_s):
        proc.kill()
        raise RuntimeError("tig serve did not log its address:\n" + "\n".join(log))
    server = Server(address[0], proc, log)
    with PlannerClient(server.address, tls=tls) as client:
        client.wait_until_serving(timeout_s)
    return server


@pytest.fixture(scope="session")
def tig_binary() -> Path:
    return _tig_binary()


@pytest.fixture(scope="session")
def server(tig_binary: Path) -> Iterator[Server]:
    """One server shared by the tests (each test uses its own map ids)."""
    srv = start_server(tig_binary)
    yield srv
    srv.stop()


@pytest.fixture
def server_factory(tig_binary: Path) -> Iterator:
    """Starts servers with extra ``tig serve`` flags; stops them after the test."""
    started: list[Server] = []

    def factory(*args: str, tls: TlsConfig | None = None, addr: str = "127.0.0.1:0") -> Server:
        srv = start_server(tig_binary, *args, tls=tls, addr=addr)
        started.append(srv)
        return srv

    yield factory
    for srv in started:
        srv.stop()


@pytest.fixture
def client(server: Server) -> Iterator[PlannerClient]:
    with PlannerClient(server.address, timeout_s=10) as c:
        yield c


_counter = iter(range(1_000_000))


@pytest.fixture
def unique_id(request: pytest.FixtureRequest):
    """Ids unique across the shared server: ``<test name>-<n>``."""
    base = re.sub(r"[^A-Za-z0-9_.-]", "-", request.node.name)[:40]

    def make(prefix: str = "") -> str:
        return f"{prefix}{base}-{next(_counter)}"

    return make


def corridor_map(n_obstacles: int = 3) -> MapSpec:
    """A 200 x 100 m map with ``n_obstacles`` ellipses on the line y = 50 between x = 50 and 150."""
    obstacles = tuple(
        Obstacle(id=i, x=50 + 100 * i / max(1, n_obstacles - 1), y=50 + (8 if i % 2 else -8), a=10, b=6, theta=0.3)
        for i in range(n_obstacles)
    )
    return MapSpec(bounds=Bounds(0, 0, 200, 100), safety_margin=2.0, obstacles=obstacles, name="corridor")


def wait_for(predicate, timeout_s: float = 10.0, poll_s: float = 0.02):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(poll_s)
    raise AssertionError("condition not met in time")
