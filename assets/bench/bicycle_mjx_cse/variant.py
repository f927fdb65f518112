"""One bench row of the MJX bicycle with a rollout variant: V0 baseline (remat per control step, no policy:
the committed rollout of calls 1-8), cse (prevent_cse=False), dots (dots_saveable policy + prevent_cse=False),
nothing (nothing_saveable), unroll2 (+cse), plain (no remat); since call 6 of ../bicycle_mjx_gpu_ratio/ (which
ran them as variant37.py, the same code): sub (remat per mjx.step substep instead of per control step, the
step's other work stored) and mbN (V0, the gradient summed over parts of N rides); since call 8: chol (V0 with
the remat policy that keeps the outputs of the step's Cholesky factorisations and triangular solves for the
backward pass, `rollout.keep_factorisations`, the committed rollout since) and cholonly (keeping the
factorisations only); since call 10: cholu2 (chol with two control steps per loop iteration, as unroll2); since call 13:
cholplainactor (chol with the actor's layers stored, not recomputed: `policy._apply_actor` replaced by the plain
`policy._actor_layers`, as before 2026-12-25's fourth session); since call 14: fused (chol with MJX's dense
Cholesky factorisations and solves written out entry by entry in jax.numpy, ../bicycle_mjx_cpu_levers/small_linalg.py,
so that XLA fuses them instead of calling cuSOLVER / cuBLAS / LAPACK). Each variant sets the rollout's `jax.checkpoint` arguments itself, so that a row means
the same whatever the committed rollout passes."""
import json, sys, time, types
import jax
import mbptt_mjx.learn.rollout as R
from mbptt_mjx import bench, compile_cache
variant, body, batch, steps, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
compile_only = len(sys.argv) > 6 and sys.argv[6] == "compile"
cache = sys.argv[7] if len(sys.argv) > 7 else None
if cache:
    compile_cache.enable(cache)
DROP = object()  # the variant passes no policy (jax.checkpoint's default: recompute everything)
kw = {}
if variant in ("V0", "cse", "unroll2") or variant.startswith("mb"):
    kw = dict(prevent_cse=False, policy=DROP)
if variant == "dots":
    kw = dict(prevent_cse=False, policy=jax.checkpoint_policies.dots_saveable)
if variant == "nothing":
    kw = dict(prevent_cse=False, policy=jax.checkpoint_policies.nothing_saveable)
if variant in ("chol", "cholu2", "cholplainactor", "fused"):
    kw = dict(prevent_cse=False, policy=R.keep_factorisations)
if variant == "cholonly":
    kw = dict(prevent_cse=False, policy=lambda prim, *_, **__: prim.name == "cholesky")
if variant not in ("V0", "cse", "dots", "nothing", "unroll2", "plain", "sub", "chol", "cholonly", "cholu2", "cholplainactor", "fused") and not (variant.startswith("mb") and variant[2:].isdigit()):
    raise SystemExit(f"unknown variant {variant}")
if variant == "fused":
    import os
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "bicycle_mjx_cpu_levers"))
    import small_linalg
    small_linalg.patch_mjx()
if variant == "cholplainactor":
    import mbptt_mjx.policy as P
    P._apply_actor = P._actor_layers
micro = int(variant[2:]) if variant.startswith("mb") else None
if variant == "sub":
    from mbptt_mjx.bodies.bicycle_mjx import MJXBicycleBody
    orig = MJXBicycleBody.physics_step
    def physics_step(self, s, torque, lean):
        return jax.checkpoint(lambda s, t, l: orig(self, s, t, l), prevent_cse=False)(s, torque, lean)
    MJXBicycleBody.physics_step = physics_step
if kw:
    def checkpoint(fn, **given):
        args = {k: v for k, v in {**given, **kw}.items() if v is not DROP}
        return jax.checkpoint(fn, **args)
    shim = types.ModuleType("jaxshim"); shim.__dict__.update(jax.__dict__)
    shim.checkpoint = checkpoint
    R.jax = shim
t0 = time.perf_counter()
row = bench.throughput("bicycle", body, batch, steps=steps, remat=variant not in ("plain", "sub"), microbatch=micro,
                       unroll=2 if variant in ("unroll2", "cholu2") else 1, compile_only=compile_only)
row["variant"] = variant; row["wall_s"] = time.perf_counter() - t0
try:
    st = jax.devices()[0].memory_stats() or {}
    row["peak_bytes_in_use"] = st.get("peak_bytes_in_use"); row["bytes_limit"] = st.get("bytes_limit")
except Exception as e:
    row["memory_stats_error"] = repr(e)
print(json.dumps(row)); json.dump(row, open(out, "w"), indent=1)
