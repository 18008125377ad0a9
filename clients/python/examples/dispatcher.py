#!/usr/bin/env python3
"""A delivery dispatcher: a city map, a fleet of 10 flights, and a pop-up obstacle.

    python clients/python/examples/dispatcher.py --addr 127.0.0.1:50051 [--token-file dispatcher.token]

1. creates a city map (a grid of elliptic buildings),
2. starts 10 flights from depots on the west edge to drop-offs on the east edge,
3. watches the whole map (one stream for the fleet) and waits for every flight's SNAPSHOT,
4. injects a pop-up obstacle (a no-fly zone) across the middle street, where several paths pass,
5. prints one line per replanned subpath as the server streams it (each line has "replan"),
6. ends the flights, deletes the map and exits 0 once every flight whose path crossed the
   pop-up got its replan (exit 1 if one never arrives within ``--timeout``).
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time

from tig_client import (
    AddObstacle,
    Bounds,
    EventKind,
    MapSpec,
    Obstacle,
    PlannerClient,
    Point,
    TigError,
)

WIDTH_M, HEIGHT_M = 1200.0, 800.0
SAFETY_MARGIN_M = 5.0
N_FLIGHTS = 10
# The no-fly zone: a tall ellipse on the street at x = 625 (between building columns).
POPUP = Obstacle(id="popup-1", x=625.0, y=400.0, a=15.0, b=200.0, theta=0.0)


def city() -> MapSpec:
    """35 buildings on a 150 m grid west of x = 1060, each rotated a little differently (deterministic)."""
    buildings = []
    for i in range(7):
        for j in range(5):
            k = i * 5 + j
            buildings.append(
                Obstacle(
                    id=k,
                    x=100.0 + 150.0 * i,
                    y=100.0 + 150.0 * j,
                    a=35.0 + 8.0 * ((k * 7) % 3),
                    b=22.0 + 6.0 * ((k * 5) % 2),
                    theta=0.4 * ((k * 3) % 5),
                )
            )
    return MapSpec(Bounds(0, 0, WIDTH_M, HEIGHT_M), SAFETY_MARGIN_M, tuple(buildings), name="city")


def fleet() -> list[tuple[str, Point, Point]]:
    """(vehicle, depot, drop-off): west edge to east edge, crossing the city diagonally."""
    out = []
    for k in range(N_FLIGHTS):
        depot = Point(15.0, 40.0 + 80.0 * k)
        dropoff = Point(WIDTH_M - 15.0, 40.0 + 80.0 * ((k + 3) % N_FLIGHTS))
        out.append((f"uav-{k:02d}", depot, dropoff))
    return out


def inside_inflated(p: Point, o: Obstacle, margin: float) -> bool:
    """Whether ``p`` is strictly inside ``o`` inflated by ``margin`` (Eq. 1: a + r, b + r)."""
    dx, dy = p.x - o.x, p.y - o.y
    c, s = math.cos(o.theta), math.sin(o.theta)
    u, v = c * dx + s * dy, -s * dx + c * dy
    return (u / (o.a + margin)) ** 2 + (v / (o.b + margin)) ** 2 < 1.0


def crosses(path: tuple[Point, ...], o: Obstacle, margin: float, step_m: float = 1.0) -> bool:
    """Whether a polyline passes through the inflated obstacle (sampled every ``step_m``)."""
    for p, q in zip(path, path[1:]):
        n = max(1, int(math.dist(p, q) / step_m))
        for t in range(n + 1):
            f = t / n
            if inside_inflated(Point(p.x + f * (q.x - p.x), p.y + f * (q.y - p.y)), o, margin):
                return True
    return False


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--addr", default="127.0.0.1:50051", help="the planner, HOST:PORT")
    parser.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for the replans")
    parser.add_argument("--wait-for-server", type=float, default=30.0, help="seconds to wait for SERVING")
    parser.add_argument(
        "--token-file",
        help="a file holding the bearer token (planner.read planner.write), for a server with --auth",
    )
    args = parser.parse_args()
    token = None
    if args.token_file:
        with open(args.token_file, encoding="utf-8") as f:
            token = f.read().strip()

    with PlannerClient(args.addr, timeout_s=10, token=token) as client:
        client.wait_until_serving(args.wait_for_server)
        spec = city()
        m = client.create_map(spec)  # the server picks the id: reruns never collide
        print(f"map {m.map_id}: {len(spec.obstacles)} buildings, version {m.version}")
        flights = {}
        for vehicle, depot, dropoff in fleet():
            f = client.start_flight(m.map_id, depot, dropoff, vehicle_id=vehicle)
            flights[f.flight_id] = f
            print(f"start {f.flight_id} ({vehicle}) {depot} -> {dropoff}: {len(f.raw_path)} waypoints")

        stream = client.watch_map(m.map_id)
        watchdog = threading.Timer(args.timeout, stream.cancel)
        watchdog.daemon = True
        watchdog.start()
        snapshots: set[str] = set()
        affected: set[str] = set()
        answered: set[str] = set()
        n_replans = 0
        injected_at = 0.0
        try:
            for event in stream:
                if event.kind == EventKind.SNAPSHOT:
                    snapshots.add(event.flight_id)
                    flights[event.flight_id] = event
                    if snapshots == set(flights) and not injected_at:
                        affected = {
                            fid for fid, f in flights.items() if crosses(f.flyable_path, POPUP, SAFETY_MARGIN_M)
                        }
                        if len(affected) < 2:
                            print(f"the pop-up crosses only {len(affected)} paths", file=sys.stderr)
                            return 1
                        upd = client.update_obstacles(m.map_id, [AddObstacle(POPUP)])
                        injected_at = time.monotonic()
                        print(
                            f"pop-up {POPUP.id} at ({POPUP.x:.0f}, {POPUP.y:.0f}) -> version {upd.version}; "
                            f"crosses {len(affected)} of {len(flights)} paths: {', '.join(sorted(affected))}"
                        )
                elif event.kind == EventKind.REPLANNED:
                    n_replans += 1
                    answered.add(event.flight_id)
                    r = event.replaced
                    span = f"vertices {r.from_idx}..{r.to_idx} ({r.from_s_m:.0f}-{r.to_s_m:.0f} m)" if r else "?"
                    subpath = " ".join(f"({p.x:.0f},{p.y:.0f})" for p in event.subpath)
                    print(
                        f"replan {event.flight_id} seq={event.seq} v{event.map_version} "
                        f"{event.replan_kind.name.lower()}: replaced {span} with {subpath} "
                        f"blocked by {list(event.blocked_by)} in {event.replan_time.total_seconds() * 1e3:.2f} ms",
                        flush=True,
                    )
                elif event.kind == EventKind.BLOCKED:
                    answered.add(event.flight_id)
                    print(f"blocked {event.flight_id}: {event.no_path.message if event.no_path else ''}")
                elif event.kind == EventKind.RESYNC:
                    print(f"resync: missed {event.missed} events")
                if injected_at and affected <= answered:
                    break
        except TigError as e:
            print(f"stream failed: {e}", file=sys.stderr)
            return 1
        finally:
            watchdog.cancel()
            stream.cancel()

        missing = affected - answered
        for fid in flights:
            client.end_flight(fid)
        client.delete_map(m.map_id)
        if not injected_at or missing:
            print(f"no replan within {args.timeout} s for: {', '.join(sorted(missing)) or 'the fleet'}", file=sys.stderr)
            return 1
        print(f"done: {n_replans} replans for {len(affected)} affected flights; flights ended, map deleted")
        return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TigError as e:  # the server refused a call or is unreachable
        print(f"dispatcher: {e}", file=sys.stderr)
        sys.exit(1)
