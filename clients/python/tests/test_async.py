"""The asyncio client against the real server."""

from __future__ import annotations

import asyncio

import grpc
import pytest
from conftest import corridor_map

from tig_client import (
    AddObstacle,
    AsyncPlannerClient,
    EventKind,
    FlightState,
    NotFound,
    Obstacle,
    RemoveObstacle,
    RetryPolicy,
    Unavailable,
    VersionMismatch,
)

pytestmark = pytest.mark.asyncio


async def test_async_every_unary_method(server, unique_id):
    async with AsyncPlannerClient(server.address, timeout_s=10) as client:
        assert await client.health() == "SERVING"
        map_id = unique_id()
        m = await client.create_map(corridor_map(), map_id=map_id)
        assert m.version == 1
        assert (await client.get_map(map_id)).spec == corridor_map()
        assert map_id in {s.map_id for s in await client.list_maps()}
        upd = await client.update_obstacles(map_id, [AddObstacle(Obstacle("x", 20, 20, 3, 3))], expected_version=1)
        assert upd.version == 2
        with pytest.raises(VersionMismatch):
            await client.update_obstacles(map_id, [RemoveObstacle("x")], expected_version=1)
        plan = await client.plan_path((5, 50), (195, 50), map_id=map_id)
        assert plan.ok and plan.map_version == 2
        flight = await client.start_flight(map_id, (5, 50), (195, 50), vehicle_id="uav-a")
        assert flight.state == FlightState.ACTIVE
        assert (await client.get_flight(flight.flight_id)).vehicle_id == "uav-a"
        assert [f.flight_id for f in await client.list_flights(map_id)] == [flight.flight_id]
        progress = await client.report_progress(flight.flight_id, position=flight.flyable_path[1])
        assert progress.flight.position == flight.flyable_path[1]
        await client.end_flight(flight.flight_id)
        assert await client.delete_map(map_id) == 0


async def test_async_watch_map_receives_replans(server, unique_id):
    async with AsyncPlannerClient(server.address, timeout_s=10) as client:
        map_id = unique_id()
        await client.create_map(corridor_map(0), map_id=map_id)
        flights = [await client.start_flight(map_id, (5, y), (195, y)) for y in (30, 50, 70)]
        stream = client.watch_map(map_id)

        async def collect():
            snapshots, replanned = set(), set()
            async for event in stream:
                if event.kind == EventKind.SNAPSHOT:
                    snapshots.add(event.flight_id)
                    if len(snapshots) == len(flights):
                        await client.update_obstacles(map_id, [AddObstacle(Obstacle("popup", 100, 50, 8, 40))])
                elif event.kind == EventKind.REPLANNED:
                    assert "popup" in event.blocked_by
                    replanned.add(event.flight_id)
                    if replanned == {f.flight_id for f in flights}:
                        return replanned

        replanned = await asyncio.wait_for(collect(), timeout=15)
        assert len(replanned) == 3
        stream.cancel()
        # After cancel the iterator ends quietly.
        assert [e async for e in stream] == []


async def test_async_errors_and_retry(server, unique_id):
    async with AsyncPlannerClient(server.address) as client:
        with pytest.raises(NotFound) as info:
            await client.get_map("missing-async")
        assert info.value.code == grpc.StatusCode.NOT_FOUND and "missing-async" in info.value.message
        map_id = unique_id()
        await client.create_map(corridor_map(), map_id=map_id)
        with pytest.raises(NotFound):
            await client.update_obstacles(map_id, [RemoveObstacle("nope")])
        with pytest.raises(NotFound):
            async for _ in client.watch_flight("missing-flight"):
                pass
    policy = RetryPolicy(max_attempts=2, initial_backoff_s=0.01)
    async with AsyncPlannerClient("127.0.0.1:1", timeout_s=2, retry=policy) as dead:
        with pytest.raises(Unavailable):
            await dead.list_maps()


async def test_async_concurrent_plans(server, unique_id):
    async with AsyncPlannerClient(server.address, timeout_s=10) as client:
        map_id = unique_id()
        await client.create_map(corridor_map(5), map_id=map_id)
        plans = await asyncio.gather(
            *(client.plan_path((5, 10 + i), (195, 90 - i), map_id=map_id) for i in range(20))
        )
        assert all(p.ok for p in plans)
