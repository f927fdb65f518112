"""Routes over a maze, as text or as a figure like the thesis's fig. 3.3."""

from __future__ import annotations

from pathlib import Path

from .learn import Evaluation
from .mazes import Cell, Maze


def tour_path(ev: Evaluation) -> list[Cell]:
    """The route of the longest evaluation episode.

    A deterministic policy follows one route whatever the exit, so the episode
    that seeks the last-found exit contains the whole tour.
    """
    return max(ev.paths, key=len)


def render_text(maze: Maze, path: list[Cell]) -> str:
    """``#`` wall, ``.`` unvisited, ``*`` visited, ``S`` start, exits numbered 1..n."""
    visited = set(path)
    lines = []
    for y in range(maze.height):
        row = []
        for x in range(maze.width):
            c = (y, x)
            if c in maze.exits:
                row.append(str(maze.exits.index(c) + 1) if len(maze.exits) < 10 else "E")
            elif c == maze.start:
                row.append("S")
            elif maze.grid[y, x]:
                row.append("#")
            else:
                row.append("*" if c in visited else ".")
        lines.append("".join(row))
    return "\n".join(lines)


def save_figure(maze: Maze, path: list[Cell], out: str | Path, title: str = "") -> Path:
    """Write a PNG (or any matplotlib format) of ``path`` over ``maze``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    H, W = maze.height, maze.width
    fig, ax = plt.subplots(figsize=(max(3.0, 0.35 * W), max(3.0, 0.35 * H)))
    visited = set(path)
    for y in range(H):
        for x in range(W):
            if maze.grid[y, x]:
                ax.add_patch(Rectangle((x, y), 1, 1, facecolor="0.85", edgecolor="0.4", hatch="xx", lw=0.3))
            else:
                face = "#f4a6a6" if (y, x) in visited else "white"
                ax.add_patch(Rectangle((x, y), 1, 1, facecolor=face, edgecolor="0.8", lw=0.3))
    xs = [x + 0.5 for _, x in path]
    ys = [y + 0.5 for y, _ in path]
    ax.plot(xs, ys, color="#b00000", lw=1.5, alpha=0.8)
    sy, sx = maze.start
    ax.add_patch(Rectangle((sx + 0.15, sy + 0.15), 0.7, 0.7, facecolor="red", edgecolor="black", lw=0.8))
    for i, (ey, ex) in enumerate(maze.exits):
        ax.add_patch(Circle((ex + 0.5, ey + 0.5), 0.38, facecolor="gold", edgecolor="black", lw=0.8))
        ax.text(ex + 0.5, ey + 0.5, str(i + 1), ha="center", va="center", fontsize=7)
    ax.set_xlim(0, W)
    ax.set_ylim(H, 0)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        ax.set_title(title, fontsize=8)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=150)
    plt.close(fig)
    return out
