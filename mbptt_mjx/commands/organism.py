"""`mbptt organism ...`: train, evaluate and plot the food-seeking organism."""

from __future__ import annotations

import argparse
from pathlib import Path

from mbptt_mjx.cli import CLIError
from mbptt_mjx.commands import common

def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("organism", help="the food-seeking organism (thesis ch. 4.2, 5, 6)",
                       description="The food-seeking organism: BPTT with memory cells inside the env step.")
    osub = p.add_subparsers(dest="command", metavar="{train,eval,plot}")
    osub.required = True

    t = osub.add_parser("train", help="train by BPTT (several seeds at once)",
                        description="Train the organism by BPTT. Writes DIR/metrics.json, checkpoints and figures.",
                        formatter_class=common.HelpFormatter)
    from mbptt_mjx.experiments.organism import OrganismConfig
    from mbptt_mjx.tasks.organism import OrganismTaskConfig

    g = t.add_argument_group("experiment")
    common.add_field_options(g, OrganismConfig, ("body",))
    common.add_field_options(g, OrganismTaskConfig, ("task",))
    common.add_field_options(g, OrganismConfig, ("memory", "memory_nodes", "gate_bias"),
                             types={"memory_nodes": common.nonneg_int})
    g.add_argument("--hidden", type=common.positive_int, default=20, help="width of the actor's tanh hidden layer")
    g.add_argument("--shortcuts", action=argparse.BooleanOptionalAction, default=True,
                   help="dense shortcut connections (the output layer also sees the inputs); "
                        "--no-shortcuts is the thesis's plain MLP")
    common.add_field_options(g, OrganismTaskConfig, ("sensor_gain",))
    g.add_argument("--steps", "--horizon", dest="steps", type=common.positive_int, default=OrganismTaskConfig().horizon,
                   help="L, control steps per episode (--horizon is accepted as an alias)")
    g.add_argument("--no-sensor", action="store_true", help="ablation: the actor does not see the food sensor")
    g.add_argument("--sees-xy", action="store_true", help="the actor also sees its position (x, y) (eq. 5.1)")
    common.add_train_options(t, default_out="runs/organism")
    t.add_argument("--no-figures", action="store_true", help="skip the PNG figures (no matplotlib needed)")
    t.set_defaults(func=cmd_train)

    e = osub.add_parser("eval", help="evaluate a checkpoint on a fresh sample of episodes",
                        description="Evaluate every seed of a checkpoint on N fresh episodes drawn from --seed. "
                        "Beside the sample's mean return it reports the mean without what the piles' "
                        "heights add to every policy's return (horizon x z per episode, expectation 0): "
                        "the keys ending in _height_adjusted, an estimate of the expected return with "
                        "less of the sample's luck in it.",
                        formatter_class=common.HelpFormatter)
    e.add_argument("checkpoint", help="checkpoint file, or run folder (its newest intact checkpoint)")
    e.add_argument("--episodes", type=common.episodes_type(1_000_000), default=10_000,
                   help="episodes per seed (at most 1,000,000: one batch in memory)")
    e.add_argument("--seed", type=common.seed, default=1, help="seed of the evaluation sample")
    e.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    e.set_defaults(func=cmd_eval)

    pl = osub.add_parser("plot", help="learning curve and top-down trajectories of a run",
                         formatter_class=common.HelpFormatter)
    pl.add_argument("checkpoint", help="checkpoint file, or run folder")
    pl.add_argument("--episodes", type=common.episodes_type(1000, "trajectories"), default=8,
                    help="trajectories to draw (at most 1000)")
    pl.add_argument("--seed", type=common.seed, default=3, help="seed of the drawn episodes")
    pl.add_argument("--out", help="folder for the PNGs (default: the run folder)")
    pl.set_defaults(func=cmd_plot)


def experiment_config(args: argparse.Namespace):
    from mbptt_mjx.experiments.organism import OrganismConfig
    from mbptt_mjx.tasks.organism import OrganismTaskConfig
    from mbptt_mjx.policy import ActorConfig

    try:
        task = OrganismTaskConfig(
            task=args.task, horizon=args.steps,
            sensor=False if args.no_sensor else None,
            sees_xy=True if args.sees_xy else None, sensor_gain=args.sensor_gain,
        )
        return OrganismConfig(body=args.body, task=task, memory=args.memory,
                              memory_nodes=args.memory_nodes, gate_bias=args.gate_bias, actor=ActorConfig(hidden=(args.hidden,), shortcuts=args.shortcuts))
    except ValueError as e:
        raise CLIError(str(e)) from None


def rebuild(meta: dict):
    from mbptt_mjx.experiments.organism import OrganismConfig, make_env

    if meta.get("experiment") != "organism":
        raise CLIError(f"this checkpoint is a {meta.get('experiment')!r} run, not an organism run")
    exp = OrganismConfig.from_json(meta["config"])
    return common.make_train(make_env(exp), exp.actor, common.train_config_from_meta(meta), devices=1)


def cmd_train(args: argparse.Namespace) -> int:
    from mbptt_mjx.experiments.organism import OrganismConfig, default_train_config, make_env
    from mbptt_mjx.tasks.organism import stand_still_return

    common.start_compile_cache(args)
    # every setting is checked (and the model built) before the run folder is touched
    exp = experiment_config(args)
    cfg = common.train_config(args, default_train_config(exp))
    seeds = common.train_seeds(args)
    common.init_distributed(args)
    train = common.make_train(make_env(exp), exp.actor, cfg, devices=args.devices)
    start, meta = common.start_params(args, rebuild, exp.actor, {"experiment": "organism", "config": exp.to_json()})
    with common.run_folder(args.out, resume=args.resume) as out:
        meta = common.resume_meta(out, args, meta, train, seeds,
                                  normalise=lambda c: OrganismConfig.from_json(c).to_json())
        common.log(f"training {exp.body} organism, task {exp.task.task}, memory {exp.memory} "
                   f"(m={exp.memory_nodes}), seeds {seeds}, {cfg.iterations} iterations -> {out}")
        ts, hist, metrics = common.fit_run(train, seeds, out, meta, resume=args.resume,
                                           progress=not args.no_progress, precompile=args.precompile, start=start)
        if not args.no_figures:
            try:
                write_figures(train, ts, hist, exp, out)
            except OSError as e:
                raise CLIError(f"could not write the figures into {str(out)!r} ({e.strerror or e}); "
                               "the checkpoints and metrics.json are written") from None
    common.log(f"final validation reward {metrics['final_validation_reward']:.3f} "
               f"(per seed {[round(x, 3) for x in metrics['per_seed_final_validation_reward']]})")
    still = stand_still_return(exp.task)
    low = [s for s, r in zip(seeds, metrics["per_seed_final_validation_reward"]) if r < still]
    if low:
        common.log(f"warning: seed(s) {low} ended below the stand-still score {still:.3f} (an organism that never "
                   "moves does better): the training diverged or did not learn; try a smaller --lr")
    if args.json:
        common.emit_json({k: v for k, v in metrics.items() if k != "config"})
    return 0


def evaluate(train, ts, episodes: int, seed: int) -> dict:
    """Per-seed mean returns on `episodes` fresh episodes drawn from `seed`."""
    import jax
    import numpy as np

    from mbptt_mjx.tasks.organism import food_height_returns, omniscient_returns

    states = train.draw(jax.random.key(seed), episodes)
    rets = np.asarray(jax.jit(jax.vmap(lambda p: train.returns(p, states)[0]))(ts.params))  # (K, N)
    bound = np.asarray(omniscient_returns(train.env, states))
    # What the piles' heights add to every policy's return on this sample (horizon x z per
    # episode, whatever the organism does): the sample's mean height is luck common to every
    # policy, so subtracting it (its expectation is 0) estimates the expected return with less noise.
    height = np.asarray(food_height_returns(train.env, states))

    def stats(r: np.ndarray, suffix: str = "") -> dict:
        return {f"mean_reward{suffix}": float(r.mean()),
                f"per_seed{suffix}": [float(x) for x in r.mean(axis=1)],
                f"per_seed_stderr{suffix}": [float(x) for x in r.std(axis=1, ddof=1) / np.sqrt(episodes)],
                # average over seeds first: the sample noise of the mean
                f"stderr{suffix}": float(r.mean(axis=0).std(ddof=1) / np.sqrt(episodes))}

    return {
        **stats(rets),
        "episodes": episodes,
        "seed": seed,
        # the omniscient organism on the same episodes: no policy can score above it
        "omniscient_mean": float(bound.mean()),
        "fraction_of_omniscient": float(rets.mean() / bound.mean()),
        "food_height_return_mean": float(height.mean()),
        **stats(rets - height, "_height_adjusted"),
    }


def cmd_eval(args: argparse.Namespace) -> int:
    train, ts, meta = common.load_checkpoint(args.checkpoint, rebuild)
    result = evaluate(train, ts, args.episodes, args.seed)
    result["iteration"] = meta["iteration"]
    if args.json:
        common.emit_json(result)
    else:
        print(f"mean reward {result['mean_reward']:.3f} +- {result['stderr']:.3f} (stderr) over "
              f"{args.episodes} episodes x {len(result['per_seed'])} seeds; per seed "
              f"{[round(x, 3) for x in result['per_seed']]}")
        if result["food_height_return_mean"]:
            print(f"the sample's pile heights add {result['food_height_return_mean']:+.3f} to every policy's mean; "
                  f"without them {result['mean_reward_height_adjusted']:.3f} +- "
                  f"{result['stderr_height_adjusted']:.3f} (stderr), per seed "
                  f"{[round(x, 3) for x in result['per_seed_height_adjusted']]}")
    return 0


def trajectories(train, params, episodes: int, seed: int):
    """(positions (n, T+1, 2), food xy (n, 2)) of one seed's params."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from mbptt_mjx.learn.rollout import rollout

    env = train.env
    states = train.draw(jax.random.key(seed), episodes)

    def one(s):
        _, traj = rollout(env, train.policy, params, s, train.horizon, record=True)
        path = jax.vmap(env.position)(traj.state)
        return jnp.concatenate([env.position(s)[None], path])

    paths = np.asarray(jax.jit(jax.vmap(one))(states))
    return paths, np.asarray(states.task.xy)


def write_figures(train, ts, hist, exp, out: Path, episodes: int = 8, seed: int = 3) -> list[Path]:
    from mbptt_mjx import figures
    from mbptt_mjx.learn.train import unstack
    from mbptt_mjx.tasks.organism import expected_omniscient_return, stand_still_return

    name = f"{exp.body} body, {exp.task.task} task, memory {exp.memory}"
    bound = expected_omniscient_return(train.env)
    hl = {f"omniscient bound {bound:.2f}": bound}
    if exp.task.task == "poe":
        hl["stand still 10.73"] = stand_still_return(exp.task)
    files = [figures.learning_curve_png(out / "learning_curve.png", {exp.memory: (hist.iteration, hist.validation_reward)},
                                      title=f"Organism: {name}", hlines=hl)]
    best = int(max(range(len(hist.validation_reward[-1])), key=lambda i: hist.validation_reward[-1][i]))
    paths, foods = trajectories(train, unstack(ts.params, best), episodes, seed)
    files.append(figures.trajectories_png(out / "trajectories.png", paths, foods,
                                        title=f"{name} (seed index {best})"))
    return files


def cmd_plot(args: argparse.Namespace) -> int:
    from mbptt_mjx.experiments.organism import OrganismConfig
    from mbptt_mjx.learn.fit import History

    train, ts, meta = common.load_checkpoint(args.checkpoint, rebuild)
    out = Path(args.out) if args.out else Path(args.checkpoint if Path(args.checkpoint).is_dir() else Path(args.checkpoint).parent.parent)
    common.prepare_out_dir(out)
    try:
        hist = History(**meta["history"])
    except (KeyError, TypeError) as e:
        raise CLIError(f"checkpoint {args.checkpoint!r} has no usable history ({type(e).__name__}: {e})") from None
    try:
        files = write_figures(train, ts, hist, OrganismConfig.from_json(meta["config"]), out,
                              episodes=args.episodes, seed=args.seed)
    except OSError as e:
        raise CLIError(f"could not write the figures into {str(out)!r} ({e.strerror or e})") from None
    for f in files:
        print(f)
    return 0
