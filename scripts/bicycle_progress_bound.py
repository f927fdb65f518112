"""A kinematic estimate of the best progress ratio a bicycle can score in the goal task, against its lean.

The task's progress ratio is (d_0 - d_T) / (v T): the distance gained on the goal over the distance
ridden in T = 10 s. A rider that turns toward the goal at a steady lean phi follows a circle of radius
r = v^2 / (g tan phi) until it faces the goal, then rides straight at it. This script rides that path
(kinematics only: no dynamics, no time to lean in, so the real bicycle scores less) for goals
U(-goal_angle, goal_angle) degrees off the heading, and prints the mean ratio for each lean: what a
steady lean of phi degrees allows at that speed and goal distance (docs/bicycle_mjx.md, "Sharper turns"),
and the task's return over that ride: the distance gained less what the lean barrier (zero below 6
degrees) takes from every step spent leaning into the turn.

    python scripts/bicycle_progress_bound.py --out assets/bicycle/progress_bound.json
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from mbptt_mjx.commands.options import finite_float, list_type

G = 9.81  # m/s^2
CONTROL_STEP = 0.01  # s: the task's control period (1,000 steps in 10 s)
SECONDS = 10.0  # s: the task's ride


def ride(speed: float, goal_distance: float, lean_deg: float, goal_angle_deg: float = 90.0,
         seconds: float = 10.0, angles: int = 181, ds: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """The turn-then-straight path at `speed` (m/s) toward goals `goal_distance` m away and `angles`
    angles evenly spread over +-`goal_angle_deg`, turning at a steady lean of `lean_deg` degrees (path
    stepped every `ds` m): per goal, the progress ratio and the seconds spent turning (leaning)."""
    for name, value in (("speed", speed), ("goal_distance", goal_distance), ("seconds", seconds), ("ds", ds)):
        if not value > 0:
            raise ValueError(f"{name} must be positive, got {value!r}")
    if not 0 <= goal_angle_deg <= 180:
        raise ValueError(f"goal_angle_deg must be between 0 and 180 degrees, got {goal_angle_deg!r}")
    if not (isinstance(angles, int) and angles >= 1):
        raise ValueError(f"angles must be a positive integer, got {angles!r}")
    if not 0 < lean_deg < 90:
        raise ValueError(f"lean_deg must be between 0 and 90 degrees, got {lean_deg!r}")
    radius = speed ** 2 / (G * np.tan(np.radians(lean_deg)))
    alpha = np.radians(np.linspace(-goal_angle_deg, goal_angle_deg, angles))
    gx, gy = goal_distance * np.cos(alpha), goal_distance * np.sin(alpha)
    x = np.zeros_like(alpha)
    y = np.zeros_like(alpha)
    h = np.zeros_like(alpha)
    turning = np.zeros_like(alpha)
    ridden = speed * seconds
    for _ in range(int(round(ridden / ds))):
        bearing = np.angle(np.exp(1j * (np.arctan2(gy - y, gx - x) - h)))  # wrapped to (-pi, pi]
        turn = np.clip(bearing, -ds / radius, ds / radius)  # turn at most at the radius, never past the goal
        turning += np.where(np.abs(bearing) > ds / radius, ds / speed, 0.0)  # a full-radius step: leaning
        h = h + turn
        x, y = x + ds * np.cos(h), y + ds * np.sin(h)
    return (goal_distance - np.hypot(gx - x, gy - y)) / ridden, turning


def mean_progress_ratio(speed: float, goal_distance: float, lean_deg: float, goal_angle_deg: float = 90.0,
                        seconds: float = 10.0, angles: int = 181, ds: float = 0.01) -> float:
    """The mean progress ratio of :func:`ride`'s path (its arguments)."""
    return float(np.mean(ride(speed, goal_distance, lean_deg, goal_angle_deg, seconds, angles, ds)[0]))


def lean_penalty_per_step(lean_deg: float) -> float:
    """What the task's lean barrier takes from each control step's reward at a steady lean of
    `lean_deg` degrees: tanh(FBBF(|omega|, pi/15, 8)) (BicycleTaskConfig's defaults; zero below 6
    degrees, 0.004 at 9, 0.04 at 10), against a step's progress of v x 0.01 s at most."""
    from mbptt_mjx.tasks.bicycle import BicycleTaskConfig, fbbf

    c = BicycleTaskConfig()
    return float(np.tanh(fbbf(np.radians(lean_deg), c.omega_width, c.power)))


def speed_distance(text: str) -> tuple[float, float]:
    """One --cases entry, 'speed:distance' (m/s : m)."""
    parts = text.split(":")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected speed:distance, got {text!r}")
    return finite_float(parts[0]), finite_float(parts[1])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cases", default="2.78:30,5:54", type=list_type(speed_distance, "speed:distance pairs"),
                   help="comma-separated speed:goal_distance pairs (m/s : m); default: Randløv's 10 km/h with "
                        "the task's 30 m goal, and the benchmark bicycle's 5 m/s with the 54 m goal")
    p.add_argument("--leans", default="3,4,6,7,8,8.5,9,9.5,10,12", type=list_type(finite_float, "numbers"),
                   help="comma-separated steady leans (degrees); the task counts a bicycle past 12 (pi/15) as fallen")
    p.add_argument("--goal-angle", type=float, default=90.0, help="goals up to this many degrees off the heading")
    p.add_argument("--out", help="write the results as JSON (atomically)")
    args = p.parse_args(argv)
    cases, leans = args.cases, args.leans
    rows = []
    try:
        for speed, distance in cases:
            for lean in leans:
                ratios, turning = ride(speed, distance, lean, args.goal_angle, SECONDS)
                ratio, turning_s, per_step = float(np.mean(ratios)), float(np.mean(turning)), lean_penalty_per_step(lean)
                radius = speed ** 2 / (G * np.tan(np.radians(lean)))
                # the task's return over the ride: the distance gained less the lean barrier while turning
                penalty = per_step * turning_s / CONTROL_STEP
                rows.append({"speed": speed, "goal_distance": distance, "lean_deg": lean, "radius": radius,
                             "mean_progress_ratio": ratio, "mean_turning_s": turning_s,
                             "lean_penalty_per_step": per_step, "mean_return": ratio * speed * SECONDS - penalty})
                print(f"{speed:5.2f} m/s, goal {distance:4.0f} m, lean {lean:4.1f} deg (radius {radius:5.1f} m): "
                      f"mean progress ratio {ratio:.3f}, {turning_s:.2f} s turning, "
                      f"return {rows[-1]['mean_return']:.2f} (lean barrier {penalty:.2f})")
    except ValueError as e:
        p.error(str(e))
    if args.out:
        from mbptt_mjx.checkpoint import atomic_write_json

        atomic_write_json(args.out, {
            "command": "python scripts/bicycle_progress_bound.py " + " ".join(sys.argv[1:] if argv is None else argv),
            "goal_angle": args.goal_angle, "seconds": SECONDS, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
