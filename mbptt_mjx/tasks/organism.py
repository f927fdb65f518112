"""The food-seeking organism's task (thesis ch. 4.2, 5, 6), on any organism body.

The task (food pile, sensor, reward, observations) is shared by every body; a
body (:mod:`mbptt_mjx.bodies.point_mass`, :mod:`mbptt_mjx.bodies.point_mass_mjx`)
only says where the organism is and how an action moves it (``init``, ``step``,
``position``).

Food density (appendix code): d(p) = z_food + exp(-|p - p_food|^2 / 8); the
sensor reads d at the body; reward r_t = d(p_{t+1}); return = sum over L steps.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from mbptt_mjx.env import State, replace

TASKS = ("fixed", "poe")


@dataclasses.dataclass(frozen=True)
class OrganismTaskConfig:
    task: str = dataclasses.field(default="poe", metadata={"choices": TASKS})  # fixed food at the origin (ch. 4), or the partially observable random food pile (ch. 5/6)
    horizon: int = 30  # L, control steps per episode
    sensor: bool | None = None  # observe the food density; None: task default (poe yes, fixed no)
    sees_xy: bool | None = None  # observe (x, y); None: task default (fixed yes, poe no)
    start_range: float = 4.0  # fixed task: start ~ U[-r, r]^2
    food_range: float = 4.0  # poe task: food xy ~ U[-r, r]^2
    food_z_range: float = 0.5  # poe task: food z ~ U[-r, r]
    length_scale: float = 8.0  # the 8 in exp(-|p - p_food|^2 / 8)
    sensor_gain: float = 10.0  # the actor observes gain x the food sensor d(p) (the thesis: 1); an input scaling, no new information

    def __post_init__(self):
        if self.task not in TASKS:
            raise ValueError(f"unknown task {self.task!r}; choose one of {', '.join(TASKS)}")
        if self.horizon <= 0:
            raise ValueError(f"horizon must be a positive number of steps, got {self.horizon}")
        if not self.sensor_gain > 0:
            raise ValueError(f"sensor-gain must be positive, got {self.sensor_gain}")

    @property
    def observes_xy(self) -> bool:
        # Fixed food: the actor sees (x, y) (thesis eq. 4.4); POE: [sensor, h].
        return (self.task == "fixed") if self.sees_xy is None else self.sees_xy

    @property
    def observes_sensor(self) -> bool:
        # The fixed task's actor sees only (x, y) in the thesis; POE sees the sensor.
        return (self.task == "poe") if self.sensor is None else self.sensor


class Food(NamedTuple):
    xy: jax.Array  # (2,)
    z: jax.Array  # ()


def food_density(cfg: OrganismTaskConfig, food: Food, pos: jax.Array) -> jax.Array:
    d2 = jnp.sum((pos - food.xy) ** 2, axis=-1)
    return food.z + jnp.exp(-d2 / cfg.length_scale)


class OrganismEnv:
    """Food-pile task on any body (see module docstring)."""

    def __init__(self, body: Any, cfg: OrganismTaskConfig = OrganismTaskConfig()):
        self.body, self.cfg = body, cfg
        self.action_size = body.action_size
        self.obs_size = 2 * cfg.observes_xy + cfg.observes_sensor
        self.horizon = cfg.horizon

    def _obs(self, pos: jax.Array, food: Food) -> jax.Array:
        parts = []
        if self.cfg.observes_sensor:
            parts.append(self.cfg.sensor_gain * food_density(self.cfg, food, pos)[None])
        if self.cfg.observes_xy:
            parts.append(pos)
        return jnp.concatenate(parts) if parts else jnp.zeros((0,), pos.dtype)

    def sample_start(self, key: jax.Array) -> tuple[jax.Array, Food]:
        """(start position, food) of one episode."""
        c = self.cfg
        k1, k2 = jax.random.split(key)
        if c.task == "fixed":
            pos = jax.random.uniform(k1, (2,), minval=-c.start_range, maxval=c.start_range)
            return pos, Food(jnp.zeros((2,)), jnp.zeros(()))
        xy = jax.random.uniform(k1, (2,), minval=-c.food_range, maxval=c.food_range)
        z = jax.random.uniform(k2, (), minval=-c.food_z_range, maxval=c.food_z_range)
        return jnp.zeros((2,)), Food(xy, z)

    def reset_to(self, pos: jax.Array, food: Food) -> State:
        bstate = self.body.init(pos)
        return State(
            body=bstate,
            task=food,
            obs=self._obs(self.body.position(bstate), food),
            reward=jnp.zeros(()),
            done=jnp.zeros((), bool),
            t=jnp.zeros((), jnp.int32),
        )

    def reset(self, key: jax.Array) -> State:
        return self.reset_to(*self.sample_start(key))

    @property
    def start_dims(self) -> int:
        """Dimension of the unit cube that `reset_uniform` maps onto starts."""
        return 2 if self.cfg.task == "fixed" else 3

    def reset_uniform(self, u: jax.Array) -> State:
        """The episode drawn at the point `u` of [0, 1)^start_dims: the same law
        as `reset` for uniform `u`, so (quasi-)random point sets can drive it."""
        c = self.cfg
        if c.task == "fixed":
            return self.reset_to(c.start_range * (2.0 * u - 1.0), Food(jnp.zeros((2,)), jnp.zeros(())))
        food = Food(c.food_range * (2.0 * u[:2] - 1.0), c.food_z_range * (2.0 * u[2] - 1.0))
        return self.reset_to(jnp.zeros((2,)), food)

    def step(self, state: State, action: jax.Array) -> State:
        bstate = self.body.step(state.body, action)
        pos = self.body.position(bstate)
        t = state.t + 1
        return replace(
            state,
            body=bstate,
            obs=self._obs(pos, state.task),
            reward=food_density(self.cfg, state.task, pos),
            done=t >= self.cfg.horizon,
            t=t,
        )

    def position(self, state: State) -> jax.Array:
        return self.body.position(state.body)


def stand_still_return(cfg: OrganismTaskConfig = OrganismTaskConfig()) -> float:
    """Exact expected POE return of an organism that never moves (DESIGN.md):
    L [(sqrt(8 pi) / (2 r)) erf(r / sqrt 8)]^2 with food xy ~ U[-r, r]^2,
    E[z] = 0. For r = 4, L = 30: 10.733."""
    import math

    r, s = cfg.food_range, cfg.length_scale
    one_d = math.sqrt(math.pi * s) / (2 * r) * math.erf(r / math.sqrt(s))
    return cfg.horizon * one_d**2


def omniscient_return(cfg: OrganismTaskConfig, pos: jax.Array, food: Food, max_speed: float = 0.2) -> jax.Array:
    """Return of the omniscient organism (knows the food, moves straight to it at
    `max_speed`, then stays) from one start: the upper bound of every policy on
    that very episode (DESIGN.md: 25.21 on average)."""

    def step(p, _):
        delta = food.xy - p
        dist = jnp.sqrt(jnp.sum(delta**2) + 1e-30)
        p = p + delta * jnp.minimum(dist, max_speed) / dist
        return p, food_density(cfg, food, p)

    _, rewards = jax.lax.scan(step, pos, None, length=cfg.horizon)
    return jnp.sum(rewards)


def omniscient_returns(env: OrganismEnv, states: Any) -> jax.Array:
    """The omniscient organism's return from each of the batched start `states` of `env`
    (or of an env wrapping it): per episode, the most any policy can score there."""
    pos0 = jax.vmap(env.position)(states)
    return jax.jit(jax.vmap(lambda p, f: omniscient_return(env.cfg, p, f)))(pos0, states.task)


def food_height_returns(env: OrganismEnv, states: Any) -> jax.Array:
    """The part of each episode's return that its pile's height adds, the same for
    every policy: horizon x z. Every reward is d = z + exp(-|p - c|^2 / 8), so z
    enters each of the horizon's rewards whatever the organism does, and a
    sample's mean return carries horizon x mean(z) for every policy alike, the
    omniscient organism's included (POE: z ~ U[-0.5, 0.5], expectation 0; on
    20,000 episodes its standard error alone is 0.06; the fixed task: 0).
    `states` are batched start states of `env` (or of an env wrapping it)."""
    return env.cfg.horizon * states.task.z


def expected_omniscient_return(env: OrganismEnv, episodes: int = 200_000, seed: int = 0) -> float:
    """The omniscient organism's mean return over `episodes` starts drawn by
    `env.reset`: the upper bound that the figures draw, computed, not typed in.
    For the thesis's task both expectations are 25.21 (over ten seeds of
    200,000 starts: fixed food 25.212 +- 0.003, POE 25.215 +- 0.010); POE's
    return varies more from start to start, so one sample of 200,000 starts
    is within about 0.03 of it (seed 0: 25.225)."""
    keys = jax.random.split(jax.random.key(seed), episodes)

    def one(key):
        s = env.reset(key)
        return omniscient_return(env.cfg, env.position(s), s.task)

    return float(jnp.mean(jax.jit(jax.vmap(one))(keys)))
