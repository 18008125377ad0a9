# UpdateObstacles latency on a durable (redb) server, without and then during online backups,
# in the same run: does a Backup hold writers up?
# Usage: python backup_writers.py TIG_BINARY [MAPS] [OBSTACLES] [UPDATES]
#   (default 1000 maps x 100 obstacles, 400 updates per phase; a release binary for figures)
# Needs the Python client installed (clients/python). Each phase's updates are checked: every
# one returns the next version of its map.
import os, subprocess, sys, tempfile, threading, time
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
from conftest import start_server  # noqa: E402
from tig_client import AddObstacle, Bounds, MapSpec, Obstacle, PlannerClient  # noqa: E402

binary = sys.argv[1]
n_maps, n_obst, n_updates = (int(a) for a in (sys.argv[2:5] + ["1000", "100", "400"][len(sys.argv[2:5]):]))
data = tempfile.mkdtemp(prefix="tig-backup-bench-")
srv = start_server(binary, data_dir=data)
try:
    with PlannerClient(srv.address, timeout_s=30) as c:
        obstacles = [Obstacle(i, 5 + (i % 50) * 19.5, 5 + (i // 50) * 19.5 % 990, 2, 2) for i in range(n_obst)]
        for m in range(n_maps):
            c.create_map(MapSpec(bounds=Bounds(0, 0, 1000, 1000), safety_margin=1, obstacles=obstacles), map_id=f"m{m}")
        version = {f"m{m}": 1 for m in range(n_maps)}

        def phase(tag):
            lat = []
            for k in range(n_updates):
                map_id = f"m{k % n_maps}"
                t = time.perf_counter()
                r = c.update_obstacles(map_id, [AddObstacle(Obstacle(f"{tag}{k}", 500, 995, 1, 1))])
                lat.append((time.perf_counter() - t) * 1000)
                version[map_id] += 1
                assert r.version == version[map_id], (r.version, version[map_id])
            lat.sort()
            q = lambda p: lat[min(len(lat) - 1, int(p * len(lat)))]
            return q(0.5), q(0.99), lat[-1]

        quiet = phase("q")
        stop, backups, sizes = threading.Event(), [], []

        def backup_loop():
            while not stop.is_set():
                t = time.perf_counter()
                out = subprocess.run([binary, "backup", "--addr", srv.address, "--out", "-"], capture_output=True, check=True).stdout
                backups.append(time.perf_counter() - t)
                sizes.append(len(out))
                assert out.endswith(b"\n") and b'"record":"end"' in out.splitlines()[-1]

        th = threading.Thread(target=backup_loop)
        th.start()
        while not backups:  # a first whole backup, so the store is as large as it gets
            time.sleep(0.05)
        during = phase("d")
        stop.set()
        th.join()
        print(f"store: {n_maps} maps x {n_obst} obstacles, redb in {data}")
        print(f"backups during the second phase: {len(backups)}, {sizes[-1] / 2**20:.1f} MiB each, "
              f"median {sorted(backups)[len(backups) // 2] * 1000:.0f} ms")
        for name, (p50, p99, mx) in (("no backup", quiet), ("during backups", during)):
            print(f"UpdateObstacles {name:>15}: p50 {p50:.2f} ms, p99 {p99:.2f} ms, max {mx:.2f} ms ({n_updates} updates)")
finally:
    srv.stop()
    subprocess.run(["rm", "-rf", data])
