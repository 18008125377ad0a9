"""Every unary RPC of the sync client against the real server."""

from __future__ import annotations

import datetime
import math

import pytest
from conftest import corridor_map

from tig_client import (
    AddObstacle,
    AlreadyExists,
    Bounds,
    ClearanceModel,
    Curve,
    FlightMode,
    FlightState,
    InvalidArgument,
    Line,
    MapSpec,
    NoPathCode,
    NotFound,
    Obstacle,
    PlannerKind,
    PlanOptions,
    PlanStatus,
    Point,
    RemoveObstacle,
    UpdateObstacle,
)


def test_health_is_serving(client):
    assert client.health() == "SERVING"


def test_create_get_list_delete_map(client, unique_id):
    map_id = unique_id("m-")
    spec = corridor_map()
    created = client.create_map(spec, map_id=map_id)
    assert created.map_id == map_id
    assert created.version == 1
    assert created.n_flights == 0
    # The server stores exactly what was sent, ids keep their Python type.
    assert created.spec == spec

    got = client.get_map(map_id)
    assert got == created
    assert client.get_map(map_id, version=1) == created

    summaries = {s.map_id: s for s in client.list_maps()}
    assert summaries[map_id].n_obstacles == len(spec.obstacles)
    assert summaries[map_id].name == "corridor"
    assert summaries[map_id].version == 1

    assert client.delete_map(map_id) == 0
    assert map_id not in {s.map_id for s in client.list_maps()}


def test_server_picks_a_map_id(client):
    created = client.create_map(corridor_map())
    assert created.map_id.startswith("map-")
    client.delete_map(created.map_id)


def test_string_and_integer_obstacle_ids_round_trip(client, unique_id):
    spec = MapSpec(
        bounds=Bounds(0, 0, 100, 100),
        obstacles=(Obstacle(7, 30, 30, 5, 3), Obstacle("7", 70, 70, 5, 3, theta=1.0)),
    )
    m = client.create_map(spec, map_id=unique_id())
    assert [o.id for o in m.spec.obstacles] == [7, "7"]


def test_update_obstacles_add_update_remove_in_one_batch(client, unique_id):
    map_id = unique_id()
    client.create_map(corridor_map(3), map_id=map_id)
    result = client.update_obstacles(
        map_id,
        [
            AddObstacle(Obstacle("new", 100, 20, 4, 4)),
            UpdateObstacle(Obstacle(1, 100, 80, 6, 3)),
            RemoveObstacle(2),
        ],
        expected_version=1,
    )
    assert result.version == 2
    assert result.n_obstacles == 3
    obstacles = {o.id: o for o in client.get_map(map_id).spec.obstacles}
    assert set(obstacles) == {0, 1, "new"}
    assert (obstacles[1].x, obstacles[1].y) == (100, 80)
    # The old version is still there to read.
    assert {o.id for o in client.get_map(map_id, version=1).spec.obstacles} == {0, 1, 2}


def test_writes_retried_with_a_request_id_happen_once(client, unique_id):
    map_id = unique_id()
    first = client.create_map(corridor_map(3), map_id=map_id, request_id=f"{map_id}-create")
    assert client.create_map(corridor_map(3), map_id=map_id, request_id=f"{map_id}-create") == first
    with pytest.raises(AlreadyExists):
        client.create_map(corridor_map(3), map_id=map_id)
    change = [AddObstacle(Obstacle("new", 100, 20, 4, 4))]
    once = client.update_obstacles(map_id, change, expected_version=1, request_id=f"{map_id}-update")
    again = client.update_obstacles(map_id, change, expected_version=1, request_id=f"{map_id}-update")
    assert once == again and once.version == 2
    assert client.get_map(map_id).version == 2
    with pytest.raises(InvalidArgument, match="request_id"):
        client.update_obstacles(map_id, change, expected_version=2, request_id=f"{map_id}-update")


def test_maps_keep_the_margin_from_real_obstacles_by_default_and_answers_say_which_model(client, unique_id):
    # A long thin wall: under Eq. 1 a path past its tip comes closer than the margin.
    wall = Obstacle("wall", 100, 50, 40, 1.5, theta=0.3)
    spec = MapSpec(bounds=Bounds(0, 0, 200, 100), safety_margin=3, obstacles=(wall,))
    map_id = unique_id()
    assert client.create_map(spec, map_id=map_id).spec.clearance == ClearanceModel.OFFSET
    assert client.get_map(map_id).spec.clearance == ClearanceModel.OFFSET
    plan = client.plan_path((5, 50), (195, 60), map_id=map_id)
    assert plan.ok and plan.clearance == ClearanceModel.OFFSET and plan.warnings == ()
    for metrics in (plan.raw_metrics, plan.smoothed_metrics):
        assert metrics is not None and metrics.min_clearance_real_m >= 3 - 1e-6
    inline = client.plan_path((5, 50), (195, 60), inline_map=spec)
    assert inline.clearance == ClearanceModel.OFFSET
    eq1 = MapSpec(bounds=spec.bounds, safety_margin=3, obstacles=(wall,), clearance=ClearanceModel.EQ1)
    eq1_id = unique_id()
    assert client.create_map(eq1, map_id=eq1_id).spec.clearance == ClearanceModel.EQ1
    assert client.plan_path((5, 50), (195, 60), map_id=eq1_id).clearance == ClearanceModel.EQ1


def test_plan_on_stored_map(client, unique_id):
    map_id = unique_id()
    client.create_map(corridor_map(), map_id=map_id)
    plan = client.plan_path((5, 50), (195, 50), map_id=map_id)
    assert plan.ok and plan.status == PlanStatus.OK
    assert plan.map_id == map_id and plan.map_version == 1
    assert plan.planner == "s-tig"
    assert plan.waypoints[0] == Point(5, 50) and plan.waypoints[-1] == Point(195, 50)
    assert plan.raw_metrics is not None and plan.raw_metrics.length_m >= 190.0
    assert plan.raw_metrics.min_clearance_inflated_m >= 0
    # Smoothing is on by default: lines and Bezier turns, a sampled polyline.
    assert plan.smoothed is not None
    assert any(isinstance(p, Curve) for p in plan.smoothed.pieces)
    assert any(isinstance(p, Line) for p in plan.smoothed.pieces)
    assert plan.smoothed.polyline[0] == Point(5, 50)
    assert plan.smoothed_metrics is not None
    assert isinstance(plan.total_time, datetime.timedelta) and plan.total_time >= plan.plan_time
    # The same query again is answered from the server's plan cache.
    assert not plan.cached
    again = client.plan_path((5, 50), (195, 50), map_id=map_id)
    assert again.cached and again.waypoints == plan.waypoints


def test_plan_inline_with_options(client):
    plan = client.plan_path(
        (5, 50),
        (195, 50),
        inline_map=corridor_map(),
        options=PlanOptions(planner=PlannerKind.S_TIG_PAPER, smoothing=False, alpha=2.0, virtual_margin_m=1.5),
    )
    assert plan.ok
    assert plan.planner == "s-tig-paper"
    assert plan.map_id == "" and plan.map_version == 0
    assert plan.smoothed is None


def test_plan_at_an_older_version(client, unique_id):
    map_id = unique_id()
    client.create_map(MapSpec(bounds=Bounds(0, 0, 100, 100)), map_id=map_id)
    client.update_obstacles(map_id, [AddObstacle(Obstacle("wall", 50, 50, 5, 60))])
    old = client.plan_path((10, 50), (90, 50), map_id=map_id, version=1)
    assert old.map_version == 1 and len(old.waypoints) == 2  # straight line on the empty map
    new = client.plan_path((10, 50), (90, 50), map_id=map_id)
    assert new.map_version == 2


def test_no_path_is_an_answer_not_an_exception(client):
    # The goal is inside no obstacle but walled off by one ellipse spanning the map.
    spec = MapSpec(bounds=Bounds(0, 0, 100, 100), obstacles=(Obstacle("wall", 50, 50, 5, 80),))
    plan = client.plan_path((10, 50), (90, 50), inline_map=spec)
    assert not plan.ok and plan.status == PlanStatus.NO_PATH
    assert plan.no_path is not None
    assert plan.no_path.code == NoPathCode.SEPARATED
    assert "wall" in plan.no_path.obstacles
    assert plan.waypoints == ()


def test_flights_start_get_list_report_end(client, unique_id):
    map_id = unique_id()
    client.create_map(corridor_map(), map_id=map_id)
    flight = client.start_flight(map_id, (5, 50), (195, 50), flight_id=unique_id("f-"), vehicle_id="uav-1")
    assert flight.state == FlightState.ACTIVE
    assert flight.mode == FlightMode.KNOWN
    assert flight.vehicle_id == "uav-1"
    assert flight.position == Point(5, 50) and flight.goal == Point(195, 50)
    assert flight.raw_path[0] == Point(5, 50) and flight.raw_path[-1] == Point(195, 50)
    assert len(flight.flyable_path) >= len(flight.raw_path)

    other = client.start_flight(map_id, (5, 20), (195, 80), mode=FlightMode.UNKNOWN, sensor_range_m=30)
    assert other.flight_id.startswith("flight-")
    assert other.mode == FlightMode.UNKNOWN

    assert client.get_flight(flight.flight_id).flight_id == flight.flight_id
    assert {f.flight_id for f in client.list_flights(map_id)} == {flight.flight_id, other.flight_id}
    assert flight.flight_id in {f.flight_id for f in client.list_flights()}
    assert client.get_map(map_id).n_flights == 2

    # Progress along the path, then a sensed obstacle: added to the map for every flight.
    progress = client.report_progress(flight.flight_id, position=flight.flyable_path[1])
    assert progress.flight.position == flight.flyable_path[1]
    assert progress.map_version == 1
    sensed = client.report_progress(other.flight_id, sensed=[Obstacle("seen", 180, 10, 3, 3)])
    assert sensed.map_version == 2
    assert "seen" in {o.id for o in client.get_map(map_id).spec.obstacles}

    client.end_flight(other.flight_id)
    # An ended flight is gone: not listed, NOT_FOUND when asked for.
    assert [f.flight_id for f in client.list_flights(map_id)] == [flight.flight_id]
    with pytest.raises(NotFound):
        client.get_flight(other.flight_id)
    assert client.delete_map(map_id) == 1  # the remaining active flight ends with the map


def test_report_progress_that_causes_a_replan_returns_the_event(client, unique_id):
    map_id = unique_id()
    client.create_map(MapSpec(bounds=Bounds(0, 0, 200, 100), safety_margin=1), map_id=map_id)
    flight = client.start_flight(map_id, (10, 50), (190, 50))
    assert len(flight.raw_path) == 2
    result = client.report_progress(flight.flight_id, position=(20, 50), sensed=[Obstacle("rock", 100, 50, 10, 10)])
    assert result.event is not None
    assert result.event.kind.name == "REPLANNED"
    assert "rock" in result.event.blocked_by
    assert len(result.flight.raw_path) > 2
    # Every point of the new path stays out of the inflated rock (radius 11).
    for p in result.flight.raw_path:
        assert math.hypot(p.x - 100, p.y - 50) >= 11 - 1e-6
