"""The client against ``tig serve --auth jwt``: a token from ``tig token``, sent as a bearer
header on plaintext; no token raises Unauthenticated, a missing scope PermissionDenied."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from conftest import corridor_map

from tig_client import PermissionDenied, PlannerClient, TigError, Unauthenticated

ISS, AUD = "https://id.test", "tig"


@pytest.fixture(scope="module")
def keys(tig_binary: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("jwt")
    subprocess.run([str(tig_binary), "token", "keygen", "--private", str(d / "jwt.key"), "--public", str(d / "jwt.pub")],
                   check=True)
    return d


def _token(tig_binary: Path, keys: Path, scope: str) -> str:
    out = subprocess.run(
        [str(tig_binary), "token", "--key", str(keys / "jwt.key"), "--issuer", ISS, "--audience", AUD,
         "--tenant", "acme", "--scope", scope, "--ttl", "10m"],
        check=True, capture_output=True, text=True,
    )
    return out.stdout.strip()


def test_tokens_scopes_and_errors(server_factory, tig_binary: Path, keys: Path) -> None:
    srv = server_factory("--auth", "jwt", "--jwt-issuer", ISS, "--jwt-audience", AUD, "--jwt-key", str(keys / "jwt.pub"))
    with PlannerClient(srv.address, timeout_s=10) as anonymous:
        with pytest.raises(Unauthenticated) as e:
            anonymous.list_maps()
        assert not isinstance(e.value, PermissionDenied)
        assert isinstance(e.value, TigError)
    with PlannerClient(srv.address, timeout_s=10, token="not-a-jwt") as bad:
        with pytest.raises(Unauthenticated):
            bad.list_maps()
    with PlannerClient(srv.address, timeout_s=10, token=_token(tig_binary, keys, "planner.read planner.write")) as rw:
        rw.create_map(corridor_map(), "yard")
        assert [m.map_id for m in rw.list_maps()] == ["yard"]
    with PlannerClient(srv.address, timeout_s=10, token=_token(tig_binary, keys, "planner.read")) as reader:
        assert [m.map_id for m in reader.list_maps()] == ["yard"]
        with pytest.raises(PermissionDenied) as e:
            reader.delete_map("yard")
        assert "planner.write" in e.value.message
        assert [m.map_id for m in reader.list_maps()] == ["yard"]
