"""Conversion between :mod:`tig_client.types` and the generated protobuf messages.

Shared by the sync and the asyncio client so both send and read exactly the
same messages. Request builders are ``*_request``; readers are ``read_*``.
"""

from __future__ import annotations

import datetime
import enum
from collections.abc import Iterable, Sequence
from typing import TypeVar, cast

from google.protobuf import duration_pb2

from ._gen import planner_pb2 as pb
from .types import (
    AddObstacle,
    Bounds,
    ClearanceModel,
    Curve,
    EndpointWarning,
    EventKind,
    Flight,
    FlightEvent,
    FlightMode,
    FlightState,
    Line,
    Map,
    MapSpec,
    MapSummary,
    NoPath,
    NoPathCode,
    Obstacle,
    ObstacleChange,
    ObstacleId,
    PathMetrics,
    PlanOptions,
    PlanResult,
    PlanStatus,
    Point,
    PointLike,
    ProgressResult,
    RemoveObstacle,
    Replaced,
    ReplanKind,
    SmoothedPath,
    UpdateObstacle,
    UpdateResult,
)

E = TypeVar("E", bound=enum.IntEnum)
P = TypeVar("P", bound=int)


def _pb_enum(cls: type[P], value: enum.IntEnum) -> P:
    """One of the client's enums as the generated stubs type the proto's (the same numbers;
    the stubs' enum classes are ``int`` subclasses that are never instantiated)."""
    return cast(P, int(value))


def _enum(cls: type[E], value: int) -> E:
    """A value a newer server may send that this client does not know reads as UNSPECIFIED."""
    try:
        return cls(value)
    except ValueError:
        return cls(0)


# ---- to protobuf -----------------------------------------------------------


def point_pb(p: PointLike) -> pb.Point:
    x, y = p
    return pb.Point(x=float(x), y=float(y))


def obstacle_id_pb(oid: ObstacleId) -> pb.ObstacleId:
    # bool is an int subclass; True as an id is surely a mistake.
    if isinstance(oid, bool) or not isinstance(oid, (int, str)):
        raise TypeError(f"obstacle id must be int or str, not {type(oid).__name__}")
    return pb.ObstacleId(num=oid) if isinstance(oid, int) else pb.ObstacleId(name=oid)


def obstacle_pb(o: Obstacle) -> pb.Obstacle:
    return pb.Obstacle(id=obstacle_id_pb(o.id), x=o.x, y=o.y, a=o.a, b=o.b, theta=o.theta)


def map_spec_pb(spec: MapSpec) -> pb.MapSpec:
    b = spec.bounds
    return pb.MapSpec(
        name=spec.name,
        bounds=pb.Bounds(xmin=b.xmin, ymin=b.ymin, xmax=b.xmax, ymax=b.ymax),
        safety_margin=spec.safety_margin,
        obstacles=[obstacle_pb(o) for o in spec.obstacles],
        clearance_model=_pb_enum(pb.ClearanceModel, spec.clearance),
    )


def change_pb(change: ObstacleChange) -> pb.ObstacleChange:
    if isinstance(change, AddObstacle):
        return pb.ObstacleChange(add=obstacle_pb(change.obstacle))
    if isinstance(change, UpdateObstacle):
        return pb.ObstacleChange(update=obstacle_pb(change.obstacle))
    if isinstance(change, RemoveObstacle):
        return pb.ObstacleChange(remove=obstacle_id_pb(change.id))
    raise TypeError(f"not an obstacle change: {change!r}")


def plan_options_pb(options: PlanOptions | None) -> pb.PlanOptions | None:
    if options is None:
        return None
    msg = pb.PlanOptions(planner=_pb_enum(pb.PlannerKind, options.planner))
    for name in (
        "smoothing",
        "min_turn_radius_m",
        "sample_spacing_m",
        "alpha",
        "virtual_margin_m",
        "max_expansions",
        "sample_lines",
    ):
        value = getattr(options, name)
        if value is not None:
            setattr(msg, name, value)
    return msg


def create_map_request(spec: MapSpec, map_id: str) -> pb.CreateMapRequest:
    return pb.CreateMapRequest(map_id=map_id, spec=map_spec_pb(spec))


def delete_map_request(map_id: str, expected_version: int | None) -> pb.DeleteMapRequest:
    req = pb.DeleteMapRequest(map_id=map_id)
    if expected_version is not None:
        req.expected_version = expected_version
    return req


def update_obstacles_request(
    map_id: str, changes: Iterable[ObstacleChange], expected_version: int | None
) -> pb.UpdateObstaclesRequest:
    req = pb.UpdateObstaclesRequest(map_id=map_id, changes=[change_pb(c) for c in changes])
    if expected_version is not None:
        req.expected_version = expected_version
    return req


def plan_path_request(
    start: PointLike,
    goal: PointLike,
    map_id: str | None,
    inline_map: MapSpec | None,
    version: int,
    options: PlanOptions | None,
) -> pb.PlanPathRequest:
    if (map_id is None) == (inline_map is None):
        raise ValueError("give exactly one of map_id and inline_map")
    req = pb.PlanPathRequest(start=point_pb(start), goal=point_pb(goal), version=version)
    if map_id is not None:
        req.map_id = map_id
    else:
        req.inline_map.CopyFrom(map_spec_pb(inline_map))  # type: ignore[arg-type]
    opts = plan_options_pb(options)
    if opts is not None:
        req.options.CopyFrom(opts)
    return req


def start_flight_request(
    map_id: str,
    start: PointLike,
    goal: PointLike,
    flight_id: str,
    vehicle_id: str,
    mode: FlightMode,
    sensor_range_m: float,
    options: PlanOptions | None,
) -> pb.StartFlightRequest:
    req = pb.StartFlightRequest(
        map_id=map_id,
        flight_id=flight_id,
        vehicle_id=vehicle_id,
        start=point_pb(start),
        goal=point_pb(goal),
        mode=_pb_enum(pb.FlightMode, mode),
        sensor_range_m=sensor_range_m,
    )
    opts = plan_options_pb(options)
    if opts is not None:
        req.options.CopyFrom(opts)
    return req


def report_progress_request(
    flight_id: str, position: PointLike | None, sensed: Sequence[Obstacle]
) -> pb.ReportProgressRequest:
    req = pb.ReportProgressRequest(flight_id=flight_id, sensed=[obstacle_pb(o) for o in sensed])
    if position is not None:
        req.position.CopyFrom(point_pb(position))
    return req


# ---- from protobuf ---------------------------------------------------------


def read_point(p: pb.Point) -> Point:
    return Point(p.x, p.y)


def read_points(ps: Iterable[pb.Point]) -> tuple[Point, ...]:
    return tuple(Point(p.x, p.y) for p in ps)


def read_obstacle_id(oid: pb.ObstacleId) -> ObstacleId:
    return oid.num if oid.WhichOneof("kind") == "num" else oid.name


def read_obstacle(o: pb.Obstacle) -> Obstacle:
    return Obstacle(id=read_obstacle_id(o.id), x=o.x, y=o.y, a=o.a, b=o.b, theta=o.theta)


def read_map_spec(s: pb.MapSpec) -> MapSpec:
    b = s.bounds
    return MapSpec(
        bounds=Bounds(b.xmin, b.ymin, b.xmax, b.ymax),
        safety_margin=s.safety_margin,
        obstacles=tuple(read_obstacle(o) for o in s.obstacles),
        name=s.name,
        clearance=_enum(ClearanceModel, s.clearance_model),
    )


def read_map(m: pb.Map) -> Map:
    return Map(map_id=m.map_id, version=m.version, spec=read_map_spec(m.spec), n_flights=m.n_flights)


def read_map_summary(m: pb.MapSummary) -> MapSummary:
    return MapSummary(m.map_id, m.version, m.name, m.n_obstacles, m.n_flights)


def read_update(r: pb.UpdateObstaclesResponse) -> UpdateResult:
    return UpdateResult(r.map_id, r.version, r.n_obstacles, r.n_flights)


def read_duration(d: duration_pb2.Duration) -> datetime.timedelta:
    return datetime.timedelta(seconds=d.seconds, microseconds=d.nanos / 1000)


def read_no_path(n: pb.NoPath) -> NoPath:
    return NoPath(
        code=_enum(NoPathCode, n.code),
        message=n.message,
        obstacles=tuple(read_obstacle_id(o) for o in n.obstacles),
    )


def read_metrics(m: pb.PathMetrics) -> PathMetrics:
    return PathMetrics(
        length_m=m.length_m,
        turning_rad=m.turning_rad,
        min_clearance_inflated_m=m.min_clearance_inflated_m,
        min_clearance_real_m=m.min_clearance_real_m,
        n_points=m.n_points,
    )


def read_smoothed(s: pb.SmoothedPath) -> SmoothedPath:
    pieces: list[Line | Curve] = []
    for piece in s.pieces:
        if piece.WhichOneof("piece") == "line":
            pieces.append(Line(read_point(getattr(piece.line, "from")), read_point(piece.line.to)))
        else:
            c = piece.curve
            pieces.append(Curve(read_point(c.p0), read_point(c.p1), read_point(c.p2)))
    return SmoothedPath(
        pieces=tuple(pieces),
        polyline=read_points(s.polyline),
        min_radius_violations=tuple(s.min_radius_violations),
    )


def read_plan(r: pb.PlanPathResponse) -> PlanResult:
    return PlanResult(
        status=_enum(PlanStatus, r.status),
        no_path=read_no_path(r.no_path) if r.HasField("no_path") else None,
        map_id=r.map_id,
        map_version=r.map_version,
        planner=r.planner,
        waypoints=read_points(r.waypoints),
        smoothed=read_smoothed(r.smoothed) if r.HasField("smoothed") else None,
        raw_metrics=read_metrics(r.raw_metrics) if r.HasField("raw_metrics") else None,
        smoothed_metrics=read_metrics(r.smoothed_metrics) if r.HasField("smoothed_metrics") else None,
        expansions=r.expansions,
        plan_time=read_duration(r.plan_time),
        total_time=read_duration(r.total_time),
        cached=r.cached,
        clearance=_enum(ClearanceModel, r.clearance_model),
        warnings=tuple(read_warning(w) for w in r.warnings),
    )


def read_warning(w: pb.EndpointWarning) -> EndpointWarning:
    return EndpointWarning(
        endpoint=w.endpoint,
        obstacle=read_obstacle_id(w.obstacle),
        distance_m=w.distance_m,
        kept_m=w.kept_m,
        message=w.message,
    )


def read_flight(f: pb.Flight) -> Flight:
    return Flight(
        flight_id=f.flight_id,
        map_id=f.map_id,
        vehicle_id=f.vehicle_id,
        mode=_enum(FlightMode, f.mode),
        state=_enum(FlightState, f.state),
        position=read_point(f.position),
        goal=read_point(f.goal),
        raw_path=read_points(f.raw_path),
        flyable_path=read_points(f.flyable_path),
        map_version=f.map_version,
        seq=f.seq,
        n_known_obstacles=f.n_known_obstacles,
        blocked=read_no_path(f.blocked) if f.HasField("blocked") else None,
    )


def read_event(e: pb.FlightEvent) -> FlightEvent:
    return FlightEvent(
        kind=_enum(EventKind, e.kind),
        flight_id=e.flight_id,
        map_id=e.map_id,
        seq=e.seq,
        map_version=e.map_version,
        state=_enum(FlightState, e.state),
        replan_kind=_enum(ReplanKind, e.replan_kind),
        replaced=(
            Replaced(e.replaced.from_idx, e.replaced.to_idx, e.replaced.from_s_m, e.replaced.to_s_m)
            if e.HasField("replaced")
            else None
        ),
        subpath=read_points(e.subpath),
        blocked_by=tuple(read_obstacle_id(o) for o in e.blocked_by),
        replan_time=read_duration(e.replan_time),
        no_path=read_no_path(e.no_path) if e.HasField("no_path") else None,
        flyable_path=read_points(e.flyable_path),
        raw_path=read_points(e.raw_path),
        position=read_point(e.position) if e.HasField("position") else None,
        missed=e.missed,
    )


def read_progress(r: pb.ReportProgressResponse) -> ProgressResult:
    return ProgressResult(
        flight=read_flight(r.flight),
        event=read_event(r.event) if r.HasField("event") else None,
        map_version=r.map_version,
    )

