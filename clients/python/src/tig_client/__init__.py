"""Python client for the tig-planner gRPC service (``tig serve``).

Layout:

- :mod:`tig_client.types`: the values methods take and return (dataclasses, enums, ``Point``).
- :mod:`tig_client.client`: :class:`PlannerClient`, synchronous, one method per RPC;
  watch streams are iterators (:class:`EventStream`).
- :mod:`tig_client.aio`: :class:`AsyncPlannerClient`, the same on ``grpc.aio``.
- :mod:`tig_client.options`: :class:`ConnectionOptions` (address, TLS, deadline, retries).
- :mod:`tig_client.errors`: :class:`TigError` and one subclass per family of status codes.
- ``tig_client._gen``: the stubs generated from ``proto/`` (``tools/gen_stubs.py``).
"""

from ._mapfile import MapFormatError
from .aio import AsyncEventStream, AsyncPlannerClient, AsyncResumingEventStream
from .client import DEFAULT, EventStream, PlannerClient, ResumingEventStream
from .errors import (
    Aborted,
    AlreadyExists,
    Cancelled,
    DeadlineExceeded,
    FailedPrecondition,
    InvalidArgument,
    NotFound,
    OutOfRange,
    PermissionDenied,
    ResourceExhausted,
    ServerError,
    TigError,
    Unauthenticated,
    Unavailable,
    VersionMismatch,
)
from .options import ConnectionOptions, ReconnectPolicy, RetryPolicy, TlsConfig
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
    Page,
    PathMetrics,
    PlannerKind,
    PlanOptions,
    PlanResult,
    PlanStatus,
    Point,
    ProgressResult,
    RemoveObstacle,
    Replaced,
    ReplanKind,
    SmoothedPath,
    UpdateObstacle,
    UpdateResult,
)

__version__ = "0.1.0"

import types as _types

__all__ = sorted(
    name for name, value in globals().items() if not name.startswith("_") and not isinstance(value, _types.ModuleType)
)
