"""One bench row of the MJX bicycle with a gradient variant (issue 13, 10,000 rides):
V0 the committed rollout (remat per control step); sub: remat per mjx.step substep instead
(each physics substep a jax.checkpoint, the control step's other work stored); mbN: V0 with the
gradient summed over parts of N rides; unroll2: V0 with two control steps per loop iteration."""
import json, sys, time
import jax
from mbptt_mjx import bench, compile_cache
from mbptt_mjx.bodies.bicycle_mjx import MJXBicycleBody
variant, body, batch, steps, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
compile_only = len(sys.argv) > 6 and sys.argv[6] == "compile"
cache = sys.argv[7] if len(sys.argv) > 7 else None
if cache:
    compile_cache.enable(cache)
remat, micro, unroll = True, None, 1
if variant == "sub":
    remat = False
    orig = MJXBicycleBody.physics_step
    def physics_step(self, s, torque, lean):
        return jax.checkpoint(lambda s, t, l: orig(self, s, t, l), prevent_cse=False)(s, torque, lean)
    MJXBicycleBody.physics_step = physics_step
elif variant.startswith("mb"):
    micro = int(variant[2:])
elif variant == "unroll2":
    unroll = 2
elif variant != "V0":
    raise SystemExit(f"unknown variant {variant}")
t0 = time.perf_counter()
row = bench.throughput("bicycle", body, batch, steps=steps, remat=remat, microbatch=micro, unroll=unroll,
                       compile_only=compile_only)
row["variant"] = variant; row["wall_s"] = time.perf_counter() - t0
try:
    st = jax.devices()[0].memory_stats() or {}
    row["peak_bytes_in_use"] = st.get("peak_bytes_in_use"); row["bytes_limit"] = st.get("bytes_limit")
except Exception as e:
    row["memory_stats_error"] = repr(e)
print(json.dumps(row)); json.dump(row, open(out, "w"), indent=1)
