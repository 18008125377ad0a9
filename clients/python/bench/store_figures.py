# The durable store's figures (issue 12), each against fresh servers started by this script.
# Usage: python store_figures.py TIG_BINARY WORK_DIR writers|restart|rss|fsync [--duration-s S]
#   writers: `tig loadgen --writers 1,8,64` against --store memory, then --store redb (same run),
#            after the fsync probe below (the disk's own tail in the same session)
#   fsync:   the disk alone: 2,000 rounds of a 4 KiB pwrite and fdatasync in WORK_DIR, what a
#            commit cannot be faster than
#   restart: 1,000 maps x 100 obstacles and 1,000 active flights on redb; SIGKILL; seconds from
#            the restarted process's spawn to health SERVING with everything listed again
#   rss:     VmRSS of a server holding 10,000 maps x 100 obstacles, --store memory and redb
# Needs the Python client installed (clients/python), for its generated stubs. WORK_DIR is a
# scratch directory on the disk to measure (data dirs are made and removed under it).
import json, os, shutil, signal, subprocess, sys, threading, time
from concurrent.futures import ThreadPoolExecutor
import grpc
from grpc_health.v1 import health_pb2, health_pb2_grpc
from tig_client._gen import planner_pb2 as pb, planner_pb2_grpc as pbg

tig, work, what = sys.argv[1], sys.argv[2], sys.argv[3]
duration = sys.argv[sys.argv.index("--duration-s") + 1] if "--duration-s" in sys.argv else "3"


# The redb backend's "store closed" log lines (batches, txns per fsync, batch and wait quantiles).
closed = []


def serve(store, data_dir, *extra):
    """Starts `tig serve` on port 0; returns (process, address, spawn time)."""
    t0 = time.monotonic()
    p = subprocess.Popen([tig, "serve", "--store", store, "--data-dir", data_dir, "--addr", "127.0.0.1:0",
                          "--log-format", "json",
                          # The store is measured, not a tenant's quotas.
                          "--quota-maps", "0", "--quota-flights", "0", "--quota-plans-per-s", "0", *extra], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    for line in p.stderr:
        if '"addr":"' in line:
            addr = line.split('"addr":"')[1].split('"')[0]
            break
    else:
        sys.exit(f"tig serve exited: {p.wait()}")
    threading.Thread(target=lambda: [closed.append(l) for l in p.stderr if '"store closed"' in l],
                     daemon=True).start()
    return p, addr, t0


def wait_serving(addr, limit_s=60):
    health = health_pb2_grpc.HealthStub(grpc.insecure_channel(addr))
    t = time.monotonic()
    while time.monotonic() - t < limit_s:
        try:
            r = health.Check(health_pb2.HealthCheckRequest(service="tig.v1.PlannerService"), timeout=1)
            if r.status == health_pb2.HealthCheckResponse.SERVING:
                return time.monotonic()
        except grpc.RpcError:
            pass
        time.sleep(0.005)
    sys.exit(f"{addr} not SERVING after {limit_s} s")


def spec(i, n_obstacles):
    # 100 circles on a 10 x 10 grid; the row y = 25 is clear for a flight.
    obs = [pb.Obstacle(id=pb.ObstacleId(num=k), x=50 + 100 * (k % 10), y=50 + 100 * (k // 10) % 1000, a=5, b=5)
           for k in range(n_obstacles)]
    return pb.MapSpec(name=f"m{i}", bounds=pb.Bounds(xmin=0, ymin=0, xmax=1000, ymax=1000), safety_margin=1.0,
                      obstacles=obs)


def populate(stub, n_maps, n_obstacles, n_flights):
    def one(i):
        stub.CreateMap(pb.CreateMapRequest(map_id=f"m{i}", spec=spec(i, n_obstacles)), timeout=60)
        if i < n_flights:
            stub.StartFlight(pb.StartFlightRequest(map_id=f"m{i}", flight_id=f"f{i}", start=pb.Point(x=5, y=25),
                                                   goal=pb.Point(x=995, y=25)), timeout=60)
    with ThreadPoolExecutor(16) as pool:
        list(pool.map(one, range(n_maps)))


def rss_kb(pid):
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS"):
            return int(line.split()[1])


def fsync_probe(rounds=2000):
    """The quantiles of a bare 4 KiB write + fdatasync on WORK_DIR's disk, in ms."""
    path = os.path.join(work, "fsync-probe.dat")
    fd = os.open(path, os.O_CREAT | os.O_RDWR | os.O_TRUNC, 0o644)
    block = bytearray(4096)
    for i in range(64):
        os.pwrite(fd, block, i * 4096)
    os.fsync(fd)
    times = []
    for i in range(rounds):
        block[0] = i % 256
        t = time.perf_counter()
        os.pwrite(fd, block, (i % 64) * 4096)
        os.fdatasync(fd)
        times.append((time.perf_counter() - t) * 1e3)
    os.close(fd)
    os.unlink(path)
    times.sort()
    q = lambda f: times[min(len(times) - 1, int(f * len(times)))]
    print(f"bare 4 KiB write + fdatasync, {rounds} rounds: p50 {q(0.5):.3f} ms, p90 {q(0.9):.3f}, "
          f"p99 {q(0.99):.3f}, p99.9 {q(0.999):.3f}, max {times[-1]:.3f} (load average {os.getloadavg()[0]:.1f})")


def fresh(name):
    d = os.path.join(work, name)
    shutil.rmtree(d, ignore_errors=True)
    return d


if what == "fsync":
    os.makedirs(work, exist_ok=True)
    fsync_probe()
elif what == "writers":
    os.makedirs(work, exist_ok=True)
    fsync_probe()
    rows = {}
    for store in ["memory", "redb"]:
        p, addr, _ = serve(store, fresh(f"writers-{store}"))
        wait_serving(addr)
        out = subprocess.run([tig, "loadgen", "--addr", addr, "--writers", "1,8,64", "--duration-s", duration,
                              "--json"], capture_output=True, text=True)
        p.send_signal(signal.SIGTERM); p.wait()
        time.sleep(0.2)  # the log thread reads the last lines
        summary = json.loads(out.stdout)
        if summary["status"] != "ok":
            sys.exit(f"loadgen on {store}: {summary}")
        rows[store] = {ph["phase"]: ph for ph in summary["phases"]}
    print(f"{'phase':<30} {'store':<7} {'p50 ms':>8} {'p99 ms':>8} {'per s':>8} {'of memory':>9}")
    for phase in rows["memory"]:
        for store in ["memory", "redb"]:
            ph = rows[store][phase]
            ratio = ph["throughput_per_s"] / rows["memory"][phase]["throughput_per_s"]
            print(f"{phase:<30} {store:<7} {ph['p50_us'] / 1e3:>8.3f} {ph['p99_us'] / 1e3:>8.3f} "
                  f"{ph['throughput_per_s']:>8.0f} {ratio:>9.2f}")
    for line in closed:
        f = json.loads(line).get("fields", {})
        print("redb over the run (all phases): " + ", ".join(
            f"{k} {f[k]}" for k in ["batches", "txns", "max_batch", "batch_p50_us", "batch_p99_us",
                                    "wait_p50_us", "wait_p99_us"] if k in f))
elif what == "restart":
    d = fresh("restart")
    p, addr, _ = serve("redb", d, "--max-maps", "2000")
    wait_serving(addr)
    t = time.monotonic()
    populate(pbg.PlannerServiceStub(grpc.insecure_channel(addr)), 1000, 100, 1000)
    print(f"populated 1,000 maps x 100 obstacles, 1,000 flights in {time.monotonic() - t:.1f} s; "
          f"data file {os.path.getsize(os.path.join(d, 'tig.redb')) / 2**20:.1f} MiB")
    p.send_signal(signal.SIGKILL); p.wait()
    for run in range(3):
        p, addr, t0 = serve("redb", d, "--max-maps", "2000")
        serving = wait_serving(addr) - t0
        stub = pbg.PlannerServiceStub(grpc.insecure_channel(addr))
        n_maps = len(stub.ListMaps(pb.ListMapsRequest(page_size=1000), timeout=30).maps)
        n_flights = len(stub.ListFlights(pb.ListFlightsRequest(page_size=1000), timeout=30).flights)
        print(f"restart {run + 1}: SERVING {serving:.3f} s after spawn; {n_maps} maps, {n_flights} flights listed")
        p.send_signal(signal.SIGKILL); p.wait()
    shutil.rmtree(d, ignore_errors=True)
elif what == "rss":
    for store in ["memory", "redb"]:
        d = fresh(f"rss-{store}")
        p, addr, _ = serve(store, d, "--max-maps", "20000")
        wait_serving(addr)
        before = rss_kb(p.pid)
        t = time.monotonic()
        populate(pbg.PlannerServiceStub(grpc.insecure_channel(addr)), 10000, 100, 0)
        print(f"{store}: VmRSS {before / 1024:.0f} MB fresh -> {rss_kb(p.pid) / 1024:.0f} MB with 10,000 maps x 100 "
              f"obstacles (loaded in {time.monotonic() - t:.0f} s)")
        p.send_signal(signal.SIGTERM); p.wait()
        if store == "redb":
            p, addr, t0 = serve(store, d, "--max-maps", "20000")
            serving = wait_serving(addr) - t0
            print(f"redb restarted on them: SERVING after {serving:.2f} s, VmRSS {rss_kb(p.pid) / 1024:.0f} MB")
            p.send_signal(signal.SIGTERM); p.wait()
        shutil.rmtree(d, ignore_errors=True)
else:
    sys.exit(f"usage: {sys.argv[0]} TIG_BINARY WORK_DIR writers|restart|rss|fsync [--duration-s S]")
