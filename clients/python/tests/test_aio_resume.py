"""The asyncio client's resuming watch (``reconnect=``): the same contract as the blocking one in
test_resume.py, through a cut connection and through a restart of a server on a durable store."""

from __future__ import annotations

import asyncio
import time

import pytest
from conftest import start_server
from test_resume import FAST, Proxy, _far_update, _free_port, _log, _map

from tig_client import (
    AddObstacle,
    AsyncPlannerClient,
    AsyncResumingEventStream,
    Bounds,
    EventKind,
    MapSpec,
    Obstacle,
    PlannerClient,
    ReconnectPolicy,
    Unavailable,
)

pytestmark = pytest.mark.asyncio


async def _next(stream, timeout: float = 20.0):
    return await asyncio.wait_for(stream.__anext__(), timeout)


async def _until(stream, kind: EventKind, timeout: float = 20.0):
    deadline = time.monotonic() + timeout
    while True:
        event = await _next(stream, max(0.1, deadline - time.monotonic()))
        if event.kind == kind:
            return event


async def test_async_resuming_watch_reconnects_after_a_cut_and_gets_exactly_what_it_missed(server, unique_id):
    proxy = Proxy(server.address)
    try:
        with PlannerClient(server.address, timeout_s=10) as direct:
            async with AsyncPlannerClient(proxy.address, timeout_s=10) as far:
                map_id = unique_id()
                _map(direct, map_id)
                stream = far.watch_map(map_id, reconnect=FAST)
                assert isinstance(stream, AsyncResumingEventStream)
                assert (await _next(stream)).kind == EventKind.SNAPSHOT
                _far_update(direct, map_id, "a")
                seen = await _next(stream)
                assert seen.kind == EventKind.MAP_UPDATED and stream.last_seq == seen.seq
                proxy.cut()
                # While the stream is down: a version and a flight that starts and ends.
                _far_update(direct, map_id, "b")
                other = direct.start_flight(map_id, (10, 20), (290, 20))
                direct.end_flight(other.flight_id)
                whole = _log(direct, map_id, lambda e: e.kind == EventKind.ENDED)
                missed = whole[seen.seq :]
                got = [await _next(stream) for _ in missed]
                assert got == missed, "resumed from last_seq: no snapshot, no duplicate, nothing lost"
                assert stream.reconnects >= 1
                stream.cancel()
                with pytest.raises(StopAsyncIteration):
                    await _next(stream)
    finally:
        proxy.close()


async def test_async_resuming_watch_follows_its_flight_across_a_restart_of_a_durable_server(tig_binary, tmp_path):
    addr = f"127.0.0.1:{_free_port()}"
    srv = start_server(tig_binary, addr=addr, data_dir=tmp_path)
    try:
        async with AsyncPlannerClient(addr, timeout_s=10) as client:
            await client.create_map(MapSpec(bounds=Bounds(0, 0, 300, 200), safety_margin=2), map_id="m")
            flight = await client.start_flight("m", (10, 100), (290, 100), flight_id="f")
            stream = client.watch_flight(flight.flight_id, reconnect=FAST)
            assert (await _next(stream)).kind == EventKind.SNAPSHOT
            await client.update_obstacles("m", [AddObstacle(Obstacle("popup", 150, 100, 20, 20))])
            replanned = await _until(stream, EventKind.REPLANNED)
            assert stream.last_seq == replanned.seq

            srv.stop()
            reading = asyncio.ensure_future(_next(stream, 60))
            deadline = time.monotonic() + 20
            while stream.reconnects < 2 and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
            assert stream.reconnects >= 2 and not reading.done(), "it keeps trying while the server is down"

            srv = start_server(tig_binary, addr=addr, data_dir=tmp_path)
            # The flight is still there; the numbers before the restart are not kept, so the
            # resume is a RESYNC with a SNAPSHOT of the restored flight, never a silent end.
            resync = await reading
            assert resync.kind == EventKind.RESYNC, resync
            snapshot = await _next(stream)
            assert (snapshot.kind, snapshot.flight_id) == (EventKind.SNAPSHOT, "f")
            assert stream.last_seq is None
            # And it flies on: a change on its path is replanned and streamed.
            await client.update_obstacles("m", [AddObstacle(Obstacle("second", 225, 100, 45, 45))])
            again = await _until(stream, EventKind.REPLANNED)
            assert again.seq > replanned.seq and stream.last_seq == again.seq
            stream.cancel()
    finally:
        srv.stop()


async def test_async_resuming_watch_gives_up_after_its_attempts(server_factory):
    srv = server_factory()
    async with AsyncPlannerClient(srv.address, timeout_s=10) as client:
        flight = await client.start_flight(
            (await client.create_map(MapSpec(bounds=Bounds(0, 0, 300, 200), safety_margin=2), map_id="m")).map_id,
            (10, 100),
            (290, 100),
        )
        policy = ReconnectPolicy(max_attempts=3, timeout_s=None, initial_backoff_s=0.05, max_backoff_s=0.1)
        stream = client.watch_flight(flight.flight_id, reconnect=policy)
        assert (await _next(stream)).kind == EventKind.SNAPSHOT
        t = time.monotonic()
        srv.stop()
        with pytest.raises(Unavailable):
            await _next(stream, 30)
        assert stream.reconnects == 3 and time.monotonic() - t < 15
