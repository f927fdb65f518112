"""Benchmarks: one timer, one row schema, every body, and time to target.

Throughput rows (:func:`throughput`, :func:`bench_rows`): a jitted, vmapped
:func:`~mbptt_mjx.learn.rollout.rollout` of an experiment's env and its
`jax.grad` of the mean return with respect to the actor parameters (one BPTT
update's work). Warm-up (compilation and one run) is excluded; each timing is
the best of a few repeats (:func:`best_seconds`), each ending in
`block_until_ready`. Every row has the keys::

    system, body, batch, steps, device,
    control_steps_per_s_forward, control_steps_per_s_grad, grad_over_forward,
    substeps, physics_steps_per_s_forward, physics_steps_per_s_grad   (MJX bodies: mjx.step calls/s)

(`substeps` and the physics rates are None for an analytic body.)
:func:`time_to_target` times one seed of organism training from nothing to a
validation reward; :func:`startup` the first chunk with and without the
ahead-of-time compile; :func:`maze_table` times the full tabular table 3.2.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import time
from typing import Any, Callable, Sequence

SYSTEMS = ("organism", "bicycle")


def device_name() -> str:
    import jax

    d = jax.devices()[0]
    if d.platform == "cpu":
        return f"cpu ({os.cpu_count()} cores, {platform.processor() or platform.machine()})"
    return f"{d.platform} ({d.device_kind})"


def best_seconds(fn: Callable[[], Any], min_time: float = 1.0, max_repeats: int = 10) -> float:
    """Best wall time of `fn` over repeats (at least 2, until `min_time` is spent)."""
    import jax

    best, spent, n = float("inf"), 0.0, 0
    while n < 2 or (spent < min_time and n < max_repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        dt = time.perf_counter() - t0
        best, spent, n = min(best, dt), spent + dt, n + 1
    return best


def _experiment(system: str, body: str, steps: int | None):
    """(env, actor, horizon) of `system`'s default experiment on `body`."""
    if system == "organism":
        from mbptt_mjx.experiments.organism import OrganismConfig, make_env

        cfg = OrganismConfig(body=body)
        if steps is not None:
            cfg = dataclasses.replace(cfg, task=dataclasses.replace(cfg.task, horizon=steps))
        return make_env(cfg), cfg.actor, cfg.task.horizon
    if system == "bicycle":
        from mbptt_mjx.experiments.bicycle import BicycleConfig, make_env
        from mbptt_mjx.tasks.bicycle import BicycleTaskConfig

        cfg = BicycleConfig(body=body, task=BicycleTaskConfig(horizon=steps or 1000))
        return make_env(cfg), cfg.actor, cfg.task.horizon
    raise ValueError(f"unknown system {system!r}; choose one of {', '.join(SYSTEMS)}")


def _body_of(env: Any) -> Any:
    """The body inside a (possibly memory-wrapped) env."""
    while not hasattr(env, "body"):
        env = env.env
    return env.body


def throughput(system: str, body: str, batch: int, *, steps: int | None = None, device: str | None = None,
               min_time: float = 1.0, max_repeats: int = 10, seed: int = 0) -> dict:
    """One benchmark row (see the module docstring) for `system`'s default experiment on `body`."""
    import jax
    import jax.numpy as jnp

    from mbptt_mjx.learn.rollout import episode_return, rollout
    from mbptt_mjx.policy import apply_actor, init_actor

    env, actor, horizon = _experiment(system, body, steps)
    if system == "bicycle":
        from mbptt_mjx.experiments.bicycle import check_rides

        check_rides(_body_of(env), batch, f"a benchmark row of batch {batch}")
    k_params, k_states = jax.random.split(jax.random.key(seed))
    params = init_actor(k_params, actor, env.obs_size, env.action_size)
    states = jax.vmap(env.reset)(jax.random.split(k_states, batch))

    def policy(p, obs):
        return apply_actor(actor, p, obs)

    def mean_return(p, s):
        _, traj = jax.vmap(lambda s0: rollout(env, policy, p, s0, horizon))(s)
        return jnp.mean(episode_return(traj))

    forward = jax.jit(mean_return)
    grad = jax.jit(jax.grad(mean_return))
    jax.block_until_ready(forward(params, states))  # compile + warm up
    jax.block_until_ready(grad(params, states))
    t_fwd = best_seconds(lambda: forward(params, states), min_time, max_repeats)
    t_grad = best_seconds(lambda: grad(params, states), min_time, max_repeats)
    n = batch * horizon
    substeps = getattr(_body_of(env), "substeps", None)
    return {
        "system": system, "body": body, "batch": batch, "steps": horizon, "device": device or device_name(),
        "control_steps_per_s_forward": n / t_fwd,
        "control_steps_per_s_grad": n / t_grad,
        "grad_over_forward": t_grad / t_fwd,
        "substeps": substeps,
        "physics_steps_per_s_forward": None if substeps is None else n / t_fwd * substeps,
        "physics_steps_per_s_grad": None if substeps is None else n / t_grad * substeps,
    }


def bench_rows(system: str, bodies: Sequence[str], batches: Sequence[int], **kwargs: Any) -> list[dict]:
    """Rows for every body and batch size of `system`."""
    return [throughput(system, b, n, **kwargs) for b in bodies for n in batches]


def time_to_target(target: float, body: str, max_seconds: float, overrides: dict | None = None) -> dict:
    """Seconds from nothing (compile included) until one seed's validation reward >= target
    (POE, MGU, the training defaults). `overrides`: TrainConfig / OrganismConfig fields
    that replace the defaults."""
    from mbptt_mjx.experiments.organism import OrganismConfig, default_train_config, make_env
    from mbptt_mjx.learn.fit import fit, stop_at
    from mbptt_mjx.learn.train import TrainConfig, make_train

    overrides = dict(overrides or {})
    train_names = {f.name for f in dataclasses.fields(TrainConfig)}
    t0 = time.perf_counter()
    exp = OrganismConfig(body=body, **{k: v for k, v in overrides.items() if k not in train_names})
    cfg = default_train_config(exp)
    cfg = dataclasses.replace(cfg, eval_every=min(cfg.eval_every, 250))
    cfg = dataclasses.replace(cfg, **{k: v for k, v in overrides.items() if k in train_names})
    train = make_train(make_env(exp), exp.actor, cfg)
    reached, best = {}, {"value": float("-inf"), "iteration": 0}

    def watch(it, _ts, hist):
        v = hist.validation_reward[-1][0]
        best.update(last_iteration=it, last_value=v, elapsed_s=time.perf_counter() - t0)
        if v > best["value"]:
            best.update(value=v, iteration=it)
        if "s" not in reached and v >= target:
            reached.update(s=time.perf_counter() - t0, it=it)
        return time.perf_counter() - t0 > max_seconds

    fit(train, [0], progress=False, hooks=[watch, stop_at(target)], precompile=True)
    return {"body": body, "target": target, "device": device_name(), "overrides": overrides,
            "seconds": reached.get("s"), "iteration": reached.get("it"),
            "gave_up_after_s": None if reached else best.get("elapsed_s"),
            "best_validation": best["value"], "best_at_iteration": best["iteration"],
            "last_iteration": best.get("last_iteration"),
            "validation_episodes": cfg.val_episodes, "eval_every": cfg.eval_every}


def startup(body: str, precompile: bool, repeats: int = 3) -> dict:
    """Seconds from nothing to the end of the first chunk and its validation of a fresh
    POE + MGU run with the training defaults (one chunk: `eval_every` iterations),
    with and without fit's ahead-of-time compile (`precompile`). JAX's caches are
    cleared before each run, so every run compiles from scratch."""
    import jax

    from mbptt_mjx.experiments.organism import OrganismConfig, default_train_config, make_env
    from mbptt_mjx.learn.fit import fit
    from mbptt_mjx.learn.train import make_train

    times = []
    for _ in range(repeats):
        jax.clear_caches()
        t0 = time.perf_counter()
        exp = OrganismConfig(body=body)
        cfg = default_train_config(exp)
        cfg = dataclasses.replace(cfg, iterations=cfg.eval_every)
        fit(make_train(make_env(exp), exp.actor, cfg), [0], progress=False, precompile=precompile)
        times.append(time.perf_counter() - t0)
    return {"body": body, "precompile": precompile, "device": device_name(), "seconds": times,
            "best_s": min(times), "iterations": cfg.eval_every}


def maze_table(trials: int = 10, episodes: int = 100_000, processes: int | None = None) -> dict:
    """Run the full tabular table 3.2 (5 mazes x 3 methods) and time it; a JSON-able dict.
    `processes` defaults to the CPU count; trials run in parallel processes."""
    from mbptt_mjx.maze.learn import DEFAULT_CONFIGS
    from mbptt_mjx.maze.table import WALL_ITERATIONS, run_table

    procs = processes or os.cpu_count() or 1
    t0 = time.perf_counter()
    result = run_table(trials=trials, episodes=episodes, processes=procs, progress=False)
    wall = time.perf_counter() - t0
    return {
        "name": "maze_table", "wall_s": round(wall, 2), "trials": trials, "episodes": episodes,
        "wall_iterations": WALL_ITERATIONS,
        "configs": {a: dataclasses.asdict(c) for a, c in DEFAULT_CONFIGS.items()},
        "processes": procs, "cpu_count": os.cpu_count(), "python": platform.python_version(),
        "machine": platform.machine(), "results": result,
    }


def render_fps(width: int, height: int, *, camera: str = "oblique", frames_per_step: int = 2,
               min_time: float = 2.0, max_repeats: int = 5, encode: bool = True) -> dict:
    """Frames per second of `mbptt render`'s organism scene at `width` x `height` (one tile):
    posing, rendering, trail and overlay of every frame of one POE episode (an untrained
    MGU actor, rolled out by the rollout core), and with `encode` also the mp4 encoding
    (mediapy, H.264) of those frames. Best of repeats (:func:`best_seconds`)."""
    import tempfile
    from pathlib import Path

    import jax

    from mbptt_mjx.experiments.organism import OrganismConfig, default_train_config, make_env
    from mbptt_mjx.learn.train import make_train, unstack
    from mbptt_mjx.render import gl, video
    from mbptt_mjx.render.organism import OrganismScene, frame_times, rollout_episodes

    exp = OrganismConfig()
    train = make_train(make_env(exp), exp.actor, dataclasses.replace(default_train_config(exp), val_episodes=16))
    ep = rollout_episodes(train, unstack(train.init([0]).params, 0), 1, 0)[0]
    times = frame_times(ep.steps, frames_per_step)
    row = {"name": "render", "width": width, "height": height, "camera": camera, "frames": len(times),
           "backend": gl.select_backend(), "device": f"cpu ({os.cpu_count()} cores, "
                                                     f"{platform.processor() or platform.machine()})",
           "load_average_1min": os.getloadavg()[0]}  # GL here is software (llvmpipe): other jobs slow it
    with OrganismScene(width, height, camera) as scene:
        scene.render(ep, 0.0)  # warm-up (GL context, shaders)
        t = best_seconds(lambda: [scene.render(ep, s) for s in times], min_time, max_repeats)
        row["frames_per_s_render"] = len(times) / t
        if encode:
            with tempfile.TemporaryDirectory() as d:
                out = Path(d) / "bench.mp4"

                def render_and_encode():
                    return video.write(out, (scene.render(ep, s) for s in times), (height, width), 15.0)

                t = best_seconds(render_and_encode, min_time, max_repeats)
            row["frames_per_s_render_and_encode"] = len(times) / t
    return row
