#!/usr/bin/env python
"""Grid of linear roll/steer controllers on a bicycle body: can the task's observations balance it?

Each controller steers into the fall through a steering servo, in the task's
observation units (obs = [tanh(10 omega), tanh(omega_dot), tanh(theta / (pi/4)),
tanh(theta_dot), sin, cos of the goal angle]):

    T / 2 = kp (a omega + b omega_dot - theta) - kd theta_dot    (linearised: a0 = T / 2)

for every (kp, a, b, kd) of the grid below, with no lean (d = 0) and no goal
steering. Each is ridden from the same randomised starts (`--randomise-start`:
theta, omega ~ N(0, 1 deg)) for `--steps` control steps; the output lists,
per controller, the fraction of rides that never rolled past pi/15 and their
mean upright steps. A reference for training (docs/bicycle_mjx.md): what a
four-gain controller does, with no learning.

    python scripts/bicycle_linear_controllers.py --body mjx-randlov --out assets/bicycle/linear_controllers_mjx-randlov.json
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time

KP = (2.0, 5.0, 10.0)  # N m per rad of steering error (T = 2 a0)
A = (1.5, 2.5, 4.0)  # steer wanted per rad of roll
B = (0.0, 0.3, 1.0)  # steer wanted per rad/s of roll rate
KD = (0.1, 0.3, 1.0)  # N m per rad/s of steering rate


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--body", default="mjx-randlov", help="bicycle body (analytic, mjx-randlov, mjx-benchmark)")
    p.add_argument("--rides", type=int, default=16, help="rides per controller (randomised starts, seed 0)")
    p.add_argument("--steps", type=int, default=1000, help="control steps per ride (0.01 s each)")
    p.add_argument("--out", help="write the results as JSON (atomically)")
    args = p.parse_args(argv)
    if args.rides <= 0 or args.steps <= 0:
        p.error(f"--rides and --steps must be positive, got {args.rides} and {args.steps}")

    import jax
    import jax.numpy as jnp
    import numpy as np

    from mbptt_mjx.experiments.bicycle import BODIES, BicycleConfig, evaluate, make_env
    from mbptt_mjx.tasks.bicycle import BicycleTaskConfig

    if args.body not in BODIES:
        p.error(f"unknown body {args.body!r}; choose one of {', '.join(BODIES)}")
    env = make_env(BicycleConfig(body=args.body, task=BicycleTaskConfig(randomise_start=True)))
    grid = list(itertools.product(KP, A, B, KD))
    # observation weights of each controller, small-signal: obs0 ~ 10 omega, obs1 ~ omega_dot, obs2 ~ 4 theta / pi
    w = np.array([[kp * a / 20.0, kp * b / 2.0, kp * np.pi / 8.0, kd / 2.0] for kp, a, b, kd in grid], np.float32)

    def policy(g, obs):
        return jnp.stack([g[0] * obs[0] + g[1] * obs[1] - g[2] * obs[2] - g[3] * obs[3], 0.0 * obs[0]])

    keys = jax.random.split(jax.random.key(0), args.rides)
    # one controller at a time (lax.map): the CPU backend hangs on more than 512 MJX rides per call
    ride_all = jax.jit(lambda ws: jax.lax.map(lambda g: evaluate(env, policy, g, keys, args.steps), ws))
    t0 = time.perf_counter()
    out = jax.block_until_ready(ride_all(jnp.asarray(w)))
    wall = time.perf_counter() - t0
    balanced = np.asarray(out["balanced"]).mean(axis=1)
    upright = np.asarray(out["upright_steps"]).mean(axis=1)
    rows = [{"kp": kp, "a": a, "b": b, "kd": kd, "weights": w[i].tolist(), "balanced_fraction": float(balanced[i]),
             "mean_upright_steps": float(upright[i])} for i, (kp, a, b, kd) in enumerate(grid)]
    rows.sort(key=lambda r: (-r["balanced_fraction"], -r["mean_upright_steps"]))
    for r in rows[:10]:
        print(f"kp {r['kp']:5.1f} a {r['a']:4.1f} b {r['b']:4.1f} kd {r['kd']:4.1f}: balanced "
              f"{r['balanced_fraction']:.3f}, upright {r['mean_upright_steps']:.0f} steps")
    full = sum(r["balanced_fraction"] == 1.0 for r in rows)
    print(f"{full} of {len(rows)} controllers balance all {args.rides} rides ({wall:.0f} s)")
    if args.out:
        import os

        from mbptt_mjx.checkpoint import atomic_write_json
        from mbptt_mjx.commands.common import machine_info

        atomic_write_json(args.out, {
            "command": "python scripts/bicycle_linear_controllers.py " + " ".join(sys.argv[1:] if argv is None else argv),
            "body": args.body, "rides": args.rides, "steps": args.steps, "start": "randomise_start (seed 0)",
            "machine": {**machine_info(), "load_average_1min": os.getloadavg()[0]}, "wall_s": wall,
            "controllers_balancing_every_ride": full, "controllers": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
