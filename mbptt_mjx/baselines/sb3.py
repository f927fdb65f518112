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

Checkpoints (:func:`run_baseline`'s `checkpoint` and `resume`): one pickle,
rewritten atomically after each evaluation and each seed, holds everything
the run needs to go on exactly where it was (the agent by SB3's own save, the
replay buffer's filled part, every generator, the env's place in its episode
stream, SB3's Monitor bookkeeping, the curve, the seeds done), so a resumed
run's result equals an uninterrupted one's bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from mbptt_mjx.baselines.config import OFF_POLICY, BaselineConfig

SCHEMA = "mbptt-baselines/1"


class CheckpointRefused(ValueError):
    """A run's checkpoint that cannot be used as asked: one that exists without `resume`, one of
    another run (config or hyper-parameters), or a file that is not one."""


CHECKPOINT_SCHEMA = "mbptt-baselines-checkpoint/1"
_MONITOR_STATE = ("rewards", "needs_reset", "episode_returns", "episode_lengths", "episode_times", "total_steps")
_BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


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
    import torch

    hp = hyperparameters(cfg)
    act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[hp.pop("activation")]
    net = hp.pop("net_arch")
    cls = _agent_class(cfg.algo)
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


def _rng_state(model) -> dict[str, Any]:
    """Every generator an SB3 agent draws from: Python's, NumPy's global one (replay sampling,
    action noise, minibatch order), torch's (stochastic policies) and the action space's (the
    random actions before `learning_starts`)."""
    import random

    import torch

    return {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state(),
            "action_space": model.action_space.np_random.bit_generator.state}


def _set_rng_state(model, state: dict[str, Any]) -> None:
    import random

    import torch

    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
    model.action_space.np_random.bit_generator.state = state["action_space"]


def _buffer_state(buf) -> dict[str, Any]:
    """The filled part of an off-policy agent's replay buffer (SB3 leaves it out of `save`).
    Only SB3's plain buffer with next observations of their own (its default, ours): the memory-
    saving one keeps the newest next observation past `pos`, a dict buffer other arrays."""
    if getattr(buf, "optimize_memory_usage", False) or not isinstance(getattr(buf, "observations", None), np.ndarray):
        raise NotImplementedError("checkpoints keep SB3's plain ReplayBuffer only (no optimize_memory_usage, "
                                  f"no dict observations); got {type(buf).__name__}")
    n = buf.buffer_size if buf.full else buf.pos
    return {"pos": buf.pos, "full": buf.full,
            **{k: getattr(buf, k)[:n].copy() for k in _BUFFER_ARRAYS if hasattr(buf, k)}}


def _set_buffer_state(buf, state: dict[str, Any]) -> None:
    for k in _BUFFER_ARRAYS:
        if k in state:
            getattr(buf, k)[:len(state[k])] = state[k]
    buf.pos, buf.full = state["pos"], state["full"]


def _monitor(model):
    """The Monitor wrapper SB3 put around our env (its episode bookkeeping is part of the run)."""
    return model.get_env().envs[0]


def _agent_state(model) -> dict[str, Any]:
    """What a resumed run needs of an agent mid-run (at the start of a rollout): SB3's own save
    (weights, optimisers, step counters, last observation), the replay buffer, every generator,
    the env's place in its episode stream and the Monitor's episode bookkeeping. The action noise
    must be stateless (Gaussian, as :func:`make_model` gives): SB3's `learn` resets it on resume."""
    import io

    f = io.BytesIO()
    model.save(f)
    buf = getattr(model, "replay_buffer", None)
    mon = _monitor(model)
    return {"model": f.getvalue(), "buffer": None if buf is None else _buffer_state(buf),
            "rng": _rng_state(model), "env": mon.unwrapped.snapshot(),
            "monitor": {k: getattr(mon, k) for k in _MONITOR_STATE}}


def _restore_agent(cfg: BaselineConfig, env, state: dict[str, Any]):
    """The agent of :func:`_agent_state` on a fresh env of `cfg`, ready to continue."""
    import io

    cls = _agent_class(cfg.algo)
    model = cls.load(io.BytesIO(state["model"]), env=env, device="cpu", force_reset=False)
    if state["buffer"] is not None:
        _set_buffer_state(model.replay_buffer, state["buffer"])
    mon = _monitor(model)
    for k, v in state["monitor"].items():
        setattr(mon, k, v)
    mon.unwrapped.restore(state["env"])
    _set_rng_state(model, state["rng"])  # last: loading the agent seeds every generator again
    return model


def _agent_class(algo: str):
    import stable_baselines3 as sb3

    return {"ppo": sb3.PPO, "a2c": sb3.A2C, "dqn": sb3.DQN, "sac": sb3.SAC, "ddpg": sb3.DDPG, "td3": sb3.TD3}[algo]


def read_checkpoint(path: str | os.PathLike, cfg: BaselineConfig) -> dict[str, Any]:
    """The checkpoint of `cfg`'s run at `path`; a file that is not one, or one of another run
    (any config field or hyper-parameter differs), is refused naming what differs
    (:class:`CheckpointRefused`). Other library versions are accepted and recorded where the
    run is resumed."""
    import pickle

    try:
        blob = pickle.loads(Path(path).read_bytes())
    except Exception as e:  # noqa: BLE001 - whatever unpickling a damaged file raises
        raise CheckpointRefused(f"{str(path)!r} is not a readable baselines checkpoint ({type(e).__name__}: {e})") from None
    if not isinstance(blob, dict) or blob.get("schema") != CHECKPOINT_SCHEMA:
        raise CheckpointRefused(f"{str(path)!r} is not a baselines checkpoint (schema {CHECKPOINT_SCHEMA})")
    for what, want, have in (("config", dataclasses.asdict(cfg), blob["config"]),
                             ("hyper-parameters", hyperparameters(cfg), blob.get("hyperparameters"))):
        have = have or {}
        differ = sorted(k for k in set(want) | set(have) if want.get(k) != have.get(k))
        if differ:
            raise CheckpointRefused(f"{str(path)!r} is a checkpoint of another run ({what}): " + ", ".join(
                f"{k} {have.get(k)!r} there, {want.get(k)!r} here" for k in differ))
    return blob


def run_baseline(cfg: BaselineConfig, progress: bool = True, checkpoint: str | os.PathLike | None = None,
                 resume: bool = False) -> dict[str, Any]:
    """Train and score `cfg.seeds` seeds of `cfg` (module docstring); the JSON-ready result.

    `checkpoint`: a file that the run keeps its state in, written atomically at the first
    rollout start after each evaluation and after each seed (the agent mid-run with its replay
    buffer, every generator, the env's episode stream, the curve so far, the seeds done). With
    `resume` a run continues from it exactly where it was written: the result equals an
    uninterrupted run's (the wall-clock times aside; the result's ``resumed`` says where it was
    resumed). An existing checkpoint without `resume` is refused (nothing is overwritten), as is
    one of another run; `resume` without one starts afresh. The caller removes the file once
    it has written the result."""
    import pickle

    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from mbptt_mjx.checkpoint import atomic_write_bytes

    torch.set_num_threads(1)
    blob: dict[str, Any] = {"schema": CHECKPOINT_SCHEMA, "config": dataclasses.asdict(cfg),
                            "hyperparameters": hyperparameters(cfg), "versions": versions(), "finished": [],
                            "current": None, "resumed": []}
    if checkpoint is not None and Path(checkpoint).exists():
        if not resume:
            raise CheckpointRefused(f"{str(checkpoint)!r} holds the checkpoint of an unfinished run; resume it "
                             "(--resume) or remove the file (nothing was overwritten)")
        blob = read_checkpoint(checkpoint, cfg)
        cur = blob["current"]
        nxt = cfg.first_seed + len(blob["finished"])  # the seed to go on with (none: all are done)
        blob["resumed"].append({"seed": cur["seed"] if cur else (nxt if len(blob["finished"]) < cfg.seeds else None),
                                "at_step": cur["curve"]["num_timesteps"] if cur else 0, "machine": machine(),
                                "versions": versions(), "written_with": blob.get("versions")})

    def save() -> None:
        if checkpoint is not None:
            atomic_write_bytes(checkpoint, pickle.dumps(blob, protocol=pickle.HIGHEST_PROTOCOL))

    evaluate, metric = make_evaluator(cfg)
    every = cfg.eval_interval
    bar = None
    if progress:
        from tqdm import tqdm

        done_steps = cfg.timesteps * len(blob["finished"]) + (
            blob["current"]["curve"]["num_timesteps"] if blob["current"] else 0)
        bar = tqdm(total=cfg.seeds * cfg.timesteps, initial=done_steps, desc=cfg.label(), unit="step",
                   file=sys.stderr, mininterval=1.0, unit_scale=True)

    class Curve(BaseCallback):
        """Scores the agent every `every` steps (the clock runs only while it trains) and writes
        the checkpoint at the first rollout start after each score."""

        def __init__(self, seed: int, restored: dict | None = None):
            super().__init__()
            self.seed = seed
            self.steps, self.values, self.wall = [], [], []
            self.train_s, self.t0, self.next, self.save_due = 0.0, None, 0, False
            if restored:
                self.steps, self.values, self.wall = restored["steps"], restored["values"], restored["wall"]
                self.train_s, self.next = restored["train_s"], restored["next"]

        def pause(self) -> None:
            if self.t0 is not None:
                self.train_s += time.perf_counter() - self.t0
            self.t0 = None

        def score(self, at: int) -> None:
            self.pause()
            value, _ = evaluate(self.model)
            self.steps.append(int(at))
            self.values.append(value)
            self.wall.append(self.train_s)
            self.next = at + every
            self.save_due = True
            self.t0 = time.perf_counter()

        def record(self) -> dict[str, Any]:
            return {"steps": self.steps, "values": self.values, "wall": self.wall, "train_s": self.train_s,
                    "next": self.next, "num_timesteps": int(self.model.num_timesteps)}

        def _on_training_start(self) -> None:
            if self.steps:  # resumed: scored at 0 before
                self.t0 = time.perf_counter()
            else:
                self.score(0)

        def _on_rollout_start(self) -> None:
            if self.save_due and checkpoint is not None and 0 < self.num_timesteps < cfg.timesteps:
                self.pause()
                blob["current"] = {"seed": self.seed, "curve": self.record(), **_agent_state(self.model)}
                save()
                self.save_due = False
                self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            if bar is not None:
                bar.update(1)
            if self.num_timesteps >= self.next and self.num_timesteps < cfg.timesteps:
                self.score(self.num_timesteps)
            return True

    try:
        for seed in range(cfg.first_seed + len(blob["finished"]), cfg.first_seed + cfg.seeds):
            env = make_gym_env(cfg)
            cur = blob["current"]
            if cur is not None and cur["seed"] == seed:
                model = _restore_agent(cfg, env, cur)
                cb = Curve(seed, cur["curve"])
                remaining = cfg.timesteps - int(model.num_timesteps)
                model.learn(total_timesteps=remaining, callback=cb, reset_num_timesteps=False)
            else:
                model = make_model(cfg, env, seed)
                cb = Curve(seed)
                model.learn(total_timesteps=cfg.timesteps, callback=cb)
            cb.pause()
            value, detail = evaluate(model)
            cb.steps.append(int(model.num_timesteps))
            cb.values.append(value)
            cb.wall.append(cb.train_s)
            blob["finished"].append({"seed": seed, "value": value, "detail": detail, "steps": cb.steps,
                                     "values": cb.values, "wall": cb.wall, "train_s": cb.train_s})
            blob["current"] = None
            save()
            env.close()
    finally:
        if bar is not None:
            bar.close()
    done = blob["finished"]
    per_seed = [d["value"] for d in done]
    n_points = min(len(d["steps"]) for d in done)
    per_seed_curve = [d["values"][:n_points] for d in done]
    result = {
        "schema": SCHEMA,
        "label": cfg.label(),
        "config": {**dataclasses.asdict(cfg), "memory": cfg.memory_name, "eval_every": every},
        "hyperparameters": hyperparameters(cfg),
        "metric": metric,
        "final": {"mean": float(np.mean(per_seed)), "stderr": _stderr(per_seed), "per_seed": per_seed,
                  "details": [d["detail"] for d in done],
                  "seeds": list(range(cfg.first_seed, cfg.first_seed + cfg.seeds))},
        "curve": {"env_steps": done[0]["steps"][:n_points], "mean": [float(v) for v in np.mean(per_seed_curve, 0)],
                  "per_seed": per_seed_curve, "wall_s": [d["wall"][:n_points] for d in done]},
        "train_time_s": [d["train_s"] for d in done],
        "machine": machine(),
        "versions": versions(),
    }
    if blob["resumed"]:
        result["resumed"] = blob["resumed"]
    return result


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
        **{k: v for k, v in parts[0].items() if k not in ("elapsed_s", "merged_from", "resumed")},
        "config": {**first, "first_seed": c0, "seeds": at - c0},
        "final": {"mean": float(np.mean(per_seed)), "stderr": _stderr(per_seed), "per_seed": per_seed,
                  "details": cat(lambda r: r["final"]["details"]), "seeds": list(range(c0, at))},
        "curve": {"env_steps": steps, "mean": [float(v) for v in np.mean(curves, 0)], "per_seed": curves,
                  "wall_s": cat(lambda r: [w[:n] for w in r["curve"]["wall_s"]])},
        "train_time_s": cat(lambda r: r["train_time_s"]),
        "merged_from": cat(lambda r: r.get("merged_from") or [
            {"first_seed": r["config"].get("first_seed", 0), "seeds": r["config"]["seeds"],
             "machine": r.get("machine"), "versions": r.get("versions"), "elapsed_s": r.get("elapsed_s"),
             **({"resumed": r["resumed"]} if r.get("resumed") else {})}]),
    }
