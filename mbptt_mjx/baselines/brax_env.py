"""The food-seeking organism (task + body + memory cell) as a Brax ``envs.Env``.

It wraps the very JAX env the BPTT learner trains on
(:func:`mbptt_mjx.experiments.organism.make_env`: the task of
:mod:`mbptt_mjx.tasks.organism` on the MJX or the analytic body, wrapped by
:func:`mbptt_mjx.memory.with_memory`), as the gymnasium ``mbptt/Organism-v0``
env does: the memory cell lives inside the environment step, so Brax's
feed-forward policies drive it; observation = task observation + memory state
``h`` (POE: ``[10 x sensor, h]``), action = 2 + k*m.

What Brax needs, and why (DESIGN.md, "Peers on the POE task"):

- Actions: Brax's policies squash into [-1, 1]; the env passes
  ``action_scale * clip(a, -1, 1)`` to the JAX env (default 5: a memory gate
  then reaches sigmoid(+-5), and the point mass its top speed; at scale 1 a
  gate could never close below 0.27).
- Episodes: 30 steps (the task's horizon), a time limit. The env itself never
  reports ``done``; Brax's ``EpisodeWrapper`` ends the episode at 30 steps
  with ``done = truncation = 1``, as for any time limit.
- Resets: Brax's ``AutoResetWrapper`` restarts every finished episode from the
  state its env had at the first ``reset``: the same food pile for ever, a
  task the policy can memorise. :func:`wrap_for_training` (pass it to a Brax
  trainer as ``wrap_env_fn``) auto-resets with :class:`FreshResetWrapper`
  instead: every episode is a fresh ``reset`` of its own key.
- Scoring: :meth:`OrganismBraxEnv.validation_set` is the BPTT trainer's fixed
  validation set (``vmap(reset)`` of ``split(key(seed), n)``, seed 20231) as a
  batched Brax env whose ``reset`` always returns those episodes; given to a
  Brax trainer as ``eval_env`` (``num_eval_envs = n``, deterministic
  evaluation), Brax's own evaluator reports the mean return on the same
  episodes our tables use (``eval/episode_reward``).
- JAX 0.10 removed ``jax.device_put_replicated``, which Brax's trainers call:
  importing this module installs the shim of :mod:`.jax_compat` when JAX has
  none (before anything imports ``brax.training``).

Keys are Brax's: raw ``uint32`` key data (``jax.random.PRNGKey``), batched
``(B, 2)`` for the wrapped envs.
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp

from mbptt_mjx.baselines import jax_compat

jax_compat.install()  # before brax.training is imported (Brax's trainers call jax.device_put_replicated)

from brax.envs.base import Env, State, Wrapper  # noqa: E402
from brax.envs.wrappers.training import EpisodeWrapper, VmapWrapper  # noqa: E402

from mbptt_mjx.baselines.config import check_organism_kwargs  # noqa: E402
from mbptt_mjx.experiments.organism import OrganismConfig, make_env  # noqa: E402
from mbptt_mjx.learn.config import TrainConfig  # noqa: E402
from mbptt_mjx.tasks.organism import OrganismTaskConfig  # noqa: E402


def _float() -> Any:
    """JAX's default float (float32; float64 under jax_enable_x64): the dtype Brax's wrappers
    give the done, step and truncation counters they create, so reward and done use it too."""
    return jax.dtypes.canonicalize_dtype(jnp.float64)


def _brax_state(s: Any) -> State:
    """The Brax State of one step of the JAX env: its State as the pipeline state, the
    observation in float32 (what Brax's networks take); never done (the time limit is Brax's)."""
    return State(pipeline_state=s, obs=s.obs.astype(jnp.float32), reward=s.reward.astype(_float()),
                 done=jnp.zeros(s.reward.shape, _float()), metrics={}, info={})


class OrganismBraxEnv(Env):
    """The organism as a Brax env: kwargs ``body`` ("mjx" | "analytic"), ``task`` ("poe" |
    "fixed"), ``memory`` (none, identity, mgu, gru, lstm, caru), ``memory_nodes`` (m,
    default 20), ``action_scale`` (default 5). Unbatched: ``reset(key)``, ``step(state, a)``."""

    def __init__(self, body: str = "mjx", task: str = "poe", memory: str = "mgu", memory_nodes: int = 20,
                 action_scale: float = 5.0):
        check_organism_kwargs(body, task, memory, memory_nodes, action_scale)
        self.config = OrganismConfig(body=body, task=OrganismTaskConfig(task=task), memory=memory,
                                     memory_nodes=int(memory_nodes))
        self.jax_env = make_env(self.config)
        self.action_scale = float(action_scale)
        self.horizon = int(self.jax_env.horizon)

    @property
    def observation_size(self) -> int:
        return int(self.jax_env.obs_size)

    @property
    def action_size(self) -> int:
        return int(self.jax_env.action_size)

    @property
    def backend(self) -> str:
        return self.config.body  # "mjx" (mjx.step) or "analytic" (the thesis's kinematics)

    def to_jax_action(self, action: jax.Array) -> jax.Array:
        """The JAX env's action for the Brax action `action` (clipped to [-1, 1], scaled)."""
        return self.action_scale * jnp.clip(action, -1.0, 1.0)

    def reset(self, rng: jax.Array) -> State:
        """A fresh episode drawn from `rng` (POE: a new food pile; the JAX env's `reset`)."""
        return _brax_state(self.jax_env.reset(rng))

    def step(self, state: State, action: jax.Array) -> State:
        s = self.jax_env.step(state.pipeline_state, self.to_jax_action(action))
        return state.replace(pipeline_state=s, obs=s.obs.astype(jnp.float32), reward=s.reward.astype(_float()))

    def validation_set(self, seed: int = TrainConfig().val_seed, episodes: int = TrainConfig().val_episodes
                       ) -> "ValidationSetEnv":
        """The BPTT trainer's fixed validation set (`seed`, `episodes`) as a batched Brax env
        (module docstring)."""
        return ValidationSetEnv(self, seed, episodes)


class ValidationSetEnv(Env):
    """A batched Brax env whose `reset` returns the same `episodes` episodes whatever its keys:
    ``vmap(env.reset)(split(key(seed), episodes))``, the episodes of the BPTT trainer's
    fixed set (learn.train.make_train's ``fixed_set``). For Brax's evaluator (``eval_env``,
    ``num_eval_envs = episodes``), through :func:`wrap_for_training`."""

    def __init__(self, env: OrganismBraxEnv, seed: int, episodes: int):
        if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
            raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
        self.env, self.seed, self.episodes = env, int(seed), episodes
        self.horizon = env.horizon
        self._states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.key(self.seed), episodes))

    @property
    def observation_size(self) -> int:
        return self.env.observation_size

    @property
    def action_size(self) -> int:
        return self.env.action_size

    @property
    def backend(self) -> str:
        return self.env.backend

    def reset(self, rng: jax.Array) -> State:
        """The fixed episodes; `rng` ((B, 2) keys) only says how many are asked for: B must be `episodes`."""
        if rng.shape[0] != self.episodes:
            raise ValueError(f"the validation set has {self.episodes:,} episodes, the evaluator asked for "
                             f"{rng.shape[0]:,}: give Brax's trainer num_eval_envs={self.episodes}")
        return self._states.replace(info={}, metrics={})  # new dicts: Brax's wrappers fill them in place

    def step(self, state: State, action: jax.Array) -> State:
        return jax.vmap(self.env.step)(state, action)


class FreshResetWrapper(Wrapper):
    """Brax's ``AutoResetWrapper``, except that a finished episode restarts from a *fresh*
    ``reset`` of the inner (batched) env, from a key each env carries in
    ``info["reset_key"]`` and splits at every step, instead of from the state of the first
    ``reset`` (Brax's replays the same food pile for ever). Pure: the state's ``info`` dict
    is copied, never changed in place."""

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(rng)
        reset_key = jax.vmap(lambda k: jax.random.fold_in(k, 1))(rng)  # independent of the first episode's key
        return state.replace(info={**state.info, "reset_key": reset_key})

    def step(self, state: State, action: jax.Array) -> State:
        info = dict(state.info)
        if "steps" in info:  # EpisodeWrapper's step count restarts with the episode
            info["steps"] = jnp.where(state.done, jnp.zeros_like(info["steps"]), info["steps"])
        state = self.env.step(state.replace(done=jnp.zeros_like(state.done), info=info), action)
        keys = jax.vmap(jax.random.split)(state.info["reset_key"])  # (B, 2, key)
        fresh = self.env.reset(keys[:, 1])
        done = state.done

        def where_done(new: jax.Array, old: jax.Array) -> jax.Array:
            return jnp.where(jnp.reshape(done, done.shape + (1,) * (old.ndim - done.ndim)) > 0, new, old)

        pipeline = jax.tree_util.tree_map(where_done, fresh.pipeline_state, state.pipeline_state)
        return state.replace(pipeline_state=pipeline, obs=where_done(fresh.obs, state.obs),
                             info={**state.info, "reset_key": keys[:, 0]})


def wrap_for_training(env: Env, episode_length: int = 30, action_repeat: int = 1,
                      randomization_fn: Callable | None = None) -> Wrapper:
    """Brax's ``envs.training.wrap`` for the organism (give it to a Brax trainer as
    ``wrap_env_fn``): an :class:`OrganismBraxEnv` is vmapped, ends its episodes after
    `episode_length` steps (Brax's EpisodeWrapper: done = truncation = 1) and restarts them
    fresh (:class:`FreshResetWrapper`); a :class:`ValidationSetEnv` (already batched, one
    episode per env) gets the EpisodeWrapper only."""
    if not isinstance(env, (OrganismBraxEnv, ValidationSetEnv)):
        raise TypeError(f"wrap_for_training wraps an OrganismBraxEnv or its validation_set(), got "
                        f"{type(env).__name__}")
    if isinstance(episode_length, bool) or episode_length != env.horizon:
        raise ValueError(f"episode_length must be the task's horizon, {env.horizon} steps, got {episode_length!r} "
                         "(the memory cell and the body freeze after it)")
    if action_repeat != 1:
        raise ValueError(f"action_repeat must be 1 (one action per control step, as BPTT), got {action_repeat!r}")
    if randomization_fn is not None:
        raise ValueError("randomization_fn must be None: the organism has no Brax System to randomise")
    if isinstance(env, ValidationSetEnv):
        return EpisodeWrapper(env, episode_length, action_repeat)
    return FreshResetWrapper(EpisodeWrapper(VmapWrapper(env), episode_length, action_repeat))
