# Server CPU seconds burnt after four PlanPath calls on a 2,000-wall tangle hit a 1 s deadline.
# Usage: python cpu_after_deadline.py HOST:PORT SERVER_PID   (a `tig serve --store memory` on this host)
# Needs the Python client installed (clients/python), for its generated stubs.
import sys, time, random, math, threading, grpc, os
from tig_client._gen import planner_pb2 as pb, planner_pb2_grpc as pbg
addr, pid = sys.argv[1], int(sys.argv[2])
tick = os.sysconf("SC_CLK_TCK")
def cpu():
    f = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / tick
stub = pbg.PlannerServiceStub(grpc.insecure_channel(addr))
rng = random.Random(11)
obs = [pb.Obstacle(id=pb.ObstacleId(num=i), x=rng.uniform(200, 800), y=rng.uniform(200, 800),
                   a=rng.uniform(150, 300), b=1.0, theta=rng.uniform(0, math.pi)) for i in range(2000)]
spec = pb.MapSpec(name="tangle", bounds=pb.Bounds(xmin=0, ymin=0, xmax=1000, ymax=1000), safety_margin=1.0, obstacles=obs)
mid = f"tangle-{time.time_ns()}"
stub.CreateMap(pb.CreateMapRequest(map_id=mid, spec=spec), timeout=60)
codes = []
def call(k):
    try:
        stub.PlanPath(pb.PlanPathRequest(map_id=mid, start=pb.Point(x=2 + k, y=2), goal=pb.Point(x=998, y=998 - k)), timeout=1.0)
        codes.append("OK")
    except grpc.RpcError as e:
        codes.append(e.code().name)
ts = [threading.Thread(target=call, args=(k,)) for k in range(4)]
t0 = time.time(); [t.start() for t in ts]; [t.join() for t in ts]
c0 = cpu(); time.sleep(3.0); c1 = cpu()
print(f"answers {codes} after {time.time() - t0 - 3.0:.2f} s; server CPU in the 3 s after: {c1 - c0:.3f} s")
