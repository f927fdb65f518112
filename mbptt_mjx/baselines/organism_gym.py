"""The food-seeking organism (task + body + memory cell) as a gymnasium env.

It wraps the very JAX env the BPTT learner trains on
(:func:`mbptt_mjx.experiments.organism.make_env`: the task of
:mod:`mbptt_mjx.tasks.organism` on the analytic or the MJX body, wrapped by
:func:`mbptt_mjx.memory.with_memory`) behind one jitted ``reset`` and one jitted
``step``. The memory cell lives inside the environment, as in the thesis, so a
feed-forward agent drives it: observation = task observation + memory state
``h`` (m values), action = 2 + k*m (the body's two, then the cell's k*m).

Actions: gymnasium agents (SAC, TD3, DDPG squash into the box) get
``Box(-1, 1)``; the env passes ``action_scale * a`` to the JAX env (default 5:
a memory gate then reaches sigmoid(+-5) = 0.007 / 0.993, and the point mass
its top speed; at scale 1 a gate could never close below 0.27, DESIGN.md).
An episode is the task's horizon (30 steps); it ends with ``truncated=True``
(a time limit: the state itself is not terminal). Reward r_t = d(p_{t+1}), the
return is the task's undiscounted sum, so returns sit in the same tables as
BPTT's.

Seeding: ``reset(seed=s)`` restarts the env's key at ``jax.random.key(s)``;
every reset (seeded or not) splits it, and the episode is ``env.reset`` of the
split key, so a seed fixes the whole sequence of episodes.
"""

from __future__ import annotations

from typing import Callable

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

from mbptt_mjx.baselines.config import check_organism_kwargs
from mbptt_mjx.experiments.organism import OrganismConfig, make_env
from mbptt_mjx.tasks.organism import OrganismTaskConfig


class OrganismGymEnv(gym.Env):
    """``mbptt/Organism-v0``: kwargs ``body`` ("analytic" | "mjx"), ``task``
    ("fixed" | "poe"), ``memory`` (one of memory.CELLS), ``memory_nodes`` (m,
    default 20), ``action_scale`` (default 5)."""

    metadata = {"render_modes": []}

    def __init__(self, body: str = "analytic", task: str = "poe", memory: str = "mgu", memory_nodes: int = 20,
                 action_scale: float = 5.0):
        check_organism_kwargs(body, task, memory, memory_nodes, action_scale)
        self.config = OrganismConfig(body=body, task=OrganismTaskConfig(task=task), memory=memory,
                                     memory_nodes=int(memory_nodes))
        self.jax_env = make_env(self.config)
        self.action_scale = float(action_scale)
        self.horizon = self.jax_env.horizon
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self.jax_env.obs_size,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.jax_env.action_size,), np.float32)
        self._reset = jax.jit(self.jax_env.reset)
        self._step = jax.jit(self._step_and_read)
        self._key = None
        self._state = None
        self._batched = None

    def to_jax_action(self, action: jax.Array) -> jax.Array:
        """The JAX env's action for the gymnasium action `action` (clipped to the box, scaled)."""
        return self.action_scale * jnp.clip(action, -1.0, 1.0)

    def _step_and_read(self, state, action):
        """One step and what the host reads of it, in one compiled call (one transfer)."""
        state = self.jax_env.step(state, self.to_jax_action(action))
        return state, (state.obs.astype(jnp.float32), state.reward, state.done, state.t)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or self._key is None:
            s = int(seed) if seed is not None else int(self.np_random.integers(2**31))
            self._key = jax.random.key(s)
        self._key, key = jax.random.split(self._key)
        self._state = self._reset(key)
        return np.asarray(self._state.obs, np.float32), {"t": 0}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        action = np.asarray(action, np.float32)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {action.shape}")
        self._state, out = self._step(self._state, action)
        obs, reward, done, t = jax.device_get(out)
        return obs, float(reward), False, bool(done), {"t": int(t)}

    def validation_returns(self, act: Callable[[np.ndarray], np.ndarray], seed: int, episodes: int) -> np.ndarray:
        """(episodes,) returns of the frozen batched policy `act` ((N, obs) -> (N, action) in
        [-1, 1]) on the fixed set the BPTT trainer validates on: ``vmap(env.reset)`` of
        ``split(key(seed), episodes)`` (learn.train.make_train's fixed_set), horizon steps."""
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
        return total
