"""Stable-Baselines3 agents on our environments, scored with our own evaluations.

:func:`run_baseline` trains ``cfg.seeds`` seeds of one agent, one after the
other, and returns one JSON-ready result (schema ``mbptt-baselines/1``, see
docs/baselines.md): the final evaluation's mean and standard error over seeds
in the units of our tables, and the learning curve against environment steps
and training wall-clock time (evaluations excluded).

Evaluations (the same as for our own learners):
- maze: the frozen deterministic policy run once per exit from the start with
  fresh memory; the accumulated steps to reach every exit (500 per exit not
  reached: 2,000 = never for four exits), as mbptt_mjx.maze.table reports.
- organism: the deterministic policy's mean return on the fixed validation set
  of the BPTT trainer (TrainConfig.val_seed, ``val_episodes`` episodes).

Hyper-parameters (the thesis's, sec. 3.3 and 4.2.4): the maze agents are the
library defaults with 2 x 64 hidden layers (tanh for PPO/A2C, ReLU for DQN);
the organism agents have a 1 x 20 tanh actor and critic, Adam at 1e-3, and
the off-policy ones (SAC, DDPG, TD3) update every 3,000 environment steps with
one gradient step per collected step (BPTT's 100 x 30 steps per update),
buffer 1e6, batch 100, tau 0.005, gamma 0.99; DDPG and TD3 explore with
Gaussian action noise of 0.1 (SB3 adds none by default).

The agents run on the CPU with one torch thread: these networks are far too
small for a second thread or a GPU to pay.
"""

from __future__ import annotations

import dataclasses
import math
import os
import platform
import sys
import time
from typing import Any, Callable

import numpy as np

from mbptt_mjx.baselines.config import OFF_POLICY, BaselineConfig

SCHEMA = "mbptt-baselines/1"


def make_gym_env(cfg: BaselineConfig):
    """A fresh gymnasium env of `cfg` (not wrapped)."""
    if cfg.env == "maze":
        from mbptt_mjx.baselines.maze_gym import MazeGymEnv

        return MazeGymEnv(maze=cfg.maze, memory=cfg.memory_name == "table")
    from mbptt_mjx.baselines.organism_gym import OrganismGymEnv

    return OrganismGymEnv(body=cfg.body, task=cfg.task, memory=cfg.memory_name, memory_nodes=cfg.memory_nodes,
                          action_scale=cfg.action_scale)


def hyperparameters(cfg: BaselineConfig) -> dict[str, Any]:
    """The keyword arguments given to the SB3 agent (JSON-ready: activation by name)."""
    if cfg.env == "maze":
        hp: dict[str, Any] = {"net_arch": [64, 64], "activation": "relu" if cfg.algo == "dqn" else "tanh"}
        if cfg.lr is not None:
            hp["learning_rate"] = cfg.lr
        return hp
    hp = {"net_arch": [20], "activation": "tanh", "learning_rate": cfg.lr or 1e-3, "gamma": 0.99}
    if cfg.algo in OFF_POLICY:
        hp.update(buffer_size=int(min(1_000_000, cfg.timesteps)), batch_size=100, tau=0.005,
                  train_freq=cfg.update_every, gradient_steps=-1)
        if cfg.algo in ("ddpg", "td3"):
            hp["action_noise_sigma"] = 0.1
    return hp


def make_model(cfg: BaselineConfig, env, seed: int):
    """The SB3 agent of `cfg` on `env`, seeded."""
    import stable_baselines3 as sb3
    import torch

    hp = hyperparameters(cfg)
    act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[hp.pop("activation")]
    net = hp.pop("net_arch")
    cls = {"ppo": sb3.PPO, "a2c": sb3.A2C, "dqn": sb3.DQN, "sac": sb3.SAC, "ddpg": sb3.DDPG, "td3": sb3.TD3}[cfg.algo]
    kwargs: dict[str, Any] = dict(hp)
    if "train_freq" in kwargs:
        kwargs["train_freq"] = (kwargs["train_freq"], "step")
    sigma = kwargs.pop("action_noise_sigma", None)
    if sigma is not None:
        from stable_baselines3.common.noise import NormalActionNoise

        n = env.action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n), sigma * np.ones(n))
    return cls("MlpPolicy", env, policy_kwargs={"net_arch": net, "activation_fn": act}, seed=seed, device="cpu",
               verbose=0, **kwargs)


def make_evaluator(cfg: BaselineConfig) -> tuple[Callable[[Any], tuple[float, dict]], dict]:
    """(evaluate(model) -> (score, details), what the score is)."""
    if cfg.env == "maze":
        from mbptt_mjx.baselines.maze_gym import tour_steps

        env = make_gym_env(cfg)

        def evaluate(model) -> tuple[float, dict]:
            steps = tour_steps(env, lambda obs: int(model.predict(obs, deterministic=True)[0]))
            return float(sum(steps)), {"steps_per_exit": steps}

        never = 500 * len(env.maze.exits)
        return evaluate, {"name": "accumulated steps to reach every exit (frozen greedy policy)",
                          "better": "lower", "never": never}
    from mbptt_mjx.learn.config import TrainConfig

    env = make_gym_env(cfg)
    val_seed = TrainConfig().val_seed

    def evaluate(model) -> tuple[float, dict]:
        act = lambda obs: model.policy.predict(obs, deterministic=True)[0]  # noqa: E731
        returns = env.validation_returns(act, val_seed, cfg.val_episodes)
        return float(np.mean(returns)), {"stderr_over_episodes": float(np.std(returns, ddof=1) / math.sqrt(len(returns)))}

    return evaluate, {"name": f"mean validation return ({cfg.val_episodes:,} fixed episodes, seed {val_seed})",
                      "better": "higher", "val_seed": val_seed, "val_episodes": cfg.val_episodes}


def machine() -> dict[str, Any]:
    from mbptt_mjx.host import cpu_model, cpu_vector_isa

    cpu = cpu_model() or platform.processor() or platform.machine()
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    return {"device": "cpu", "cpu": cpu, "cpu_count": os.cpu_count(), "cpus_usable": affinity,
            "vector_isa": cpu_vector_isa(), "python": platform.python_version()}


def versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    return {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__,
            "gymnasium": gymnasium.__version__}


def _stderr(xs: list[float]) -> float:
    return float(np.std(xs, ddof=1) / math.sqrt(len(xs))) if len(xs) > 1 else 0.0


def run_baseline(cfg: BaselineConfig, progress: bool = True) -> dict[str, Any]:
    """Train and score `cfg.seeds` seeds of `cfg` (module docstring); the JSON-ready result."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)
    evaluate, metric = make_evaluator(cfg)
    every = cfg.eval_interval
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.seeds * cfg.timesteps, desc=cfg.label(), unit="step", file=sys.stderr,
                   mininterval=1.0, unit_scale=True)

    class Curve(BaseCallback):
        """Scores the agent every `every` steps; the clock runs only while it trains."""

        def __init__(self):
            super().__init__()
            self.steps, self.values, self.wall = [], [], []
            self.train_s, self.t0, self.next = 0.0, None, 0

        def score(self, at: int) -> None:
            if self.t0 is not None:
                self.train_s += time.perf_counter() - self.t0
            value, _ = evaluate(self.model)
            self.steps.append(int(at))
            self.values.append(value)
            self.wall.append(self.train_s)
            self.next = at + every
            self.t0 = time.perf_counter()

        def _on_training_start(self) -> None:
            self.score(0)

        def _on_step(self) -> bool:
            if bar is not None:
                bar.update(1)
            if self.num_timesteps >= self.next and self.num_timesteps < cfg.timesteps:
                self.score(self.num_timesteps)
            return True

    per_seed, details, curves, train_time = [], [], [], []
    try:
        for seed in range(cfg.first_seed, cfg.first_seed + cfg.seeds):
            env = make_gym_env(cfg)
            model = make_model(cfg, env, seed)
            cb = Curve()
            model.learn(total_timesteps=cfg.timesteps, callback=cb)
            cb.train_s += time.perf_counter() - cb.t0
            value, detail = evaluate(model)
            cb.steps.append(int(model.num_timesteps))
            cb.values.append(value)
            cb.wall.append(cb.train_s)
            per_seed.append(value)
            details.append(detail)
            curves.append(cb)
            train_time.append(cb.train_s)
            env.close()
    finally:
        if bar is not None:
            bar.close()
    n_points = min(len(c.steps) for c in curves)
    per_seed_curve = [c.values[:n_points] for c in curves]
    return {
        "schema": SCHEMA,
        "label": cfg.label(),
        "config": {**dataclasses.asdict(cfg), "memory": cfg.memory_name, "eval_every": every},
        "hyperparameters": hyperparameters(cfg),
        "metric": metric,
        "final": {"mean": float(np.mean(per_seed)), "stderr": _stderr(per_seed), "per_seed": per_seed,
                  "details": details, "seeds": list(range(cfg.first_seed, cfg.first_seed + cfg.seeds))},
        "curve": {"env_steps": curves[0].steps[:n_points], "mean": [float(v) for v in np.mean(per_seed_curve, 0)],
                  "per_seed": per_seed_curve, "wall_s": [c.wall[:n_points] for c in curves]},
        "train_time_s": train_time,
        "machine": machine(),
        "versions": versions(),
    }


def merge_results(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """One result from results of the same run over consecutive seed ranges (each a
    :func:`run_baseline` result, in seed order: seeds 0-1, then 2, ...): the seeds' final
    scores, details, curves and training times side by side, the mean and standard error
    over all of them, `config` with the whole range, and `merged_from` saying which range ran
    where and when (machine, versions, elapsed seconds). Results of different runs (any
    config field but the seed range), a gap or an overlap between the ranges, or curves
    scored at different steps are refused."""
    if not parts:
        raise ValueError("nothing to merge")
    first = parts[0]["config"]
    c0 = at = first.get("first_seed", 0)  # the range's first seed; `at`: the next part's
    for r in parts:
        c = r["config"]
        other = {k for k in set(c) | set(first) if k not in ("seeds", "first_seed") and c.get(k) != first.get(k)}
        if other:
            raise ValueError(f"cannot merge results of different runs: {sorted(other)} differ")
        if c.get("first_seed", 0) != at:
            raise ValueError(f"seed ranges must follow each other: expected first seed {at}, "
                             f"got {c.get('first_seed', 0)}")
        at += c["seeds"]
    n = min(len(r["curve"]["env_steps"]) for r in parts)
    steps = parts[0]["curve"]["env_steps"][:n]
    if any(r["curve"]["env_steps"][:n] != steps for r in parts):
        raise ValueError("the learning curves were scored at different environment steps")
    cat = lambda f: [x for r in parts for x in f(r)]  # noqa: E731 - the seeds of every part, in order
    per_seed = cat(lambda r: r["final"]["per_seed"])
    curves = cat(lambda r: [c[:n] for c in r["curve"]["per_seed"]])
    return {
        **{k: v for k, v in parts[0].items() if k not in ("elapsed_s", "merged_from")},
        "config": {**first, "first_seed": c0, "seeds": at - c0},
        "final": {"mean": float(np.mean(per_seed)), "stderr": _stderr(per_seed), "per_seed": per_seed,
                  "details": cat(lambda r: r["final"]["details"]), "seeds": list(range(c0, at))},
        "curve": {"env_steps": steps, "mean": [float(v) for v in np.mean(curves, 0)], "per_seed": curves,
                  "wall_s": cat(lambda r: [w[:n] for w in r["curve"]["wall_s"]])},
        "train_time_s": cat(lambda r: r["train_time_s"]),
        "merged_from": cat(lambda r: r.get("merged_from") or [
            {"first_seed": r["config"].get("first_seed", 0), "seeds": r["config"]["seeds"],
             "machine": r.get("machine"), "versions": r.get("versions"), "elapsed_s": r.get("elapsed_s")}]),
    }
