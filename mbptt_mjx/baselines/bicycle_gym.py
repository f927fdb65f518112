"""The bicycle task (any of its bodies) as a gymnasium env, ``mbptt/Bicycle-v0``.

It wraps the very JAX env the BPTT learner trains on
(:func:`mbptt_mjx.experiments.bicycle.make_env`: the task of
:mod:`mbptt_mjx.tasks.bicycle` on the analytic Randløv body or one of the MJCF
bicycles on MJX) behind one jitted ``reset`` and one jitted ``step``
(:mod:`mbptt_mjx.baselines.jax_gym`, which also says how it is seeded).

- kwargs: ``body`` (one of experiments.bicycle.BODIES), the MJX bodies'
  ``contact_timeconst`` and ``speed`` (:class:`~mbptt_mjx.experiments.bicycle.BicycleConfig`'s;
  e.g. ``body="mjx-benchmark", speed=2.78`` rides it at Randløv's 10 km/h), and
  any field of :class:`~mbptt_mjx.tasks.bicycle.BicycleTaskConfig` (``reward``,
  ``terminate``, ``goal_angle``, ``horizon``, ``lean_noise``, ...), whose
  defaults are the BPTT task's.
- observation ``Box(-1, 1, (6,))``: the task's squashed lean, lean rate,
  handlebar angle and rate, and sin / cos of the angle to the goal (or of the
  heading, ``reward="forward"``).
- action ``Box(-1, 1, (2,))``: the actor's outputs, which the task turns into
  the steering torque T = 2 a_0 N m and the lean d = 0.02 a_1 m.
- reward: the task's (progress minus the tanh-wrapped barrier penalties).
- ends: ``truncated`` after ``horizon`` steps (1,000 = 10 s by default);
  with ``terminate=True`` a ride that leans past pi/9 ends ``terminated``
  (Randløv's episodic task). Without it a fallen bicycle goes on to the
  horizon, as in BPTT training.
- info: ``t``, ``balanced`` (never leaned past pi/15 so far), ``reached`` (the
  front tyre came within the goal radius before any fall).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

from mbptt_mjx.baselines.config import check_choice
from mbptt_mjx.baselines.jax_gym import JaxGymEnv
from mbptt_mjx.experiments.bicycle import BODIES, BicycleConfig, check_rides, make_env, ride_outcomes, summarise
from mbptt_mjx.tasks.bicycle import TERMINATE_AT, BicycleTaskConfig

TASK_FIELDS = tuple(f.name for f in dataclasses.fields(BicycleTaskConfig))


class BicycleGymEnv(JaxGymEnv):
    """``mbptt/Bicycle-v0``: kwargs ``body`` ("analytic" | "mjx-randlov" | "mjx-benchmark"), the MJX
    bodies' ``contact_timeconst`` (s) and ``speed`` (m/s), and the task's options (:data:`TASK_FIELDS`)."""

    def __init__(self, body: str = "analytic", contact_timeconst: float | None = None,
                 speed: float | None = None, **task: Any):
        check_choice("body", body, BODIES)
        bad = sorted(set(task) - set(TASK_FIELDS))
        if bad:
            raise ValueError(f"unknown bicycle task option {bad[0]!r}; choose from {', '.join(TASK_FIELDS)}")
        self.config = BicycleConfig(body=body, task=BicycleTaskConfig(**task),
                                    contact_timeconst=contact_timeconst, speed=speed)
        jax_env = make_env(self.config)
        self._wrap(jax_env, gym.spaces.Box(-1.0, 1.0, (jax_env.obs_size,), np.float32),
                   gym.spaces.Box(-1.0, 1.0, (jax_env.action_size,), np.float32))

    def ends(self, state: Any) -> tuple[jax.Array, jax.Array]:
        """A ride ends terminated when the task ended it for a fall, truncated at its horizon."""
        fell = jnp.abs(self.jax_env.body.bike(state.body).omega) >= TERMINATE_AT
        terminated = state.done & fell if self.config.task.terminate else jnp.zeros((), bool)
        return terminated, state.done & ~terminated

    def info(self, state: Any) -> dict[str, jax.Array]:
        return {"t": state.t, "balanced": state.task.balanced, "reached": state.task.reached}

    def validation_outcomes(self, act: Callable[[np.ndarray], np.ndarray], seed: int = 20231,
                            episodes: int = 100) -> dict:
        """``experiments.bicycle.summarise`` of the frozen batched policy `act` ((N, 6) -> (N, 2) in
        [-1, 1]) on the fixed rides the BPTT trainer validates on (``vmap(env.reset)`` of
        ``split(key(seed), episodes)``; TrainConfig's val_seed 20231 and the bicycle's 100 rides by
        default): the same numbers ``mbptt bicycle eval`` reports for a BPTT actor."""
        check_rides(self.jax_env.body, episodes, "validation_outcomes")
        final, returns = self.frozen_rollout(act, seed, episodes)
        env, steps = self.jax_env, self.horizon
        outcomes = jax.vmap(lambda s, r: ride_outcomes(env, s, r, s.t, steps))(final, jnp.asarray(returns))
        return summarise(outcomes)
