"""Retries: idempotent calls only, counted on the wire by a client interceptor."""

from __future__ import annotations

import threading
import time

import grpc
import pytest
from conftest import corridor_map

from tig_client import ConnectionOptions, PlannerClient, RetryPolicy, Unavailable


class CountingInterceptor(grpc.UnaryUnaryClientInterceptor):
    """Counts the attempts of each method that actually went to the channel."""

    def __init__(self) -> None:
        self.calls: dict[str, int] = {}

    def intercept_unary_unary(self, continuation, client_call_details, request):
        name = client_call_details.method.rsplit("/", 1)[-1]
        self.calls[name] = self.calls.get(name, 0) + 1
        return continuation(client_call_details, request)


FAST = RetryPolicy(max_attempts=3, initial_backoff_s=0.01, max_backoff_s=0.02)


def test_reads_are_retried_writes_are_not():
    counter = CountingInterceptor()
    opts = ConnectionOptions(address="127.0.0.1:1", timeout_s=2, retry=FAST, interceptors=(counter,))
    with PlannerClient(options=opts) as client:
        with pytest.raises(Unavailable):
            client.get_map("m")
        with pytest.raises(Unavailable):
            client.plan_path((0, 0), (1, 1), map_id="m")
        with pytest.raises(Unavailable):
            client.create_map(corridor_map())
        with pytest.raises(Unavailable):
            client.update_obstacles("m", [])
        with pytest.raises(Unavailable):
            client.start_flight("m", (0, 0), (1, 1))
    assert counter.calls == {"GetMap": 3, "PlanPath": 3, "CreateMap": 1, "UpdateObstacles": 1, "StartFlight": 1}


def test_backoff_grows_and_is_capped():
    policy = RetryPolicy(initial_backoff_s=0.1, multiplier=2, max_backoff_s=0.3)
    assert [policy.backoff_s(a) for a in (1, 2, 3, 4)] == [0.1, 0.2, 0.3, 0.3]
    with pytest.raises(ValueError):
        RetryPolicy(max_attempts=0)


def test_a_read_rides_out_a_server_that_comes_up_late(tig_binary):
    """The first attempts find nothing listening; a retry reaches the server once it is up."""
    import socket

    # Reserve a port, release it, and start the server on it a little later.
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    started: list = []

    def late_start() -> None:
        time.sleep(0.5)
        started.append(start_server_on(tig_binary, f"127.0.0.1:{port}"))

    t = threading.Thread(target=late_start)
    t.start()
    try:
        policy = RetryPolicy(max_attempts=30, initial_backoff_s=0.1, max_backoff_s=0.2)
        with PlannerClient(f"127.0.0.1:{port}", timeout_s=2, retry=policy) as client:
            assert client.list_maps() == []
    finally:
        t.join()
        for srv in started:
            srv.stop()


def start_server_on(binary, addr):
    import subprocess

    proc = subprocess.Popen(
        [str(binary), "serve", "--store", "memory", "--addr", addr], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )

    class _S:
        def stop(self) -> None:
            proc.terminate()
            proc.wait(timeout=15)

    return _S()

