"""Throughput of the organism bodies (analytic and MJX), forward and with gradients.

One row per (body, batch): a jitted, vmapped :func:`mbptt_mjx.bptt.rollout`
of the POE task with an MGU memory (m = 20, the thesis's setup, the same env
as `mbptt organism train`) and its `jax.grad` of the mean return with respect
to the actor parameters. Warm-up (compilation and one run) is excluded; each
timing is the best of a few repeats, each ending in `block_until_ready`.

    control_steps_per_s_*  = batch * horizon / seconds
    physics_steps_per_s_*  = control steps/s * substeps (`mjx.step` calls; mjx only)
    grad_over_forward      = forward steps/s / gradient steps/s
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp

from mbptt_mjx.bptt import episode_return, rollout
from mbptt_mjx.organism import OrganismConfig, make_env
from mbptt_mjx.policy import apply_actor, init_actor

BODIES = ("analytic", "mjx")


def _seconds(fn: Callable[[], Any], min_time: float, max_repeats: int) -> float:
    """Best wall time of `fn` over repeats (at least 2, until `min_time` is spent)."""
    best, spent, n = float("inf"), 0.0, 0
    while n < 2 or (spent < min_time and n < max_repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        dt = time.perf_counter() - t0
        best, spent, n = min(best, dt), spent + dt, n + 1
    return best


def bench_one(body: str, batch: int, device_name: str, *, cfg: OrganismConfig | None = None,
              min_time: float = 1.0, max_repeats: int = 10, seed: int = 0) -> dict:
    """One benchmark row (see module docstring)."""
    cfg = dataclasses.replace(cfg or OrganismConfig(), body=body)  # cfg's task/memory, this body
    env = make_env(cfg)
    horizon = cfg.task.horizon
    k_params, k_states = jax.random.split(jax.random.key(seed))
    params = init_actor(k_params, cfg.actor, env.obs_size, env.action_size)
    states = jax.vmap(env.reset)(jax.random.split(k_states, batch))
    policy = lambda p, obs: apply_actor(cfg.actor, p, obs)

    def mean_return(p, s):
        _, traj = jax.vmap(lambda s0: rollout(env, policy, p, s0, horizon))(s)
        return jnp.mean(episode_return(traj))

    forward = jax.jit(mean_return)
    grad = jax.jit(jax.grad(mean_return))
    jax.block_until_ready(forward(params, states))  # compile + warm up
    jax.block_until_ready(grad(params, states))
    t_fwd = _seconds(lambda: forward(params, states), min_time, max_repeats)
    t_grad = _seconds(lambda: grad(params, states), min_time, max_repeats)
    steps = batch * horizon
    row = {
        "body": body,
        "batch": batch,
        "device": device_name,
        "control_steps_per_s_forward": steps / t_fwd,
        "control_steps_per_s_grad": steps / t_grad,
        "grad_over_forward": t_grad / t_fwd,
    }
    if body == "mjx":
        substeps = _body_of(env).substeps
        row["substeps"] = substeps
        row["physics_steps_per_s_forward"] = row["control_steps_per_s_forward"] * substeps
        row["physics_steps_per_s_grad"] = row["control_steps_per_s_grad"] * substeps
    return row


def _body_of(env: Any) -> Any:
    """The body inside a (possibly memory-wrapped) organism env."""
    while not hasattr(env, "body"):
        env = env.env
    return env.body


def bench_rows(device_name: str, batches: Sequence[int] = (100, 1000, 10000),
               bodies: Sequence[str] = BODIES, **kwargs: Any) -> list[dict]:
    """Rows for every body and batch size (see module docstring)."""
    return [bench_one(b, n, device_name, **kwargs) for b in bodies for n in batches]


if __name__ == "__main__":  # a quick look; scripts/bench.py is the real entry point
    import json
    import sys

    batches = tuple(int(x) for x in sys.argv[1:]) or (100, 1000)
    for r in bench_rows(jax.devices()[0].device_kind, batches):
        print(json.dumps(r))
