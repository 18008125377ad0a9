"""The client over TLS and mutual TLS against ``tig serve --tls-cert ... [--tls-client-ca ...]``,
with a throwaway CA made by the ``openssl`` command at test time."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import corridor_map

from tig_client import PlannerClient, RetryPolicy, TlsConfig, Unauthenticated, Unavailable

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command")


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True)


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """ca.pem, server.pem/.key for "localhost" and client.pem/.key, signed by the CA."""
    d = tmp_path_factory.mktemp("pki")
    ec = ("-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes")
    _openssl("req", "-x509", *ec, "-keyout", "ca.key", "-out", "ca.pem", "-days", "1", "-subj", "/CN=tig test CA",
             "-addext", "basicConstraints=critical,CA:TRUE", "-addext", "keyUsage=critical,keyCertSign", cwd=d)
    for name, san in (("server", "DNS:localhost"), ("client", "DNS:uav-dispatcher")):
        _openssl("req", *ec, "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", f"/CN={name}", cwd=d)
        (d / f"{name}.ext").write_text(f"subjectAltName={san}\n")
        _openssl("x509", "-req", "-in", f"{name}.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
                 "-days", "1", "-out", f"{name}.pem", "-extfile", f"{name}.ext", cwd=d)
    return d


def _tls(pki: Path, client_cert: bool = False) -> TlsConfig:
    return TlsConfig(
        root_certificates=(pki / "ca.pem").read_bytes(),
        certificate_chain=(pki / "client.pem").read_bytes() if client_cert else None,
        private_key=(pki / "client.key").read_bytes() if client_cert else None,
        server_name="localhost",
    )


def test_tls_client_trusting_the_ca_is_served_and_plaintext_is_not(server_factory, pki):
    srv = server_factory("--tls-cert", str(pki / "server.pem"), "--tls-key", str(pki / "server.key"), tls=_tls(pki))
    with PlannerClient(srv.address, tls=_tls(pki), timeout_s=10) as client:
        assert client.health() == "SERVING"
        m = client.create_map(corridor_map())
        assert client.get_map(m.map_id).version == 1
    with PlannerClient(srv.address, timeout_s=3, retry=RetryPolicy(max_attempts=1)) as plain:
        with pytest.raises(Unavailable):
            plain.list_maps()


def test_mutual_tls_needs_the_client_certificate(server_factory, pki):
    srv = server_factory(
        "--tls-cert", str(pki / "server.pem"), "--tls-key", str(pki / "server.key"),
        "--tls-client-ca", str(pki / "ca.pem"),
        tls=_tls(pki, client_cert=True),
    )
    with PlannerClient(srv.address, tls=_tls(pki, client_cert=True), timeout_s=10) as client:
        assert client.list_maps() == []
    with PlannerClient(srv.address, tls=_tls(pki), timeout_s=3, retry=RetryPolicy(max_attempts=1)) as anonymous:
        with pytest.raises(Unavailable):
            anonymous.list_maps()


def test_a_token_over_tls_goes_as_call_credentials(server_factory, pki, tig_binary, tmp_path):
    tig = str(tig_binary)
    subprocess.run([tig, "token", "keygen", "--private", str(tmp_path / "k"), "--public", str(tmp_path / "p")], check=True)
    token = subprocess.run(
        [tig, "token", "--key", str(tmp_path / "k"), "--issuer", "i", "--audience", "a", "--tenant", "acme",
         "--scope", "planner.read"],
        check=True, capture_output=True, text=True,
    ).stdout.strip()
    srv = server_factory(
        "--tls-cert", str(pki / "server.pem"), "--tls-key", str(pki / "server.key"),
        "--auth", "jwt", "--jwt-issuer", "i", "--jwt-audience", "a", "--jwt-key", str(tmp_path / "p"),
        tls=_tls(pki),
    )
    with PlannerClient(srv.address, tls=_tls(pki), timeout_s=10, token=token) as client:
        assert client.options.call_metadata() is None  # the token is in the channel's credentials
        assert client.list_maps() == []
    with PlannerClient(srv.address, tls=_tls(pki), timeout_s=10) as anonymous:
        with pytest.raises(Unauthenticated):
            anonymous.list_maps()
