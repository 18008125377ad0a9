"""The client against ``tig serve --auth jwt``: a token from ``tig token``, sent as a bearer
header on plaintext; no token or an expired one raises Unauthenticated, a missing scope
PermissionDenied."""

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


def _token(tig_binary: Path, keys: Path, scope: str, *extra: str) -> str:
    out = subprocess.run(
        [str(tig_binary), "token", "--key", str(keys / "jwt.key"), "--issuer", ISS, "--audience", AUD,
         "--tenant", "acme", "--scope", scope, "--ttl", "10m", *extra],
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


def test_an_expired_token_is_unauthenticated_and_a_vehicle_cannot_write(
    server_factory, tig_binary: Path, keys: Path
) -> None:
    srv = server_factory("--auth", "jwt", "--jwt-issuer", ISS, "--jwt-audience", AUD, "--jwt-key", str(keys / "jwt.pub"))
    # Issued 20 minutes ago with 10 to live: expired 10 minutes ago, far past the clock skew.
    expired = _token(tig_binary, keys, "planner.read planner.write", "--backdate", "20m")
    with PlannerClient(srv.address, timeout_s=10, token=expired) as late:
        with pytest.raises(Unauthenticated) as e:
            late.list_maps()
        assert "valid bearer token" in e.value.message
        with pytest.raises(Unauthenticated):
            late.create_map(corridor_map(), "late")
    with PlannerClient(srv.address, timeout_s=10, token=_token(tig_binary, keys, "planner.read")) as reader:
        with pytest.raises(PermissionDenied) as e:
            reader.create_map(corridor_map(), "read-only")
        assert "CreateMap needs the scope planner.write" in e.value.message
    with PlannerClient(srv.address, timeout_s=10, token=_token(tig_binary, keys, "planner.report")) as vehicle:
        with pytest.raises(PermissionDenied) as e:
            vehicle.create_map(corridor_map(), "vehicle")
        assert "planner.write" in e.value.message
        with pytest.raises(PermissionDenied) as e:
            vehicle.list_maps()
        assert "ListMaps needs the scope planner.read" in e.value.message
    with PlannerClient(srv.address, timeout_s=10, token=_token(tig_binary, keys, "planner.read")) as reader:
        assert list(reader.list_maps()) == []
