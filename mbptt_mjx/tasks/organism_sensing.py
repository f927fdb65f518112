"""What an organism that only senses the food at its own position can score on POE.

The omniscient organism (:func:`~mbptt_mjx.tasks.organism.omniscient_return`,
25.21 in expectation) knows the pile from the start. An organism that senses
d(p) = z + exp(-|p - c|^2 / 8) only where it stands (the POE task) cannot: its
first reading d(p_0) is the same for every direction of the pile, so its first
move is blind, and it learns the direction only from readings taken after it
has moved. This module brackets the best such organism, in numpy, on the
thesis's task and kinematics (start at the origin, pile c ~ U[-4, 4]^2,
z ~ U[-0.5, 0.5], 30 steps of at most 0.2):

* upper bounds, by giving the organism more than it can sense:
  :func:`first_move_bound` lets the first move depend on |c| and z (more than
  d(p_0) tells) and then reveals the pile; :func:`second_move_bound` lets the
  second move also know |p_1 - c|, which fixes the pile up to its mirror
  image about the line of the first move, and reveals it after that.
  No sensing organism scores more in expectation. Both are integrals over
  the pile's distance and direction (a midpoint rule, whose error the same
  rule's omniscient organism shows: :func:`omniscient_expectation`),
  maximised over finite sets of moves. A finite set can only underestimate
  a maximum, so the sets must be fine enough: the second bound needs its
  first moves' directions a few degrees apart (at 15 degrees it came out
  0.005 low).

z adds the same 30 z to every policy's return, so the bounds leave it out and
add its expectation, 0. A lower bound is any trained policy's expected score
(25.21 minus its gap to the omniscient organism on the same episodes).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mbptt_mjx.tasks.organism import OrganismTaskConfig

_POE = OrganismTaskConfig()


@dataclasses.dataclass(frozen=True)
class SensingTask:
    """The POE task's constants (defaults: those of
    :class:`~mbptt_mjx.tasks.organism.OrganismTaskConfig`) and the analytic body's top speed."""

    horizon: int = _POE.horizon
    food_range: float = _POE.food_range
    food_z_range: float = _POE.food_z_range  # recorded with the results; z adds 30 z to every return, so no bound uses it
    length_scale: float = _POE.length_scale
    max_speed: float = 0.2  # PointMassBody's, the thesis's v_max

    def __post_init__(self):
        if self.horizon < 3:
            raise ValueError(f"horizon must be at least 3 steps for these bounds, got {self.horizon}")
        for name in ("food_range", "length_scale", "max_speed"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")


def bump(task: SensingTask, p: np.ndarray, c: np.ndarray) -> np.ndarray:
    """exp(-|p - c|^2 / 8): the density without z (p and c broadcast, last axis xy)."""
    return np.exp(-np.sum((p - c) ** 2, axis=-1) / task.length_scale)


class Tail:
    """tail(n, r): sum of exp(-r_k^2 / 8) over the next n moves of an organism
    that moves straight at the pile, at distance r, at full speed (r_k =
    max(r - 0.2 k, 0)): the omniscient organism's rewards without z. Tabulated
    per n on a fine grid of r and interpolated (error below 1e-7)."""

    def __init__(self, task: SensingTask, r_max: float = 12.0, step: float = 2e-4):
        self.task = task
        self.r = np.arange(0.0, r_max + step, step)
        k = np.arange(1, task.horizon + 1)
        left = np.maximum(self.r[:, None] - task.max_speed * k[None, :], 0.0)
        self.table = np.cumsum(np.exp(-left**2 / task.length_scale), axis=1)  # [r, n - 1]

    def __call__(self, n: int, r: np.ndarray) -> np.ndarray:
        return np.interp(r, self.r, self.table[:, n - 1])


def _polar_grid(task: SensingTask, radii: int, angles: int):
    """Midpoints in r over (0, r sqrt 2) and in the angle over [0, 2 pi), with the
    weight of each (r, angle) cell under the uniform law of c on the square
    (cells outside the square weigh 0; the weights sum to 1)."""
    rmax = task.food_range * np.sqrt(2.0)
    dr, dphi = rmax / radii, 2 * np.pi / angles
    r = (np.arange(radii) + 0.5) * dr
    phi = (np.arange(angles) + 0.5) * dphi
    c = r[:, None, None] * np.stack([np.cos(phi), np.sin(phi)], -1)[None]  # [r, phi, 2]
    inside = np.all(np.abs(c) <= task.food_range, axis=-1)
    w = inside * (r[:, None] * dr * dphi) / (2 * task.food_range) ** 2
    return r, c, w / w.sum()


def _moves(speeds, degrees) -> np.ndarray:
    """The candidate moves: standing still, and every speed along every angle (degrees)."""
    th = np.radians(np.asarray(degrees, float))
    ring = np.asarray(speeds, float)[:, None, None] * np.stack([np.cos(th), np.sin(th)], -1)[None]
    return np.concatenate([np.zeros((1, 2)), ring.reshape(-1, 2)])


def omniscient_expectation(task: SensingTask = SensingTask(), radii: int = 400, angles: int = 720) -> float:
    """The omniscient organism's expected return by the same integral as the bounds
    (a check of the integral: 25.21, as :func:`~mbptt_mjx.tasks.organism.expected_omniscient_return`)."""
    r, c, w = _polar_grid(task, radii, angles)
    return float(np.sum(w * Tail(task)(task.horizon, np.linalg.norm(c, axis=-1))))


def first_move_bound(task: SensingTask = SensingTask(), radii: int = 400, angles: int = 720,
                     speeds=np.linspace(0.02, 0.2, 10), degrees=np.arange(0, 46)) -> dict:
    """Upper bound: the first move chosen knowing |c| and z (d(p_0) is a function of
    them), then the pile revealed. Per distance r the best move from the
    candidates (standing still, `speeds` x `degrees` in [0, 45]: the law of c
    given r is symmetric under the square's eight symmetries, so other angles
    repeat these) maximises the mean over c's direction of
    bump(p_1) + tail(L - 1, |p_1 - c|). The finite candidate set can only
    underestimate the maximum; here standing still is best at every distance, and
    halving both grid steps of the defaults (speeds 0.01 apart, angles 0.5 degrees)
    leaves the bound unchanged."""
    tail = Tail(task)
    r, c, w = _polar_grid(task, radii, angles)
    a0 = _moves(speeds, degrees)  # [A, 2]
    per_r, best = [], []
    for i in range(len(r)):
        ci, wi = c[i], w[i]
        if wi.sum() == 0:
            per_r.append(0.0), best.append(a0[0])
            continue
        p1 = a0[:, None, :]  # [A, 1, 2]
        v = bump(task, p1, ci[None]) + tail(task.horizon - 1, np.linalg.norm(p1 - ci[None], axis=-1))
        mean = v @ wi  # [A]: sum over directions, weighted
        j = int(np.argmax(mean))
        per_r.append(mean[j]), best.append(a0[j])
    bound = float(np.sum(per_r))
    best = np.asarray(best)
    return {"bound": bound, "r": r.tolist(), "best_speed": np.linalg.norm(best, axis=-1).tolist(),
            "candidates": int(len(a0))}


def second_move_bound(task: SensingTask = SensingTask(), radii: int = 160, angles: int = 360,
                      first_speeds=(0.05, 0.1, 0.2), first_degrees=np.arange(0, 46, 5),
                      second_speeds=(0.1, 0.2), second_degrees=np.arange(0, 360, 2)) -> dict:
    """Upper bound: the first move chosen knowing |c| and z; the second knowing
    also |p_1 - c| (d(p_1) is a function of it), which leaves c and its mirror
    image c' about the line of the first move (the law of c gives each the same
    weight, when c' lies in the square); then the pile revealed. Per r: the
    best first move of the mean over c's direction of the best second move of
    the mean over {c, c'} of bump(p_1) + bump(p_2) + tail(L - 2, |p_2 - c|).
    Standing still first (no information) is a candidate too: then the second
    move is chosen, like the first, on |c| alone."""
    tail = Tail(task)
    r, c, w = _polar_grid(task, radii, angles)
    a0s = _moves(first_speeds, first_degrees)
    a1s = _moves(second_speeds, second_degrees)  # [B, 2]
    per_r, best_first = [], []
    for i in range(len(r)):
        ci, wi = c[i], w[i]  # [P, 2], [P]
        if wi.sum() == 0:
            per_r.append(0.0), best_first.append(0.0)
            continue
        values = []
        for a0 in a0s:
            s = np.linalg.norm(a0)
            if s == 0:  # no information: the second move is chosen on |c| alone
                p2 = a1s[:, None, :]  # [B, 1, 2]
                v = bump(task, np.zeros(2), ci) + bump(task, p2, ci[None]) \
                    + tail(task.horizon - 2, np.linalg.norm(p2 - ci[None], axis=-1))  # [B, P]
                values.append(float(np.max(v @ wi)))
                continue
            u = a0 / s
            mirror = 2 * (ci @ u)[:, None] * u[None] - ci  # [P, 2]
            both = np.stack([ci, mirror], 1)  # [P, 2 (c, c'), 2]
            m_in = np.all(np.abs(mirror) <= task.food_range, axis=-1) & (np.linalg.norm(mirror - ci, axis=-1) > 1e-12)
            weight = np.where(m_in[:, None], 0.5, np.array([[1.0, 0.0]]))  # [P, 2]: c alone where c' is not a pile
            p2 = a0 + a1s  # [B, 2]
            v = (bump(task, a0, both)[None] + bump(task, p2[:, None, None, :], both[None])
                 + tail(task.horizon - 2, np.linalg.norm(p2[:, None, None, :] - both[None], axis=-1)))  # [B, P, 2]
            pick = np.argmax(np.sum(v * weight[None], -1), axis=0)  # [P]: the best second move per pair
            got = v[pick, np.arange(len(ci)), 0]  # its value at the real c
            values.append(float(got @ wi))
        j = int(np.argmax(values))
        per_r.append(values[j]), best_first.append(float(np.linalg.norm(a0s[j])))
    return {"bound": float(np.sum(per_r)), "r": r.tolist(), "best_first_speed": best_first,
            "first_candidates": int(len(a0s)), "second_candidates": int(len(a1s))}
