"""The dataclass <-> protobuf layer, without a server."""

from __future__ import annotations

import datetime

import pytest

from tig_client import (
    AddObstacle,
    Bounds,
    ClearanceModel,
    EventKind,
    MapSpec,
    Obstacle,
    PlanOptions,
    RemoveObstacle,
    UpdateObstacle,
)
from tig_client import _convert as cv
from tig_client._gen import planner_pb2 as pb


def test_map_spec_round_trips_with_both_id_kinds():
    spec = MapSpec(Bounds(0, 0, 10, 10), 1.5, (Obstacle(1, 2, 3, 1, 1), Obstacle("1", 5, 5, 1, 2, 0.3)), "n")
    msg = cv.map_spec_pb(spec)
    assert msg.obstacles[0].id.WhichOneof("kind") == "num"
    assert msg.obstacles[1].id.WhichOneof("kind") == "name"
    assert cv.read_map_spec(msg) == spec


def test_a_map_spec_asks_for_offset_unless_told_otherwise():
    assert cv.map_spec_pb(MapSpec(Bounds(0, 0, 10, 10))).clearance_model == pb.CLEARANCE_MODEL_OFFSET
    eq1 = MapSpec(Bounds(0, 0, 10, 10), clearance=ClearanceModel.EQ1)
    assert cv.map_spec_pb(eq1).clearance_model == pb.CLEARANCE_MODEL_EQ1
    assert cv.read_map_spec(cv.map_spec_pb(eq1)) == eq1
    # A model this client does not know reads as UNSPECIFIED rather than failing.
    assert cv.read_map_spec(pb.MapSpec(clearance_model=7)).clearance == ClearanceModel.UNSPECIFIED


def test_bad_obstacle_ids_are_refused_before_sending():
    with pytest.raises(TypeError):
        cv.obstacle_id_pb(True)
    with pytest.raises(TypeError):
        cv.obstacle_id_pb(1.5)  # type: ignore[arg-type]


def test_changes_map_to_the_oneof():
    o = Obstacle("x", 1, 1, 1, 1)
    kinds = [cv.change_pb(c).WhichOneof("change") for c in (AddObstacle(o), UpdateObstacle(o), RemoveObstacle("x"))]
    assert kinds == ["add", "update", "remove"]


def test_unset_options_stay_unset_and_zero_is_sent():
    msg = cv.plan_options_pb(PlanOptions(smoothing=False, alpha=0.0))
    assert msg.HasField("smoothing") and msg.smoothing is False
    assert msg.HasField("alpha") and msg.alpha == 0.0
    assert not msg.HasField("min_turn_radius_m")
    assert cv.plan_options_pb(None) is None


def test_plan_request_needs_exactly_one_target():
    with pytest.raises(ValueError):
        cv.plan_path_request((0, 0), (1, 1), None, None, 0, None)
    with pytest.raises(ValueError):
        cv.plan_path_request((0, 0), (1, 1), "m", MapSpec(Bounds(0, 0, 1, 1)), 0, None)
    assert cv.plan_path_request((0, 0), (1, 1), "m", None, 3, None).WhichOneof("target") == "map_id"


def test_expected_version_presence():
    assert not cv.update_obstacles_request("m", [], None).HasField("expected_version")
    assert cv.update_obstacles_request("m", [], 0).HasField("expected_version")


def test_unknown_enum_values_from_a_newer_server_read_as_unspecified():
    event = cv.read_event(pb.FlightEvent(kind=99, flight_id="f"))
    assert event.kind == EventKind.UNSPECIFIED
    assert event.replaced is None and event.position is None


def test_durations_become_timedelta():
    msg = pb.FlightEvent(kind=3)
    msg.replan_time.seconds = 1
    msg.replan_time.nanos = 500_000_000
    assert cv.read_event(msg).replan_time == datetime.timedelta(seconds=1.5)
