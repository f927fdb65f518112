"""One MJX bicycle bench row with MJX's dense factorisations from LAPACK (the committed model) or written out
entry by entry (small_linalg, beside this file): python linalg_row.py lapack|fused BODY RIDES STEPS OUT [CACHE]"""
import json, os, sys, time
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mbptt_mjx import bench, compile_cache
mode, body, rides, steps, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
if len(sys.argv) > 6:
    compile_cache.enable(sys.argv[6])
if mode == "fused":
    import small_linalg
    small_linalg.patch_mjx()
t0 = time.perf_counter()
row = bench.throughput("bicycle", body, rides, steps=steps, remat=False)
row["linalg"] = mode; row["wall_s"] = time.perf_counter() - t0
print(json.dumps(row)); json.dump(row, open(out, "w"), indent=1)
