"""gRPC failures become TigError subclasses carrying the code and the server's message."""

from __future__ import annotations

import grpc
import pytest
from conftest import corridor_map

from tig_client import (
    Aborted,
    AddObstacle,
    AlreadyExists,
    Bounds,
    ClearanceModel,
    DeadlineExceeded,
    FailedPrecondition,
    InvalidArgument,
    MapSpec,
    NotFound,
    Obstacle,
    PlanOptions,
    PlannerClient,
    PlannerKind,
    RemoveObstacle,
    ResourceExhausted,
    TigError,
    VersionMismatch,
)
from tig_client.errors import OutOfRange, ServerError, Unavailable, error_class


def test_not_found_names_the_map(client):
    with pytest.raises(NotFound) as info:
        client.get_map("no-such-map")
    err = info.value
    assert isinstance(err, TigError)
    assert err.code == grpc.StatusCode.NOT_FOUND
    assert "no-such-map" in err.message
    assert err.method == "GetMap"
    assert "NOT_FOUND" in str(err)


def test_not_found_flight_and_obstacle(client, unique_id):
    with pytest.raises(NotFound):
        client.get_flight("no-such-flight")
    map_id = unique_id()
    client.create_map(corridor_map(), map_id=map_id)
    with pytest.raises(NotFound) as info:
        client.update_obstacles(map_id, [RemoveObstacle("ghost")])
    assert "ghost" in info.value.message


def test_invalid_argument_names_the_obstacle(client, unique_id):
    bad = MapSpec(bounds=Bounds(0, 0, 100, 100), obstacles=(Obstacle("flat", 50, 50, 0.0, 3),))
    with pytest.raises(InvalidArgument) as info:
        client.create_map(bad, map_id=unique_id())
    assert info.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert "flat" in info.value.message


def test_invalid_argument_for_nan(client):
    with pytest.raises(InvalidArgument):
        client.plan_path((float("nan"), 1), (90, 90), inline_map=MapSpec(bounds=Bounds(0, 0, 100, 100)))


def test_already_exists(client, unique_id):
    map_id = unique_id()
    client.create_map(corridor_map(), map_id=map_id)
    with pytest.raises(AlreadyExists):
        client.create_map(corridor_map(), map_id=map_id)
    with pytest.raises(AlreadyExists):
        client.update_obstacles(map_id, [AddObstacle(Obstacle(0, 10, 10, 2, 2))])


def test_failed_precondition_start_inside_obstacle(client, unique_id):
    map_id = unique_id()
    client.create_map(corridor_map(), map_id=map_id)
    inside = corridor_map().obstacles[0]
    with pytest.raises(FailedPrecondition) as info:
        client.plan_path((inside.x, inside.y), (195, 50), map_id=map_id)
    assert not isinstance(info.value, VersionMismatch), "only the server's reason makes a version mismatch"


def test_stale_expected_version_is_a_version_mismatch_and_changes_nothing(client, unique_id):
    map_id = unique_id()
    client.create_map(corridor_map(), map_id=map_id)
    client.update_obstacles(map_id, [AddObstacle(Obstacle("a", 10, 10, 2, 2))], expected_version=1)
    with pytest.raises(VersionMismatch) as info:
        client.update_obstacles(map_id, [AddObstacle(Obstacle("b", 20, 10, 2, 2))], expected_version=1)
    err = info.value
    assert err.code == grpc.StatusCode.FAILED_PRECONDITION
    assert err.message == (
        f"expected_version: map {map_id} is at version 2, not the expected 1: re-read the map and retry"
    )
    # Code written for FAILED_PRECONDITION, or for the ABORTED of older servers, still catches it.
    assert isinstance(err, FailedPrecondition) and isinstance(err, Aborted)
    with pytest.raises(VersionMismatch):
        client.delete_map(map_id, expected_version=1)
    m = client.get_map(map_id)
    assert m.version == 2
    assert "b" not in {o.id for o in m.spec.obstacles}


def test_failed_batch_is_all_or_nothing(client, unique_id):
    map_id = unique_id()
    client.create_map(corridor_map(), map_id=map_id)
    with pytest.raises(NotFound):
        client.update_obstacles(map_id, [AddObstacle(Obstacle("ok", 10, 10, 2, 2)), RemoveObstacle("missing")])
    m = client.get_map(map_id)
    assert m.version == 1 and "ok" not in {o.id for o in m.spec.obstacles}


def test_resource_exhausted_names_the_limit(server_factory):
    srv = server_factory("--max-maps", "1")
    with PlannerClient(srv.address) as client:
        client.create_map(corridor_map())
        with pytest.raises(ResourceExhausted) as info:
            client.create_map(corridor_map())
    assert "max-maps" in info.value.message


def test_deadline_exceeded(client, unique_id):
    # The exact optimum among 1,600 obstacles takes seconds; the deadline is
    # 300 ms, long enough that the server's planner (not a transport timer
    # racing a 1 ms deadline) is what answers.
    # EQ1: this test is about the deadline, and under OFFSET (the default) fitting the covers of
    # 1,600 elongated obstacles takes a debug server longer than CreateMap's deadline.
    obstacles = tuple(Obstacle(i, 10 + (i % 40) * 24.5, 10 + (i // 40) * 24.5, 6, 4, i * 0.1) for i in range(1600))
    spec = MapSpec(bounds=Bounds(0, 0, 1000, 1000), safety_margin=1, obstacles=obstacles, clearance=ClearanceModel.EQ1)
    map_id = unique_id()
    client.create_map(spec, map_id=map_id)
    exact = PlanOptions(planner=PlannerKind.TANGENT_GRAPH)
    with pytest.raises(DeadlineExceeded) as info:
        client.plan_path((0.5, 0.5), (999.5, 999.5), map_id=map_id, options=exact, timeout=0.3)
    assert info.value.code == grpc.StatusCode.DEADLINE_EXCEEDED


def test_unavailable_when_nothing_listens():
    # Port 1 on localhost: connection refused at once.
    with PlannerClient("127.0.0.1:1", timeout_s=2, retry=_no_retry()) as client:
        with pytest.raises(Unavailable) as info:
            client.list_maps()
    assert info.value.code == grpc.StatusCode.UNAVAILABLE


def test_every_status_code_maps_to_a_class():
    for code in grpc.StatusCode:
        if code == grpc.StatusCode.OK:
            continue
        assert issubclass(error_class(code), TigError)
    assert error_class(grpc.StatusCode.OUT_OF_RANGE) is OutOfRange
    assert issubclass(OutOfRange, InvalidArgument)
    assert error_class(grpc.StatusCode.INTERNAL) is ServerError
    assert error_class(grpc.StatusCode.FAILED_PRECONDITION, "VERSION_MISMATCH") is VersionMismatch
    assert error_class(grpc.StatusCode.FAILED_PRECONDITION) is FailedPrecondition
    assert error_class(grpc.StatusCode.ABORTED) is Aborted
    # A reason under another code is not trusted to mean the same.
    assert error_class(grpc.StatusCode.INTERNAL, "VERSION_MISMATCH") is ServerError


def _no_retry():
    from tig_client import RetryPolicy

    return RetryPolicy(max_attempts=1)


def test_tls_channel_against_the_plaintext_server_fails_cleanly(server):
    """The shared server speaks plaintext, so this checks that TlsConfig really makes a TLS
    channel (the handshake fails) and that the failure is a TigError, not a hang (TLS that
    works: test_tls.py)."""
    from tig_client import TlsConfig

    with PlannerClient(server.address, tls=TlsConfig(server_name="localhost"), timeout_s=3, retry=_no_retry()) as c:
        with pytest.raises(Unavailable):
            c.list_maps()
