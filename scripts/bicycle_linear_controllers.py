#!/usr/bin/env python
"""Grid of linear roll/steer controllers on a bicycle body: can the task's observations balance it?

Each controller steers into the fall through a steering servo, in the task's
observation units (obs = [tanh(10 omega), tanh(omega_dot), tanh(theta / (pi/4)),
tanh(theta_dot), sin, cos of the goal angle]):

    T = kp (a omega + b omega_dot - theta) - kd theta_dot    (torque output a0 = T / 2; each tanh linearised)

for every (kp, a, b, kd) of the grid (KP, A, B, KD below, or --kp/--a/--b/--kd), with no lean (d = 0) and no goal
steering. With --goal-leans g1,g2,... each also steers toward the goal by
leaning into the turn, omega_ref = -g sin(psi_g) in place of 0 (a weight on
the observation sin(psi_g): `experiments.bicycle.linear_gains`). Each is
ridden from the same randomised starts (`--randomise-start`: theta, omega ~
N(0, 1 deg)) for `--steps` control steps; the output lists, per controller,
the fraction of rides that never rolled past pi/15, their mean upright steps
and their mean progress ratio toward the goal. A reference for training
(docs/bicycle_mjx.md): what a four- or five-gain controller does, with no
learning.

    python scripts/bicycle_linear_controllers.py --body mjx-randlov --out assets/bicycle/linear_controllers_mjx-randlov.json
    python scripts/bicycle_linear_controllers.py --body mjx-randlov --contact-timeconst 0.02 \
        --goal-leans 0.02,0.025,0.03 --out assets/bicycle/linear_goal_controllers_mjx-randlov.json

With --write-checkpoint DIR it rides nothing and writes a run folder whose actor
is one such controller (--gains kp,a,b,kd[,goal_lean]), a start for BPTT:

    python scripts/bicycle_linear_controllers.py --body mjx-randlov --contact-timeconst 0.02 \
        --gains 10,2.5,0.3,1,0.025 --write-checkpoint runs/linear_randlov
    mbptt bicycle train --body mjx-randlov --contact-timeconst 0.02 --init-from runs/linear_randlov ...
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time

from mbptt_mjx.commands.options import finite_float, list_type
from mbptt_mjx.tasks.bicycle import BicycleTaskConfig

KP = (2.0, 5.0, 10.0)  # N m per rad of steering error (T = 2 a0)
A = (1.5, 2.5, 4.0)  # steer wanted per rad of roll
B = (0.0, 0.3, 1.0)  # steer wanted per rad/s of roll rate
KD = (0.1, 0.3, 1.0)  # N m per rad/s of steering rate
GAIN_NAMES = ("kp", "a", "b", "kd", "goal_lean")


def write_checkpoint(out: str, body: str, gains: list[float], contact_timeconst: float | None = None,
                     goal_distance: float = BicycleTaskConfig.goal_distance, speed: float | None = None) -> None:
    """A run folder `out` holding one checkpoint (iteration 0, seed 0) of a bicycle run on `body` whose actor
    is the linear controller `gains` = (kp, a, b, kd[, goal_lean]) (`experiments.bicycle.linear_gains`,
    `linear_controller_params`)."""
    from pathlib import Path

    from mbptt_mjx.experiments.bicycle import (BicycleConfig, default_train_config, linear_controller_params,
                                               linear_gains, make_env)
    from mbptt_mjx.learn.fit import History, save_checkpoint
    from mbptt_mjx.learn.train import make_train, start_from

    if Path(out).exists() and any(Path(out).iterdir()):
        raise FileExistsError(f"{out} exists and is not empty: choose a new folder")
    exp = BicycleConfig(body=body, contact_timeconst=contact_timeconst, speed=speed,
                        task=BicycleTaskConfig(goal_distance=goal_distance))
    env = make_env(exp)
    cfg = default_train_config(exp)
    train = make_train(env, exp.actor, cfg, devices=1)
    ts = start_from(train.optimizer, train.init([0]), linear_controller_params(exp, env, linear_gains(*gains)))
    meta = {"experiment": "bicycle", "config": exp.to_json(), "linear_controller": dict(zip(GAIN_NAMES, gains))}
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
    p.add_argument("--goal-leans", default="", type=list_type(finite_float, "numbers (rad)", empty=True),
                   help="comma-separated goal leans g (rad): each grid controller also leans into the turn toward "
                        "the goal, omega_ref = -g sin(psi_g), once per g (the grid grows by that factor); default: "
                        "no goal term")
    p.add_argument("--goal-distance", type=float, default=BicycleTaskConfig.goal_distance,
                   help="m from the front tyre to the goal (the task's default: 30; mjx-benchmark rides at 5 m/s, "
                        "so its 10 s rides are 50 m and a 30 m goal caps the progress ratio at 0.6: use 54)")
    p.add_argument("--gains", default="2,2.5,0.3,0.3", type=list_type(finite_float, "numbers"),
                   help="--write-checkpoint: the controller's kp,a,b,kd, or kp,a,b,kd,goal_lean")
    for name, default, what in (("kp", KP, "N m per rad of steering error"), ("a", A, "steer per rad of roll"),
                                 ("b", B, "steer per rad/s of roll rate"), ("kd", KD, "N m per rad/s of steering rate")):
        p.add_argument(f"--{name}", default=",".join(f"{x:g}" for x in default), type=list_type(finite_float, "numbers"),
                       help=f"the grid's {name} values ({what}), comma-separated (default: %(default)s; "
                            f"--write-checkpoint takes --gains instead)")
    p.add_argument("--contact-timeconst", type=float,
                   help="the MJX body's tyre contact time constant (s): the grid's rides, or, with "
                        "--write-checkpoint, the one recorded with the run")
    p.add_argument("--speed", type=float,
                   help="the MJX body's forward speed (m/s; default: the parameter set's): the grid's rides, or, "
                        "with --write-checkpoint, the one recorded with the run")
    args = p.parse_args(argv)
    if args.rides <= 0 or args.steps <= 0:
        p.error(f"--rides and --steps must be positive, got {args.rides} and {args.steps}")
    goal_leans, axes = args.goal_leans, {name: getattr(args, name) for name in ("kp", "a", "b", "kd")}
    if args.write_checkpoint:
        gains = args.gains
        if len(gains) not in (4, 5):
            p.error(f"--gains must be four numbers kp,a,b,kd or five kp,a,b,kd,goal_lean, got {len(gains)}: {gains}")
        try:
            write_checkpoint(args.write_checkpoint, args.body, gains, args.contact_timeconst, args.goal_distance,
                             args.speed)
        except (ValueError, FileExistsError) as e:
            p.error(str(e))
        print(f"wrote {args.write_checkpoint}: the linear controller {dict(zip(GAIN_NAMES, gains))} on {args.body}")
        return 0

    import jax
    import jax.numpy as jnp
    import numpy as np

    from mbptt_mjx.experiments.bicycle import BODIES, BicycleConfig, evaluate, linear_gains, make_env
    if args.body not in BODIES:
        p.error(f"unknown body {args.body!r}; choose one of {', '.join(BODIES)}")
    try:
        env = make_env(BicycleConfig(body=args.body, task=BicycleTaskConfig(randomise_start=True,
                                                                            goal_distance=args.goal_distance),
                                     contact_timeconst=args.contact_timeconst, speed=args.speed))
    except ValueError as e:
        p.error(str(e))
    grid = list(itertools.product(axes["kp"], axes["a"], axes["b"], axes["kd"], goal_leans or [None]))
    # each controller's weights on the first five observations (experiments.bicycle.linear_gains; without a
    # goal lean the fifth, on sin(psi_g), is 0)
    w = np.array([(linear_gains(*g) + [0.0])[:5] for g in grid], np.float32)

    def policy(g, obs):
        return jnp.stack([g @ obs[:5], 0.0 * obs[0]])

    keys = jax.random.split(jax.random.key(0), args.rides)
    # one controller at a time (lax.map): the CPU backend hangs on more than 512 MJX rides per call
    ride_all = jax.jit(lambda ws: jax.lax.map(lambda g: evaluate(env, policy, g, keys, args.steps), ws))
    t0 = time.perf_counter()
    out = jax.block_until_ready(ride_all(jnp.asarray(w)))
    wall = time.perf_counter() - t0
    balanced = np.asarray(out["balanced"]).mean(axis=1)
    upright = np.asarray(out["upright_steps"]).mean(axis=1)
    progress = np.asarray(out["progress_ratio"]).mean(axis=1)
    rows = [{**dict(zip(GAIN_NAMES, g)), "weights": w[i].tolist(), "balanced_fraction": float(balanced[i]),
             "mean_upright_steps": float(upright[i]), "mean_progress_ratio": float(progress[i])}
            for i, g in enumerate(grid)]
    # the balancing controllers first; among them, with goal leans, those that get closest to the goal
    second = "mean_progress_ratio" if goal_leans else "mean_upright_steps"
    rows.sort(key=lambda r: (-r["balanced_fraction"], -r[second]))
    for r in rows[:10]:
        goal = "" if r["goal_lean"] is None else f" goal_lean {r['goal_lean']:.3f}"
        print(f"kp {r['kp']:5.1f} a {r['a']:4.1f} b {r['b']:4.1f} kd {r['kd']:4.1f}{goal}: balanced "
              f"{r['balanced_fraction']:.3f}, upright {r['mean_upright_steps']:.0f} steps, progress "
              f"{r['mean_progress_ratio']:.3f}")
    full = sum(r["balanced_fraction"] == 1.0 for r in rows)
    print(f"{full} of {len(rows)} controllers balance all {args.rides} rides ({wall:.0f} s)")
    if args.out:
        import os

        from mbptt_mjx.checkpoint import atomic_write_json
        from mbptt_mjx.commands.common import machine_info

        atomic_write_json(args.out, {
            "command": "python scripts/bicycle_linear_controllers.py " + " ".join(sys.argv[1:] if argv is None else argv),
            "body": args.body, "rides": args.rides, "steps": args.steps, "start": "randomise_start (seed 0)",
            "contact_timeconst": args.contact_timeconst, "speed": args.speed, "goal_leans": goal_leans,
            "goal_distance": args.goal_distance,
            "machine": {**machine_info(), "load_average_1min": os.getloadavg()[0]}, "wall_s": wall,
            "controllers_balancing_every_ride": full, "controllers": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
