"""On this machine's default device: the organism's gradient with the actor recomputed in the backward pass
(policy.apply_actor, today's) against autodiff of the plain formula (policy._actor_layers, the same
operations without the checkpoint: tests/test_policy.py's reference),
bit for bit, and both gradients' time, alternated (best of 30 rounds), at 200, 1,000 and 10,000 trajectories."""
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from mbptt_mjx.experiments.organism import OrganismConfig, make_env
from mbptt_mjx.learn.rollout import episode_return, rollout
from mbptt_mjx.policy import _actor_layers as plain_actor, apply_actor, init_actor

cfg = OrganismConfig()
env = make_env(cfg)
rows = []
for batch in (200, 1000, 10000):
    kp, ks = jax.random.split(jax.random.key(0))
    params = init_actor(kp, cfg.actor, env.obs_size, env.action_size)
    states = jax.vmap(env.reset)(jax.random.split(ks, batch))
    fns = {}
    for name, ap in (("recomputed", apply_actor), ("plain", plain_actor)):
        def mean_return(p, s, ap=ap):
            _, traj = jax.vmap(lambda s0: rollout(env, lambda q, o: ap(cfg.actor, q, o), p, s0, cfg.task.horizon))(s)
            return jnp.sum(episode_return(traj)) / batch
        fns[name] = jax.jit(jax.grad(mean_return))
    g = {k: [np.asarray(x) for x in jax.tree_util.tree_leaves(f(params, states))] for k, f in fns.items()}
    best = {k: float("inf") for k in fns}
    for _ in range(30):
        for k, f in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f(params, states))
            best[k] = min(best[k], time.perf_counter() - t0)
    rows.append({"batch": batch, "identical": all(np.array_equal(a, b) for a, b in zip(g["recomputed"], g["plain"])),
                 "max_abs_difference": max(float(np.max(np.abs(a - b))) for a, b in zip(g["recomputed"], g["plain"])),
                 "grad_ms": {k: v * 1e3 for k, v in best.items()}})
    print(json.dumps(rows[-1]), flush=True)
print(json.dumps({"device": str(jax.devices()[0].device_kind), "jax": jax.__version__, "rows": rows}))
