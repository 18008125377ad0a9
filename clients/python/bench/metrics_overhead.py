# PlanPath throughput with metrics on (--metrics-addr, scraped every second during the load)
# and off, in the same run: fresh `tig serve --store memory` servers, alternately off and on,
# ROUNDS times each, each loaded by `tig loadgen --json`. Prints each phase's median
# throughput per setting and the on/off ratio. Standard library only.
# Usage: python metrics_overhead.py TIG_BINARY [ROUNDS] [DURATION_S]
import json, statistics, subprocess, sys, threading, time, urllib.request

tig = sys.argv[1]
rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 2
duration = sys.argv[3] if len(sys.argv) > 3 else "3"


def serve(metrics):
    """`tig serve` on port 0 (and /metrics on port 0); returns (process, addr, metrics addr)."""
    extra = ["--metrics-addr", "127.0.0.1:0"] if metrics else []
    p = subprocess.Popen([tig, "serve", "--store", "memory", "--addr", "127.0.0.1:0", "--log-format", "json",
                          "--log", "info", *extra], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    addrs = {}
    for line in p.stderr:
        entry = json.loads(line)
        fields = entry.get("fields", {})
        if fields.get("message") == "listening":
            addrs["grpc"] = fields["addr"]
        if fields.get("message") == "serving metrics at /metrics":
            addrs["metrics"] = fields["addr"]
        if "grpc" in addrs and ("metrics" in addrs or not metrics):
            break
    else:
        sys.exit(f"tig serve exited: {p.wait()}")
    threading.Thread(target=lambda: [None for _ in p.stderr], daemon=True).start()
    return p, addrs["grpc"], addrs.get("metrics")


def scrape(addr):
    return urllib.request.urlopen(f"http://{addr}/metrics", timeout=10).read().decode()


def run(metrics):
    p, addr, maddr = serve(metrics)
    done = threading.Event()
    scrapes = []

    def scraper():
        while not done.wait(1.0):
            scrapes.append(len(scrape(maddr)))

    if metrics:
        threading.Thread(target=scraper, daemon=True).start()
    out = subprocess.run([tig, "loadgen", "--addr", addr, "--duration-s", duration, "--json"],
                         capture_output=True, text=True, check=True)
    done.set()
    phases = {ph["phase"]: ph for ph in json.loads(out.stdout)["phases"]}
    if metrics:
        # Honest figures: the server counted the PlanPath calls loadgen saw answered.
        text = scrape(maddr)
        ok = sum(float(l.rsplit(" ", 1)[1]) for l in text.splitlines()
                 if l.startswith('grpc_server_handled_total{grpc_type="unary",grpc_service="tig.v1.PlannerService",'
                                 'grpc_method="PlanPath",grpc_code="OK"}'))
        answered = sum(ph["ok"] for name, ph in phases.items() if name.startswith("PlanPath"))
        assert ok >= answered, (ok, answered)
        print(f"  metrics on: {len(scrapes)} scrapes of ~{max(scrapes, default=0) // 1024} KiB; "
              f"PlanPath OK counted {int(ok)} >= {answered} answered to loadgen", flush=True)
    p.terminate()
    p.wait(timeout=30)
    return phases


results = {False: [], True: []}
for r in range(rounds):
    for metrics in (False, True):
        print(f"round {r + 1}, metrics {'on' if metrics else 'off'}", flush=True)
        results[metrics].append(run(metrics))

print(f"\n{'phase':<48} {'off /s':>10} {'on /s':>10} {'on/off':>7}")
for name in results[False][0]:
    if not name.startswith("PlanPath") and not name.startswith("health"):
        continue
    off = statistics.median(p[name]["throughput_per_s"] for p in results[False])
    on = statistics.median(p[name]["throughput_per_s"] for p in results[True])
    print(f"{name:<48} {off:>10.0f} {on:>10.0f} {on / off:>7.3f}")
