"""Timing of the full tabular table 3.2 (for ``scripts/bench.py --only maze``)."""

from __future__ import annotations

import os
import platform
import time
from dataclasses import asdict

from .learn import DEFAULT_CONFIGS
from .table import WALL_ITERATIONS, run_table


def bench_table(trials: int = 10, episodes: int = 100_000, processes: int | None = None) -> dict:
    """Run the full table (5 mazes x 3 methods) and time it; returns a JSON-able dict.

    ``processes`` defaults to the CPU count; trials run in parallel processes.
    """
    procs = processes or os.cpu_count() or 1
    t0 = time.perf_counter()
    result = run_table(trials=trials, episodes=episodes, processes=procs, progress=False)
    wall = time.perf_counter() - t0
    return {
        "name": "maze_table",
        "wall_s": round(wall, 2),
        "trials": trials,
        "episodes": episodes,
        "wall_iterations": WALL_ITERATIONS,
        "configs": {a: asdict(c) for a, c in DEFAULT_CONFIGS.items()},
        "processes": procs,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "machine": platform.machine(),
        "results": result,
    }
