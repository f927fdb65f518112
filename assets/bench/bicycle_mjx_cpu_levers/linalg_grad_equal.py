"""The MJX bicycle with MJX's dense factorisations written out entry by entry (small_linalg) against the
committed LAPACK / cuSOLVER ones, float64 on the CPU: forward return and remat gradient of mjx-randlov and
mjx-benchmark, 3 rides x 30 control steps, the thesis actor scaled by 300 so that it acts.

    python assets/bench/bicycle_mjx_cpu_levers/linalg_grad_equal.py > assets/bench/bicycle_mjx_cpu_levers/linalg_grad_equal.txt"""
import sys
import os
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import jax, jax.numpy as jnp, numpy as np
jax.config.update("jax_enable_x64", True)
import mbptt_mjx.learn.rollout as R
from mbptt_mjx import bench
from mbptt_mjx.learn.rollout import episode_return
from mbptt_mjx.policy import apply_actor, init_actor
import small_linalg

def run(body):
    env, actor, horizon = bench._experiment("bicycle", body, 30)
    params = jax.tree_util.tree_map(lambda a: a * 300, init_actor(jax.random.key(0), actor, env.obs_size, env.action_size))
    states = jax.vmap(env.reset)(jax.random.split(jax.random.key(1), 3))
    def mean_return(p, s):
        ride = lambda s0: R.rollout(env, lambda q, o: apply_actor(actor, q, o), p, s0, horizon, remat=True)[1]
        return jnp.mean(jax.vmap(lambda s0: episode_return(ride(s0)))(s))
    v, g = jax.jit(jax.value_and_grad(mean_return))(params, states)
    return float(v), np.concatenate([np.ravel(x) for x in jax.tree_util.tree_leaves(g)])

bodies = ("mjx-randlov", "mjx-benchmark")
lapack = {b: run(b) for b in bodies}
small_linalg.patch_mjx()
for b in bodies:
    (v0, g0), (v, g) = lapack[b], run(b)
    print(f"{b}: return {v0:.15f} (LAPACK) {v:.15f} (written out), differs by {abs(v - v0):.1e}; "
          f"gradient differs by {np.max(np.abs(g - g0)) / np.max(np.abs(g0)):.1e} relative to its largest entry")
