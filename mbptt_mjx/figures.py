"""Figures: learning curves with 95% bands over seeds, top-down trajectories.

matplotlib with the Agg backend (no display needed); every function draws on
an Axes it is given or returns a saved Figure path.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

def t95(dof: int) -> float:
    """Two-sided 95% Student-t quantile for `dof` degrees of freedom (scipy.stats.t)."""
    from scipy.stats import t

    return float(t.ppf(0.975, dof)) if dof > 0 else float("nan")


def mean_ci95(values: np.ndarray, axis: int = -1) -> tuple[np.ndarray, np.ndarray]:
    """Mean and 95% confidence half-width (Student t over seeds) along `axis`."""
    v = np.asarray(values, float)
    n = v.shape[axis]
    mean = v.mean(axis=axis)
    if n < 2:
        return mean, np.zeros_like(mean)
    return mean, t95(n - 1) * v.std(axis=axis, ddof=1) / math.sqrt(n)


def figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_curve(ax, iterations: Sequence[int], values, label: str, color=None) -> None:
    """values: [point][seed]. Draws the mean and a 95% band over seeds."""
    v = np.asarray(values, float)
    mean, half = mean_ci95(v, axis=1)
    line, = ax.plot(iterations, mean, label=f"{label} (n={v.shape[1]})", color=color)
    ax.fill_between(iterations, mean - half, mean + half, alpha=0.25, color=line.get_color(), lw=0)


def save(fig, path: str | Path) -> Path:
    from mbptt_mjx.checkpoint import atomic_write_bytes
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    figure().close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return Path(path)


def learning_curve_png(path: str | Path, curves: dict[str, tuple[Sequence[int], list]], *,
                       title: str, ylabel: str = "validation reward",
                       hlines: dict[str, float] | None = None) -> Path:
    plt = figure()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for label, (its, vals) in curves.items():
        plot_curve(ax, its, vals, label)
    for label, y in (hlines or {}).items():
        ax.axhline(y, ls="--", lw=1, color="gray")
        ax.annotate(label, (ax.get_xlim()[0], y), fontsize=8, color="gray", va="bottom")
    ax.set_xlabel("iteration")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, path)


def trajectories_png(path: str | Path, paths: np.ndarray, foods: np.ndarray | None, *, title: str,
                     lim: float = 6.0) -> Path:
    """Top-down organism paths with arrows (figs 4.4, 5.5).

    paths: (n, T+1, 2) positions; foods: (n, 2) food positions or None.
    """
    plt = figure()
    n = len(paths)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.2 * rows), squeeze=False)
    for i, ax in enumerate(axes.flat):
        if i >= n:
            ax.axis("off")
            continue
        p = paths[i]
        if foods is not None:
            g = np.linspace(-lim, lim, 121)
            X, Y = np.meshgrid(g, g)
            D = np.exp(-((X - foods[i, 0]) ** 2 + (Y - foods[i, 1]) ** 2) / 8.0)
            ax.contourf(X, Y, D, levels=12, cmap="Greens", alpha=0.6)
            ax.plot(*foods[i], marker="*", color="darkgreen", ms=12)
        ax.plot(p[:, 0], p[:, 1], color="tab:red", lw=1)
        d = np.diff(p, axis=0)
        ax.quiver(p[:-1, 0], p[:-1, 1], d[:, 0], d[:, 1], angles="xy", scale_units="xy", scale=1,
                  color="tab:red", width=0.006)
        ax.plot(*p[0], "o", color="black", ms=4)
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
    fig.suptitle(title)
    return save(fig, path)


def _density(X: np.ndarray, Y: np.ndarray, food_xy, food_z: float = 0.0, length_scale: float = 8.0) -> np.ndarray:
    """The food density z_food + exp(-|p - p_food|^2 / L) on a grid (tasks.organism.food_density)."""
    return food_z + np.exp(-((X - food_xy[0]) ** 2 + (Y - food_xy[1]) ** 2) / length_scale)


def food_surface_3d_png(path: str | Path, paths: np.ndarray, food_xy=(0.0, 0.0), food_z: float = 0.0, *,
                        title: str, lim: float = 5.0, length_scale: float = 8.0) -> Path:
    """Fig. 4.1: the food density as a 3-D surface with trained paths lying on it
    (each starts at a circle and ends at an x). paths: (n, T+1, 2)."""
    plt = figure()
    fig = plt.figure(figsize=(7, 5.2))
    ax = fig.add_subplot(projection="3d", computed_zorder=False)  # the paths stay in front of the surface
    g = np.linspace(-lim, lim, 61)
    X, Y = np.meshgrid(g, g)
    Z = _density(X, Y, food_xy, food_z, length_scale)
    ax.plot_surface(X, Y, Z, cmap="Greens", alpha=0.45, linewidth=0, antialiased=True, rstride=2, cstride=2,
                    zorder=1)
    colors = plt.get_cmap("tab10")
    for i, p in enumerate(np.asarray(paths)):
        z = _density(p[:, 0], p[:, 1], food_xy, food_z, length_scale) + 0.01
        c = colors((i + 1) % 10)
        ax.plot(p[:, 0], p[:, 1], np.full(len(p), Z.min()), color=c, lw=0.8, ls="--", alpha=0.6, zorder=2)  # shadow
        ax.plot(p[:, 0], p[:, 1], z, color=c, lw=2.0, zorder=5)
        ax.scatter(*p[0], z[0], color=c, marker="o", s=22, zorder=6)
        ax.scatter(*p[-1], z[-1], color="black", marker="x", s=36, zorder=6)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("food density d(p)")
    ax.view_init(elev=32, azim=-60)
    ax.set_title(title, fontsize=10)
    return save(fig, path)


def _paths_panel(ax, paths: np.ndarray, foods: np.ndarray, lim: float) -> None:
    import matplotlib.pyplot as plt

    colors = plt.get_cmap("tab10")
    for i, (p, f) in enumerate(zip(paths, foods)):
        c = colors(i % 10)
        ax.plot(p[:, 0], p[:, 1], color=c, lw=1.1, marker=".", ms=2.5)
        ax.plot(*f, marker="X", color=c, ms=8, mec="black", mew=0.5, ls="none")
    ax.plot(0, 0, "o", color="black", ms=4)
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=7)


def poe_paths_zoom_png(path: str | Path, paths: np.ndarray, foods: np.ndarray, *, title: str,
                       lim: float = 5.0, zoom: float = 0.5) -> Path:
    """Fig. 5.5: POE paths from the common start (0, 0), each in its own colour with its
    food pile (X); (a) the whole arena, (b) the close-up [-zoom, zoom]^2 of the start
    (the exploration before the paths separate). paths: (n, T+1, 2); foods: (n, 2)."""
    plt = figure()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.8))
    _paths_panel(a, paths, foods, lim)
    a.set_title("(a) paths and food piles (X)", fontsize=9)
    _paths_panel(b, paths, foods, zoom)
    b.set_title(f"(b) close-up of the start, [-{zoom}, {zoom}]^2", fontsize=9)
    fig.suptitle(title, fontsize=10)
    return save(fig, path)


def paths_per_seed_png(path: str | Path, panels: list[tuple[str, np.ndarray, np.ndarray]], *, title: str,
                       lim: float = 5.0) -> Path:
    """Figs. 6.2-6.5: one top-down panel of POE paths (and their food piles) per trained
    seed of one memory cell. panels: [(label, paths (n, T+1, 2), foods (n, 2))]."""
    plt = figure()
    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 3.9), squeeze=False)
    for ax, (label, paths, foods) in zip(axes.flat, panels):
        _paths_panel(ax, paths, foods, lim)
        ax.set_title(label, fontsize=9)
    fig.suptitle(title, fontsize=10)
    return save(fig, path)


def whipple_eigenvalues_png(path: str | Path, reference: dict, mujoco: dict | None = None, *,
                            title: str = "Benchmark bicycle: eigenvalues against speed") -> Path:
    """The benchmark paper's eigenvalue figure: real parts (solid) and imaginary parts (dashed) against
    speed for the linear reference, the MuJoCo model's as markers, weave and capsize speeds marked.

    reference, mujoco: {"weave_speed", "capsize_speed", "eigenvalues": {"5.0": [[re, im], ...]}}.
    """
    plt = figure()
    fig, ax = plt.subplots(figsize=(7, 4.5))

    def arrays(res):
        keys = sorted(res["eigenvalues"], key=float)
        v = np.array([float(k) for k in keys])
        ev = np.array([[complex(*z) for z in res["eigenvalues"][k]] for k in keys])  # (speeds, 4)
        return v, ev

    v, ev = arrays(reference)
    for j in range(ev.shape[1]):
        ax.plot(v, ev[:, j].real, color="black", lw=1.2, label="reference: real part" if j == 0 else None)
    ax.plot(v, np.abs(ev.imag).max(axis=1), color="black", lw=1, ls="--", label="reference: |imaginary part|")
    if mujoco is not None:
        vm, em = arrays(mujoco)
        for j in range(em.shape[1]):
            ax.plot(vm, em[:, j].real, ls="none", marker="o", ms=2.5, color="tab:red",
                    label="MuJoCo model: real part" if j == 0 else None)
        ax.plot(vm, np.abs(em.imag).max(axis=1), ls="none", marker="x", ms=3, color="tab:blue",
                label="MuJoCo model: |imaginary part|")
    ax.set_ylim(-10, 10)
    for res, ls, who, y, va in ((reference, ":", "reference", 9.8, "top"), (mujoco, "-.", "MuJoCo", -9.8, "bottom")):
        if res is None:
            continue
        for key, name in (("weave_speed", "weave"), ("capsize_speed", "capsize")):
            if res.get(key) is not None:
                ax.axvline(res[key], color="gray", ls=ls, lw=0.8)
                ax.annotate(f"{who} {name} {res[key]:.3f}", (res[key], y), rotation=90, fontsize=7,
                            color="gray", va=va, ha="right" if who == "reference" else "left")
    ax.axhline(0, color="gray", lw=0.6)
    ax.set_xlim(v.min(), v.max())
    ax.set_xlabel("forward speed v (m/s)")
    ax.set_ylabel("eigenvalue (1/s)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    return save(fig, path)


def bicycle_compare_png(path: str | Path, cases: dict, dt: float, *, title: str) -> Path:
    """One row per case: roll, steer and front-tyre path of each body's ride.
    `cases`: name -> {body label: stacked BikeState-like object with omega, theta, xf, yf}."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(cases), 3, figsize=(13, 3.3 * len(cases)), squeeze=False)
    styles = {"analytic": dict(color="tab:blue"), "mujoco": dict(color="tab:orange", ls="--")}
    for row, (case, rides) in enumerate(cases.items()):
        for label, r in rides.items():
            t = np.arange(len(np.asarray(r.omega))) * dt
            kw = styles.get(label, {})
            axes[row, 0].plot(t, np.degrees(np.asarray(r.omega)), label=label, **kw)
            axes[row, 1].plot(t, np.degrees(np.asarray(r.theta)), label=label, **kw)
            axes[row, 2].plot(np.asarray(r.xf), np.asarray(r.yf), label=label, **kw)
        axes[row, 0].set_ylabel(f"{case}\nroll omega (deg)")
        axes[row, 1].set_ylabel("steer theta (deg)")
        axes[row, 2].set_ylabel("front tyre y (m)")
        axes[row, 2].set_aspect("equal", adjustable="datalim")
        for lim in (12, -12):
            axes[row, 0].axhline(lim, color="k", ls=":", lw=0.8)
    for ax in axes[-1, :2]:
        ax.set_xlabel("time (s)")
    axes[-1, 2].set_xlabel("front tyre x (m)")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return save(fig, path)
