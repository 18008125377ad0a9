"""Watch streams as iterators: snapshots, replans after an obstacle update, end of stream."""

from __future__ import annotations

import queue
import threading

import pytest

from tig_client import (
    AddObstacle,
    Bounds,
    EventKind,
    MapSpec,
    NotFound,
    Obstacle,
    ReplanKind,
)


def _open_map(client, unique_id):
    map_id = unique_id()
    client.create_map(MapSpec(bounds=Bounds(0, 0, 300, 200), safety_margin=2), map_id=map_id)
    return map_id


class Collector:
    """Reads a stream on a thread into a queue, so the test can wait with a timeout."""

    def __init__(self, stream) -> None:
        self.stream = stream
        self.events: queue.Queue = queue.Queue()
        self.error: list[BaseException] = []
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            for event in self.stream:
                self.events.put(event)
        except BaseException as e:  # handed to the test
            self.error.append(e)
        finally:
            self.events.put(None)

    def next(self, timeout: float = 10.0):
        return self.events.get(timeout=timeout)

    def until(self, predicate, timeout: float = 10.0):
        while True:
            event = self.next(timeout)
            if event is None or predicate(event):
                return event


def test_watch_flight_snapshot_replan_end(client, unique_id):
    map_id = _open_map(client, unique_id)
    flight = client.start_flight(map_id, (10, 100), (290, 100))
    stream = client.watch_flight(flight.flight_id)
    col = Collector(stream)

    snap = col.next()
    assert snap.kind == EventKind.SNAPSHOT
    assert snap.flight_id == flight.flight_id
    assert snap.raw_path == flight.raw_path

    result = client.update_obstacles(map_id, [AddObstacle(Obstacle("popup", 150, 100, 20, 20))])
    replan = col.until(lambda e: e.kind == EventKind.REPLANNED)
    assert replan is not None, col.error
    assert replan.map_version == result.version
    assert "popup" in replan.blocked_by
    assert replan.replan_kind in (ReplanKind.SPLICE, ReplanKind.FROM_POSITION)
    assert replan.replaced is not None and replan.replaced.to_idx > replan.replaced.from_idx
    assert len(replan.subpath) >= 3
    assert replan.seq > snap.seq
    assert replan.flyable_path[-1] == flight.goal

    client.end_flight(flight.flight_id)
    ended = col.until(lambda e: e.kind == EventKind.ENDED)
    assert ended is not None and ended.kind == EventKind.ENDED
    # The server closes the stream after ENDED: the iterator simply stops.
    assert col.next() is None
    assert col.error == []


def test_watch_map_sees_every_flight(client, unique_id):
    map_id = _open_map(client, unique_id)
    first = client.start_flight(map_id, (10, 50), (290, 50))
    with client.watch_map(map_id) as stream:
        col = Collector(stream)
        snap = col.next()
        assert snap.kind == EventKind.SNAPSHOT and snap.flight_id == first.flight_id

        second = client.start_flight(map_id, (10, 150), (290, 150))
        started = col.until(lambda e: e.kind == EventKind.STARTED)
        assert started is not None and started.flight_id == second.flight_id

        # A wall across the middle blocks both paths: one replan per flight.
        client.update_obstacles(map_id, [AddObstacle(Obstacle("wall", 150, 100, 10, 70))])
        replanned = set()
        while replanned != {first.flight_id, second.flight_id}:
            event = col.until(lambda e: e.kind == EventKind.REPLANNED)
            assert event is not None, col.error
            replanned.add(event.flight_id)
    # Leaving the with block cancelled the stream: the iterator ends without an error.
    col.thread.join(timeout=5)
    assert not col.thread.is_alive()
    assert col.error == []


def test_watch_unknown_flight_raises_not_found(client):
    with pytest.raises(NotFound):
        next(iter(client.watch_flight("no-such-flight")))


def test_deleting_the_map_ends_flight_and_map_streams(client, unique_id):
    map_id = _open_map(client, unique_id)
    flight = client.start_flight(map_id, (10, 50), (290, 50))
    map_col = Collector(client.watch_map(map_id))
    flight_col = Collector(client.watch_flight(flight.flight_id))
    assert map_col.next().kind == EventKind.SNAPSHOT
    assert flight_col.next().kind == EventKind.SNAPSHOT
    assert client.delete_map(map_id) == 1
    # The flight's watcher gets ENDED, then its stream closes.
    ended = flight_col.next()
    assert ended is not None and ended.kind == EventKind.ENDED and ended.flight_id == flight.flight_id
    assert flight_col.next() is None
    # The map's watcher gets the flight's ENDED too, then its stream closes.
    map_ended = map_col.next()
    assert map_ended is not None and map_ended.kind == EventKind.ENDED and map_ended.flight_id == flight.flight_id
    # Then MAP_DELETED, the map stream's last event, and the stream closes.
    deleted = map_col.next()
    assert deleted is not None and deleted.kind == EventKind.MAP_DELETED and deleted.seq == map_ended.seq + 1
    assert map_col.next() is None
    assert map_col.error == [] and flight_col.error == []
