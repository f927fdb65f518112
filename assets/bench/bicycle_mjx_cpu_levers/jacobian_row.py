"""One MJX bicycle bench row, dense (MuJoCo's default for nv < 60) or sparse (opt.jacobian = sparse, so that
MJX factorises the mass matrix with its own elementwise LDL): python row.py dense|sparse BODY RIDES STEPS OUT [CACHE]"""
import json, sys, time
import mujoco
from mbptt_mjx.bodies import mjx_device
from mbptt_mjx import bench, compile_cache
mode, body, rides, steps, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
if len(sys.argv) > 6:
    compile_cache.enable(sys.argv[6])
orig = mjx_device.put
def put(m):
    if mode == "sparse":
        m.opt.jacobian = mujoco.mjtJacobian.mjJAC_SPARSE
    return orig(m)
mjx_device.put = put
t0 = time.perf_counter()
row = bench.throughput("bicycle", body, rides, steps=steps, remat=False)
row["jacobian"] = mode; row["wall_s"] = time.perf_counter() - t0
print(json.dumps(row)); json.dump(row, open(out, "w"), indent=1)
