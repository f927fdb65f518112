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

Seeding and the jitted reset / step: :mod:`mbptt_mjx.baselines.jax_gym`.
"""

from __future__ import annotations

from typing import Callable

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

from mbptt_mjx.baselines.config import check_organism_kwargs
from mbptt_mjx.baselines.jax_gym import JaxGymEnv
from mbptt_mjx.experiments.organism import OrganismConfig, make_env
from mbptt_mjx.tasks.organism import OrganismTaskConfig


class OrganismGymEnv(JaxGymEnv):
    """``mbptt/Organism-v0``: kwargs ``body`` ("analytic" | "mjx"), ``task``
    ("fixed" | "poe"), ``memory`` (one of memory.CELLS), ``memory_nodes`` (m,
    default 20), ``action_scale`` (default 5)."""

    def __init__(self, body: str = "analytic", task: str = "poe", memory: str = "mgu", memory_nodes: int = 20,
                 action_scale: float = 5.0):
        check_organism_kwargs(body, task, memory, memory_nodes, action_scale)
        self.config = OrganismConfig(body=body, task=OrganismTaskConfig(task=task), memory=memory,
                                     memory_nodes=int(memory_nodes))
        jax_env = make_env(self.config)
        self.action_scale = float(action_scale)
        self._wrap(jax_env, gym.spaces.Box(-np.inf, np.inf, (jax_env.obs_size,), np.float32),
                   gym.spaces.Box(-1.0, 1.0, (jax_env.action_size,), np.float32))

    def to_jax_action(self, action: jax.Array) -> jax.Array:
        """The JAX env's action for the gymnasium action `action` (clipped to the box, scaled)."""
        return self.action_scale * jnp.clip(action, -1.0, 1.0)

    def validation_returns(self, act: Callable[[np.ndarray], np.ndarray], seed: int, episodes: int) -> np.ndarray:
        """(episodes,) returns of the frozen batched policy `act` ((N, obs) -> (N, action) in
        [-1, 1]) on the fixed set the BPTT trainer validates on: ``vmap(env.reset)`` of
        ``split(key(seed), episodes)`` (learn.train.make_train's fixed_set), horizon steps."""
        return self.frozen_rollout(act, seed, episodes)[1]
