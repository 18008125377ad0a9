import datetime

from google.protobuf import duration_pb2 as _duration_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class ClearanceModel(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    CLEARANCE_MODEL_UNSPECIFIED: _ClassVar[ClearanceModel]
    CLEARANCE_MODEL_OFFSET: _ClassVar[ClearanceModel]
    CLEARANCE_MODEL_EQ1: _ClassVar[ClearanceModel]

class PlannerKind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    PLANNER_KIND_UNSPECIFIED: _ClassVar[PlannerKind]
    PLANNER_KIND_S_TIG: _ClassVar[PlannerKind]
    PLANNER_KIND_S_TIG_PAPER: _ClassVar[PlannerKind]
    PLANNER_KIND_ASTAR: _ClassVar[PlannerKind]
    PLANNER_KIND_PRM: _ClassVar[PlannerKind]
    PLANNER_KIND_PRM_SHORTCUT: _ClassVar[PlannerKind]
    PLANNER_KIND_RRT_STAR: _ClassVar[PlannerKind]
    PLANNER_KIND_RRT_STAR_SHORTCUT: _ClassVar[PlannerKind]
    PLANNER_KIND_TANGENT_GRAPH: _ClassVar[PlannerKind]
    PLANNER_KIND_APPATT: _ClassVar[PlannerKind]
    PLANNER_KIND_APF: _ClassVar[PlannerKind]

class PlanStatus(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    PLAN_STATUS_UNSPECIFIED: _ClassVar[PlanStatus]
    PLAN_STATUS_OK: _ClassVar[PlanStatus]
    PLAN_STATUS_NO_PATH: _ClassVar[PlanStatus]

class NoPathCode(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    NO_PATH_CODE_UNSPECIFIED: _ClassVar[NoPathCode]
    NO_PATH_CODE_SEPARATED: _ClassVar[NoPathCode]
    NO_PATH_CODE_GOAL_COVERED: _ClassVar[NoPathCode]
    NO_PATH_CODE_SEARCH_EXHAUSTED: _ClassVar[NoPathCode]
    NO_PATH_CODE_EXPANSION_LIMIT: _ClassVar[NoPathCode]
    NO_PATH_CODE_VEHICLE_INSIDE: _ClassVar[NoPathCode]
    NO_PATH_CODE_GRID_TOO_LARGE: _ClassVar[NoPathCode]
    NO_PATH_CODE_LOCAL_MINIMUM: _ClassVar[NoPathCode]
    NO_PATH_CODE_SAMPLES_EXHAUSTED: _ClassVar[NoPathCode]
    NO_PATH_CODE_INFEASIBLE: _ClassVar[NoPathCode]

class FlightMode(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    FLIGHT_MODE_UNSPECIFIED: _ClassVar[FlightMode]
    FLIGHT_MODE_KNOWN: _ClassVar[FlightMode]
    FLIGHT_MODE_PARTIAL: _ClassVar[FlightMode]
    FLIGHT_MODE_UNKNOWN: _ClassVar[FlightMode]

class FlightState(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    FLIGHT_STATE_UNSPECIFIED: _ClassVar[FlightState]
    FLIGHT_STATE_ACTIVE: _ClassVar[FlightState]
    FLIGHT_STATE_BLOCKED: _ClassVar[FlightState]
    FLIGHT_STATE_ENDED: _ClassVar[FlightState]

class EventKind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    EVENT_KIND_UNSPECIFIED: _ClassVar[EventKind]
    EVENT_KIND_SNAPSHOT: _ClassVar[EventKind]
    EVENT_KIND_STARTED: _ClassVar[EventKind]
    EVENT_KIND_REPLANNED: _ClassVar[EventKind]
    EVENT_KIND_BLOCKED: _ClassVar[EventKind]
    EVENT_KIND_ENDED: _ClassVar[EventKind]
    EVENT_KIND_RESYNC: _ClassVar[EventKind]
    EVENT_KIND_CLEARED: _ClassVar[EventKind]
    EVENT_KIND_MAP_UPDATED: _ClassVar[EventKind]
    EVENT_KIND_MAP_DELETED: _ClassVar[EventKind]

class ReplanKind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    REPLAN_KIND_UNSPECIFIED: _ClassVar[ReplanKind]
    REPLAN_KIND_SPLICE: _ClassVar[ReplanKind]
    REPLAN_KIND_FROM_POSITION: _ClassVar[ReplanKind]
    REPLAN_KIND_RESMOOTH: _ClassVar[ReplanKind]
CLEARANCE_MODEL_UNSPECIFIED: ClearanceModel
CLEARANCE_MODEL_OFFSET: ClearanceModel
CLEARANCE_MODEL_EQ1: ClearanceModel
PLANNER_KIND_UNSPECIFIED: PlannerKind
PLANNER_KIND_S_TIG: PlannerKind
PLANNER_KIND_S_TIG_PAPER: PlannerKind
PLANNER_KIND_ASTAR: PlannerKind
PLANNER_KIND_PRM: PlannerKind
PLANNER_KIND_PRM_SHORTCUT: PlannerKind
PLANNER_KIND_RRT_STAR: PlannerKind
PLANNER_KIND_RRT_STAR_SHORTCUT: PlannerKind
PLANNER_KIND_TANGENT_GRAPH: PlannerKind
PLANNER_KIND_APPATT: PlannerKind
PLANNER_KIND_APF: PlannerKind
PLAN_STATUS_UNSPECIFIED: PlanStatus
PLAN_STATUS_OK: PlanStatus
PLAN_STATUS_NO_PATH: PlanStatus
NO_PATH_CODE_UNSPECIFIED: NoPathCode
NO_PATH_CODE_SEPARATED: NoPathCode
NO_PATH_CODE_GOAL_COVERED: NoPathCode
NO_PATH_CODE_SEARCH_EXHAUSTED: NoPathCode
NO_PATH_CODE_EXPANSION_LIMIT: NoPathCode
NO_PATH_CODE_VEHICLE_INSIDE: NoPathCode
NO_PATH_CODE_GRID_TOO_LARGE: NoPathCode
NO_PATH_CODE_LOCAL_MINIMUM: NoPathCode
NO_PATH_CODE_SAMPLES_EXHAUSTED: NoPathCode
NO_PATH_CODE_INFEASIBLE: NoPathCode
FLIGHT_MODE_UNSPECIFIED: FlightMode
FLIGHT_MODE_KNOWN: FlightMode
FLIGHT_MODE_PARTIAL: FlightMode
FLIGHT_MODE_UNKNOWN: FlightMode
FLIGHT_STATE_UNSPECIFIED: FlightState
FLIGHT_STATE_ACTIVE: FlightState
FLIGHT_STATE_BLOCKED: FlightState
FLIGHT_STATE_ENDED: FlightState
EVENT_KIND_UNSPECIFIED: EventKind
EVENT_KIND_SNAPSHOT: EventKind
EVENT_KIND_STARTED: EventKind
EVENT_KIND_REPLANNED: EventKind
EVENT_KIND_BLOCKED: EventKind
EVENT_KIND_ENDED: EventKind
EVENT_KIND_RESYNC: EventKind
EVENT_KIND_CLEARED: EventKind
EVENT_KIND_MAP_UPDATED: EventKind
EVENT_KIND_MAP_DELETED: EventKind
REPLAN_KIND_UNSPECIFIED: ReplanKind
REPLAN_KIND_SPLICE: ReplanKind
REPLAN_KIND_FROM_POSITION: ReplanKind
REPLAN_KIND_RESMOOTH: ReplanKind

class Point(_message.Message):
    __slots__ = ("x", "y")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ...) -> None: ...

class ObstacleId(_message.Message):
    __slots__ = ("num", "name")
    NUM_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    num: int
    name: str
    def __init__(self, num: _Optional[int] = ..., name: _Optional[str] = ...) -> None: ...

class Obstacle(_message.Message):
    __slots__ = ("id", "x", "y", "a", "b", "theta")
    ID_FIELD_NUMBER: _ClassVar[int]
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    A_FIELD_NUMBER: _ClassVar[int]
    B_FIELD_NUMBER: _ClassVar[int]
    THETA_FIELD_NUMBER: _ClassVar[int]
    id: ObstacleId
    x: float
    y: float
    a: float
    b: float
    theta: float
    def __init__(self, id: _Optional[_Union[ObstacleId, _Mapping]] = ..., x: _Optional[float] = ..., y: _Optional[float] = ..., a: _Optional[float] = ..., b: _Optional[float] = ..., theta: _Optional[float] = ...) -> None: ...

class Bounds(_message.Message):
    __slots__ = ("xmin", "ymin", "xmax", "ymax")
    XMIN_FIELD_NUMBER: _ClassVar[int]
    YMIN_FIELD_NUMBER: _ClassVar[int]
    XMAX_FIELD_NUMBER: _ClassVar[int]
    YMAX_FIELD_NUMBER: _ClassVar[int]
    xmin: float
    ymin: float
    xmax: float
    ymax: float
    def __init__(self, xmin: _Optional[float] = ..., ymin: _Optional[float] = ..., xmax: _Optional[float] = ..., ymax: _Optional[float] = ...) -> None: ...

class MapSpec(_message.Message):
    __slots__ = ("name", "bounds", "safety_margin", "obstacles", "clearance_model")
    NAME_FIELD_NUMBER: _ClassVar[int]
    BOUNDS_FIELD_NUMBER: _ClassVar[int]
    SAFETY_MARGIN_FIELD_NUMBER: _ClassVar[int]
    OBSTACLES_FIELD_NUMBER: _ClassVar[int]
    CLEARANCE_MODEL_FIELD_NUMBER: _ClassVar[int]
    name: str
    bounds: Bounds
    safety_margin: float
    obstacles: _containers.RepeatedCompositeFieldContainer[Obstacle]
    clearance_model: ClearanceModel
    def __init__(self, name: _Optional[str] = ..., bounds: _Optional[_Union[Bounds, _Mapping]] = ..., safety_margin: _Optional[float] = ..., obstacles: _Optional[_Iterable[_Union[Obstacle, _Mapping]]] = ..., clearance_model: _Optional[_Union[ClearanceModel, str]] = ...) -> None: ...

class Map(_message.Message):
    __slots__ = ("map_id", "version", "spec", "n_flights")
    MAP_ID_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    SPEC_FIELD_NUMBER: _ClassVar[int]
    N_FLIGHTS_FIELD_NUMBER: _ClassVar[int]
    map_id: str
    version: int
    spec: MapSpec
    n_flights: int
    def __init__(self, map_id: _Optional[str] = ..., version: _Optional[int] = ..., spec: _Optional[_Union[MapSpec, _Mapping]] = ..., n_flights: _Optional[int] = ...) -> None: ...

class MapSummary(_message.Message):
    __slots__ = ("map_id", "version", "name", "n_obstacles", "n_flights")
    MAP_ID_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    N_OBSTACLES_FIELD_NUMBER: _ClassVar[int]
    N_FLIGHTS_FIELD_NUMBER: _ClassVar[int]
    map_id: str
    version: int
    name: str
    n_obstacles: int
    n_flights: int
    def __init__(self, map_id: _Optional[str] = ..., version: _Optional[int] = ..., name: _Optional[str] = ..., n_obstacles: _Optional[int] = ..., n_flights: _Optional[int] = ...) -> None: ...

class CreateMapRequest(_message.Message):
    __slots__ = ("map_id", "spec", "request_id")
    MAP_ID_FIELD_NUMBER: _ClassVar[int]
    SPEC_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    map_id: str
    spec: MapSpec
    request_id: str
    def __init__(self, map_id: _Optional[str] = ..., spec: _Optional[_Union[MapSpec, _Mapping]] = ..., request_id: _Optional[str] = ...) -> None: ...

class GetMapRequest(_message.Message):
    __slots__ = ("map_id", "version")
    MAP_ID_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    map_id: str
    version: int
    def __init__(self, map_id: _Optional[str] = ..., version: _Optional[int] = ...) -> None: ...

class ListMapsRequest(_message.Message):
    __slots__ = ("page_size", "page_token")
    PAGE_SIZE_FIELD_NUMBER: _ClassVar[int]
    PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    page_size: int
    page_token: str
    def __init__(self, page_size: _Optional[int] = ..., page_token: _Optional[str] = ...) -> None: ...

class ListMapsResponse(_message.Message):
    __slots__ = ("maps", "next_page_token")
    MAPS_FIELD_NUMBER: _ClassVar[int]
    NEXT_PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    maps: _containers.RepeatedCompositeFieldContainer[MapSummary]
    next_page_token: str
    def __init__(self, maps: _Optional[_Iterable[_Union[MapSummary, _Mapping]]] = ..., next_page_token: _Optional[str] = ...) -> None: ...

class DeleteMapRequest(_message.Message):
    __slots__ = ("map_id", "expected_version", "request_id")
    MAP_ID_FIELD_NUMBER: _ClassVar[int]
    EXPECTED_VERSION_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    map_id: str
    expected_version: int
    request_id: str
    def __init__(self, map_id: _Optional[str] = ..., expected_version: _Optional[int] = ..., request_id: _Optional[str] = ...) -> None: ...

class DeleteMapResponse(_message.Message):
    __slots__ = ("n_flights_ended",)
    N_FLIGHTS_ENDED_FIELD_NUMBER: _ClassVar[int]
    n_flights_ended: int
    def __init__(self, n_flights_ended: _Optional[int] = ...) -> None: ...

class ObstacleChange(_message.Message):
    __slots__ = ("add", "update", "remove")
    ADD_FIELD_NUMBER: _ClassVar[int]
    UPDATE_FIELD_NUMBER: _ClassVar[int]
    REMOVE_FIELD_NUMBER: _ClassVar[int]
    add: Obstacle
    update: Obstacle
    remove: ObstacleId
    def __init__(self, add: _Optional[_Union[Obstacle, _Mapping]] = ..., update: _Optional[_Union[Obstacle, _Mapping]] = ..., remove: _Optional[_Union[ObstacleId, _Mapping]] = ...) -> None: ...

class UpdateObstaclesRequest(_message.Message):
    __slots__ = ("map_id", "expected_version", "changes", "request_id")
    MAP_ID_FIELD_NUMBER: _ClassVar[int]
    EXPECTED_VERSION_FIELD_NUMBER: _ClassVar[int]
    CHANGES_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    map_id: str
    expected_version: int
    changes: _containers.RepeatedCompositeFieldContainer[ObstacleChange]
    request_id: str
    def __init__(self, map_id: _Optional[str] = ..., expected_version: _Optional[int] = ..., changes: _Optional[_Iterable[_Union[ObstacleChange, _Mapping]]] = ..., request_id: _Optional[str] = ...) -> None: ...

class UpdateObstaclesResponse(_message.Message):
    __slots__ = ("map_id", "version", "n_obstacles", "n_flights")
    MAP_ID_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    N_OBSTACLES_FIELD_NUMBER: _ClassVar[int]
    N_FLIGHTS_FIELD_NUMBER: _ClassVar[int]
    map_id: str
    version: int
    n_obstacles: int
    n_flights: int
    def __init__(self, map_id: _Optional[str] = ..., version: _Optional[int] = ..., n_obstacles: _Optional[int] = ..., n_flights: _Optional[int] = ...) -> None: ...

class PlanOptions(_message.Message):
    __slots__ = ("planner", "smoothing", "min_turn_radius_m", "sample_spacing_m", "alpha", "virtual_margin_m", "max_expansions", "sample_lines")
    PLANNER_FIELD_NUMBER: _ClassVar[int]
    SMOOTHING_FIELD_NUMBER: _ClassVar[int]
    MIN_TURN_RADIUS_M_FIELD_NUMBER: _ClassVar[int]
    SAMPLE_SPACING_M_FIELD_NUMBER: _ClassVar[int]
    ALPHA_FIELD_NUMBER: _ClassVar[int]
    VIRTUAL_MARGIN_M_FIELD_NUMBER: _ClassVar[int]
    MAX_EXPANSIONS_FIELD_NUMBER: _ClassVar[int]
    SAMPLE_LINES_FIELD_NUMBER: _ClassVar[int]
    planner: PlannerKind
    smoothing: bool
    min_turn_radius_m: float
    sample_spacing_m: float
    alpha: float
    virtual_margin_m: float
    max_expansions: int
    sample_lines: bool
    def __init__(self, planner: _Optional[_Union[PlannerKind, str]] = ..., smoothing: _Optional[bool] = ..., min_turn_radius_m: _Optional[float] = ..., sample_spacing_m: _Optional[float] = ..., alpha: _Optional[float] = ..., virtual_margin_m: _Optional[float] = ..., max_expansions: _Optional[int] = ..., sample_lines: _Optional[bool] = ...) -> None: ...

class PlanPathRequest(_message.Message):
    __slots__ = ("map_id", "inline_map", "version", "start", "goal", "options")
    MAP_ID_FIELD_NUMBER: _ClassVar[int]
    INLINE_MAP_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    START_FIELD_NUMBER: _ClassVar[int]
    GOAL_FIELD_NUMBER: _ClassVar[int]
    OPTIONS_FIELD_NUMBER: _ClassVar[int]
    map_id: str
    inline_map: MapSpec
    version: int
    start: Point
    goal: Point
    options: PlanOptions
    def __init__(self, map_id: _Optional[str] = ..., inline_map: _Optional[_Union[MapSpec, _Mapping]] = ..., version: _Optional[int] = ..., start: _Optional[_Union[Point, _Mapping]] = ..., goal: _Optional[_Union[Point, _Mapping]] = ..., options: _Optional[_Union[PlanOptions, _Mapping]] = ...) -> None: ...

class NoPath(_message.Message):
    __slots__ = ("code", "message", "obstacles")
    CODE_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    OBSTACLES_FIELD_NUMBER: _ClassVar[int]
    code: NoPathCode
    message: str
    obstacles: _containers.RepeatedCompositeFieldContainer[ObstacleId]
    def __init__(self, code: _Optional[_Union[NoPathCode, str]] = ..., message: _Optional[str] = ..., obstacles: _Optional[_Iterable[_Union[ObstacleId, _Mapping]]] = ...) -> None: ...

class LineSegment(_message.Message):
    __slots__ = ("to",)
    FROM_FIELD_NUMBER: _ClassVar[int]
    TO_FIELD_NUMBER: _ClassVar[int]
    to: Point
    def __init__(self, to: _Optional[_Union[Point, _Mapping]] = ..., **kwargs) -> None: ...

class QuadBezier(_message.Message):
    __slots__ = ("p0", "p1", "p2")
    P0_FIELD_NUMBER: _ClassVar[int]
    P1_FIELD_NUMBER: _ClassVar[int]
    P2_FIELD_NUMBER: _ClassVar[int]
    p0: Point
    p1: Point
    p2: Point
    def __init__(self, p0: _Optional[_Union[Point, _Mapping]] = ..., p1: _Optional[_Union[Point, _Mapping]] = ..., p2: _Optional[_Union[Point, _Mapping]] = ...) -> None: ...

class PathPiece(_message.Message):
    __slots__ = ("line", "curve")
    LINE_FIELD_NUMBER: _ClassVar[int]
    CURVE_FIELD_NUMBER: _ClassVar[int]
    line: LineSegment
    curve: QuadBezier
    def __init__(self, line: _Optional[_Union[LineSegment, _Mapping]] = ..., curve: _Optional[_Union[QuadBezier, _Mapping]] = ...) -> None: ...

class SmoothedPath(_message.Message):
    __slots__ = ("pieces", "polyline", "min_radius_violations")
    PIECES_FIELD_NUMBER: _ClassVar[int]
    POLYLINE_FIELD_NUMBER: _ClassVar[int]
    MIN_RADIUS_VIOLATIONS_FIELD_NUMBER: _ClassVar[int]
    pieces: _containers.RepeatedCompositeFieldContainer[PathPiece]
    polyline: _containers.RepeatedCompositeFieldContainer[Point]
    min_radius_violations: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, pieces: _Optional[_Iterable[_Union[PathPiece, _Mapping]]] = ..., polyline: _Optional[_Iterable[_Union[Point, _Mapping]]] = ..., min_radius_violations: _Optional[_Iterable[int]] = ...) -> None: ...

class PathMetrics(_message.Message):
    __slots__ = ("length_m", "turning_rad", "min_clearance_inflated_m", "min_clearance_real_m", "n_points")
    LENGTH_M_FIELD_NUMBER: _ClassVar[int]
    TURNING_RAD_FIELD_NUMBER: _ClassVar[int]
    MIN_CLEARANCE_INFLATED_M_FIELD_NUMBER: _ClassVar[int]
    MIN_CLEARANCE_REAL_M_FIELD_NUMBER: _ClassVar[int]
    N_POINTS_FIELD_NUMBER: _ClassVar[int]
    length_m: float
    turning_rad: float
    min_clearance_inflated_m: float
    min_clearance_real_m: float
    n_points: int
    def __init__(self, length_m: _Optional[float] = ..., turning_rad: _Optional[float] = ..., min_clearance_inflated_m: _Optional[float] = ..., min_clearance_real_m: _Optional[float] = ..., n_points: _Optional[int] = ...) -> None: ...

class PlanPathResponse(_message.Message):
    __slots__ = ("status", "no_path", "map_id", "map_version", "planner", "waypoints", "smoothed", "raw_metrics", "smoothed_metrics", "expansions", "plan_time", "total_time", "cached", "clearance_model", "warnings")
    STATUS_FIELD_NUMBER: _ClassVar[int]
    NO_PATH_FIELD_NUMBER: _ClassVar[int]
    MAP_ID_FIELD_NUMBER: _ClassVar[int]
    MAP_VERSION_FIELD_NUMBER: _ClassVar[int]
    PLANNER_FIELD_NUMBER: _ClassVar[int]
    WAYPOINTS_FIELD_NUMBER: _ClassVar[int]
    SMOOTHED_FIELD_NUMBER: _ClassVar[int]
    RAW_METRICS_FIELD_NUMBER: _ClassVar[int]
    SMOOTHED_METRICS_FIELD_NUMBER: _ClassVar[int]
    EXPANSIONS_FIELD_NUMBER: _ClassVar[int]
    PLAN_TIME_FIELD_NUMBER: _ClassVar[int]
    TOTAL_TIME_FIELD_NUMBER: _ClassVar[int]
    CACHED_FIELD_NUMBER: _ClassVar[int]
    CLEARANCE_MODEL_FIELD_NUMBER: _ClassVar[int]
    WARNINGS_FIELD_NUMBER: _ClassVar[int]
    status: PlanStatus
    no_path: NoPath
    map_id: str
    map_version: int
    planner: str
    waypoints: _containers.RepeatedCompositeFieldContainer[Point]
    smoothed: SmoothedPath
    raw_metrics: PathMetrics
    smoothed_metrics: PathMetrics
    expansions: int
    plan_time: _duration_pb2.Duration
    total_time: _duration_pb2.Duration
    cached: bool
    clearance_model: ClearanceModel
    warnings: _containers.RepeatedCompositeFieldContainer[EndpointWarning]
    def __init__(self, status: _Optional[_Union[PlanStatus, str]] = ..., no_path: _Optional[_Union[NoPath, _Mapping]] = ..., map_id: _Optional[str] = ..., map_version: _Optional[int] = ..., planner: _Optional[str] = ..., waypoints: _Optional[_Iterable[_Union[Point, _Mapping]]] = ..., smoothed: _Optional[_Union[SmoothedPath, _Mapping]] = ..., raw_metrics: _Optional[_Union[PathMetrics, _Mapping]] = ..., smoothed_metrics: _Optional[_Union[PathMetrics, _Mapping]] = ..., expansions: _Optional[int] = ..., plan_time: _Optional[_Union[datetime.timedelta, _duration_pb2.Duration, _Mapping]] = ..., total_time: _Optional[_Union[datetime.timedelta, _duration_pb2.Duration, _Mapping]] = ..., cached: _Optional[bool] = ..., clearance_model: _Optional[_Union[ClearanceModel, str]] = ..., warnings: _Optional[_Iterable[_Union[EndpointWarning, _Mapping]]] = ...) -> None: ...

class EndpointWarning(_message.Message):
    __slots__ = ("endpoint", "obstacle", "distance_m", "kept_m", "message")
    ENDPOINT_FIELD_NUMBER: _ClassVar[int]
    OBSTACLE_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    KEPT_M_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    endpoint: str
    obstacle: ObstacleId
    distance_m: float
    kept_m: float
    message: str
    def __init__(self, endpoint: _Optional[str] = ..., obstacle: _Optional[_Union[ObstacleId, _Mapping]] = ..., distance_m: _Optional[float] = ..., kept_m: _Optional[float] = ..., message: _Optional[str] = ...) -> None: ...

class StartFlightRequest(_message.Message):
    __slots__ = ("map_id", "flight_id", "vehicle_id", "start", "goal", "mode", "sensor_range_m", "options", "request_id")
    MAP_ID_FIELD_NUMBER: _ClassVar[int]
    FLIGHT_ID_FIELD_NUMBER: _ClassVar[int]
    VEHICLE_ID_FIELD_NUMBER: _ClassVar[int]
    START_FIELD_NUMBER: _ClassVar[int]
    GOAL_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    SENSOR_RANGE_M_FIELD_NUMBER: _ClassVar[int]
    OPTIONS_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    map_id: str
    flight_id: str
    vehicle_id: str
    start: Point
    goal: Point
    mode: FlightMode
    sensor_range_m: float
    options: PlanOptions
    request_id: str
    def __init__(self, map_id: _Optional[str] = ..., flight_id: _Optional[str] = ..., vehicle_id: _Optional[str] = ..., start: _Optional[_Union[Point, _Mapping]] = ..., goal: _Optional[_Union[Point, _Mapping]] = ..., mode: _Optional[_Union[FlightMode, str]] = ..., sensor_range_m: _Optional[float] = ..., options: _Optional[_Union[PlanOptions, _Mapping]] = ..., request_id: _Optional[str] = ...) -> None: ...

class Flight(_message.Message):
    __slots__ = ("flight_id", "map_id", "vehicle_id", "mode", "state", "position", "goal", "raw_path", "flyable_path", "map_version", "seq", "n_known_obstacles", "blocked")
    FLIGHT_ID_FIELD_NUMBER: _ClassVar[int]
    MAP_ID_FIELD_NUMBER: _ClassVar[int]
    VEHICLE_ID_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    GOAL_FIELD_NUMBER: _ClassVar[int]
    RAW_PATH_FIELD_NUMBER: _ClassVar[int]
    FLYABLE_PATH_FIELD_NUMBER: _ClassVar[int]
    MAP_VERSION_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    N_KNOWN_OBSTACLES_FIELD_NUMBER: _ClassVar[int]
    BLOCKED_FIELD_NUMBER: _ClassVar[int]
    flight_id: str
    map_id: str
    vehicle_id: str
    mode: FlightMode
    state: FlightState
    position: Point
    goal: Point
    raw_path: _containers.RepeatedCompositeFieldContainer[Point]
    flyable_path: _containers.RepeatedCompositeFieldContainer[Point]
    map_version: int
    seq: int
    n_known_obstacles: int
    blocked: NoPath
    def __init__(self, flight_id: _Optional[str] = ..., map_id: _Optional[str] = ..., vehicle_id: _Optional[str] = ..., mode: _Optional[_Union[FlightMode, str]] = ..., state: _Optional[_Union[FlightState, str]] = ..., position: _Optional[_Union[Point, _Mapping]] = ..., goal: _Optional[_Union[Point, _Mapping]] = ..., raw_path: _Optional[_Iterable[_Union[Point, _Mapping]]] = ..., flyable_path: _Optional[_Iterable[_Union[Point, _Mapping]]] = ..., map_version: _Optional[int] = ..., seq: _Optional[int] = ..., n_known_obstacles: _Optional[int] = ..., blocked: _Optional[_Union[NoPath, _Mapping]] = ...) -> None: ...

class GetFlightRequest(_message.Message):
    __slots__ = ("flight_id",)
    FLIGHT_ID_FIELD_NUMBER: _ClassVar[int]
    flight_id: str
    def __init__(self, flight_id: _Optional[str] = ...) -> None: ...

class ListFlightsRequest(_message.Message):
    __slots__ = ("map_id", "page_size", "page_token")
    MAP_ID_FIELD_NUMBER: _ClassVar[int]
    PAGE_SIZE_FIELD_NUMBER: _ClassVar[int]
    PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    map_id: str
    page_size: int
    page_token: str
    def __init__(self, map_id: _Optional[str] = ..., page_size: _Optional[int] = ..., page_token: _Optional[str] = ...) -> None: ...

class ListFlightsResponse(_message.Message):
    __slots__ = ("flights", "next_page_token")
    FLIGHTS_FIELD_NUMBER: _ClassVar[int]
    NEXT_PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    flights: _containers.RepeatedCompositeFieldContainer[Flight]
    next_page_token: str
    def __init__(self, flights: _Optional[_Iterable[_Union[Flight, _Mapping]]] = ..., next_page_token: _Optional[str] = ...) -> None: ...

class ReportProgressRequest(_message.Message):
    __slots__ = ("flight_id", "position", "sensed", "request_id")
    FLIGHT_ID_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    SENSED_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    flight_id: str
    position: Point
    sensed: _containers.RepeatedCompositeFieldContainer[Obstacle]
    request_id: str
    def __init__(self, flight_id: _Optional[str] = ..., position: _Optional[_Union[Point, _Mapping]] = ..., sensed: _Optional[_Iterable[_Union[Obstacle, _Mapping]]] = ..., request_id: _Optional[str] = ...) -> None: ...

class ReportProgressResponse(_message.Message):
    __slots__ = ("flight", "event", "map_version")
    FLIGHT_FIELD_NUMBER: _ClassVar[int]
    EVENT_FIELD_NUMBER: _ClassVar[int]
    MAP_VERSION_FIELD_NUMBER: _ClassVar[int]
    flight: Flight
    event: FlightEvent
    map_version: int
    def __init__(self, flight: _Optional[_Union[Flight, _Mapping]] = ..., event: _Optional[_Union[FlightEvent, _Mapping]] = ..., map_version: _Optional[int] = ...) -> None: ...

class EndFlightRequest(_message.Message):
    __slots__ = ("flight_id", "request_id")
    FLIGHT_ID_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    flight_id: str
    request_id: str
    def __init__(self, flight_id: _Optional[str] = ..., request_id: _Optional[str] = ...) -> None: ...

class EndFlightResponse(_message.Message):
    __slots__ = ("flight",)
    FLIGHT_FIELD_NUMBER: _ClassVar[int]
    flight: Flight
    def __init__(self, flight: _Optional[_Union[Flight, _Mapping]] = ...) -> None: ...

class WatchFlightRequest(_message.Message):
    __slots__ = ("flight_id", "after_seq")
    FLIGHT_ID_FIELD_NUMBER: _ClassVar[int]
    AFTER_SEQ_FIELD_NUMBER: _ClassVar[int]
    flight_id: str
    after_seq: int
    def __init__(self, flight_id: _Optional[str] = ..., after_seq: _Optional[int] = ...) -> None: ...

class WatchMapRequest(_message.Message):
    __slots__ = ("map_id", "after_seq")
    MAP_ID_FIELD_NUMBER: _ClassVar[int]
    AFTER_SEQ_FIELD_NUMBER: _ClassVar[int]
    map_id: str
    after_seq: int
    def __init__(self, map_id: _Optional[str] = ..., after_seq: _Optional[int] = ...) -> None: ...

class Replaced(_message.Message):
    __slots__ = ("from_idx", "to_idx", "from_s_m", "to_s_m")
    FROM_IDX_FIELD_NUMBER: _ClassVar[int]
    TO_IDX_FIELD_NUMBER: _ClassVar[int]
    FROM_S_M_FIELD_NUMBER: _ClassVar[int]
    TO_S_M_FIELD_NUMBER: _ClassVar[int]
    from_idx: int
    to_idx: int
    from_s_m: float
    to_s_m: float
    def __init__(self, from_idx: _Optional[int] = ..., to_idx: _Optional[int] = ..., from_s_m: _Optional[float] = ..., to_s_m: _Optional[float] = ...) -> None: ...

class FlightEvent(_message.Message):
    __slots__ = ("kind", "flight_id", "map_id", "seq", "map_version", "state", "replan_kind", "replaced", "subpath", "blocked_by", "replan_time", "no_path", "flyable_path", "raw_path", "position", "missed")
    KIND_FIELD_NUMBER: _ClassVar[int]
    FLIGHT_ID_FIELD_NUMBER: _ClassVar[int]
    MAP_ID_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    MAP_VERSION_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    REPLAN_KIND_FIELD_NUMBER: _ClassVar[int]
    REPLACED_FIELD_NUMBER: _ClassVar[int]
    SUBPATH_FIELD_NUMBER: _ClassVar[int]
    BLOCKED_BY_FIELD_NUMBER: _ClassVar[int]
    REPLAN_TIME_FIELD_NUMBER: _ClassVar[int]
    NO_PATH_FIELD_NUMBER: _ClassVar[int]
    FLYABLE_PATH_FIELD_NUMBER: _ClassVar[int]
    RAW_PATH_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    MISSED_FIELD_NUMBER: _ClassVar[int]
    kind: EventKind
    flight_id: str
    map_id: str
    seq: int
    map_version: int
    state: FlightState
    replan_kind: ReplanKind
    replaced: Replaced
    subpath: _containers.RepeatedCompositeFieldContainer[Point]
    blocked_by: _containers.RepeatedCompositeFieldContainer[ObstacleId]
    replan_time: _duration_pb2.Duration
    no_path: NoPath
    flyable_path: _containers.RepeatedCompositeFieldContainer[Point]
    raw_path: _containers.RepeatedCompositeFieldContainer[Point]
    position: Point
    missed: int
    def __init__(self, kind: _Optional[_Union[EventKind, str]] = ..., flight_id: _Optional[str] = ..., map_id: _Optional[str] = ..., seq: _Optional[int] = ..., map_version: _Optional[int] = ..., state: _Optional[_Union[FlightState, str]] = ..., replan_kind: _Optional[_Union[ReplanKind, str]] = ..., replaced: _Optional[_Union[Replaced, _Mapping]] = ..., subpath: _Optional[_Iterable[_Union[Point, _Mapping]]] = ..., blocked_by: _Optional[_Iterable[_Union[ObstacleId, _Mapping]]] = ..., replan_time: _Optional[_Union[datetime.timedelta, _duration_pb2.Duration, _Mapping]] = ..., no_path: _Optional[_Union[NoPath, _Mapping]] = ..., flyable_path: _Optional[_Iterable[_Union[Point, _Mapping]]] = ..., raw_path: _Optional[_Iterable[_Union[Point, _Mapping]]] = ..., position: _Optional[_Union[Point, _Mapping]] = ..., missed: _Optional[int] = ...) -> None: ...

class BackupRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class BackupChunk(_message.Message):
    __slots__ = ("data",)
    DATA_FIELD_NUMBER: _ClassVar[int]
    data: bytes
    def __init__(self, data: _Optional[bytes] = ...) -> None: ...
