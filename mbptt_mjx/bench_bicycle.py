"""Throughput of the analytic bicycle: rides x steps per second, with and without gradients.

`bench_rows(device_name)` times batch 100 x 1,000-step rides of the thesis's
actor on the bicycle task (forward: the return; grad: the return and its
gradient with respect to the actor's parameters, i.e. one BPTT update's
work), after a compile-and-warm-up call, best of `repeats`.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp

from mbptt_mjx import bicycle as B
from mbptt_mjx.bptt import rollout
from mbptt_mjx.policy import apply_actor, init_actor


def _best_time(fn, *args, repeats: int) -> float:
    jax.block_until_ready(fn(*args))  # compile + warm up
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t)
    return best


def bench_rows(device_name: str, *, batch: int = 100, steps: int = 1000, repeats: int = 3) -> list[dict]:
    """One row for the analytic bicycle on JAX's default device (named `device_name`)."""
    cfg = B.BicycleConfig(task=B.BicycleTaskConfig(horizon=steps))
    env = B.make_env(cfg)
    params = init_actor(jax.random.key(0), cfg.actor, env.obs_size, env.action_size)
    starts = jax.vmap(env.reset)(jax.random.split(jax.random.key(1), batch))
    policy = lambda p, o: apply_actor(cfg.actor, p, o)  # noqa: E731

    def mean_return(p, s):
        def one(s0):
            _, traj = rollout(env, policy, p, s0, steps)
            return jnp.sum(traj.reward)

        return jnp.mean(jax.vmap(one)(s))

    fwd = jax.jit(mean_return)
    grad = jax.jit(jax.value_and_grad(mean_return))
    t_fwd = _best_time(fwd, params, starts, repeats=repeats)
    t_grad = _best_time(grad, params, starts, repeats=repeats)
    n = batch * steps
    return [{
        "body": "bicycle-analytic",
        "batch": batch,
        "steps": steps,
        "device": device_name,
        "steps_per_s_forward": n / t_fwd,
        "steps_per_s_grad": n / t_grad,
        "grad_over_forward": t_grad / t_fwd,
    }]

