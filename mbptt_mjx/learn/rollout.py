"""The one rollout core of the project: training, validation, evaluation, plots and videos call it."""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

from mbptt_mjx.env import Env, State

Policy = Callable[[Any, jax.Array], jax.Array]  # (params, obs) -> action


class Trajectory(NamedTuple):
    reward: jax.Array  # (T,) reward of each step
    done: jax.Array  # (T,) episode over after the step
    state: Any = None  # (T, ...) States after each step, when recorded


def keep_factorisations(prim: Any, *_: Any, **__: Any) -> bool:
    """`rollout`'s remat policy: the outputs of Cholesky factorisations and triangular solves (an
    MJX body's mass matrix and constraint solver) are kept for the backward pass, everything else
    is recomputed. They are small (a few nv x nv matrices per step) and their batched kernels are
    among the costliest of an MJX step on a GPU; a body without them (the analytic ones) is not
    affected."""
    return prim.name in ("cholesky", "triangular_solve")


def rollout(
    env: Env,
    policy: Policy,
    params: Any,
    state: State,
    horizon: int,
    *,
    record: bool = False,
    truncate: int | None = None,
    remat: bool = False,
    unroll: int = 1,
) -> tuple[State, Trajectory]:
    """Run one episode of `horizon` control steps from `state` (unbatched).

    `truncate=W` cuts the gradient between windows of W steps (truncated BPTT;
    the forward pass is unchanged). `remat` recomputes each control step's
    internals in the backward pass (`jax.checkpoint`): the gradient then keeps
    only the State between steps and the step's factorisations
    (`keep_factorisations`), not every step's intermediates (an MJX body's
    are a thousand times larger), for about one more forward pass;
    XLA is free to fuse the recomputation into the backward pass (no CSE
    barriers: the step runs inside a scan).
    `unroll=k` runs k control steps per iteration of the loop (`jax.lax.scan`'s
    unroll): the same steps, fewer loop iterations, a larger program. With
    `record` the trajectory holds every State after each step.
    """

    def step(s: State, _):
        nxt = env.step(s, policy(params, s.obs))
        return nxt, Trajectory(nxt.reward, nxt.done, nxt if record else None)

    if remat:
        # the step is always a scan's body, where JAX's CSE barriers are not needed (jax.checkpoint's
        # docs) and cost GPU time: without them the MJX bicycle's gradient runs 8% faster at 10,000
        # rides on an H200 (docs/bicycle_mjx.md, "Without the CSE barriers"); the factorisations are
        # kept, not recomputed (docs/bicycle_mjx.md, "Keeping the factorisations")
        step = jax.checkpoint(step, prevent_cse=False, policy=keep_factorisations)
    if truncate is None or truncate >= horizon:
        return jax.lax.scan(step, state, None, length=horizon, unroll=unroll)
    if horizon % truncate:
        raise ValueError(f"horizon {horizon} must be a multiple of the truncation window {truncate}")

    def window(s: State, _):
        s, traj = jax.lax.scan(step, jax.lax.stop_gradient(s), None, length=truncate, unroll=unroll)
        return s, traj

    final, traj = jax.lax.scan(window, state, None, length=horizon // truncate)
    return final, jax.tree_util.tree_map(lambda x: x.reshape((horizon,) + x.shape[2:]), traj)


def episode_return(traj: Trajectory) -> jax.Array:
    """Undiscounted sum of the rewards (over the leading time axis)."""
    return jnp.sum(traj.reward, axis=0)


def survival(traj: Trajectory) -> jax.Array:
    """Steps taken before the episode ended (the horizon if it never did)."""
    return jnp.sum(1 - traj.done.astype(jnp.int32), axis=0) + jnp.any(traj.done, axis=0)
