# Peak RSS of a fresh server after one hostile request of each kind.
# Usage: python peak_rss.py HOST:PORT SERVER_PID wide|thin|apf   (a fresh `tig serve --store memory` per run)
# Needs the Python client installed (clients/python), for its generated stubs.
import sys, random, grpc
from tig_client._gen import planner_pb2 as pb, planner_pb2_grpc as pbg
addr, pid, kind = sys.argv[1], int(sys.argv[2]), sys.argv[3]
stub = pbg.PlannerServiceStub(grpc.insecure_channel(addr, options=[("grpc.max_send_message_length", 64 << 20), ("grpc.max_receive_message_length", 64 << 20)]))
rng = random.Random(3)
def hwm():
    for l in open(f"/proc/{pid}/status"):
        if l.startswith("VmHWM"): return l.split()[1]
before = hwm()
try:
    if kind == "wide":   # obstacles whose boxes cover the whole map (the old N^2 scene grid)
        obs = [pb.Obstacle(id=pb.ObstacleId(num=i), x=rng.uniform(400, 600), y=rng.uniform(400, 600), a=480, b=0.5, theta=rng.uniform(0, 3.14)) for i in range(20000)]
        spec = pb.MapSpec(name="wide", bounds=pb.Bounds(xmin=0, ymin=0, xmax=1000, ymax=1000), safety_margin=0.1, obstacles=obs)
        stub.CreateMap(pb.CreateMapRequest(map_id="wide", spec=spec), timeout=120)
        stub.PlanPath(pb.PlanPathRequest(map_id="wide", start=pb.Point(x=1, y=1), goal=pb.Point(x=999, y=999)), timeout=30)
    elif kind == "thin":  # bounds a fraction of a millimetre wide (the old tens-of-GB grid)
        spec = pb.MapSpec(name="thin", bounds=pb.Bounds(xmin=0, ymin=0, xmax=1.0, ymax=1e9), safety_margin=0.0,
                          obstacles=[pb.Obstacle(id=pb.ObstacleId(num=0), x=0.5, y=5e8, a=3, b=3)])
        stub.PlanPath(pb.PlanPathRequest(inline_map=spec, start=pb.Point(x=0.5, y=1), goal=pb.Point(x=0.5, y=1e9 - 1)), timeout=30)
    elif kind == "apf":   # a planner whose answer used to be 80 MB
        spec = pb.MapSpec(name="big", bounds=pb.Bounds(xmin=0, ymin=0, xmax=1e9, ymax=1e9), safety_margin=1.0,
                          obstacles=[pb.Obstacle(id=pb.ObstacleId(num=0), x=5e8, y=5e8, a=1e3, b=1e3)])
        stub.PlanPath(pb.PlanPathRequest(inline_map=spec, start=pb.Point(x=1, y=1), goal=pb.Point(x=1e9 - 1, y=1e9 - 1), options=pb.PlanOptions(planner=pb.PLANNER_KIND_APF)), timeout=60)
    res = "OK"
except grpc.RpcError as e:
    res = f"{e.code().name}: {e.details()[:100]}"
print(f"{kind}: {res}; VmHWM {before} kB -> {hwm()} kB")
