"""The MJX bicycle's remat gradient with and without JAX's CSE barriers (and two more checkpoint variants),
float64, 4 rides of 30 control steps of `mjx-benchmark` under the thesis actor scaled up 5x so that it acts.

    python assets/bench/bicycle_mjx_cse/gradient_check.py > assets/bench/bicycle_mjx_cse/gradient_check.txt

Prints, for each variant, the return's difference from the barrier gradient's run and the largest
difference of the gradient, relative to its largest entry."""
import functools
import types

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

import mbptt_mjx.learn.rollout as R  # noqa: E402
from mbptt_mjx import bench  # noqa: E402
from mbptt_mjx.learn.rollout import episode_return  # noqa: E402
from mbptt_mjx.policy import apply_actor, init_actor  # noqa: E402

env, actor, horizon = bench._experiment("bicycle", "mjx-benchmark", 30)
params = jax.tree_util.tree_map(lambda a: a * 5, init_actor(jax.random.key(0), actor, env.obs_size, env.action_size))
states = jax.vmap(env.reset)(jax.random.split(jax.random.key(1), 4))


def grad_of(checkpoint_kw: dict, unroll: int = 1):
    """The rollout's remat gradient with its jax.checkpoint given `checkpoint_kw`."""
    shim = types.ModuleType("jax_with_checkpoint")
    shim.__dict__.update(jax.__dict__)
    shim.checkpoint = functools.partial(jax.checkpoint, **checkpoint_kw)
    R.jax = shim

    def mean_return(p, s):
        ride = lambda s0: R.rollout(env, lambda q, o: apply_actor(actor, q, o), p, s0, horizon, remat=True,  # noqa: E731
                                    unroll=unroll)[1]
        return jnp.mean(jax.vmap(lambda s0: episode_return(ride(s0)))(s))

    v, g = jax.jit(jax.value_and_grad(mean_return))(params, states)
    return float(v), np.concatenate([np.ravel(x) for x in jax.tree_util.tree_leaves(g)])


v0, g0 = grad_of({"prevent_cse": True})
print(f"with the barriers (prevent_cse=True): return {v0:.12f}, gradient norm {np.linalg.norm(g0):.6e}")
for name, kw, unroll in (("without the barriers (prevent_cse=False, the rollout's)", {"prevent_cse": False}, 1),
                         ("dots saveable, no barriers", {"prevent_cse": False,
                                                         "policy": jax.checkpoint_policies.dots_saveable}, 1),
                         ("no barriers, unroll 2", {"prevent_cse": False}, 2)):
    v, g = grad_of(kw, unroll)
    print(f"{name}: return differs by {abs(v - v0):.1e}, gradient by {np.max(np.abs(g - g0)) / np.max(np.abs(g0)):.1e} "
          "relative")
