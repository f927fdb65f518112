"""The primitives of one mjx-randlov control step (the thesis actor), with MJX's factorisations from LAPACK or
written out (small_linalg):
    for m in lapack fused; do python assets/bench/bicycle_mjx_cpu_levers/linalg_primitives.py $m; done \\
        > assets/bench/bicycle_mjx_cpu_levers/linalg_primitives.txt"""
import collections, os, sys
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import jax
from mbptt_mjx import bench
from mbptt_mjx.policy import apply_actor, init_actor
import small_linalg
if sys.argv[1] == "fused":
    small_linalg.patch_mjx()
env, actor, _ = bench._experiment("bicycle", "mjx-randlov", 12)
params = init_actor(jax.random.key(0), actor, env.obs_size, env.action_size)
s0 = env.reset(jax.random.key(1))
count = collections.Counter()
def walk(jaxpr):
    for e in jaxpr.eqns:
        count[e.primitive.name] += 1
        for v in e.params.values():
            for sub in (v if isinstance(v, (list, tuple)) else [v]):
                if hasattr(sub, "jaxpr"):
                    walk(sub.jaxpr if hasattr(sub.jaxpr, "eqns") else sub.jaxpr.jaxpr)
walk(jax.make_jaxpr(lambda s: env.step(s, apply_actor(actor, params, s.obs)))(s0).jaxpr)
print(sys.argv[1], {k: count[k] for k in ("cholesky", "triangular_solve")}, "equations", sum(count.values()))
