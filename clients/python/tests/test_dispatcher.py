"""The dispatcher example, run as users run it, against the real server."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "dispatcher.py"


def test_dispatcher_prints_replans_and_exits_0(server, client):
    before = {s.map_id for s in client.list_maps()}
    proc = subprocess.run(
        [sys.executable, str(EXAMPLE), "--addr", server.address, "--timeout", "30"],
        capture_output=True,
        text=True,
        timeout=90,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = proc.stdout.splitlines()
    assert sum(line.startswith("start ") for line in lines) == 10
    replans = [line for line in lines if line.startswith("replan ")]
    popup = next(line for line in lines if line.startswith("pop-up "))
    n_affected = int(popup.split("crosses ")[1].split(" of ")[0])
    assert n_affected >= 2
    # One line per replanned subpath, at least one per affected flight, each naming the pop-up.
    assert len({line.split()[1] for line in replans}) >= n_affected
    assert all("popup-1" in line for line in replans)
    # It cleaned up after itself.
    assert {s.map_id for s in client.list_maps()} == before
