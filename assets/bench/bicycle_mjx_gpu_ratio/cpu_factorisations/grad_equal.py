"""The MJX bicycle's remat gradient with the factorisations kept (rollout.keep_factorisations) against the one
that recomputes them, in float64 on the CPU: mjx-benchmark, 3 rides x 12 control steps, the thesis actor with
its weights scaled by 300 so that it acts. Prints the primitives of one control step and the largest relative
difference of the two gradients.

    python assets/bench/bicycle_mjx_gpu_ratio/cpu_factorisations/grad_equal.py > .../grad_equal.txt"""
import collections
import types

import jax
import jax.numpy as jnp

jax.config.update("jax_enable_x64", True)
import mbptt_mjx.learn.rollout as R  # noqa: E402
from mbptt_mjx import bench  # noqa: E402
from mbptt_mjx.policy import apply_actor, init_actor  # noqa: E402

env, actor, _ = bench._experiment("bicycle", "mjx-benchmark", 12)
params = jax.tree_util.tree_map(lambda x: 300 * x, init_actor(jax.random.key(0), actor, env.obs_size, env.action_size))
states = jax.vmap(env.reset)(jax.random.split(jax.random.key(1), 3))


def policy(p, o):
    return apply_actor(actor, p, o)


count = collections.Counter()


def walk(jaxpr):
    for e in jaxpr.eqns:
        count[e.primitive.name] += 1
        for v in e.params.values():
            for sub in (v if isinstance(v, (list, tuple)) else [v]):
                if hasattr(sub, "jaxpr"):
                    walk(sub.jaxpr if hasattr(sub.jaxpr, "eqns") else sub.jaxpr.jaxpr)


s0 = jax.tree_util.tree_map(lambda x: x[0], states)
walk(jax.make_jaxpr(lambda s: env.step(s, policy(params, s.obs)))(s0).jaxpr)
print("primitives of one control step:", {k: count[k] for k in ("cholesky", "triangular_solve", "cond", "scan")})


def gradient(policy_kw):
    shim = types.ModuleType("jaxshim")
    shim.__dict__.update(jax.__dict__)

    def checkpoint(fn, **given):
        return jax.checkpoint(fn, **{k: v for k, v in {**given, **policy_kw}.items() if v is not None})

    shim.checkpoint = checkpoint
    R.jax = shim

    def mean_return(p, s):
        _, traj = jax.vmap(lambda x: R.rollout(env, policy, p, x, 12, remat=True))(s)
        return jnp.mean(R.episode_return(traj))

    return jax.tree_util.tree_leaves(jax.jit(jax.grad(mean_return))(params, states))


kept = gradient({"policy": R.keep_factorisations})
recomputed = gradient({"policy": None})
rel = max(float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b))) for a, b in zip(kept, recomputed))
print(f"gradient norm {float(sum(jnp.sum(b * b) for b in recomputed)) ** 0.5:.6g}; largest relative difference, "
      f"leaf by leaf: {rel:.3g}")
