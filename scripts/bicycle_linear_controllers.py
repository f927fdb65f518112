#!/usr/bin/env python
"""Grid of linear roll/steer controllers on a bicycle body: can the task's observations balance it?

Each controller steers into the fall through a steering servo, in the task's
observation units (obs = [tanh(10 omega), tanh(omega_dot), tanh(theta / (pi/4)),
tanh(theta_dot), sin, cos of the goal angle]):

    T = kp (a omega + b omega_dot - theta) - kd theta_dot    (torque output a0 = T / 2; each tanh linearised)

for every (kp, a, b, kd) of the grid below, with no lean (d = 0) and no goal
steering. Each is ridden from the same randomised starts (`--randomise-start`:
theta, omega ~ N(0, 1 deg)) for `--steps` control steps; the output lists,
per controller, the fraction of rides that never rolled past pi/15 and their
mean upright steps. A reference for training (docs/bicycle_mjx.md): what a
four-gain controller does, with no learning.

    python scripts/bicycle_linear_controllers.py --body mjx-randlov --out assets/bicycle/linear_controllers_mjx-randlov.json

With --write-checkpoint DIR it rides nothing and writes a run folder whose actor
is one such controller (--gains), a start for BPTT:

    python scripts/bicycle_linear_controllers.py --body mjx-randlov --contact-timeconst 0.02 --write-checkpoint runs/linear_randlov
    mbptt bicycle train --body mjx-randlov --contact-timeconst 0.02 --init-from runs/linear_randlov ...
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


def write_checkpoint(out: str, body: str, gains: list[float], contact_timeconst: float | None = None) -> None:
    """A run folder `out` holding one checkpoint (iteration 0, seed 0) of a bicycle run on `body` whose actor
    is the linear controller `gains` = (kp, a, b, kd) (`experiments.bicycle.linear_controller_params`)."""
    from pathlib import Path

    from mbptt_mjx.experiments.bicycle import (BicycleConfig, default_train_config, linear_controller_params,
                                               linear_gains, make_env)
    from mbptt_mjx.learn.fit import History, save_checkpoint
    from mbptt_mjx.learn.train import make_train, start_from

    if Path(out).exists() and any(Path(out).iterdir()):
        raise FileExistsError(f"{out} exists and is not empty: choose a new folder")
    exp = BicycleConfig(body=body, contact_timeconst=contact_timeconst)
    env = make_env(exp)
    cfg = default_train_config(exp)
    train = make_train(env, exp.actor, cfg, devices=1)
    ts = start_from(train.optimizer, train.init([0]), linear_controller_params(exp, env, linear_gains(*gains)))
    meta = {"experiment": "bicycle", "config": exp.to_json(), "linear_controller": dict(zip(("kp", "a", "b", "kd"), gains))}
    Path(out).mkdir(parents=True, exist_ok=True)
    save_checkpoint(out, ts, None, History(), 0, [0], train, meta)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--body", default="mjx-randlov", help="bicycle body (analytic, mjx-randlov, mjx-benchmark)")
    p.add_argument("--rides", type=int, default=16, help="rides per controller (randomised starts, seed 0)")
    p.add_argument("--steps", type=int, default=1000, help="control steps per ride (0.01 s each)")
    p.add_argument("--out", help="write the results as JSON (atomically)")
    p.add_argument("--write-checkpoint", metavar="DIR",
                   help="ride no grid: write a run folder DIR whose checkpoint holds the controller --gains in the "
                        "thesis actor (a start for `mbptt bicycle train --init-from DIR`), and exit")
    p.add_argument("--gains", default="2,2.5,0.3,0.3", help="--write-checkpoint: the controller's kp,a,b,kd")
    p.add_argument("--contact-timeconst", type=float,
                   help="--write-checkpoint: the MJX body's tyre contact time constant (s) recorded with it")
    args = p.parse_args(argv)
    if args.rides <= 0 or args.steps <= 0:
        p.error(f"--rides and --steps must be positive, got {args.rides} and {args.steps}")
    if args.write_checkpoint:
        try:
            gains = [float(x) for x in args.gains.split(",")]
        except ValueError:
            gains = []
        if len(gains) != 4:
            p.error(f"--gains must be four numbers kp,a,b,kd, got {args.gains!r}")
        try:
            write_checkpoint(args.write_checkpoint, args.body, gains, args.contact_timeconst)
        except (ValueError, FileExistsError) as e:
            p.error(str(e))
        print(f"wrote {args.write_checkpoint}: the linear controller kp,a,b,kd = {gains} on {args.body}")
        return 0

    import jax
    import jax.numpy as jnp
    import numpy as np

    from mbptt_mjx.experiments.bicycle import BODIES, BicycleConfig, evaluate, linear_gains, make_env
    from mbptt_mjx.tasks.bicycle import BicycleTaskConfig

    if args.body not in BODIES:
        p.error(f"unknown body {args.body!r}; choose one of {', '.join(BODIES)}")
    env = make_env(BicycleConfig(body=args.body, task=BicycleTaskConfig(randomise_start=True)))
    grid = list(itertools.product(KP, A, B, KD))
    # each controller's weights on the first four observations (experiments.bicycle.linear_gains)
    w = np.array([linear_gains(kp, a, b, kd) for kp, a, b, kd in grid], np.float32)

    def policy(g, obs):
        return jnp.stack([g @ obs[:4], 0.0 * obs[0]])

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
