# Health.Check latency while `tig loadgen` saturates the planner.
# Usage: python health_p99.py HOST:PORT N   (while `tig loadgen --addr HOST:PORT` saturates the planner)
# Needs the Python client installed (clients/python), for its generated stubs.
import sys, time, statistics, grpc
from grpc_health.v1 import health_pb2, health_pb2_grpc
addr, n = sys.argv[1], int(sys.argv[2])
ch = grpc.insecure_channel(addr)
stub = health_pb2_grpc.HealthStub(ch)
stub.Check(health_pb2.HealthCheckRequest(), timeout=5)
lat = []
for _ in range(n):
    t = time.perf_counter()
    r = stub.Check(health_pb2.HealthCheckRequest(), timeout=5)
    lat.append((time.perf_counter() - t) * 1000)
    assert r.status == health_pb2.HealthCheckResponse.SERVING, r
    time.sleep(0.02)
lat.sort()
q = lambda p: lat[min(len(lat) - 1, int(p * len(lat)))]
print(f"health checks {n}: p50 {q(0.5):.2f} ms, p99 {q(0.99):.2f} ms, max {lat[-1]:.2f} ms")
