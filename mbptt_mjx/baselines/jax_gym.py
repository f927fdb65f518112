"""What every gymnasium adapter of a JAX env of this project shares.

A JAX env here is ``reset(key) -> State`` and ``step(state, action) -> State``
with ``State.obs``, ``.reward``, ``.done`` and ``.t`` (:mod:`mbptt_mjx.env`).
:class:`JaxGymEnv` puts one jitted ``reset`` and one jitted ``step`` behind
gymnasium's API; the step returns everything the host reads of it
(observation, reward, the two ends, the info) in one transfer.

Seeding: ``reset(seed=s)`` restarts the env's key at ``jax.random.key(s)``;
every reset (seeded or not) splits it, and the episode is ``jax_env.reset`` of
the split key, so a seed fixes the whole sequence of episodes.

:meth:`JaxGymEnv.snapshot` and :meth:`JaxGymEnv.restore` carry the env's
place in that sequence (its key, the episode's state, gymnasium's generator)
across processes, so that a resumed training run continues it step for step.

Subclasses say how a gymnasium action becomes the JAX env's
(:meth:`JaxGymEnv.to_jax_action`), how a finished episode ended
(:meth:`JaxGymEnv.ends`) and what the info holds (:meth:`JaxGymEnv.info`).
"""

from __future__ import annotations

from typing import Any, Callable

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np


def _host(info: dict) -> dict:
    """The info dict with Python scalars (what gymnasium's users print and compare)."""
    return {k: np.asarray(v).item() for k, v in info.items()}


def _is_key(x: Any) -> bool:
    return jax.dtypes.issubdtype(getattr(x, "dtype", None), jax.dtypes.prng_key)


class JaxGymEnv(gym.Env):
    """A gymnasium env over the JAX env `jax_env` (set by the subclass with :meth:`_wrap`)."""

    metadata = {"render_modes": []}

    def _wrap(self, jax_env: Any, observation_space: gym.spaces.Box, action_space: gym.spaces.Box) -> None:
        self.jax_env = jax_env
        self.horizon = jax_env.horizon
        self.observation_space = observation_space
        self.action_space = action_space
        self._reset = jax.jit(jax_env.reset)
        self._step = jax.jit(self._step_and_read)
        self._key = None
        self._state = None
        self._batched = None

    # ---- what a subclass says ----------------------------------------------------------------
    def to_jax_action(self, action: jax.Array) -> jax.Array:
        """The JAX env's action for the gymnasium action `action` (default: clipped to the box)."""
        return jnp.clip(action, self.action_space.low, self.action_space.high)

    def ends(self, state: Any) -> tuple[jax.Array, jax.Array]:
        """(terminated, truncated) of `state` (default: an episode only ever ends at its time limit)."""
        return jnp.zeros((), bool), state.done

    def info(self, state: Any) -> dict[str, jax.Array]:
        """The info dict's entries of `state` (JAX scalars; read in the same transfer as the step)."""
        return {"t": state.t}

    # ---- gymnasium's API ---------------------------------------------------------------------
    def _step_and_read(self, state, action):
        """One step and what the host reads of it, in one compiled call (one transfer)."""
        state = self.jax_env.step(state, self.to_jax_action(action))
        terminated, truncated = self.ends(state)
        return state, (state.obs.astype(jnp.float32), state.reward, terminated, truncated, self.info(state))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or self._key is None:
            s = int(seed) if seed is not None else int(self.np_random.integers(2**31))
            self._key = jax.random.key(s)
        self._key, key = jax.random.split(self._key)
        self._state = self._reset(key)
        return np.asarray(self._state.obs, np.float32), _host(jax.device_get(self.info(self._state)))

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        action = np.asarray(action, np.float32)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {action.shape}")
        self._state, out = self._step(self._state, action)
        obs, reward, terminated, truncated, info = jax.device_get(out)
        return obs, float(reward), bool(terminated), bool(truncated), _host(info)

    # ---- a resumed run --------------------------------------------------------------------------
    def snapshot(self) -> dict[str, Any]:
        """Where this env is in its episode stream, as host values (picklable): the key, the
        current episode's state (its leaves; key leaves as their data) and gymnasium's generator."""
        leaves = None if self._state is None else [
            ("key", np.asarray(jax.random.key_data(x))) if _is_key(x) else ("array", np.asarray(x))
            for x in jax.tree.leaves(self._state)]
        return {"key": None if self._key is None else np.asarray(jax.random.key_data(self._key)),
                "state": leaves, "np_random": self.np_random.bit_generator.state}

    def restore(self, snap: dict[str, Any]) -> None:
        """Continue from `snap` (a :meth:`snapshot` of an env built with the same arguments)."""
        self.np_random.bit_generator.state = snap["np_random"]
        self._key = None if snap["key"] is None else jax.random.wrap_key_data(jnp.asarray(snap["key"]))
        if snap["state"] is None:
            self._state = None
            return
        template, tree = jax.tree.flatten(self._reset(jax.random.key(0)))
        if len(template) != len(snap["state"]):
            raise ValueError(f"the snapshot holds {len(snap['state'])} state leaves, this env's state has "
                             f"{len(template)}: not a snapshot of this env")
        leaves = [jax.random.wrap_key_data(jnp.asarray(v), impl=jax.random.key_impl(t)) if kind == "key"
                  else jnp.asarray(v, t.dtype) for (kind, v), t in zip(snap["state"], template)]
        self._state = jax.tree.unflatten(tree, leaves)

    # ---- a frozen batched policy on a fixed set of episodes ----------------------------------
    def frozen_rollout(self, act: Callable[[np.ndarray], np.ndarray], seed: int, episodes: int):
        """(final states, (episodes,) returns) of the frozen batched policy `act` ((N, obs) ->
        (N, action), gymnasium actions) on the fixed set ``vmap(jax_env.reset)`` of
        ``split(key(seed), episodes)`` (the BPTT trainer's validation set: learn.train.make_train's
        fixed_set), ``horizon`` steps. A finished episode stays frozen and earns nothing."""
        if self._batched is None:  # compiled once per env (per batch size), not per evaluation
            env = self.jax_env
            self._batched = (jax.jit(jax.vmap(env.reset)),
                             jax.jit(jax.vmap(lambda s, a: env.step(s, self.to_jax_action(a)))))
        reset, step = self._batched
        states = reset(jax.random.split(jax.random.key(seed), episodes))
        total = np.zeros(episodes)
        for _ in range(self.horizon):
            a = np.asarray(act(np.asarray(states.obs, np.float32)), np.float32)
            states = step(states, jnp.asarray(a))
            total += np.asarray(states.reward, np.float64)
        return states, total
