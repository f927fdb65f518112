"""Benchmarks: one timer, one row schema, every body, and time to target.

Throughput rows (:func:`throughput`, :func:`bench_rows`): a jitted, vmapped
:func:`~mbptt_mjx.learn.rollout.rollout` of an experiment's env and its
`jax.grad` of the mean return with respect to the actor parameters (one BPTT
update's work). Warm-up (compilation and one run) is excluded; the two passes
are timed alternately, one call of each per round, and each timing is the best of
its rounds (:func:`best_seconds_each`), each call ending in `block_until_ready`:
on a machine that other jobs share, a load that comes and goes then slows both
passes' rounds alike instead of one pass's block of repeats. Every row has the keys::

    system, body, batch, steps, device,
    control_steps_per_s_forward, control_steps_per_s_grad, grad_over_forward, remat, microbatch,
    forward_microbatch, unroll, substeps, physics_steps_per_s_forward, physics_steps_per_s_grad
    (MJX bodies: mjx.step calls/s)

(`substeps` and the physics rates are None for an analytic body; `remat`: whether
the gradient recomputed each control step; `microbatch`: the trajectories per part
when the gradient was summed over parts of the batch, as TrainConfig.microbatch does,
else None; `forward_microbatch`: the same for the forward pass, which runs the whole
batch at once (None) except where the backend steps fewer rides of the body per
compiled call than the batch holds (an MJX bicycle on the CPU: then both passes run
in parts); `unroll`: control steps per iteration of the rollout's loop.)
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
    """The device a measurement ran on: the GPU's kind, or the CPU's cores, architecture and
    vector extension (:func:`mbptt_mjx.host.cpu_vector_isa`), e.g. "cpu (2 cores, x86_64, avx2)"."""
    import jax

    from mbptt_mjx.host import cpu_vector_isa

    d = jax.devices()[0]
    if d.platform == "cpu":
        isa = cpu_vector_isa()
        arch = platform.processor() or platform.machine()
        return f"cpu ({os.cpu_count()} cores, {arch}" + (f", {isa})" if isa else ")")
    return f"{d.platform} ({d.device_kind})"


def best_seconds_each(fns: Sequence[Callable[[], Any]], min_time: float = 1.0, max_repeats: int = 10) -> list[float]:
    """Best wall time of each of `fns` over rounds that call each once, in turn (at least 2
    rounds; more until `min_time` is spent in all or `max_repeats` rounds have run)."""
    import jax

    best, spent, n = [float("inf")] * len(fns), 0.0, 0
    while n < 2 or (spent < min_time and n < max_repeats):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            jax.block_until_ready(fn())
            dt = time.perf_counter() - t0
            best[i], spent = min(best[i], dt), spent + dt
        n += 1
    return best


def best_seconds(fn: Callable[[], Any], min_time: float = 1.0, max_repeats: int = 10) -> float:
    """Best wall time of `fn` over repeats (at least 2, until `min_time` is spent)."""
    return best_seconds_each([fn], min_time, max_repeats)[0]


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
               min_time: float = 2.0, max_repeats: int = 200, seed: int = 0, remat: bool = False,
               microbatch: int | None = None, unroll: int = 1, compile_only: bool = False) -> dict:
    """One benchmark row (see the module docstring) for `system`'s default experiment on `body`;
    `remat`: the gradient recomputes each control step (`rollout`'s `remat`); `microbatch`: the
    gradient is summed over parts of this many trajectories (`learn.train.sum_over_microbatches`,
    the trainer's TrainConfig.microbatch); the forward pass is the whole batch at once, except for a
    body that takes fewer rides per compiled call on this backend (an MJX bicycle on the CPU:
    `experiments.bicycle.max_rides`), whose rows run both passes over parts within that limit;
    `unroll`: control steps per iteration of the rollout's loop (TrainConfig.unroll), both passes.

    `compile_only`: compile the row's two programs and run neither (the row then has
    ``compiled_only`` and the compile seconds instead of throughputs): with JAX's persistent
    cache on (`compile_cache.enable`), many such processes can fill the cache side by side on
    a GPU machine's CPU cores, using no device memory for the rollouts, and a later run times
    the rows alone, loading the programs (the MJX bicycle's gradient compiles for minutes)."""
    import jax
    import jax.numpy as jnp

    from mbptt_mjx.learn.config import check_microbatch
    from mbptt_mjx.learn.rollout import episode_return, rollout
    from mbptt_mjx.learn.train import sum_over_microbatches
    from mbptt_mjx.policy import apply_actor, init_actor

    check_microbatch(microbatch, batch)  # before building the env and compiling
    env, actor, horizon = _experiment(system, body, steps)
    forward_parts = None
    if system == "bicycle":
        from mbptt_mjx.experiments.bicycle import check_rides, max_rides

        limit = max_rides(_body_of(env))
        if limit is not None and batch > limit:
            # this backend steps at most `limit` rides of the body per compiled call (an MJX bicycle on the
            # CPU): both passes run over parts of the largest divisor of the batch within the limit, in one scan
            forward_parts = max(d for d in range(1, limit + 1) if batch % d == 0)
            microbatch = microbatch or forward_parts
        check_rides(_body_of(env), microbatch or batch, f"a benchmark row of batch {batch}"
                    + (f" in parts of {microbatch}" if microbatch else ""))
    k_params, k_states = jax.random.split(jax.random.key(seed))
    params = init_actor(k_params, actor, env.obs_size, env.action_size)
    states = jax.vmap(env.reset)(jax.random.split(k_states, batch))

    def policy(p, obs):
        return apply_actor(actor, p, obs)

    def mean_return(p, s):  # over the whole batch; a part's share when given a part of it
        _, traj = jax.vmap(lambda s0: rollout(env, policy, p, s0, horizon, remat=remat, unroll=unroll))(s)
        return jnp.sum(episode_return(traj)) / batch

    forward = jax.jit(lambda p, s: sum_over_microbatches(mean_return, p, s, forward_parts))
    grad = jax.jit(lambda p, s: sum_over_microbatches(jax.grad(mean_return), p, s, microbatch))
    if compile_only:  # the same arguments as the timed calls below, so that they find these programs
        seconds = {}
        for name, fn in (("forward", forward), ("grad", grad)):
            t0 = time.perf_counter()
            fn.lower(params, states).compile()
            seconds[name] = time.perf_counter() - t0
        return {"system": system, "body": body, "batch": batch, "steps": horizon,
                "device": device or device_name(), "remat": remat, "microbatch": microbatch,
                "forward_microbatch": forward_parts, "unroll": unroll, "compiled_only": True,
                "compile_s_forward": seconds["forward"], "compile_s_grad": seconds["grad"]}
    jax.block_until_ready(forward(params, states))  # compile + warm up
    jax.block_until_ready(grad(params, states))
    t_fwd, t_grad = best_seconds_each([lambda: forward(params, states), lambda: grad(params, states)],
                                      min_time, max_repeats)
    n = batch * horizon
    substeps = getattr(_body_of(env), "substeps", None)
    return {
        "system": system, "body": body, "batch": batch, "steps": horizon, "device": device or device_name(),
        "control_steps_per_s_forward": n / t_fwd,
        "control_steps_per_s_grad": n / t_grad,
        "grad_over_forward": t_grad / t_fwd,
        "remat": remat,
        "microbatch": microbatch,
        "forward_microbatch": forward_parts,
        "unroll": unroll,
        "substeps": substeps,
        "physics_steps_per_s_forward": None if substeps is None else n / t_fwd * substeps,
        "physics_steps_per_s_grad": None if substeps is None else n / t_grad * substeps,
    }


def _autodiff_mgu_cell():
    """The MGU cell as the formula alone, differentiated by JAX itself (no written-out
    backward): the reference of :func:`mgu_backward_ab`."""
    from mbptt_mjx.memory import MemoryCell, _ident, _mgu_fwd, _zeros

    # the forward of memory.mgu_update, without its custom_vjp: autodiff sees the same operations
    return MemoryCell("mgu", 2, _zeros, lambda h, u: _mgu_fwd(h, u)[0], _ident)


def mgu_backward_ab(batches: Sequence[int], rounds: int = 20, seed: int = 0) -> list[dict]:
    """Forward and gradient time of the default POE + MGU rollout (analytic body) with the
    MGU's written-out backward (`memory.mgu_update`, the default) and with JAX's own
    derivative of the same formula, timed alternately in one process: each of `rounds`
    rounds times each variant 3 times; the best time of each counts. On a shared
    machine this compares the two far better than separate processes do. Both must give
    the same gradient bit for bit (checked: `identical`)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from mbptt_mjx.experiments.organism import OrganismConfig, make_body
    from mbptt_mjx.learn.rollout import episode_return, rollout
    from mbptt_mjx.memory import with_memory
    from mbptt_mjx.policy import apply_actor, init_actor
    from mbptt_mjx.tasks.organism import OrganismEnv

    exp = OrganismConfig()
    inner = OrganismEnv(make_body("analytic"), exp.task)
    envs = {"written_out": with_memory(inner, "mgu", exp.memory_nodes),
            "autodiff": with_memory(inner, _autodiff_mgu_cell(), exp.memory_nodes)}
    rows = []
    for batch in batches:
        fns = {}
        for name, env in envs.items():
            k_params, k_states = jax.random.split(jax.random.key(seed))
            params = init_actor(k_params, exp.actor, env.obs_size, env.action_size)
            states = jax.vmap(env.reset)(jax.random.split(k_states, batch))

            def mean_return(p, s, env=env):
                _, traj = jax.vmap(lambda s0: rollout(env, lambda q, o: apply_actor(exp.actor, q, o), p, s0,
                                                      exp.task.horizon))(s)
                return jnp.mean(episode_return(traj))

            fwd, grad = jax.jit(mean_return), jax.jit(jax.grad(mean_return))
            jax.block_until_ready((fwd(params, states), grad(params, states)))
            fns[name] = (fwd, grad, params, states)
        g = {k: [np.asarray(x) for x in jax.tree_util.tree_leaves(v[1](v[2], v[3]))] for k, v in fns.items()}
        identical = all(np.array_equal(a, b) for a, b in zip(g["written_out"], g["autodiff"]))
        best = {k: [float("inf"), float("inf")] for k in fns}
        for _ in range(rounds):
            for k, (fwd, grad, params, states) in fns.items():
                for i, fn in enumerate((fwd, grad)):
                    for _ in range(3):
                        t0 = time.perf_counter()
                        jax.block_until_ready(fn(params, states))
                        best[k][i] = min(best[k][i], time.perf_counter() - t0)
        row = {"batch": batch, "steps": exp.task.horizon, "device": device_name(), "identical": identical,
               "load_average_1min": os.getloadavg()[0], "affinity_cores": len(os.sched_getaffinity(0))}
        for k, (tf, tg) in best.items():
            row[k] = {"forward_ms": tf * 1e3, "grad_ms": tg * 1e3, "grad_over_forward": tg / tf}
        rows.append(row)
    return rows


def bench_rows(system: str, bodies: Sequence[str], batches: Sequence[int], **kwargs: Any) -> list[dict]:
    """Rows for every body and batch size of `system`."""
    return [throughput(system, b, n, **kwargs) for b in bodies for n in batches]


def time_to_target(target: float, body: str, max_seconds: float, overrides: dict | None = None,
                   marks: dict | None = None, seed: int = 0) -> dict:
    """Seconds from nothing (compile included) until the validation reward of one seed (`seed`)
    reaches target (POE, MGU, the training defaults). `overrides`: TrainConfig, OrganismConfig
    and ActorConfig (the actor's) fields that replace the defaults. `marks` (a dict) gets `unix`:
    the wall-clock time at which the target was reached (:func:`time_to_target_process` measures
    from process start)."""
    import jax

    from mbptt_mjx.experiments.organism import OrganismConfig, default_train_config, make_env
    from mbptt_mjx.learn.fit import fit, stop_at
    from mbptt_mjx.learn.train import TrainConfig, make_train
    from mbptt_mjx.policy import ActorConfig

    overrides = dict(overrides or {})
    train_names = {f.name for f in dataclasses.fields(TrainConfig)}
    actor_names = {f.name for f in dataclasses.fields(ActorConfig)}
    t0 = time.perf_counter()
    # a tuple field (the actor's hidden widths) comes back from JSON as a list
    actor = dataclasses.replace(OrganismConfig().actor, **{k: tuple(v) if isinstance(v, list) else v
                                                           for k, v in overrides.items() if k in actor_names})
    exp = OrganismConfig(body=body, actor=actor,
                         **{k: v for k, v in overrides.items() if k not in train_names | actor_names})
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
            if marks is not None:
                marks["unix"] = time.time()
        return time.perf_counter() - t0 > max_seconds

    from mbptt_mjx.learn import programs

    stored = programs.entries()  # the traced programs on disk at the start (0: the store is off or empty)
    fit(train, [seed], progress=False, hooks=[watch, stop_at(target)], precompile=True,
        program_key={"experiment": "organism", "config": exp.to_json()})
    return {"body": body, "target": target, "seed": seed, "device": device_name(), "overrides": overrides,
            # the defaults changed over time (Adam, then muon; 300 x 10,000, then 200 x 24,000): say which ran
            "optimizer": cfg.optimizer, "batch_size": cfg.batch_size, "iterations": cfg.iterations,
            "hidden": list(exp.actor.hidden), "memory_nodes": exp.memory_nodes,
            "jax_devices": jax.device_count(),  # the batch is split over all of them (learn.train)
            "seconds": reached.get("s"), "iteration": reached.get("it"),
            "gave_up_after_s": None if reached else best.get("elapsed_s"),
            "best_validation": best["value"], "best_at_iteration": best["iteration"],
            "last_iteration": best.get("last_iteration"),
            "validation_episodes": cfg.val_episodes, "eval_every": cfg.eval_every,
            "program_store": None if programs.folder() is None else {"entries_at_start": stored},
            "load_average_1min": os.getloadavg()[0]}  # a shared machine: other jobs slow it


# Environment variables that change a GPU process's start-up: XLA_PYTHON_CLIENT_PREALLOCATE=false
# skips reserving most of the card's memory at the first operation (about 1 s on one H100,
# docs/organism.md), the others change what is compiled and how it is loaded (MBPTT_PROGRAM_CACHE=off:
# without the store of traced programs, mbptt_mjx.learn.programs).
XLA_ENVIRONMENT = ("XLA_PYTHON_CLIENT_PREALLOCATE", "XLA_PYTHON_CLIENT_MEM_FRACTION", "XLA_FLAGS",
                   "CUDA_MODULE_LOADING", "JAX_PLATFORMS", "MBPTT_PROGRAM_CACHE")


def time_to_target_process(target: float, body: str, max_seconds: float, overrides: dict | None = None,
                           compile_cache: str | None = None, label: str | None = None, seed: int = 0) -> dict:
    """:func:`time_to_target` in a fresh Python process, so that nothing is compiled yet,
    with JAX's persistent compilation cache in the folder `compile_cache` (None: off;
    mbptt_mjx.compile_cache). The row adds `process_seconds`: from the launch of that
    process (interpreter start and imports included) to the validation that reached the
    target, `process_cpu_seconds`: the CPU time that process used in all (it ends at the
    target), `xla_environment`: those of :data:`XLA_ENVIRONMENT` that are set (the process
    inherits them), `compile_cache`: `label` ("cold": an empty folder, "warm": one a run
    of the same shapes filled) or None, and `malloc`: "huge-pages" where that process's glibc was
    started with transparent huge pages (`host.huge_pages_on`; it inherits this process's
    environment: scripts/bench.py and the `mbptt` commands set them up), else "default"."""
    import json
    import subprocess
    import sys

    code = ("import json, sys, time; from mbptt_mjx import bench, compile_cache, host; "
            "compile_cache.enable(sys.argv[1] or None); "
            "marks = {}; row = bench.time_to_target(float(sys.argv[2]), sys.argv[3], float(sys.argv[4]), "
            "json.loads(sys.argv[5]), marks=marks, seed=int(sys.argv[6])); row['reached_at_unix'] = marks.get('unix'); "
            "row['malloc'] = 'huge-pages' if host.huge_pages_on() else 'default'; "
            "print(json.dumps(row))")
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (repo, os.environ.get("PYTHONPATH")) if p))
    import resource

    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    launched = time.time()
    out = subprocess.run([sys.executable, "-c", code, compile_cache or "", str(target), body, str(max_seconds),
                          json.dumps(overrides or {}), str(seed)], capture_output=True, text=True, env=env, check=True)
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    row = json.loads(out.stdout.strip().splitlines()[-1])
    reached = row.pop("reached_at_unix")
    row["process_seconds"] = None if reached is None else reached - launched
    # CPU time of the whole process (every thread; it stops at the target): on a shared
    # machine far steadier than wall-clock time, which other jobs stretch
    row["process_cpu_seconds"] = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    row["compile_cache"] = label
    # the settings of the environment that change how the process starts on a GPU (what is set of them)
    row["xla_environment"] = {k: os.environ[k] for k in XLA_ENVIRONMENT if k in os.environ}
    return row


def breakdown(iterations: int = 1500, body: str = "analytic") -> dict:
    """Where a fresh default POE + MGU run's time goes (one seed, as `mbptt organism train`
    runs it): the first chunk of `eval_every` iterations (compile included), the first
    validation and monitor passes (compile included), the rest of the start-up (the
    seeds' initialisation, drawing the fixed sets: compiles too), then per later chunk
    the training steps, the validation and monitor passes, and the host's own work
    (finite check, guard, history). Seconds, from this call."""
    import jax

    from mbptt_mjx.experiments.organism import OrganismConfig, default_train_config, make_env
    from mbptt_mjx.learn.fit import fit
    from mbptt_mjx.learn.train import make_train

    t0 = time.perf_counter()
    exp = OrganismConfig(body=body)
    cfg = dataclasses.replace(default_train_config(exp), iterations=iterations)
    train = make_train(make_env(exp), exp.actor, cfg)
    spent = {"chunk": 0.0, "evaluate": 0.0}

    def timed(name, fn):
        def call(*args):
            t = time.perf_counter()
            out = jax.block_until_ready(fn(*args))
            spent[name] += time.perf_counter() - t
            return out
        return call

    train = train._replace(chunk=timed("chunk", train.chunk), evaluate=timed("evaluate", train.evaluate))
    first: dict = {}

    def hook(_it, _ts, _hist):
        if not first:
            first.update(t=time.perf_counter() - t0, **spent)

    _, hist = fit(train, [0], progress=False, hooks=[hook])
    total = time.perf_counter() - t0
    n = len(hist.iteration) - 1
    later = total - first["t"]
    chunk, ev = spent["chunk"] - first["chunk"], spent["evaluate"] - first["evaluate"]
    return {"body": body, "device": device_name(), "iterations": iterations, "eval_every": cfg.eval_every,
            "first_chunk_s": first["chunk"], "first_evaluations_s": first["evaluate"],
            "other_start_up_s": first["t"] - first["chunk"] - first["evaluate"], "to_first_validation_s": first["t"],
            "later_chunks": n, "per_chunk_train_s": chunk / n, "per_chunk_evaluations_s": ev / n,
            "per_chunk_host_s": (later - chunk - ev) / n, "total_s": total,
            "load_average_1min": os.getloadavg()[0], "affinity_cores": len(os.sched_getaffinity(0))}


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


_IMPORTS_PROBE = """
import json, time
t = [time.perf_counter()]
import numpy
t.append(time.perf_counter())
import ml_dtypes
t.append(time.perf_counter())
import jax
t.append(time.perf_counter())
jax.devices()
t.append(time.perf_counter())
import mbptt_mjx.learn.fit, mbptt_mjx.experiments.organism
t.append(time.perf_counter())
print(json.dumps({"numpy": t[1] - t[0], "ml_dtypes": t[2] - t[1], "jax": t[3] - t[2], "backend": t[4] - t[3],
                  "mbptt_mjx": t[5] - t[4], "versions": {"numpy": numpy.__version__,
                  "ml_dtypes": ml_dtypes.__version__, "jax": jax.__version__}}))
"""


def imports(repeats: int = 5) -> dict:
    """Seconds a fresh Python process spends importing numpy, then ml_dtypes, then jax, starting JAX's
    backend (`jax.devices()`) and importing the trainer (`mbptt_mjx.learn.fit`, the organism
    experiment), each measured inside `repeats` fresh processes (best and median of each step),
    with the versions imported: the start-up that every command and every time-to-target run pays
    before it computes anything. (ml_dtypes 0.7.0 takes about half a second to import, 0.6.0 a few
    milliseconds: the project's requirement keeps it below 0.7; docs/organism.md.)"""
    import json
    import statistics
    import subprocess
    import sys

    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", _IMPORTS_PROBE], check=True, capture_output=True, text=True)
        run = json.loads(out.stdout.strip().splitlines()[-1])
        run["process"] = time.perf_counter() - t0
        runs.append(run)
    steps = ("numpy", "ml_dtypes", "jax", "backend", "mbptt_mjx", "process")
    return {"device": device_name(), "versions": runs[0]["versions"], "repeats": repeats,
            "best_s": {k: min(r[k] for r in runs) for k in steps},
            "median_s": {k: statistics.median(r[k] for r in runs) for k in steps}}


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
