"""The synchronous client: one method per RPC of ``tig.v1.PlannerService``."""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

import grpc
from grpc_health.v1 import health_pb2, health_pb2_grpc

from . import _convert as cv
from ._gen import planner_pb2 as pb
from ._gen import planner_pb2_grpc as pb_grpc
from ._resume import ResumeState
from .errors import TigError, from_rpc_error
from .options import NO_RETRY, ConnectionOptions, ReconnectPolicy
from .types import (
    Flight,
    FlightEvent,
    FlightMode,
    Map,
    MapSpec,
    MapSummary,
    Obstacle,
    ObstacleChange,
    Page,
    PlanOptions,
    PlanResult,
    PointLike,
    ProgressResult,
    UpdateResult,
)


class _Default:
    def __repr__(self) -> str:
        return "DEFAULT"


DEFAULT: Any = _Default()
"""``timeout=DEFAULT`` (the default) uses :attr:`ConnectionOptions.timeout_s`; ``None`` means no deadline."""


def _with_id(request: Any, request_id: str) -> Any:
    """Sets a write's ``request_id`` (AIP-155): a retry with the same id gets the first answer,
    so a write that carries one is retried like a read."""
    if request_id:
        request.request_id = request_id
    return request


def resolve_options(address: str | None, options: ConnectionOptions | None, overrides: dict) -> ConnectionOptions:
    opts = options or ConnectionOptions()
    if address is not None:
        overrides = {"address": address, **overrides}
    return dataclasses.replace(opts, **overrides) if overrides else opts


class EventStream(Iterator[FlightEvent]):
    """The events of a watch stream, as an iterator. Iteration ends when the server closes the
    stream (the flight ended, the map was deleted) or after :meth:`cancel`; a failure raises a
    :class:`~tig_client.TigError`: when the server shuts down, an
    :class:`~tig_client.Unavailable` (reconnect and resume with ``after_seq``, or use
    ``reconnect=``, which does it). Use it as a context manager to cancel on exit."""

    def __init__(self, call: Any, method: str) -> None:
        self._call = call
        self._method = method
        self._cancelled = False

    def __iter__(self) -> EventStream:
        return self

    def __next__(self) -> FlightEvent:
        try:
            msg = next(self._call)
        except grpc.RpcError as e:
            if self._cancelled and e.code() == grpc.StatusCode.CANCELLED:
                raise StopIteration from None
            raise from_rpc_error(e, self._method) from e
        return cv.read_event(msg)

    def cancel(self) -> None:
        """Closes the stream; a blocked ``next`` in another thread ends the iteration."""
        self._cancelled = True
        self._call.cancel()

    def __enter__(self) -> EventStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.cancel()


class ResumingEventStream(Iterator[FlightEvent]):
    """A watch stream that reconnects by itself and resumes from its last sequence number.

    It iterates like :class:`EventStream`. When the stream breaks with a code of the
    :class:`ReconnectPolicy` (UNAVAILABLE: the server shut down or restarted, the connection
    broke), it waits (bounded exponential backoff) and opens the stream again with
    ``after_seq`` = :attr:`last_seq`, so the server sends exactly the events it missed; when
    the server no longer holds them, the server's RESYNC and SNAPSHOTs come instead. Without a
    number yet (only SNAPSHOTs seen) it watches afresh and yields a RESYNC of its own
    (``missed == 0``) before the new SNAPSHOTs, so a consumer always knows when its state is
    replaced; the same when the server answers OUT_OF_RANGE (the number is not of this map: it
    was deleted and created again). Events a SNAPSHOT already covers (a flight's events up to
    its snapshot's ``seq``) are skipped. When the policy's attempts or time are used up, the
    last error is raised; any other error (e.g. :class:`~tig_client.NotFound`: the flight ended
    or the map is gone, as after a restart of a server with an in-memory store) is raised at
    once. :attr:`reconnects` counts the streams opened again.
    """

    def __init__(
        self, open_call: Callable[[int | None], Any], method: str, policy: ReconnectPolicy, after_seq: int | None
    ) -> None:
        self._open = open_call
        self._method = method
        self._state = ResumeState(policy, after_seq)
        self._cancelled = threading.Event()
        self._pending: list[FlightEvent] = []
        self._call = open_call(after_seq)

    @property
    def last_seq(self) -> int | None:
        """The ``seq`` of the last event handled that was not a SNAPSHOT or RESYNC: where a
        reconnect resumes (``None``: watch afresh)."""
        return self._state.last_seq

    @property
    def reconnects(self) -> int:
        """How many times the stream was opened again after a break."""
        return self._state.reconnects

    def __iter__(self) -> ResumingEventStream:
        return self

    def __next__(self) -> FlightEvent:
        while not self._pending:
            try:
                msg = next(self._call)
            except grpc.RpcError as e:
                if self._cancelled.is_set():
                    raise StopIteration from None
                wait = self._state.on_error(from_rpc_error(e, self._method), e)
                if self._cancelled.wait(wait):
                    raise StopIteration from None
                self._call = self._open(self._state.reopen())
                continue
            self._pending.extend(self._state.on_event(cv.read_event(msg)))
        return self._pending.pop(0)

    def cancel(self) -> None:
        """Closes the stream; a blocked ``next`` in another thread ends the iteration."""
        self._cancelled.set()
        self._call.cancel()

    def __enter__(self) -> ResumingEventStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.cancel()


class PlannerClient:
    """A connection to a ``tig serve`` server.

    >>> with PlannerClient("127.0.0.1:50051", timeout_s=5) as client:   # doctest: +SKIP
    ...     m = client.create_map(MapSpec(Bounds(0, 0, 100, 100), safety_margin=2))
    ...     plan = client.plan_path((5, 5), (95, 95), map_id=m.map_id)

    ``address`` and keyword ``overrides`` (any :class:`ConnectionOptions` field: ``tls``,
    ``timeout_s``, ``retry``, ``metadata``, ...) replace the fields of ``options``. Every method
    takes ``timeout=`` (seconds, or ``None`` for no deadline) to override the default deadline.
    Reads and ``plan_path`` are retried per the options' :class:`RetryPolicy`; calls that
    change state only when given a ``request_id=`` (1 to 128 characters, unique per write, e.g.
    ``str(uuid.uuid4())``): the server then answers a retry with the first answer instead of
    applying the write twice. Failures raise :class:`~tig_client.TigError` subclasses.
    """

    def __init__(
        self, address: str | None = None, *, options: ConnectionOptions | None = None, **overrides: Any
    ) -> None:
        self.options = resolve_options(address, options, overrides)
        self._channel = self.options.sync_channel()
        self._stub = pb_grpc.PlannerServiceStub(self._channel)
        self._health = health_pb2_grpc.HealthStub(self._channel)

    # ---- plumbing ---------------------------------------------------------

    def close(self) -> None:
        """Closes the channel; calls still running (watch streams too) are cancelled."""
        self._channel.close()

    def __enter__(self) -> PlannerClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _timeout(self, timeout: Any) -> float | None:
        return self.options.timeout_s if timeout is DEFAULT else timeout

    def _call(self, stub: Any, name: str, request: Any, *, idempotent: bool, timeout: Any) -> Any:
        rpc = getattr(stub, name)
        deadline = self._timeout(timeout)
        policy = self.options.retry if idempotent else NO_RETRY
        attempt = 1
        while True:
            try:
                return rpc(request, timeout=deadline, metadata=self.options.call_metadata())
            except grpc.RpcError as e:
                err = from_rpc_error(e, name)
                if not policy.should_retry(err, attempt):
                    raise err from e
            time.sleep(policy.wait_s(err, attempt))
            attempt += 1

    def _unary(self, name: str, request: Any, *, idempotent: bool, timeout: Any) -> Any:
        return self._call(self._stub, name, request, idempotent=idempotent, timeout=timeout)

    # ---- health -----------------------------------------------------------

    def health(self, service: str = "", *, timeout: Any = DEFAULT) -> str:
        """The ``grpc.health.v1`` status name of the server (``""``) or one service: ``"SERVING"``,
        ``"NOT_SERVING"``, ... Retried like a read."""
        resp = self._call(
            self._health, "Check", health_pb2.HealthCheckRequest(service=service), idempotent=True, timeout=timeout
        )
        return health_pb2.HealthCheckResponse.ServingStatus.Name(resp.status)

    def wait_until_serving(self, timeout_s: float = 10.0, poll_s: float = 0.05) -> None:
        """Returns once the server answers SERVING, polling every ``poll_s``; raises the last
        error (or ``TimeoutError``) after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                if self.health(timeout=max(0.05, min(1.0, deadline - time.monotonic()))) == "SERVING":
                    return
                last: TigError | None = None
            except TigError as e:
                last = e
            if time.monotonic() >= deadline:
                if last is not None:
                    raise last
                raise TimeoutError(f"{self.options.address} not SERVING after {timeout_s} s")
            time.sleep(poll_s)

    # ---- maps -------------------------------------------------------------

    def create_map(
        self, spec: MapSpec, map_id: str = "", *, request_id: str = "", timeout: Any = DEFAULT
    ) -> Map:
        """Stores a new map at version 1. Empty ``map_id``: the server picks ``map-N``."""
        req = _with_id(cv.create_map_request(spec, map_id), request_id)
        resp = self._unary("CreateMap", req, idempotent=bool(request_id), timeout=timeout)
        return cv.read_map(resp)

    def get_map(self, map_id: str, version: int = 0, *, timeout: Any = DEFAULT) -> Map:
        """The map at its latest version (``version=0``) or at a retained older one."""
        resp = self._unary("GetMap", pb.GetMapRequest(map_id=map_id, version=version), idempotent=True, timeout=timeout)
        return cv.read_map(resp)

    def list_maps(self, *, page_size: int = 0, timeout: Any = DEFAULT) -> list[MapSummary]:
        """Every map, in creation order, fetched ``page_size`` at a time (0: the server's default,
        100); ``timeout`` applies to each page."""
        maps: list[MapSummary] = []
        token = ""
        while True:
            page = self.list_maps_page(page_size, token, timeout=timeout)
            maps.extend(page.items)
            if not page.next_page_token:
                return maps
            token = page.next_page_token

    def list_maps_page(
        self, page_size: int = 0, page_token: str = "", *, timeout: Any = DEFAULT
    ) -> Page[MapSummary]:
        """One page of maps: at most ``page_size`` (0: 100; the server caps it at 1000), after
        ``page_token`` (a previous page's ``next_page_token``; empty for the first page)."""
        req = pb.ListMapsRequest(page_size=page_size, page_token=page_token)
        resp = self._unary("ListMaps", req, idempotent=True, timeout=timeout)
        return Page(tuple(cv.read_map_summary(m) for m in resp.maps), resp.next_page_token)

    def delete_map(
        self, map_id: str, expected_version: int | None = None, *, request_id: str = "", timeout: Any = DEFAULT
    ) -> int:
        """Deletes a map (only at ``expected_version`` if given); returns how many flights ended."""
        req = _with_id(cv.delete_map_request(map_id, expected_version), request_id)
        return self._unary("DeleteMap", req, idempotent=bool(request_id), timeout=timeout).n_flights_ended

    def update_obstacles(
        self,
        map_id: str,
        changes: Iterable[ObstacleChange],
        expected_version: int | None = None,
        *,
        request_id: str = "",
        timeout: Any = DEFAULT,
    ) -> UpdateResult:
        """Applies :class:`AddObstacle` / :class:`UpdateObstacle` / :class:`RemoveObstacle` changes
        atomically as one new version; :class:`~tig_client.VersionMismatch` if ``expected_version`` is stale."""
        req = _with_id(cv.update_obstacles_request(map_id, changes, expected_version), request_id)
        return cv.read_update(self._unary("UpdateObstacles", req, idempotent=bool(request_id), timeout=timeout))

    # ---- planning ---------------------------------------------------------

    def plan_path(
        self,
        start: PointLike,
        goal: PointLike,
        *,
        map_id: str | None = None,
        inline_map: MapSpec | None = None,
        version: int = 0,
        options: PlanOptions | None = None,
        timeout: Any = DEFAULT,
    ) -> PlanResult:
        """Plans on a stored map (``map_id``, at ``version`` or the latest) or on ``inline_map``.
        The server plans within the call's deadline. "No path" is a result, not an exception."""
        req = cv.plan_path_request(start, goal, map_id, inline_map, version, options)
        return cv.read_plan(self._unary("PlanPath", req, idempotent=True, timeout=timeout))

    # ---- flights ----------------------------------------------------------

    def start_flight(
        self,
        map_id: str,
        start: PointLike,
        goal: PointLike,
        *,
        flight_id: str = "",
        vehicle_id: str = "",
        mode: FlightMode = FlightMode.KNOWN,
        sensor_range_m: float = 0.0,
        options: PlanOptions | None = None,
        request_id: str = "",
        timeout: Any = DEFAULT,
    ) -> Flight:
        """Starts a flight and plans its initial path; ``sensor_range_m`` is required for
        PARTIAL and UNKNOWN modes."""
        req = cv.start_flight_request(map_id, start, goal, flight_id, vehicle_id, mode, sensor_range_m, options)
        req = _with_id(req, request_id)
        return cv.read_flight(self._unary("StartFlight", req, idempotent=bool(request_id), timeout=timeout))

    def get_flight(self, flight_id: str, *, timeout: Any = DEFAULT) -> Flight:
        """A flight's current state and remaining path."""
        req = pb.GetFlightRequest(flight_id=flight_id)
        return cv.read_flight(self._unary("GetFlight", req, idempotent=True, timeout=timeout))

    def list_flights(self, map_id: str = "", *, page_size: int = 0, timeout: Any = DEFAULT) -> list[Flight]:
        """Every flight, or those of ``map_id``, by id, fetched ``page_size`` at a time (0: the
        server's default, 100); ``timeout`` applies to each page."""
        flights: list[Flight] = []
        token = ""
        while True:
            page = self.list_flights_page(map_id, page_size, token, timeout=timeout)
            flights.extend(page.items)
            if not page.next_page_token:
                return flights
            token = page.next_page_token

    def list_flights_page(
        self, map_id: str = "", page_size: int = 0, page_token: str = "", *, timeout: Any = DEFAULT
    ) -> Page[Flight]:
        """One page of flights (of ``map_id``, or of every map), by id: at most ``page_size``
        after ``page_token``; a token is valid only with the ``map_id`` it was issued for."""
        req = pb.ListFlightsRequest(map_id=map_id, page_size=page_size, page_token=page_token)
        resp = self._unary("ListFlights", req, idempotent=True, timeout=timeout)
        return Page(tuple(cv.read_flight(f) for f in resp.flights), resp.next_page_token)

    def report_progress(
        self,
        flight_id: str,
        position: PointLike | None = None,
        sensed: Sequence[Obstacle] = (),
        *,
        request_id: str = "",
        timeout: Any = DEFAULT,
    ) -> ProgressResult:
        """Reports where the vehicle is and what it sensed (added to the map for every flight)."""
        req = _with_id(cv.report_progress_request(flight_id, position, sensed), request_id)
        return cv.read_progress(self._unary("ReportProgress", req, idempotent=bool(request_id), timeout=timeout))

    def end_flight(self, flight_id: str, *, request_id: str = "", timeout: Any = DEFAULT) -> None:
        """Ends a flight: its watchers get an ENDED event and their streams close."""
        req = pb.EndFlightRequest(flight_id=flight_id, request_id=request_id)
        self._unary("EndFlight", req, idempotent=bool(request_id), timeout=timeout)

    # ---- streams ----------------------------------------------------------

    def _watch(
        self, name: str, make: Callable[[int | None], Any], after_seq: int | None, reconnect: Any, timeout: Any
    ) -> Any:
        def open_call(seq: int | None) -> Any:
            return getattr(self._stub, name)(make(seq), timeout=timeout, metadata=self.options.call_metadata())

        if reconnect is None:
            return EventStream(open_call(after_seq), name)
        return ResumingEventStream(open_call, name, reconnect, after_seq)

    def watch_flight(
        self,
        flight_id: str,
        *,
        after_seq: int | None = None,
        reconnect: ReconnectPolicy | None = None,
        timeout: float | None = None,
    ) -> EventStream | ResumingEventStream:
        """Streams one flight: a SNAPSHOT, then every event until it ends. With ``after_seq``
        (the ``seq`` of the last event handled), the events after it instead of the SNAPSHOT
        (or RESYNC and a SNAPSHOT when the server no longer holds them). With ``reconnect=``
        (a :class:`ReconnectPolicy`), a :class:`ResumingEventStream` that reconnects and
        resumes by itself."""

        def make(seq: int | None) -> Any:
            return pb.WatchFlightRequest(flight_id=flight_id, after_seq=seq)

        return self._watch("WatchFlight", make, after_seq, reconnect, timeout)

    def watch_map(
        self,
        map_id: str,
        *,
        after_seq: int | None = None,
        reconnect: ReconnectPolicy | None = None,
        timeout: float | None = None,
    ) -> EventStream | ResumingEventStream:
        """Streams a map: a SNAPSHOT per flight, then every event of the map's stream (its new
        versions as MAP_UPDATED, its flights' events, new flights as STARTED, MAP_DELETED at
        the end). ``after_seq`` and ``reconnect`` as for :meth:`watch_flight`."""

        def make(seq: int | None) -> Any:
            return pb.WatchMapRequest(map_id=map_id, after_seq=seq)

        return self._watch("WatchMap", make, after_seq, reconnect, timeout)
