"""Resuming watches: ``after_seq`` gets exactly the missed events, a shutdown ends a stream with
UNAVAILABLE (never a silent end), and ``reconnect=`` reconnects and resumes by itself."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from tig_client import (
    AddObstacle,
    Bounds,
    EventKind,
    MapSpec,
    NotFound,
    Obstacle,
    OutOfRange,
    PlannerClient,
    ReconnectPolicy,
    Unavailable,
)

from conftest import start_server
from test_stream import Collector

FAST = ReconnectPolicy(max_attempts=100, timeout_s=30, initial_backoff_s=0.05, max_backoff_s=0.3)


def _map(client, map_id):
    client.create_map(MapSpec(bounds=Bounds(0, 0, 300, 200), safety_margin=2), map_id=map_id)
    return client.start_flight(map_id, (10, 100), (290, 100), flight_id=f"{map_id}-f")


def _far_update(client, map_id, name):
    """A new map version that touches no flight: one MAP_UPDATED."""
    return client.update_obstacles(map_id, [AddObstacle(Obstacle(name, 20, 190, 3, 3))]).version


def _log(client, map_id, until):
    """The map's whole stream from its log (after_seq=0), up to the first event ``until`` accepts."""
    with client.watch_map(map_id, after_seq=0) as stream:
        events = []
        for event in stream:
            events.append(event)
            if until(event):
                return events
    raise AssertionError(f"the stream ended before the wanted event: {events}")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Proxy:
    """A TCP proxy to a server whose connections can be cut, as a network failure would."""

    def __init__(self, target: str) -> None:
        host, port = target.rsplit(":", 1)
        self.target = (host, int(port))
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.address = f"127.0.0.1:{self.listener.getsockname()[1]}"
        self.sockets: list[socket.socket] = []
        self.lock = threading.Lock()
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self.listener.accept()
            except OSError:
                return
            upstream = socket.create_connection(self.target)
            with self.lock:
                self.sockets += [client, upstream]
            for a, b in ((client, upstream), (upstream, client)):
                threading.Thread(target=self._pump, args=(a, b), daemon=True).start()

    @staticmethod
    def _pump(src: socket.socket, dst: socket.socket) -> None:
        try:
            while data := src.recv(65536):
                dst.sendall(data)
        except OSError:
            pass
        for s in (src, dst):
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def cut(self) -> None:
        """Breaks every open connection; new ones are still accepted."""
        with self.lock:
            sockets, self.sockets = self.sockets, []
        for s in sockets:
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            s.close()

    def close(self) -> None:
        self.listener.close()
        self.cut()


def test_after_seq_gets_exactly_the_missed_events(client, unique_id):
    map_id = unique_id()
    flight = _map(client, map_id)
    with client.watch_map(map_id) as stream:
        col = Collector(stream)
        assert col.next().kind == EventKind.SNAPSHOT
        version = _far_update(client, map_id, "a")
        updated = col.next()
        assert (updated.kind, updated.map_version, updated.flight_id) == (EventKind.MAP_UPDATED, version, "")
    last = updated.seq
    # Away: a version, a new flight, an end.
    _far_update(client, map_id, "b")
    other = client.start_flight(map_id, (10, 20), (290, 20))
    client.end_flight(flight.flight_id)
    whole = _log(client, map_id, lambda e: e.kind == EventKind.ENDED)
    assert [e.seq for e in whole] == list(range(1, len(whole) + 1)), "one sequence per map, no gap"
    missed = whole[last:]
    assert [(e.kind, e.flight_id) for e in missed] == [
        (EventKind.MAP_UPDATED, ""),
        (EventKind.STARTED, other.flight_id),
        (EventKind.ENDED, flight.flight_id),
    ]
    with client.watch_map(map_id, after_seq=last) as resumed:
        col = Collector(resumed)
        assert [col.next() for _ in missed] == missed, "exactly the missed events, in order, no snapshot"
        with pytest.raises(Exception):
            col.next(timeout=0.3)  # and nothing more
    # A flight's stream carries the map's numbers: its own events only.
    with client.watch_flight(other.flight_id, after_seq=missed[0].seq) as resumed:
        assert next(resumed).kind == EventKind.STARTED
    with pytest.raises(OutOfRange, match="after_seq"):
        next(iter(client.watch_map(map_id, after_seq=10**9)))


def test_a_resuming_watch_reconnects_after_a_cut_and_gets_exactly_what_it_missed(server, unique_id):
    proxy = Proxy(server.address)
    try:
        with PlannerClient(server.address, timeout_s=10) as direct, PlannerClient(proxy.address, timeout_s=10) as far:
            map_id = unique_id()
            _map(direct, map_id)
            stream = far.watch_map(map_id, reconnect=FAST)
            col = Collector(stream)
            assert col.next().kind == EventKind.SNAPSHOT
            _far_update(direct, map_id, "a")
            seen = col.next()
            assert seen.kind == EventKind.MAP_UPDATED and stream.last_seq == seen.seq
            proxy.cut()
            # While the stream is down: a version and a new flight.
            _far_update(direct, map_id, "b")
            other = direct.start_flight(map_id, (10, 20), (290, 20))
            direct.end_flight(other.flight_id)
            whole = _log(direct, map_id, lambda e: e.kind == EventKind.ENDED)
            missed = whole[seen.seq :]
            got = [col.next(timeout=20) for _ in missed]
            assert got == missed, "resumed from last_seq: no snapshot, no duplicate, nothing lost"
            assert stream.reconnects >= 1
            assert col.thread.is_alive() and col.error == []
            stream.cancel()
            assert col.next() is None and col.error == []
    finally:
        proxy.close()


def test_shutdown_ends_a_watch_with_unavailable_and_a_resuming_watch_reconnects(tig_binary):
    addr = f"127.0.0.1:{_free_port()}"
    srv = start_server(tig_binary, addr=addr)
    try:
        with PlannerClient(addr, timeout_s=10) as client:
            flight = _map(client, "m")
            plain = Collector(client.watch_flight(flight.flight_id))
            resuming_stream = client.watch_flight(flight.flight_id, reconnect=FAST)
            resuming = Collector(resuming_stream)
            assert plain.next().kind == EventKind.SNAPSHOT
            assert resuming.next().kind == EventKind.SNAPSHOT
            client.update_obstacles("m", [AddObstacle(Obstacle("popup", 150, 100, 20, 20))])
            assert plain.until(lambda e: e.kind == EventKind.REPLANNED) is not None
            replanned = resuming.until(lambda e: e.kind == EventKind.REPLANNED)
            assert resuming_stream.last_seq == replanned.seq

            srv.stop()
            # The plain watch ends loudly: UNAVAILABLE saying why, not a silent end.
            assert plain.next() is None
            assert len(plain.error) == 1 and isinstance(plain.error[0], Unavailable), plain.error
            assert "shutting down" in plain.error[0].message
            # The resuming one keeps trying to reconnect.
            deadline = time.monotonic() + 10
            while resuming_stream.reconnects < 2 and time.monotonic() < deadline:
                time.sleep(0.05)
            assert resuming_stream.reconnects >= 2 and resuming.thread.is_alive() and resuming.error == []

            # Back on the same address, but an in-memory server lost its flights: NotFound.
            srv = start_server(tig_binary, addr=addr)
            assert resuming.next(timeout=20) is None
            assert len(resuming.error) == 1 and isinstance(resuming.error[0], NotFound), resuming.error
    finally:
        srv.stop()


def test_a_resuming_watch_gives_up_after_its_attempts(server_factory):
    srv = server_factory()
    with PlannerClient(srv.address, timeout_s=10) as client:
        flight = _map(client, "m")
        policy = ReconnectPolicy(max_attempts=3, timeout_s=None, initial_backoff_s=0.05, max_backoff_s=0.1)
        stream = client.watch_flight(flight.flight_id, reconnect=policy)
        col = Collector(stream)
        assert col.next().kind == EventKind.SNAPSHOT
        t = time.monotonic()
        srv.stop()
        assert col.next(timeout=20) is None
        assert len(col.error) == 1 and isinstance(col.error[0], Unavailable), col.error
        assert stream.reconnects == 3 and time.monotonic() - t < 15


def test_a_resume_from_before_the_kept_history_yields_resync_then_snapshots(server_factory):
    srv = server_factory("--event-history", "2")
    with PlannerClient(srv.address, timeout_s=10) as client:
        flight = _map(client, "m")
        for k in range(5):
            _far_update(client, "m", f"far{k}")
        stream = client.watch_map("m", after_seq=1, reconnect=FAST)
        col = Collector(stream)
        resync = col.next()
        assert (resync.kind, resync.missed) == (EventKind.RESYNC, 5)
        snap = col.next()
        assert (snap.kind, snap.flight_id) == (EventKind.SNAPSHOT, flight.flight_id)
        assert stream.last_seq is None, "a RESYNC forgets the number"
        _far_update(client, "m", "later")
        assert col.next().seq == 7 and stream.last_seq == 7
        stream.cancel()
        # A number from another map (OUT_OF_RANGE here) makes a resuming watch start afresh,
        # with a RESYNC of its own first.
        stream = client.watch_map("m", after_seq=10**6, reconnect=FAST)
        events = [next(stream), next(stream)]
        assert [(e.kind, e.missed) for e in events] == [(EventKind.RESYNC, 0), (EventKind.SNAPSHOT, 0)]
        stream.cancel()
