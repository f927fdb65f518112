"""Brax APG and Brax PPO beside our BPTT on the POE task, on one machine, in one process.

:func:`run_compare` trains each learner of a :class:`~mbptt_mjx.baselines.config.BraxCompareConfig`
one after the other on the organism's POE task (MGU memory, m = 20; the body
of ``cfg.body``) and returns one JSON-ready result (schema ``SCHEMA``): for
each learner its validation curve and, for each target reward, the wall-clock
time and the environment steps at the first validation that reached it.

- Scoring: every learner on the BPTT trainer's fixed validation set
  (``val_episodes`` episodes of seed 20231), the deterministic policy. Brax's
  learners are scored by Brax's own evaluator on
  :meth:`~mbptt_mjx.baselines.brax_env.OrganismBraxEnv.validation_set`
  (``eval/episode_reward``), ours by ``Train.validate``.
- Time: from the learner's start (building its env included, every compile
  included) to the validation; ``train_s`` leaves out the validations' own time
  (Brax's ``eval/walltime``; ours measured around ``evaluate``), ``wall_s``
  keeps it. A learner stops at the first validation after ``budget_s`` seconds
  of ``train_s``, or (``stop_at_last_target``) once it reaches the highest
  target.
- Brax APG (DESIGN.md's recipe): a 1 x ``apg_hidden`` tanh actor,
  lecun-uniform weights, no LayerNorm (Brax's default 4 x 32 elu LayerNorm
  actor with orthogonal(0.01) weights stays at standing still), Brax's
  tanh-Gaussian policy (var_scale 0.1), ``apg_envs`` envs, gradient windows of
  ``apg_horizon`` steps, Adam (Brax's b = (0.7, 0.95), updates clipped at 1)
  at ``apg_lr`` decaying by ``apg_decay`` per update.
- Brax PPO: ``ppo_hidden`` x ``ppo_hidden`` swish policy and value networks
  (Brax's activation), observations normalised, the settings of
  ``BraxCompareConfig``'s ``ppo_*`` fields.
- Both Brax learners run on :func:`~mbptt_mjx.baselines.brax_env.wrap_for_training`
  (fresh food pile every episode) on one device (``max_devices_per_host=1``).
- Our BPTT: :func:`mbptt_mjx.learn.fit.fit` with the organism's tuned POE
  defaults (:func:`mbptt_mjx.experiments.organism.default_train_config`: its
  optimiser, batch and cosine schedule, clip 1, divergence guard 0.5, whose
  monitor passes count as training; the result's ``settings`` record them),
  validated every ``bptt_eval_every`` iterations instead of 250 for the time
  resolution.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import sys
import time
from typing import Any, Callable, Sequence

from mbptt_mjx.baselines.config import COMPARE_LEARNERS, BraxCompareConfig

SCHEMA = "mbptt-compare-brax/1"
TARGETS = (20.0, 22.0, 23.0)


class _Stop(Exception):
    """Raised from a Brax progress callback to end training (Brax has no stop hook)."""


class Recorder:
    """One learner's validation curve, timed from its creation; says when to stop."""

    def __init__(self, name: str, targets: Sequence[float], budget_s: float, stop_at_last: bool,
                 progress: Callable[[str], None] | None = None):
        self.name, self.targets, self.budget_s, self.stop_at_last = name, sorted(targets), budget_s, stop_at_last
        self.progress = progress
        self.t0 = time.perf_counter()
        self.eval_s = 0.0  # validation time measured here (kept out of train_s)
        self.curve: dict[str, list] = {"env_steps": [], "value": [], "wall_s": [], "train_s": []}
        self.reached: dict[str, dict | None] = {f"{t:g}": None for t in self.targets}
        self.stopped = "budget of updates or steps spent"

    def add(self, env_steps: int, value: float, reported_eval_s: float = 0.0) -> bool:
        """Record a validation; `reported_eval_s`: the validations' total time so far as the
        learner itself measured it (Brax's ``eval/walltime``), on top of `eval_s`. True once
        the learner should stop."""
        wall = time.perf_counter() - self.t0
        train = wall - self.eval_s - reported_eval_s
        for key, x in (("env_steps", int(env_steps)), ("value", float(value)), ("wall_s", wall), ("train_s", train)):
            self.curve[key].append(x)
        for t in self.targets:
            if self.reached[f"{t:g}"] is None and value >= t:
                self.reached[f"{t:g}"] = {"env_steps": int(env_steps), "train_s": train, "wall_s": wall}
        if self.progress:
            self.progress(f"{self.name}: {int(env_steps):>12,} steps  {train:7.1f} s  validation {value:.3f}")
        if self.stop_at_last and self.reached[f"{self.targets[-1]:g}"] is not None:
            self.stopped = f"reached {self.targets[-1]:g}"
            return True
        if train > self.budget_s:
            self.stopped = f"time budget ({self.budget_s:g} s) spent"
            return True
        return False

    def result(self, **extra: Any) -> dict:
        values = self.curve["value"]
        best = max(range(len(values)), key=values.__getitem__) if values else None
        return {"reached": self.reached, "stopped": self.stopped,
                "best": None if best is None else {"value": values[best], "env_steps": self.curve["env_steps"][best],
                                                   "train_s": self.curve["train_s"][best]},
                "final": None if best is None else {k: v[-1] for k, v in self.curve.items()},
                "curve": self.curve, **extra}


# ---- our BPTT ----------------------------------------------------------------------------
def run_bptt(cfg: BraxCompareConfig, rec: Recorder) -> dict:
    """The project's BPTT with its POE defaults (module docstring), timed by `rec`."""
    import jax

    from mbptt_mjx.experiments.organism import OrganismConfig, default_train_config, make_env
    from mbptt_mjx.learn.fit import fit
    from mbptt_mjx.learn.train import make_train

    exp = OrganismConfig(body=cfg.body)
    tc = dataclasses.replace(default_train_config(exp), eval_every=cfg.bptt_eval_every, val_episodes=cfg.val_episodes)
    train = make_train(make_env(exp), exp.actor, tc, devices=1)
    t = time.perf_counter()
    val = train.validation_states()  # drawn (and compiled) now, as validation time
    rec.eval_s += time.perf_counter() - t

    def evaluate(params, states):
        t = time.perf_counter()
        out = jax.block_until_ready(train.evaluate(params, states))
        if states is val:  # the guard's monitor passes are part of the trainer
            rec.eval_s += time.perf_counter() - t
        return out

    steps_per_iteration = tc.batch_size * train.horizon

    def hook(it, _ts, hist) -> bool:
        return rec.add(it * steps_per_iteration, hist.validation_reward[-1][0])

    _, hist = fit(train._replace(evaluate=evaluate), [cfg.seed], progress=False, hooks=[hook])
    return rec.result(settings={**dataclasses.asdict(tc), "body": cfg.body, "memory": exp.memory,
                                "memory_nodes": exp.memory_nodes, "actor": dataclasses.asdict(exp.actor)},
                      env_steps_per_update=steps_per_iteration, rollbacks=len(hist.rollbacks))


# ---- Brax ---------------------------------------------------------------------------------
def apg_network_factory(hidden: int):
    """Brax APG networks: a 1 x `hidden` tanh actor with lecun-uniform weights and no LayerNorm,
    Brax's tanh-Gaussian action distribution (var_scale 0.1, as Brax's own APG networks)."""
    import jax
    from brax.training import distribution, networks
    from brax.training.agents.apg import networks as apg_networks
    from flax import linen

    def make(observation_size, action_size, preprocess_observations_fn=lambda x, _: x):
        dist = distribution.NormalTanhDistribution(event_size=action_size, var_scale=0.1)
        net = networks.make_policy_network(dist.param_size, observation_size,
                                           preprocess_observations_fn=preprocess_observations_fn,
                                           hidden_layer_sizes=(hidden,), activation=linen.tanh,
                                           kernel_init=jax.nn.initializers.lecun_uniform(), layer_norm=False)
        return apg_networks.APGNetworks(policy_network=net, parametric_action_distribution=dist)

    return make


def _brax_progress(rec: Recorder, env_steps: Callable[[int], int]):
    def progress(step: int, metrics: dict) -> None:
        if rec.add(env_steps(step), float(metrics["eval/episode_reward"]), float(metrics["eval/walltime"])):
            raise _Stop

    return progress


def _validation_set(env, cfg: BraxCompareConfig, rec: Recorder):
    """The fixed validation set of `env`, drawn (and compiled) now, as validation time."""
    t = time.perf_counter()
    val = env.validation_set(episodes=cfg.val_episodes)
    rec.eval_s += time.perf_counter() - t
    return val


def apg_settings(cfg: BraxCompareConfig) -> dict:
    """What Brax's `apg.train` is given (besides the env, the networks and the callbacks)."""
    n_evals = max(1, cfg.apg_updates // cfg.apg_eval_every)
    return dict(episode_length=30, policy_updates=n_evals * cfg.apg_eval_every, horizon_length=cfg.apg_horizon,
                num_envs=cfg.apg_envs, num_evals=n_evals + 1, num_eval_envs=cfg.val_episodes,
                learning_rate=cfg.apg_lr, use_schedule=True, schedule_decay=cfg.apg_decay,
                deterministic_eval=True, normalize_observations=False, seed=cfg.seed, max_devices_per_host=1)


def ppo_settings(cfg: BraxCompareConfig) -> dict:
    """What Brax's `ppo.train` is given (besides the env, the networks and the callbacks)."""
    per_eval = max(1, cfg.ppo_steps // cfg.ppo_eval_every)
    return dict(num_timesteps=per_eval * cfg.ppo_eval_every, episode_length=30, num_envs=cfg.ppo_envs,
                num_evals=per_eval + 1, num_eval_envs=cfg.val_episodes, learning_rate=cfg.ppo_lr,
                entropy_cost=cfg.ppo_entropy, discounting=cfg.ppo_discount, unroll_length=cfg.ppo_unroll,
                batch_size=cfg.ppo_batch, num_minibatches=cfg.ppo_minibatches, num_updates_per_batch=cfg.ppo_epochs,
                normalize_observations=True, reward_scaling=1.0, deterministic_eval=True, seed=cfg.seed,
                max_devices_per_host=1)


def run_apg(cfg: BraxCompareConfig, rec: Recorder) -> dict:
    from brax.training.agents.apg import train as apg

    from mbptt_mjx.baselines.brax_env import OrganismBraxEnv, wrap_for_training

    env = OrganismBraxEnv(body=cfg.body, action_scale=cfg.action_scale)
    val = _validation_set(env, cfg, rec)
    kw = apg_settings(cfg)
    steps_per_update = cfg.apg_envs * cfg.apg_horizon
    per_epoch = kw["policy_updates"] // (kw["num_evals"] - 1)
    try:
        apg.train(env, wrap_env_fn=wrap_for_training, eval_env=val,
                  network_factory=apg_network_factory(cfg.apg_hidden),
                  progress_fn=_brax_progress(rec, lambda epoch: epoch * per_epoch * steps_per_update), **kw)
    except _Stop:
        pass
    return rec.result(settings={**kw, "actor": f"1 x {cfg.apg_hidden} tanh, lecun-uniform, no LayerNorm",
                                "adam_b": [0.7, 0.95], "action_scale": cfg.action_scale, "body": cfg.body},
                      env_steps_per_update=steps_per_update)


def run_ppo(cfg: BraxCompareConfig, rec: Recorder) -> dict:
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo

    from mbptt_mjx.baselines.brax_env import OrganismBraxEnv, wrap_for_training

    env = OrganismBraxEnv(body=cfg.body, action_scale=cfg.action_scale)
    val = _validation_set(env, cfg, rec)
    kw = ppo_settings(cfg)
    sizes = (cfg.ppo_hidden, cfg.ppo_hidden)
    factory = functools.partial(ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=sizes,
                                value_hidden_layer_sizes=sizes)
    try:
        ppo.train(env, wrap_env_fn=wrap_for_training, eval_env=val,
                  network_factory=factory, progress_fn=_brax_progress(rec, int), **kw)
    except _Stop:
        pass
    return rec.result(settings={**kw, "networks": f"policy and value {sizes[0]} x {sizes[1]} swish",
                                "action_scale": cfg.action_scale, "body": cfg.body})


RUNNERS = {"bptt": run_bptt, "apg": run_apg, "ppo": run_ppo}
assert tuple(RUNNERS) == COMPARE_LEARNERS


# ---- the record ---------------------------------------------------------------------------
def machine() -> dict[str, Any]:
    """CPU model, cores, and the JAX device the learners ran on (e.g. "gpu (NVIDIA H100 80GB HBM3)")."""
    import jax

    from mbptt_mjx.baselines.sb3 import machine as cpu_machine

    d, cpu = jax.devices()[0], cpu_machine()
    device = f"cpu ({cpu['cpu_count']} cores, {cpu['cpu']})" if d.platform == "cpu" else f"{d.platform} ({d.device_kind})"
    return {**cpu, "device": device, "jax_devices": jax.device_count()}


def versions() -> dict[str, str | None]:
    from mbptt_mjx.learn.programs import package_versions

    return package_versions(("jax", "jaxlib", "mujoco", "mujoco-mjx", "brax", "flax", "optax", "numpy"))


def run_compare(cfg: BraxCompareConfig, learners: Sequence[str] = COMPARE_LEARNERS,
                targets: Sequence[float] = TARGETS, progress: bool = True,
                on_learner_done: Callable[[dict], None] | None = None) -> dict:
    """Train `learners` one after the other (module docstring); the JSON-ready result.
    `on_learner_done(result_so_far)` is called after each learner (to write partial files)."""
    bad = [x for x in learners if x not in RUNNERS]
    if bad or not learners:
        raise ValueError(f"unknown learner(s) {bad}; choose from {', '.join(COMPARE_LEARNERS)}")
    if not targets or any(not isinstance(t, (int, float)) for t in targets):
        raise ValueError(f"targets must be numbers, got {list(targets)!r}")
    say = (lambda msg: print(msg, file=sys.stderr, flush=True)) if progress else None
    out: dict[str, Any] = {
        "schema": SCHEMA, "task": "poe", "memory": "mgu", "memory_nodes": 20, "body": cfg.body,
        "targets": [float(t) for t in sorted(targets)], "config": dataclasses.asdict(cfg),
        "metric": {"name": f"mean validation return ({cfg.val_episodes:,} fixed episodes, seed 20231), "
                           "deterministic policy", "val_seed": 20231, "val_episodes": cfg.val_episodes},
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "loadavg_start": list(os.getloadavg()),
        "machine": machine(), "versions": versions(), "seeds": {x: cfg.seed for x in learners},
        "learners": {},
    }
    cpu0 = os.times()
    for name in learners:
        if say:
            say(f"{name}: starting ({cfg.body} body, budget {cfg.budget_s:g} s of training)")
        load = list(os.getloadavg())
        rec = Recorder(name, targets, cfg.budget_s, cfg.stop_at_last_target, say)
        c0 = os.times()
        result = RUNNERS[name](cfg, rec)
        c1 = os.times()
        result["cpu_s"] = (c1.user - c0.user) + (c1.system - c0.system)  # this process's, all its threads
        result["loadavg_start"], result["loadavg_end"] = load, list(os.getloadavg())
        out["learners"][name] = result
        if say:
            say(f"{name}: {result['stopped']}; reached {result['reached']}")
        if on_learner_done:
            on_learner_done(out)
    cpu1 = os.times()
    out["cpu_s"] = (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system)
    out["loadavg_end"] = list(os.getloadavg())
    out["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    return out
