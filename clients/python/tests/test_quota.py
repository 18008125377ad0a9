"""A tenant's rate quota surfaces as ResourceExhausted with retry_after_ms from the server's
``tig-retry-after-ms`` trailer; the retry policy waits at least that long."""

from __future__ import annotations

import time

import grpc
from conftest import corridor_map

from tig_client import PlannerClient, ResourceExhausted, RetryPolicy, TigError
from tig_client.errors import from_rpc_error

ONCE = RetryPolicy(max_attempts=1)


def test_rate_quota_raises_resource_exhausted_with_retry_after(server_factory) -> None:
    srv = server_factory("--quota-plans-per-s", "2", "--quota-plan-burst", "1")
    with PlannerClient(srv.address, timeout_s=10, retry=ONCE) as client:
        client.create_map(corridor_map(), "m")
        client.plan_path((5, 5), (195, 95), map_id="m")
        try:
            client.plan_path((5, 5), (195, 95), map_id="m")
        except ResourceExhausted as e:
            assert isinstance(e, TigError)
            assert e.code == grpc.StatusCode.RESOURCE_EXHAUSTED
            assert "PlanPath rate quota of 2/s (burst 1)" in e.message
            assert e.retry_after_ms is not None and 1 <= e.retry_after_ms <= 500, e.retry_after_ms
            time.sleep(e.retry_after_ms / 1000)
        else:
            raise AssertionError("the second plan of a burst of 1 was admitted")
        client.plan_path((5, 5), (195, 95), map_id="m")
    # With retries, the client waits as long as the server said and gets through.
    with PlannerClient(srv.address, timeout_s=10, retry=RetryPolicy(max_attempts=3, initial_backoff_s=0.001)) as c:
        c.plan_path((5, 5), (195, 95), map_id="m")
        c.plan_path((5, 5), (195, 95), map_id="m")


class _Refused(grpc.RpcError):
    def __init__(self, trailers: tuple[tuple[str, str], ...]) -> None:
        self._trailers = trailers

    def code(self) -> grpc.StatusCode:
        return grpc.StatusCode.RESOURCE_EXHAUSTED

    def details(self) -> str:
        return "limit"

    def trailing_metadata(self):
        return self._trailers


def test_retry_after_is_none_without_the_trailer_and_the_wait_honours_it() -> None:
    limited = from_rpc_error(_Refused((("tig-retry-after-ms", "750"),)), "PlanPath")
    assert isinstance(limited, ResourceExhausted) and limited.retry_after_ms == 750
    shed = from_rpc_error(_Refused(()), "PlanPath")
    assert isinstance(shed, ResourceExhausted) and shed.retry_after_ms is None
    policy = RetryPolicy(initial_backoff_s=0.1)
    assert policy.wait_s(limited, 1) == 0.75
    assert policy.wait_s(shed, 1) == 0.1
