"""Plain, typed values for the ``tig.v1`` API: what the client methods take and return.

Everything is an immutable dataclass (or a ``NamedTuple`` for points) with
Python types: obstacle ids are ``int`` or ``str`` (the integer 7 and the string
"7" are different ids, as on the server), durations are ``datetime.timedelta``,
enums are ``IntEnum`` with the proto's numbers, printed as their names. Units are metres and
radians, angles counter-clockwise from +x. Conversion to and from the generated protobuf
messages lives in :mod:`tig_client._convert`, so these classes stay plain data.
"""

from __future__ import annotations

import datetime
import enum
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Generic, NamedTuple, TypeVar, Union

T = TypeVar("T")

ObstacleId = Union[int, str]
"""An obstacle id: an ``int`` or a non-empty ``str`` of at most 128 bytes."""


class Point(NamedTuple):
    """A point in the map's frame, metres. A plain ``(x, y)`` tuple works wherever a Point is taken."""

    x: float
    y: float


PointLike = Union[Point, tuple[float, float]]


class _NamedEnum(enum.IntEnum):
    """An ``IntEnum`` (the proto's numbers, compares equal to them) that prints as its name:
    ``str()`` and ``f"{x}"`` give ``"OK"``, ``repr()`` gives ``PlanStatus.OK``, so a printed
    :class:`PlanResult` reads ``status=PlanStatus.OK`` rather than ``1`` or
    ``<PlanStatus.OK: 1>``. A format spec of a number type (``f"{x:d}"``, ``f"{x:03x}"``)
    formats the number, any other (``f"{x:>10}"``) the name."""

    def __str__(self) -> str:
        return self.name

    def __repr__(self) -> str:
        return f"{type(self).__name__}.{self.name}"

    def __format__(self, spec: str) -> str:
        numeric = spec != "" and spec[-1] in "bcdeEfFgGnoxX%"
        return int(self).__format__(spec) if numeric else self.name.__format__(spec)


class PlannerKind(_NamedEnum):
    UNSPECIFIED = 0
    #: S-TIG ranked by cost so far plus Eq. 3 (the server's default).
    S_TIG = 1
    #: S-TIG ranked by Eq. 3 exactly as printed in the paper.
    S_TIG_PAPER = 2
    #: The baselines, with their default parameters (``alpha`` and
    #: ``virtual_margin_m`` apply to S-TIG only; flights always use S-TIG).
    ASTAR = 3
    PRM = 4
    PRM_SHORTCUT = 5
    RRT_STAR = 6
    RRT_STAR_SHORTCUT = 7
    #: The exact shortest path among the inflated ellipses.
    TANGENT_GRAPH = 8
    APPATT = 9
    APF = 10


class ClearanceModel(_NamedEnum):
    """What a map's ``safety_margin`` promises."""

    #: The server's default (``OFFSET``); answers never carry it.
    UNSPECIFIED = 0
    #: Every point of every returned raw and smoothed path keeps at least ``safety_margin`` from
    #: every real obstacle, checked exactly (the client's default).
    OFFSET = 1
    #: The paper's Eq. 1: paths stay out of the ellipse with semi-axes ``a + r``, ``b + r``, which
    #: near the tips of an elongated obstacle is closer than ``r`` to it.
    EQ1 = 2


class PlanStatus(_NamedEnum):
    UNSPECIFIED = 0
    OK = 1
    NO_PATH = 2


class NoPathCode(_NamedEnum):
    UNSPECIFIED = 0
    SEPARATED = 1
    GOAL_COVERED = 2
    SEARCH_EXHAUSTED = 3
    EXPANSION_LIMIT = 4
    VEHICLE_INSIDE = 5
    #: From the baseline planners.
    GRID_TOO_LARGE = 6
    LOCAL_MINIMUM = 7
    SAMPLES_EXHAUSTED = 8
    INFEASIBLE = 9


class FlightMode(_NamedEnum):
    UNSPECIFIED = 0
    #: Every obstacle of the map, and every later change at once (the default).
    KNOWN = 1
    #: The map at take-off; later changes once within ``sensor_range_m`` (Algorithm 2).
    PARTIAL = 2
    #: Only obstacles sensed within ``sensor_range_m`` (Algorithm 3).
    UNKNOWN = 3


class FlightState(_NamedEnum):
    UNSPECIFIED = 0
    ACTIVE = 1
    BLOCKED = 2
    ENDED = 3


class EventKind(_NamedEnum):
    UNSPECIFIED = 0
    #: Current state and full remaining path: first on every watch and after RESYNC.
    SNAPSHOT = 1
    #: A new flight with its initial path (map watchers).
    STARTED = 2
    #: A changed obstacle blocked the remaining path; see ``replaced``/``subpath``/``blocked_by``.
    REPLANNED = 3
    #: The known obstacles block every way to the goal (``no_path``).
    BLOCKED = 4
    ENDED = 5
    #: This watcher fell behind or resumed after events no longer kept (``missed`` events);
    #: SNAPSHOTs follow.
    RESYNC = 6
    #: A BLOCKED flight's path is clear again.
    CLEARED = 7
    #: The map reached ``map_version`` (map streams; no ``flight_id``).
    MAP_UPDATED = 8
    #: The map was deleted: the last event of a map stream.
    MAP_DELETED = 9


class ReplanKind(_NamedEnum):
    UNSPECIFIED = 0
    #: Only the blocked stretch was replanned and spliced in.
    SPLICE = 1
    #: No local detour was clear: replanned from the position to the goal.
    FROM_POSITION = 2
    #: The raw path was clear but its smoothing was not: smoothed again.
    RESMOOTH = 3


@dataclass(frozen=True, slots=True)
class Bounds:
    """The rectangle a vehicle must stay in; ``min < max`` on both axes."""

    xmin: float
    ymin: float
    xmax: float
    ymax: float


@dataclass(frozen=True, slots=True)
class Obstacle:
    """A real (uninflated) elliptic obstacle: centre ``(x, y)``, semi-axes ``a``, ``b`` > 0 along
    its own axes, rotation ``theta`` radians."""

    id: ObstacleId
    x: float
    y: float
    a: float
    b: float
    theta: float = 0.0


@dataclass(frozen=True, slots=True)
class MapSpec:
    """A map's content, for :meth:`PlannerClient.create_map` or inline planning.

    ``safety_margin`` is r_safe (metres, >= 0) in the sense ``clearance`` gives it: under
    ``OFFSET`` (the default) every returned path keeps at least that distance from every real
    obstacle; under ``EQ1`` it is added to both semi-axes (the paper's Eq. 1). A map read back
    from the server (:meth:`PlannerClient.get_map`) states the model it is planned under.
    """

    bounds: Bounds
    safety_margin: float = 0.0
    obstacles: tuple[Obstacle, ...] = ()
    name: str = ""
    clearance: ClearanceModel = ClearanceModel.OFFSET

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> MapSpec:
        """The map of a parsed map file of the CLI (``tig plan map.json``), e.g. ``json.load``'s
        result: the same field names and defaults (``name`` "", ``clearance`` "offset"); ``start``,
        ``goal`` and unknown fields (``family``, ``expect``, ...) are ignored.

        Raises :class:`~tig_client.MapFormatError` (a ``ValueError``) naming the field when the
        document is not of that format; the ranges are checked by the server.
        """
        # Imported here: _mapfile builds on this module.
        from ._mapfile import map_spec_from_json

        return map_spec_from_json(doc)

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> MapSpec:
        """The map of a map file of the CLI (see :meth:`from_json`); errors start with the path,
        and a file that is not JSON raises :class:`~tig_client.MapFormatError` too."""
        from ._mapfile import map_spec_from_file

        return map_spec_from_file(path)


@dataclass(frozen=True, slots=True)
class Map:
    """A stored map at one version (versions start at 1; every change bumps by one)."""

    map_id: str
    version: int
    spec: MapSpec
    n_flights: int


@dataclass(frozen=True, slots=True)
class MapSummary:
    map_id: str
    version: int
    name: str
    n_obstacles: int
    n_flights: int


@dataclass(frozen=True, slots=True)
class Page(Generic[T]):
    """One page of a listing (:meth:`PlannerClient.list_maps_page`, ``list_flights_page``)."""

    items: tuple[T, ...]
    #: Pass it as ``page_token`` (with the same other arguments) for the next page; empty on
    #: the last page.
    next_page_token: str


@dataclass(frozen=True, slots=True)
class AddObstacle:
    """Adds a new obstacle (ALREADY_EXISTS if the id is taken)."""

    obstacle: Obstacle


@dataclass(frozen=True, slots=True)
class UpdateObstacle:
    """New geometry for an existing id (NOT_FOUND if unknown)."""

    obstacle: Obstacle


@dataclass(frozen=True, slots=True)
class RemoveObstacle:
    """Removes an obstacle (NOT_FOUND if unknown)."""

    id: ObstacleId


ObstacleChange = Union[AddObstacle, UpdateObstacle, RemoveObstacle]


@dataclass(frozen=True, slots=True)
class UpdateResult:
    """The map after an obstacle batch: its new version and counts."""

    map_id: str
    version: int
    n_obstacles: int
    n_flights: int


@dataclass(frozen=True, slots=True)
class PlanOptions:
    """How to plan; ``None`` leaves the server's default (see the proto for each)."""

    planner: PlannerKind = PlannerKind.UNSPECIFIED
    smoothing: bool | None = None
    min_turn_radius_m: float | None = None
    sample_spacing_m: float | None = None
    alpha: float | None = None
    virtual_margin_m: float | None = None
    max_expansions: int | None = None
    #: Also sample straight pieces every ``sample_spacing_m`` (default: one polyline segment each).
    sample_lines: bool | None = None


@dataclass(frozen=True, slots=True)
class NoPath:
    """Why there is no path: a code, the reason in words, the obstacles involved."""

    code: NoPathCode
    message: str
    obstacles: tuple[ObstacleId, ...] = ()


@dataclass(frozen=True, slots=True)
class Line:
    start: Point
    end: Point


@dataclass(frozen=True, slots=True)
class Curve:
    """A smoothed turn: quadratic Bezier whose middle control point ``p1`` is the raw waypoint."""

    p0: Point
    p1: Point
    p2: Point


@dataclass(frozen=True, slots=True)
class SmoothedPath:
    pieces: tuple[Line | Curve, ...]
    polyline: tuple[Point, ...]
    #: Indices into the waypoints of turns that could not meet ``min_turn_radius_m``.
    min_radius_violations: tuple[int, ...] = ()


@dataclass(frozen=True, slots=True)
class PathMetrics:
    """The paper's section 5.2 measures of one path."""

    length_m: float
    turning_rad: float
    min_clearance_inflated_m: float
    min_clearance_real_m: float
    n_points: int


@dataclass(frozen=True, slots=True)
class EndpointWarning:
    """A start or goal closer than the safety margin to a real obstacle (legal outside its Eq. 1
    ellipse): the path leaves it outward, keeping ``kept_m`` from that obstacle."""

    endpoint: str
    obstacle: ObstacleId
    distance_m: float
    kept_m: float
    message: str


@dataclass(frozen=True, slots=True)
class PlanResult:
    """The answer of :meth:`PlannerClient.plan_path`. "No path" is an answer, not an exception:
    check :attr:`ok` or :attr:`status`, and :attr:`no_path` for the reason."""

    status: PlanStatus
    no_path: NoPath | None
    map_id: str
    map_version: int
    planner: str
    waypoints: tuple[Point, ...]
    smoothed: SmoothedPath | None
    raw_metrics: PathMetrics | None
    smoothed_metrics: PathMetrics | None
    expansions: int
    plan_time: datetime.timedelta
    total_time: datetime.timedelta
    #: Served from the server's plan cache: the same map version, start, goal and options were
    #: planned before; the times and expansions are those of that computation.
    cached: bool = False
    #: The model the path was planned and verified under (never ``UNSPECIFIED`` from a server
    #: that knows the field).
    clearance: ClearanceModel = ClearanceModel.UNSPECIFIED
    #: Endpoints too close to an obstacle to keep the margin from it.
    warnings: tuple[EndpointWarning, ...] = ()

    @property
    def ok(self) -> bool:
        return self.status == PlanStatus.OK


@dataclass(frozen=True, slots=True)
class Flight:
    """A flight's state and remaining path (position to goal)."""

    flight_id: str
    map_id: str
    vehicle_id: str
    mode: FlightMode
    state: FlightState
    position: Point
    goal: Point
    raw_path: tuple[Point, ...]
    flyable_path: tuple[Point, ...]
    map_version: int
    seq: int
    n_known_obstacles: int
    blocked: NoPath | None = None


@dataclass(frozen=True, slots=True)
class Replaced:
    """The stretch of the old remaining raw path a replan replaced (vertex indices, both ends
    kept, and the same stretch as arc length from the vehicle's position)."""

    from_idx: int
    to_idx: int
    from_s_m: float
    to_s_m: float


@dataclass(frozen=True, slots=True)
class FlightEvent:
    """One event of a watch stream. Which fields are meaningful depends on :attr:`kind`."""

    kind: EventKind
    flight_id: str
    map_id: str
    seq: int
    map_version: int
    state: FlightState
    replan_kind: ReplanKind = ReplanKind.UNSPECIFIED
    replaced: Replaced | None = None
    subpath: tuple[Point, ...] = ()
    blocked_by: tuple[ObstacleId, ...] = ()
    replan_time: datetime.timedelta = field(default_factory=datetime.timedelta)
    no_path: NoPath | None = None
    flyable_path: tuple[Point, ...] = ()
    raw_path: tuple[Point, ...] = ()
    position: Point | None = None
    missed: int = 0


@dataclass(frozen=True, slots=True)
class ProgressResult:
    """The answer of :meth:`PlannerClient.report_progress`."""

    flight: Flight
    #: The replan the report caused, if any.
    event: FlightEvent | None
    #: The map's version after the report (bumped when obstacles were sensed).
    map_version: int
