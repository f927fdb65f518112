"""`mbptt bicycle ...`: simulate, train and evaluate the Randløv bicycle."""

from __future__ import annotations

import argparse

from mbptt_mjx.cli import CLIError
from mbptt_mjx.commands import common

def _penalty_list(text: str) -> tuple[str, ...]:
    from mbptt_mjx.tasks.bicycle import PENALTIES

    if text.strip().lower() in ("", "none"):
        return ()
    names = tuple(p.strip() for p in text.split(",") if p.strip())
    bad = [p for p in names if p not in PENALTIES]
    if bad:
        raise argparse.ArgumentTypeError(
            f"unknown penalty {bad[0]!r}; give a comma-separated subset of {','.join(PENALTIES)} or 'none'")
    return names


def _angle(text: str) -> float:
    v = common.finite_float(text)
    if not 0 <= v <= 180:
        raise argparse.ArgumentTypeError(f"expected an angle between 0 and 180 degrees, got {v}")
    return v


def register(sub: argparse._SubParsersAction) -> None:
    from mbptt_mjx.experiments.bicycle import BODIES

    p = sub.add_parser("bicycle", help="the Randløv bicycle (thesis ch. 4.3, appendix 2)",
                       description="Balance the Randløv & Alstrøm (1998) bicycle and ride it to a goal by BPTT.")
    bsub = p.add_subparsers(dest="command", metavar="{simulate,train,eval,compare,whipple}")
    bsub.required = True
    fmt = common.HelpFormatter

    s = bsub.add_parser("simulate", formatter_class=fmt, help="open-loop ride with constant torque and lean",
                        description="Open-loop ride of the original model (no omega clip, no noise) from the "
                                    "upright start: back tyre (0, 0), front tyre (0, l), heading +y.")
    add_body_option(s)
    add_speed_option(s)
    s.add_argument("--torque", type=common.finite_float, default=0.0, help="T, handlebar torque (N m), applied as given")
    s.add_argument("--lean", type=common.finite_float, default=0.0, help="d, centre-of-mass displacement (m), as given")
    s.add_argument("--steps", type=common.positive_int, required=True, help="N, steps of 0.01 s")
    s.add_argument("--omega0", type=common.finite_float, default=0.0, help="initial roll angle (rad)")
    s.add_argument("--wheelbase", choices=["always", "branch"], default="always",
                   help="wheelbase correction every step, or only past 0.01 m drift (the code's branch)")
    s.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    s.set_defaults(func=cmd_simulate)

    t = bsub.add_parser("train", formatter_class=fmt, help="train by BPTT (several seeds at once)",
                        description="Train the thesis's bicycle actor by BPTT. Writes DIR/metrics.json and checkpoints.")
    add_task_options(t)
    t.add_argument("--truncate", type=common.positive_int, help="truncated-BPTT window in steps (divides --steps)")
    common.add_train_options(t, default_out="runs/bicycle")
    t.set_defaults(func=cmd_train)

    e = bsub.add_parser("eval", formatter_class=fmt, help="evaluate a checkpoint on fresh rides",
                        description="Evaluate a checkpoint on N rides drawn from --seed (starts and goals from the "
                                    "training task's distribution unless overridden).")
    e.add_argument("checkpoint", help="checkpoint file, or run folder (its newest intact checkpoint)")
    e.add_argument("--episodes", type=common.episodes_type(100_000, "rides"), default=100,
                   help="rides per seed (at most 100,000: one batch in memory)")
    e.add_argument("--seed", type=common.seed, default=1, help="seed of the evaluation sample")
    e.add_argument("--goal-distance", type=common.positive_float, help="m (default: the training task's)")
    e.add_argument("--goal-radius", type=common.positive_float, help="m, reached within this radius (default 1)")
    e.add_argument("--goal-angle", type=_angle, help="degrees off the initial heading (default: the training task's)")
    e.add_argument("--steps", type=common.positive_int, help="steps per ride (default: the training horizon)")
    e.add_argument("--lean-noise", type=common.nonneg_float, help="m, uniform noise on d (default: the training task's)")
    e.add_argument("--body", choices=BODIES, help="refuse the checkpoint unless it was trained on this body")
    e.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    e.set_defaults(func=cmd_eval)

    c = bsub.add_parser("compare", formatter_class=fmt, help="the analytic against the MJX (randlov) bicycle",
                        description="Ride the analytic Randløv model and the MJCF bicycle with Randløv's parameters "
                                    "on MJX (mjx-randlov) from the same start under the same open-loop inputs "
                                    "(three cases: a constant torque, a constant lean, an initial roll) and, with "
                                    "--checkpoint, under the same trained controller; print how they differ and "
                                    "plot roll, steer and paths.")
    c.add_argument("--torque", type=common.finite_float, default=0.1, help="T of the torque case (N m)")
    c.add_argument("--lean", type=common.finite_float, default=0.01, help="d of the lean case (m)")
    c.add_argument("--omega0", type=common.finite_float, default=0.02, help="initial roll of the roll case (rad)")
    c.add_argument("--steps", type=common.positive_int, default=300, help="steps of 0.01 s per open-loop ride")
    c.add_argument("--checkpoint", help="also ride both bodies with this bicycle checkpoint's controller "
                                        "(its first seed; a file or run folder)")
    c.add_argument("--controlled-steps", type=common.positive_int, default=1000,
                   help="steps of the controlled ride")
    c.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    c.add_argument("--out", metavar="DIR", help="write compare.json and compare.png there")
    c.set_defaults(func=cmd_compare)

    w = bsub.add_parser("whipple", formatter_class=fmt, help="the MuJoCo benchmark bicycle against the Whipple benchmark",
                        description="Eigenvalues against speed (0.5-10 m/s, steps of 0.1) and the weave and capsize "
                                    "speeds of the Meijaard et al. (2007) linear benchmark ('reference') and of the "
                                    "MuJoCo 'benchmark' bicycle linearised about upright rolling ('mujoco'; "
                                    "docs/bicycle_mjx.md). A few seconds on one CPU core.")
    w.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    w.add_argument("--out", metavar="DIR", help="folder: write whipple.json and whipple.png (the paper's eigenvalue figure) there")
    w.set_defaults(func=cmd_whipple)


def add_body_option(p: argparse.ArgumentParser) -> None:
    from mbptt_mjx.experiments.bicycle import BODIES

    p.add_argument("--body", "--model", dest="body", choices=BODIES, default="analytic",
                   help="bicycle body: the Randløv equations (analytic) or the MJCF bicycle on MJX with "
                        "Randløv's or the Whipple benchmark's parameters (--model is accepted as an alias)")


def add_speed_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--speed", type=common.positive_float, metavar="M/S",
                   help="MJX bodies: the forward speed the rear drive holds, in m/s (default: the parameter set's: "
                        "10 km/h for mjx-randlov, 5 m/s for mjx-benchmark; 2.78 rides mjx-benchmark at Randløv's "
                        "10 km/h, below its self-stable window)")


def add_task_options(p: argparse.ArgumentParser) -> None:
    from mbptt_mjx.experiments.bicycle import BicycleConfig
    from mbptt_mjx.tasks.bicycle import BicycleTaskConfig

    task = BicycleTaskConfig()
    g = p.add_argument_group("experiment")
    add_body_option(g)
    common.add_field_options(g, BicycleTaskConfig, ("reward",))
    g.add_argument("--penalties", type=_penalty_list, default=task.penalties,
                   help="barrier penalties switched on: comma-separated subset of theta,omega,psi, or none")
    common.add_field_options(g, BicycleTaskConfig, ("tanh", "terminate", "clip_omega", "randomise_start",
                                                    "goal_distance", "goal_angle", "goal_radius", "lean_noise"),
                             types={"goal_angle": _angle})
    g.add_argument("--steps", type=common.positive_int, default=task.horizon, help="steps per training ride (0.01 s each)")
    g.add_argument("--contact-timeconst", type=common.positive_float, metavar="S",
                   help="MJX bodies: the tyre contacts' time constant in s (default: the stiffest, 0.01 s; 0.02, "
                        "MuJoCo's default, keeps the gradient of long rides bounded: docs/bicycle_mjx.md)")
    add_speed_option(g)
    common.add_field_options(g, BicycleConfig, ("memory", "memory_nodes"), types={"memory_nodes": common.nonneg_int})


def experiment_config(args: argparse.Namespace):
    from mbptt_mjx.experiments.bicycle import BicycleConfig
    from mbptt_mjx.tasks.bicycle import BicycleTaskConfig

    try:
        task = BicycleTaskConfig(
            reward=args.reward, penalties=args.penalties, tanh=args.tanh, terminate=args.terminate,
            clip_omega=args.clip_omega, randomise_start=args.randomise_start, goal_distance=args.goal_distance,
            goal_angle=args.goal_angle, goal_radius=args.goal_radius, horizon=args.steps,
            lean_noise=args.lean_noise,
        )
        return BicycleConfig(body=args.body, task=task, contact_timeconst=args.contact_timeconst, speed=args.speed,
                             memory=args.memory, memory_nodes=args.memory_nodes)
    except ValueError as e:
        raise CLIError(str(e)) from None


def cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from mbptt_mjx.bodies import randlov as phys
    from mbptt_mjx.experiments.bicycle import make_body, open_loop, task_params

    params = phys.BicycleParams()
    if args.body == "analytic" and args.speed is not None:
        raise CLIError(f"--speed {args.speed:g}: the analytic body rides at Randløv's 10 km/h; the forward speed is "
                       f"an option of the MJX bodies")
    if args.body == "analytic":  # the original model: no omega clip
        body = phys.RandlovBody(params, wheelbase=args.wheelbase, clip_omega=False)
    elif args.wheelbase != "always":
        raise CLIError(f"--wheelbase {args.wheelbase} is an option of the analytic body's kinematics; "
                       f"the {args.body} body has none")
    else:
        try:
            body = make_body(args.body, speed=args.speed)
        except ValueError as e:
            raise CLIError(str(e)) from None
    try:
        s0 = phys.initial_state(task_params(body, params), omega=args.omega0)
        traj = open_loop(body, s0, args.torque, args.lean, args.steps)
    except ValueError as e:
        raise CLIError(str(e)) from None
    names = {"omega": "omega", "omega_dot": "omega_dot", "theta": "theta", "theta_dot": "theta_dot",
             "x_f": "xf", "y_f": "yf", "x_b": "xb", "y_b": "yb", "psi": "psi"}
    out = {k: np.asarray(getattr(traj, f)).tolist() for k, f in names.items()}
    out["fallen_at"] = phys.fallen_at(out["omega"])
    out.update(body=args.body, model=args.body, torque=args.torque, lean=args.lean, steps=args.steps, dt=float(params.dt),
               speed=float(task_params(body, params).v))
    if args.json:
        common.emit_json(out)
    else:
        fa = out["fallen_at"]
        print(f"{args.body}, {args.steps} steps, T={args.torque} N m, d={args.lean} m: "
              + (f"fallen (|omega| > pi/15) after {fa} steps" if fa is not None else "never fallen")
              + f"; final omega {out['omega'][-1]:.4f} rad, theta {out['theta'][-1]:.4f} rad, "
                f"front tyre ({out['x_f'][-1]:.3f}, {out['y_f'][-1]:.3f}) m, psi {out['psi'][-1]:.4f} rad")
    return 0


def rebuild(meta: dict, expect_body: str | tuple[str, ...] | None = None, **task_changes):
    import dataclasses

    from mbptt_mjx.experiments.bicycle import BicycleConfig, make_env

    if meta.get("experiment") != "bicycle":
        raise CLIError(f"this checkpoint is a {meta.get('experiment')!r} run, not a bicycle run")
    exp = BicycleConfig.from_json(meta["config"])
    wanted = (expect_body,) if isinstance(expect_body, str) else expect_body
    if wanted and exp.body not in wanted:
        raise CLIError(f"this checkpoint was trained on the {exp.body} body, not on {' or '.join(wanted)}")
    if task_changes:
        try:
            exp = dataclasses.replace(exp, task=dataclasses.replace(exp.task, **task_changes))
        except ValueError as e:
            raise CLIError(str(e)) from None
    return common.make_train(make_env(exp), exp.actor, common.train_config_from_meta(meta), devices=1)


def cmd_train(args: argparse.Namespace) -> int:
    import dataclasses

    from mbptt_mjx.experiments.bicycle import BicycleConfig, check_rides, default_train_config, make_env

    common.start_compile_cache(args)
    # every setting is checked (and the model built) before the run folder is touched
    common.init_distributed(args)
    exp = experiment_config(args)
    cfg = common.train_config(args, default_train_config(exp))
    if args.truncate is not None:
        if exp.task.horizon % args.truncate:
            raise CLIError(f"--truncate {args.truncate} must divide --steps {exp.task.horizon}")
        cfg = dataclasses.replace(cfg, truncate=args.truncate)
    seeds = common.train_seeds(args)
    try:
        env = make_env(exp)
    except ValueError as e:  # a body setting out of range (the contact time constant)
        raise CLIError(str(e)) from None
    try:  # seeds are vmapped: every seed's batch, validation and monitor rides are stepped at once
        for what, n in (("--batch-size", cfg.batch_size), ("--val-episodes", cfg.val_episodes),
                        ("the divergence guard's monitor set", cfg.monitor_episodes if cfg.rollback else 0)):
            check_rides(env.body, len(seeds) * n, f"{what} {n} x {len(seeds)} seeds")
    except ValueError as e:
        raise CLIError(str(e)) from None
    train = common.make_train(env, exp.actor, cfg, devices=args.devices)
    start, meta = common.start_params(args, rebuild, exp.actor, {"experiment": "bicycle", "config": exp.to_json()})
    tk = exp.task
    with common.run_folder(args.out, resume=args.resume) as out:
        meta = common.resume_meta(out, args, meta, train, seeds,
                                  normalise=lambda c: BicycleConfig.from_json(c).to_json())
        common.log(f"training {exp.body} bicycle, reward {tk.reward}, penalties {','.join(tk.penalties) or 'none'}, "
                   f"tanh {tk.tanh}, terminate {tk.terminate}, seeds {seeds}, {cfg.iterations} iterations "
                   f"x {cfg.batch_size} rides x {tk.horizon} steps -> {out}")
        ts, hist, metrics = common.fit_run(train, seeds, out, meta, resume=args.resume,
                                           progress=not args.no_progress, precompile=args.precompile, start=start)
    common.log(f"final validation return {metrics['final_validation_reward']:.3f} "
               f"(per seed {[round(x, 3) for x in metrics['per_seed_final_validation_reward']]})")
    if args.json:
        common.emit_json({k: v for k, v in metrics.items() if k != "config"})
    return 0


def evaluate_checkpoint(train, ts, episodes: int, seed: int, steps: int | None = None) -> dict:
    """Outcome fractions over every seed's `episodes` rides drawn from `seed`."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from mbptt_mjx.experiments.bicycle import evaluate, max_rides, summarise

    keys = jax.random.split(jax.random.key(seed), episodes)
    k = jax.tree_util.tree_leaves(ts.params)[0].shape[0]
    # every seed's rides in one call or, where the body limits the rides per call (an MJX body on the CPU),
    # in equal chunks of at most that many rides over all seeds, the last chunk padded: the same rides
    limit = max_rides(train.env.body)
    per = episodes if limit is None else max(1, limit // k)
    chunks = -(-episodes // per)
    size = -(-episodes // chunks)
    padded = jnp.concatenate([keys, keys[: size * chunks - episodes]])
    fn = jax.jit(jax.vmap(lambda p, ks: evaluate(train.env, train.policy, p, ks, steps), in_axes=(0, None)))
    parts = [jax.tree_util.tree_map(np.asarray, fn(ts.params, padded[j * size:(j + 1) * size])) for j in range(chunks)]
    outcomes = {n: np.concatenate([q[n] for q in parts], axis=1)[:, :episodes] for n in parts[0]}  # each (K, N)
    result = summarise(outcomes)
    result["episodes"] = episodes
    result["per_seed"] = [summarise({n: v[i] for n, v in outcomes.items()}) for i in range(k)]
    return result


def cmd_eval(args: argparse.Namespace) -> int:
    changes = {}
    if args.goal_distance is not None:
        changes["goal_distance"] = args.goal_distance
    if args.goal_radius is not None:
        changes["goal_radius"] = args.goal_radius
    if args.goal_angle is not None:
        changes["goal_angle"] = args.goal_angle
    if args.steps is not None:
        changes["horizon"] = args.steps
    if args.lean_noise is not None:
        changes["lean_noise"] = args.lean_noise
    train, ts, meta = common.load_checkpoint(args.checkpoint,
                                             lambda m: rebuild(m, expect_body=args.body, **changes))
    tk = train.env.cfg
    result = evaluate_checkpoint(train, ts, args.episodes, args.seed, tk.horizon)
    result.update(iteration=meta["iteration"], seed=args.seed, steps=tk.horizon, goal_distance=tk.goal_distance,
                  goal_angle=tk.goal_angle, goal_radius=tk.goal_radius, lean_noise=tk.lean_noise,
                  body=train.env.body.name, speed=float(train.env.params.v))
    if args.json:
        common.emit_json(result)
    else:
        print(f"{args.episodes} rides x {len(result['per_seed'])} seeds, {tk.horizon} steps, goal "
              f"{tk.goal_distance:g} m up to {tk.goal_angle:g} deg off (radius {tk.goal_radius:g} m): "
              f"balanced {result['balanced_fraction']:.3f}, progress ratio {result['mean_progress_ratio']:.3f}, "
              f"reached {result['goal_reached_fraction']:.3f}")
    return 0



def cmd_compare(args: argparse.Namespace) -> int:
    from pathlib import Path

    import jax
    import numpy as np

    from mbptt_mjx.bodies import randlov as phys
    from mbptt_mjx.experiments import bicycle as B
    from mbptt_mjx.learn.train import unstack

    ckpt_parts = None
    if args.checkpoint:  # checked before anything is simulated
        ckpt_parts = common.load_checkpoint(args.checkpoint, lambda m: rebuild(m, expect_body=B.COMPARE_BODIES))
        try:
            configs = B.compare_configs(B.BicycleConfig.from_json(ckpt_parts[2]["config"]))
        except ValueError as e:
            raise CLIError(str(e)) from None
    params = phys.BicycleParams()
    dt = float(params.dt)
    bodies = {"analytic": phys.RandlovBody(params, clip_omega=False), "mujoco": B.make_body("mjx-randlov")}
    cases = {"torque": (args.torque, 0.0, 0.0), "lean": (0.0, args.lean, 0.0), "roll": (0.0, 0.0, args.omega0)}
    rides, result = {}, {"bodies": {"analytic": "analytic", "mujoco": "mjx-randlov"}, "dt": dt, "cases": {}}
    for case, (torque, lean, omega0) in cases.items():
        start = phys.initial_state(params, omega=omega0)
        rides[case] = {k: B.open_loop(b, start, torque, lean, args.steps) for k, b in bodies.items()}
        result["cases"][case] = {"torque": torque, "lean": lean, "omega0": omega0, "steps": args.steps,
                                 **B.ride_metrics(rides[case]["analytic"], rides[case]["mujoco"], dt)}
    if ckpt_parts is not None:
        train, ts, meta = ckpt_parts
        exp = B.BicycleConfig.from_json(meta["config"])
        key = jax.random.key(args.controlled_steps)
        bike, goal = train.env.sample_start(key)
        one = unstack(ts.params, 0)
        ctl = {label: B.controlled_ride(B.make_env(cfg), train.policy, one, bike, goal, args.controlled_steps)
               for label, cfg in configs.items()}
        rides["controller"] = ctl
        result["cases"]["controller"] = {"checkpoint": str(args.checkpoint), "trained_on": exp.body,
                                         "steps": args.controlled_steps, "goal": np.asarray(goal).tolist(),
                                         **B.ride_metrics(ctl["analytic"], ctl["mujoco"], dt)}
    for case, r in result["cases"].items():
        for k in ("time_to_fall_s", "rms_roll_difference_rad", "max_path_deviation_m"):
            result.setdefault(k, {})[case] = r[k]
    if args.out:
        from mbptt_mjx.checkpoint import atomic_write_json
        from mbptt_mjx.figures import bicycle_compare_png

        d = Path(args.out)
        atomic_write_json(d / "compare.json", result)
        bicycle_compare_png(d / "compare.png", rides, dt,
                            title="analytic Randløv model (solid) against the MJCF bicycle on MJX (dashed)")
        common.log(f"wrote {d / 'compare.json'} and {d / 'compare.png'}")
    if args.json:
        common.emit_json(result)
    else:
        for case, r in result["cases"].items():
            tf = r["time_to_fall_s"]
            print(f"{case:10s} fell after: analytic {tf['analytic']} s, mujoco {tf['mujoco']} s; "
                  f"RMS roll difference {r['rms_roll_difference_rad']:.4f} rad, "
                  f"largest path deviation {r['max_path_deviation_m']:.3f} m (over {r['compared_steps']} steps)")
    return 0


def cmd_whipple(args: argparse.Namespace) -> int:
    from pathlib import Path

    import numpy as np

    from mbptt_mjx.bodies import bicycle_linear, whipple

    ref = bicycle_linear.reference_sweep()
    try:
        mj = bicycle_linear.benchmark_sweep()
    except RuntimeError as e:
        raise CLIError(f"linearising the MuJoCo benchmark bicycle failed: {e}") from None
    r5 = np.array([complex(*z) for z in ref["eigenvalues"]["5.0"]])
    m5 = np.array([complex(*z) for z in mj["eigenvalues"]["5.0"]])

    def diff(key):
        return None if mj[key] is None or ref[key] is None else mj[key] - ref[key]

    out = {"reference": ref, "mujoco": mj,
           "comparison": {"weave_speed_error": diff("weave_speed"), "capsize_speed_error": diff("capsize_speed"),
                          "eigenvalue_relative_error_5": [float(abs(a - b) / abs(b)) for a, b in zip(m5, r5)],
                          "eigenvalue_part_relative_error_5": [
                              [float(a.real / b.real - 1), float(a.imag / b.imag - 1) if b.imag else None]
                              for a, b in zip(m5, r5)]},
           "published": {"weave_speed": whipple.PUBLISHED_WEAVE_SPEED, "capsize_speed": whipple.PUBLISHED_CAPSIZE_SPEED},
           "model": "benchmark"}
    if args.out:
        from mbptt_mjx.checkpoint import atomic_write_bytes
        from mbptt_mjx.figures import whipple_eigenvalues_png
        import json

        d = Path(args.out)
        atomic_write_bytes(d / "whipple.json", (json.dumps(out, indent=1) + "\n").encode())
        whipple_eigenvalues_png(d / "whipple.png", ref, mj)
        common.log(f"wrote {d / 'whipple.json'} and {d / 'whipple.png'}")
    if args.json:
        common.emit_json(out)
    else:
        c = out["comparison"]

        def fmt(x):
            return "not found" if x is None else f"{x:.4f} m/s"

        print(f"weave speed:   reference {fmt(ref['weave_speed'])}, MuJoCo {fmt(mj['weave_speed'])}")
        print(f"capsize speed: reference {fmt(ref['capsize_speed'])}, MuJoCo {fmt(mj['capsize_speed'])}")
        print("eigenvalues at 5 m/s: reference " + ", ".join(f"{z:.4f}" for z in r5))
        print("                      MuJoCo    " + ", ".join(f"{z:.4f}" for z in m5))
        print("relative errors |mujoco - reference| / |reference|: "
              + ", ".join(f"{x:.2%}" for x in c["eigenvalue_relative_error_5"]))
    return 0
