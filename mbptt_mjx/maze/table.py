"""Table 3.2's tabular rows: train, freeze, evaluate, over trials and processes.

One *trial* of ``q-memory`` or ``q`` trains a fresh Q-table on one maze for
``episodes`` episodes (the exit rotating every episode) and evaluates the
frozen greedy policy: the accumulated steps to reach every exit once. One
trial of ``wall-follower`` trains one table on the cross maze for
``wall_iterations`` iterations of all its exits (the thesis: 20,000, i.e.
80,000 episodes) and evaluates it on every maze. Each cell reports the mean
and the standard error (sample std / sqrt(trials)) over trials.

Trials run in parallel processes; each has its own seed derived from
``(seed, maze, algorithm, trial)``, so results do not depend on the number
of processes.
"""

from __future__ import annotations

import math
import os
import sys
import zlib
import multiprocessing
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np

from .learn import ALGOS, DEFAULT_CONFIGS, Evaluation, QConfig, evaluate, train_tabular, train_wall_follower
from .mazes import MAZES, Maze
from .tour import optimal_tour

# Table 3.2 of the thesis (10 trials, 100k episodes): (mean, stderr).
THESIS: dict[str, dict[str, object]] = {
    "small_corridor": {"optimal": 4, "q-memory": (4.0, 0.0), "q": (501.0, 0.0), "wall-follower": (4.0, 0.0)},
    "long_corridor": {"optimal": 30, "q-memory": (30.4, 0.4), "q": (902.6, 64.93), "wall-follower": (221.0, 0.0)},
    "t_shaped": {"optimal": 16, "q-memory": (16.0, 0.0), "q": (703.6, 80.67), "wall-follower": (42.0, 0.0)},
    "cross": {"optimal": 32, "q-memory": (32.0, 0.0), "q": (1701.2, 81.32), "wall-follower": (32.0, 0.0)},
    "complex_looped": {
        "optimal": 232,
        "q-memory": (390.8, 124.9),
        "q": (1951.7, 48.3),
        "wall-follower": (1731.0, 0.0),
    },
}
WALL_ITERATIONS = 20_000

# Table 3.2's model-free rows (Stable-Baselines defaults, 10 trials, 100k episodes): (mean, stderr)
# per maze, per (algorithm, memory): memory "table" = the bits C[y, x, :] observed, "none" = position only.
THESIS_RL: dict[str, dict[tuple[str, str], tuple[float, float]]] = {
    "small_corridor": {("ppo", "table"): (77.22, 34.61), ("ppo", "none"): (600.8, 124.47),
                       ("a2c", "table"): (361.33, 72.94), ("a2c", "none"): (800.4, 81.48),
                       ("dqn", "table"): (445.88, 55.11), ("dqn", "none"): (47.2, 10.83)},
    "long_corridor": {("ppo", "table"): (215.0, 67.33), ("ppo", "none"): (1000.0, 0.0),
                      ("a2c", "table"): (786.44, 84.44), ("a2c", "none"): (1000.0, 0.0),
                      ("dqn", "table"): (1000.0, 0.0), ("dqn", "none"): (948.4, 35.07)},
    "t_shaped": {("ppo", "table"): (47.66, 8.51), ("ppo", "none"): (1000.0, 0.0),
                 ("a2c", "table"): (230.22, 105.02), ("a2c", "none"): (1000.0, 0.0),
                 ("dqn", "table"): (1000.0, 0.0), ("dqn", "none"): (738.4, 93.82)},
    "cross": {("ppo", "table"): (652.22, 162.91), ("ppo", "none"): (1352.6, 149.4),
              ("a2c", "table"): (1452.77, 49.97), ("a2c", "none"): (1452.2, 156.6),
              ("dqn", "table"): (1557.44, 55.32), ("dqn", "none"): (887.0, 75.32)},
    "complex_looped": {("ppo", "table"): (2000.0, 0.0), ("ppo", "none"): (2000.0, 0.0),
                       ("a2c", "table"): (1950.55, 49.44), ("a2c", "none"): (2000.0, 0.0),
                       ("dqn", "table"): (2000.0, 0.0), ("dqn", "none"): (1667.9, 77.10)},
}


def _seed(*parts: int) -> int:
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1)[0])


def _maze_id(maze: Maze) -> int:
    return zlib.crc32(maze.name.encode())


def run_trial(maze: Maze, algo: str, trial: int, *, episodes: int, wall_iterations: int = WALL_ITERATIONS,
              seed: int = 0, config: QConfig | None = None) -> Evaluation:
    """Trial number `trial` of `algo` on `maze`, with the very seeds :func:`run_table` gives it
    (`mbptt maze show --trial N` and the reproduce script draw routes with it)."""
    config = config or DEFAULT_CONFIGS[algo]
    if algo == "wall-follower":
        s, Q = _wall_policy(trial, wall_iterations, seed, config)
        return _wall_evaluation(maze, s, Q, config)
    s = _seed(seed, _maze_id(maze), ALGOS.index(algo), trial)
    Q = train_tabular(maze, algo == "q-memory", episodes, s, config)
    return evaluate(algo, maze, Q, seed=s, max_steps=config.max_steps)


def _wall_policy(trial: int, iterations: int, seed: int, config: QConfig):
    """(seed, Q) of a wall-follower trial: trained on the cross maze (4 exits) only."""
    s = _seed(seed, 0, ALGOS.index("wall-follower"), trial)
    return s, train_wall_follower(iterations * 4, s, config)


def _wall_evaluation(maze: Maze, s: int, Q: np.ndarray, config: QConfig) -> Evaluation:
    return evaluate("wall-follower", maze, Q, seed=_seed(s, _maze_id(maze)), max_steps=config.max_steps)


def _tabular_job(maze: Maze, algo: str, trial: int, episodes: int, seed: int, config: QConfig) -> list:
    ev = run_trial(maze, algo, trial, episodes=episodes, seed=seed, config=config)
    return [(maze.name, algo, trial, ev.total)]


def _wall_job(mazes: list[Maze], trial: int, iterations: int, seed: int, config: QConfig) -> list:
    s, Q = _wall_policy(trial, iterations, seed, config)
    return [(maze.name, "wall-follower", trial, _wall_evaluation(maze, s, Q, config).total) for maze in mazes]


def summarize(totals: list[float]) -> dict[str, float]:
    """Mean, standard error and count of per-trial accumulated steps."""
    n = len(totals)
    mean = float(np.mean(totals))
    stderr = float(np.std(totals, ddof=1) / math.sqrt(n)) if n > 1 else 0.0
    return {"mean": mean, "stderr": stderr, "trials": n}


def run_table(
    mazes: list[Maze] | None = None,
    algos: list[str] | None = None,
    trials: int = 10,
    episodes: int = 100_000,
    wall_iterations: int = WALL_ITERATIONS,
    seed: int = 0,
    processes: int | None = None,
    configs: dict[str, QConfig] | None = None,
    progress: bool = True,
) -> dict[str, dict[str, dict]]:
    """Run the table; returns ``{maze: {algo: {mean, stderr, trials, totals}}}``.

    ``configs`` maps an algorithm to its hyper-parameters; missing ones take
    ``DEFAULT_CONFIGS``.
    """
    configs = {**DEFAULT_CONFIGS, **(configs or {})}
    mazes = list(MAZES.values()) if mazes is None else list(mazes)
    algos = list(ALGOS) if algos is None else list(algos)
    for a in algos:
        if a not in ALGOS:
            raise ValueError(f"unknown algorithm {a!r}; expected one of {', '.join(ALGOS)}")
    jobs = []  # (cost estimate, fn, args)
    for algo in algos:
        if algo == "wall-follower":
            jobs += [(wall_iterations * 4, _wall_job, (mazes, t, wall_iterations, seed, configs[algo])) for t in range(trials)]
            continue
        for maze in mazes:
            cost = episodes * maze.open_cells * (3 if algo == "q" else 1)
            jobs += [(cost, _tabular_job, (maze, algo, t, episodes, seed, configs[algo])) for t in range(trials)]
    jobs.sort(key=lambda j: -j[0])  # longest first balances the pool
    processes = processes or os.cpu_count() or 1
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc="maze table", unit="trial", file=sys.stderr)
    rows = []
    if processes == 1:
        for _, fn, args in jobs:
            rows += fn(*args)
            if bar:
                bar.update()
    else:
        # "spawn", not fork: a process that has JAX loaded (tests, notebooks) is
        # multithreaded, and forking it can deadlock.
        with ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = [pool.submit(fn, *args) for _, fn, args in jobs]
            for fut in as_completed(futures):
                rows += fut.result()
                if bar:
                    bar.update()
    if bar:
        bar.close()
    result: dict[str, dict[str, dict]] = {}
    for maze in mazes:
        result[maze.name] = {}
        for algo in algos:
            totals = [tot for (m, a, t, tot) in sorted(rows, key=lambda r: r[2]) if m == maze.name and a == algo]
            result[maze.name][algo] = {**summarize(totals), "totals": totals}
    return result


def _fmt(mean: float, stderr: float) -> str:
    return f"{mean:.1f} ± {stderr:.1f}"


def markdown_table(result: dict[str, dict[str, dict]], trials: int, episodes: int) -> str:
    """Our numbers beside the thesis's table 3.2, as a markdown table."""
    algos = list(next(iter(result.values())).keys()) if result else []
    head = ["maze", "optimal tour (ours)", "thesis A*"]
    for a in algos:
        head += [f"{a} (ours)", f"{a} (thesis)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, per_algo in result.items():
        thesis = THESIS.get(name, {})
        row = [name, str(optimal_tour(MAZES[name]) if name in MAZES else "?"), str(thesis.get("optimal", "-"))]
        for a in algos:
            r = per_algo[a]
            row.append(_fmt(r["mean"], r["stderr"]))
            t = thesis.get(a)
            row.append(_fmt(*t) if t else "-")
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    lines.append(
        f"Accumulated steps to reach every exit once with the frozen greedy policy; mean ± standard error "
        f"over {trials} trials of {episodes} training episodes (wall follower: trained on the cross maze)."
    )
    return "\n".join(lines)
