"""The asyncio client (``grpc.aio``): the same methods as :class:`~tig_client.PlannerClient`,
as coroutines, and watch streams as async iterators."""

from __future__ import annotations

import asyncio
import re
import time
from collections.abc import AsyncIterator, Callable, Iterable, Sequence
from typing import Any, TypeVar

import grpc
from grpc_health.v1 import health_pb2, health_pb2_grpc

from . import _convert as cv
from ._gen import planner_pb2 as pb
from ._gen import planner_pb2_grpc as pb_grpc
from .client import DEFAULT, EventStream, PlannerClient, ResumingEventStream, _with_id, resolve_options
from .errors import TigError, from_rpc_error
from ._resume import ResumeState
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

# How a sync docstring reads for its asyncio twin: the same words, the async classes.
_ASYNC_WORDING = (
    (re.compile(r"\bResumingEventStream\b"), "AsyncResumingEventStream"),
    (re.compile(r"\bEventStream\b"), "AsyncEventStream"),
    (re.compile(r"a blocked ``next`` in another thread"), "a pending ``async for``"),
)


def async_doc(sync_doc: str | None) -> str | None:
    """``sync_doc`` as the asyncio twin's docstring (see :func:`_docs_from`)."""
    if sync_doc is None:
        return None
    for pattern, wording in _ASYNC_WORDING:
        sync_doc = pattern.sub(wording, sync_doc)
    return sync_doc


C = TypeVar("C", bound=type)


def _docs_from(sync_cls: type) -> Callable[[C], C]:
    """Gives every public method and property of the decorated asyncio class the docstring of
    its twin in ``sync_cls`` (:func:`async_doc`), so the two are one text, not two kept by hand.
    A twin with a docstring of its own is refused at import."""

    def apply(async_cls: C) -> C:
        for name, member in vars(async_cls).items():
            twin = getattr(sync_cls, name, None)
            if name.startswith("_") or twin is None:
                continue
            if member.__doc__ is not None:
                raise TypeError(f"{async_cls.__name__}.{name} has a docstring; it takes {sync_cls.__name__}'s")
            member.__doc__ = async_doc(twin.__doc__)
        return async_cls

    return apply


@_docs_from(EventStream)
class AsyncEventStream(AsyncIterator[FlightEvent]):
    """The events of a watch stream, as an async iterator (``async for event in stream``).
    Ends when the server closes the stream or after :meth:`cancel`; failures raise
    :class:`~tig_client.TigError`. ``async with`` cancels on exit."""

    def __init__(self, call: Any, method: str) -> None:
        self._call = call
        self._method = method
        self._cancelled = False

    def __aiter__(self) -> AsyncEventStream:
        return self

    async def __anext__(self) -> FlightEvent:
        try:
            msg = await self._call.read()
        except asyncio.CancelledError:
            if self._cancelled:
                raise StopAsyncIteration from None
            raise
        except grpc.aio.AioRpcError as e:
            if self._cancelled and e.code() == grpc.StatusCode.CANCELLED:
                raise StopAsyncIteration from None
            raise from_rpc_error(e, self._method) from e
        if msg is grpc.aio.EOF:
            raise StopAsyncIteration
        return cv.read_event(msg)

    def cancel(self) -> None:
        self._cancelled = True
        self._call.cancel()

    async def __aenter__(self) -> AsyncEventStream:
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.cancel()


@_docs_from(ResumingEventStream)
class AsyncResumingEventStream(AsyncIterator[FlightEvent]):
    """The asyncio twin of :class:`~tig_client.ResumingEventStream`: an async iterator that,
    when its stream breaks with a code of the :class:`ReconnectPolicy` (UNAVAILABLE: the server
    shut down or restarted, the connection broke), waits (bounded exponential backoff) and opens
    it again with ``after_seq`` = :attr:`last_seq`, so it gets exactly the events it missed, or
    the server's RESYNC and SNAPSHOTs when the server no longer holds them (as after a restart:
    event numbers from before it are not kept). A fresh watch after a break (no number yet, or
    OUT_OF_RANGE) is preceded by a RESYNC of its own. Other errors, and an outage longer than
    the policy allows, raise. :meth:`cancel` (or leaving ``async with``) ends the iteration,
    also during a backoff wait."""

    def __init__(
        self, open_call: Callable[[int | None], Any], method: str, policy: ReconnectPolicy, after_seq: int | None
    ) -> None:
        self._open = open_call
        self._method = method
        self._state = ResumeState(policy, after_seq)
        self._cancelled = asyncio.Event()
        self._pending: list[FlightEvent] = []
        self._call = open_call(after_seq)

    @property
    def last_seq(self) -> int | None:
        return self._state.last_seq

    @property
    def reconnects(self) -> int:
        return self._state.reconnects

    def __aiter__(self) -> AsyncResumingEventStream:
        return self

    async def __anext__(self) -> FlightEvent:
        while not self._pending:
            try:
                msg = await self._call.read()
            except asyncio.CancelledError:
                if self._cancelled.is_set():
                    raise StopAsyncIteration from None
                raise
            except grpc.aio.AioRpcError as e:
                if self._cancelled.is_set():
                    raise StopAsyncIteration from None
                wait = self._state.on_error(from_rpc_error(e, self._method), e)
                try:
                    await asyncio.wait_for(self._cancelled.wait(), wait)
                    raise StopAsyncIteration from None
                except asyncio.TimeoutError:
                    pass
                self._call = self._open(self._state.reopen())
                continue
            if msg is grpc.aio.EOF:
                raise StopAsyncIteration
            self._pending.extend(self._state.on_event(cv.read_event(msg)))
        return self._pending.pop(0)

    def cancel(self) -> None:
        self._cancelled.set()
        self._call.cancel()

    async def __aenter__(self) -> AsyncResumingEventStream:
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.cancel()


@_docs_from(PlannerClient)
class AsyncPlannerClient:
    """The asyncio twin of :class:`~tig_client.PlannerClient` (same arguments and options).

    >>> async with AsyncPlannerClient("127.0.0.1:50051") as client:   # doctest: +SKIP
    ...     async for event in client.watch_map("city"):
    ...         print(event.kind.name, event.flight_id)

    Create it inside the running event loop that will use it.
    """

    def __init__(
        self, address: str | None = None, *, options: ConnectionOptions | None = None, **overrides: Any
    ) -> None:
        self.options = resolve_options(address, options, overrides)
        self._channel = self.options.aio_channel()
        self._stub = pb_grpc.PlannerServiceStub(self._channel)
        self._health = health_pb2_grpc.HealthStub(self._channel)

    async def close(self) -> None:
        await self._channel.close()

    async def __aenter__(self) -> AsyncPlannerClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    def _timeout(self, timeout: Any) -> float | None:
        return self.options.timeout_s if timeout is DEFAULT else timeout

    async def _call(self, stub: Any, name: str, request: Any, *, idempotent: bool, timeout: Any) -> Any:
        rpc = getattr(stub, name)
        deadline = self._timeout(timeout)
        policy = self.options.retry if idempotent else NO_RETRY
        attempt = 1
        while True:
            try:
                return await rpc(request, timeout=deadline, metadata=self.options.call_metadata())
            except grpc.aio.AioRpcError as e:
                err = from_rpc_error(e, name)
                if not policy.should_retry(err, attempt):
                    raise err from e
            await asyncio.sleep(policy.wait_s(err, attempt))
            attempt += 1

    async def _unary(self, name: str, request: Any, *, idempotent: bool, timeout: Any) -> Any:
        return await self._call(self._stub, name, request, idempotent=idempotent, timeout=timeout)

    async def health(self, service: str = "", *, timeout: Any = DEFAULT) -> str:
        resp = await self._call(
            self._health, "Check", health_pb2.HealthCheckRequest(service=service), idempotent=True, timeout=timeout
        )
        return health_pb2.HealthCheckResponse.ServingStatus.Name(resp.status)

    async def wait_until_serving(self, timeout_s: float = 10.0, poll_s: float = 0.05) -> None:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                if await self.health(timeout=max(0.05, min(1.0, deadline - time.monotonic()))) == "SERVING":
                    return
                last: TigError | None = None
            except TigError as e:
                last = e
            if time.monotonic() >= deadline:
                if last is not None:
                    raise last
                raise TimeoutError(f"{self.options.address} not SERVING after {timeout_s} s")
            await asyncio.sleep(poll_s)

    async def create_map(
        self, spec: MapSpec, map_id: str = "", *, request_id: str = "", timeout: Any = DEFAULT
    ) -> Map:
        req = _with_id(cv.create_map_request(spec, map_id), request_id)
        resp = await self._unary("CreateMap", req, idempotent=bool(request_id), timeout=timeout)
        return cv.read_map(resp)

    async def get_map(self, map_id: str, version: int = 0, *, timeout: Any = DEFAULT) -> Map:
        req = pb.GetMapRequest(map_id=map_id, version=version)
        return cv.read_map(await self._unary("GetMap", req, idempotent=True, timeout=timeout))

    async def list_maps(self, *, page_size: int = 0, timeout: Any = DEFAULT) -> list[MapSummary]:
        maps: list[MapSummary] = []
        token = ""
        while True:
            page = await self.list_maps_page(page_size, token, timeout=timeout)
            maps.extend(page.items)
            if not page.next_page_token:
                return maps
            token = page.next_page_token

    async def list_maps_page(
        self, page_size: int = 0, page_token: str = "", *, timeout: Any = DEFAULT
    ) -> Page[MapSummary]:
        req = pb.ListMapsRequest(page_size=page_size, page_token=page_token)
        resp = await self._unary("ListMaps", req, idempotent=True, timeout=timeout)
        return Page(tuple(cv.read_map_summary(m) for m in resp.maps), resp.next_page_token)

    async def delete_map(
        self, map_id: str, expected_version: int | None = None, *, request_id: str = "", timeout: Any = DEFAULT
    ) -> int:
        req = _with_id(cv.delete_map_request(map_id, expected_version), request_id)
        return (await self._unary("DeleteMap", req, idempotent=bool(request_id), timeout=timeout)).n_flights_ended

    async def update_obstacles(
        self,
        map_id: str,
        changes: Iterable[ObstacleChange],
        expected_version: int | None = None,
        *,
        request_id: str = "",
        timeout: Any = DEFAULT,
    ) -> UpdateResult:
        req = _with_id(cv.update_obstacles_request(map_id, changes, expected_version), request_id)
        return cv.read_update(await self._unary("UpdateObstacles", req, idempotent=bool(request_id), timeout=timeout))

    async def plan_path(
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
        req = cv.plan_path_request(start, goal, map_id, inline_map, version, options)
        return cv.read_plan(await self._unary("PlanPath", req, idempotent=True, timeout=timeout))

    async def start_flight(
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
        req = cv.start_flight_request(map_id, start, goal, flight_id, vehicle_id, mode, sensor_range_m, options)
        req = _with_id(req, request_id)
        return cv.read_flight(await self._unary("StartFlight", req, idempotent=bool(request_id), timeout=timeout))

    async def get_flight(self, flight_id: str, *, timeout: Any = DEFAULT) -> Flight:
        req = pb.GetFlightRequest(flight_id=flight_id)
        return cv.read_flight(await self._unary("GetFlight", req, idempotent=True, timeout=timeout))

    async def list_flights(self, map_id: str = "", *, page_size: int = 0, timeout: Any = DEFAULT) -> list[Flight]:
        flights: list[Flight] = []
        token = ""
        while True:
            page = await self.list_flights_page(map_id, page_size, token, timeout=timeout)
            flights.extend(page.items)
            if not page.next_page_token:
                return flights
            token = page.next_page_token

    async def list_flights_page(
        self, map_id: str = "", page_size: int = 0, page_token: str = "", *, timeout: Any = DEFAULT
    ) -> Page[Flight]:
        req = pb.ListFlightsRequest(map_id=map_id, page_size=page_size, page_token=page_token)
        resp = await self._unary("ListFlights", req, idempotent=True, timeout=timeout)
        return Page(tuple(cv.read_flight(f) for f in resp.flights), resp.next_page_token)

    async def report_progress(
        self,
        flight_id: str,
        position: PointLike | None = None,
        sensed: Sequence[Obstacle] = (),
        *,
        request_id: str = "",
        timeout: Any = DEFAULT,
    ) -> ProgressResult:
        req = _with_id(cv.report_progress_request(flight_id, position, sensed), request_id)
        return cv.read_progress(await self._unary("ReportProgress", req, idempotent=bool(request_id), timeout=timeout))

    async def end_flight(self, flight_id: str, *, request_id: str = "", timeout: Any = DEFAULT) -> None:
        req = pb.EndFlightRequest(flight_id=flight_id, request_id=request_id)
        await self._unary("EndFlight", req, idempotent=bool(request_id), timeout=timeout)

    def _watch(
        self, name: str, make: Callable[[int | None], Any], after_seq: int | None, reconnect: Any, timeout: Any
    ) -> Any:
        def open_call(seq: int | None) -> Any:
            return getattr(self._stub, name)(make(seq), timeout=timeout, metadata=self.options.call_metadata())

        if reconnect is None:
            return AsyncEventStream(open_call(after_seq), name)
        return AsyncResumingEventStream(open_call, name, reconnect, after_seq)

    def watch_flight(
        self,
        flight_id: str,
        *,
        after_seq: int | None = None,
        reconnect: ReconnectPolicy | None = None,
        timeout: float | None = None,
    ) -> AsyncEventStream | AsyncResumingEventStream:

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
    ) -> AsyncEventStream | AsyncResumingEventStream:

        def make(seq: int | None) -> Any:
            return pb.WatchMapRequest(map_id=map_id, after_seq=seq)

        return self._watch("WatchMap", make, after_seq, reconnect, timeout)
