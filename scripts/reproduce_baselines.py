#!/usr/bin/env python
"""Model-free baselines (Stable-Baselines3) on our maze and organism, beside BPTT (issue 15).

Runs every baseline of RUNS with `mbptt_mjx.baselines.sb3.run_baseline` (the
engine of `mbptt baselines run`) and writes one result file per run under
assets/baselines/ (schema mbptt-baselines/1, written atomically; a run whose
file exists with the same config is skipped, so an interrupted script
resumes; a run stopped mid-way continues from its checkpoint, kept under
runs/baselines/ while it lasts, exactly where it was: `run_baseline`'s
`checkpoint`, rewritten after every evaluation). For the organism it also trains our BPTT on the same tasks
(`bptt_<task>.json`: validation return against environment steps and
wall-clock time, same validation set) and draws both on one plot
(`organism_<task>.png`: against environment steps and against training time).
The README's `baselines` table is generated from these files
(scripts/readme_tables.py).

The budgets are far below the thesis's (it trained the maze agents 100,000
episodes, up to 50M steps): this script fits a shared 2-core CPU, one thread
per run. The budgets are in RUNS.

    taskset -c 1 python scripts/reproduce_baselines.py [--only maze|organism] [--algos a,b] [--dry-run] [--long]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mbptt_mjx.baselines.config import ALGOS as ENV_ALGOS, BaselineConfig  # noqa: E402
from mbptt_mjx.commands.options import list_type  # noqa: E402

ALGOS = tuple(dict.fromkeys(a for algos in ENV_ALGOS.values() for a in algos))  # every agent of RUNS
from mbptt_mjx.maze.mazes import MAZES  # noqa: E402

OUT = ROOT / "assets" / "baselines"
CHECKPOINTS = ROOT / "runs" / "baselines"  # unfinished runs (ignored by git), mirroring OUT's folders
# One budget per environment, the same for every agent (the rule); the organism's 90,000 steps are 30
# of the off-policy agents' 3,000-step rounds (SAC: about 8 ms per step on one core here, 12 min per seed).
MAZE_STEPS, ORGANISM_STEPS = 30_000, 90_000
RUNS = (
    [BaselineConfig(env="maze", algo=a, maze=m, memory=mem, timesteps=MAZE_STEPS, seeds=3, eval_every=5_000)
     for m in MAZES for mem in ("table", "none") for a in ("ppo", "a2c", "dqn")]
    + [BaselineConfig(env="organism", algo=a, task=t, memory="none" if t == "fixed" else "mgu", seeds=3,
                      timesteps=ORGANISM_STEPS, eval_every=9_000)
       for t in ("fixed", "poe") for a in ("sac", "td3", "ddpg", "ppo", "a2c")]
)
# Long budgets, the suggested 1M environment steps x 3 seeds, every organism agent; `--long` runs
# them into assets/baselines/long/, adding the missing seeds to a result that has fewer (seeds_to_add). Per
# seed on one shared core here: PPO 25-29 min, A2C 20-21, TD3 and DDPG about an hour, SAC about 2.2 hours.
LONG = OUT / "long"
LONG_RUNS = [BaselineConfig(env="organism", algo=a, task=t, memory="none" if t == "fixed" else "mgu", seeds=3,
                            timesteps=1_000_000, eval_every=50_000)
             for t in ("poe", "fixed") for a in ("ppo", "a2c", "td3", "ddpg", "sac")]
# and ten times the maze's budget where an agent with the memory had not reached the optimal tour at 30,000
# steps (its curve not flat at the optimum): three mazes, every agent, the memory observed; 2.5-15 min per
# seed on one core here (docs/baselines.md).
MAZE_LONG_STEPS = 300_000
LONG_RUNS += [BaselineConfig(env="maze", algo=a, maze=m, memory="table", timesteps=MAZE_LONG_STEPS, seeds=3,
                             eval_every=25_000)
              for m in ("long_corridor", "cross", "complex_looped") for a in ("ppo", "a2c", "dqn")]
# A little learning-rate tuning (the thesis tuned its baselines' rates a little): POE with MGU, where every
# agent ends below standing still at the thesis's 1e-3, at a third and three times that rate, seed 0 (the
# first seed of the main runs, so that each row differs from it in the rate alone); `--lr-sweep` runs them
# into assets/baselines/lr/lr_<rate>/.
LR = OUT / "lr"
LR_RATES = (3e-4, 3e-3)
LR_RUNS = [BaselineConfig(env="organism", algo=a, task="poe", memory="mgu", seeds=1, timesteps=ORGANISM_STEPS,
                          eval_every=9_000, lr=lr) for lr in LR_RATES for a in ("ppo", "a2c", "ddpg", "td3", "sac")]
BPTT_ITERATIONS = {"fixed": 300, "poe": 1500}  # enough to pass every baseline's final score
BPTT_EVAL_EVERY = 10  # iterations between validations (fixed: 30,000 environment steps; poe: 90,000)


def result_path(cfg: BaselineConfig, folder: Path | None = None) -> Path:
    return (folder or OUT) / f"{cfg.label()}.json"


def checkpoint_path(cfg: BaselineConfig, path: Path) -> Path:
    """Where the run of `cfg` (its seed range) that will write `path` keeps its checkpoint."""
    last = cfg.first_seed + cfg.seeds - 1
    return CHECKPOINTS / path.parent.relative_to(OUT) / f"{path.stem}.seeds{cfg.first_seed}-{last}.checkpoint.pkl"


def lr_folder(lr: float) -> Path:
    """Where the learning-rate sweep keeps its runs at `lr`."""
    return LR / f"lr_{lr:g}"


def done_config(path: Path) -> dict | None:
    """The config of the result at `path` (None when there is none yet); read once per question."""
    return json.loads(path.read_text())["config"] if path.exists() else None


def _run_of(done: dict) -> tuple:
    """What makes two results the same run, seeds aside: budget, rate and first seed (a file
    written before the first seed was recorded started at seed 0)."""
    return done["timesteps"], done.get("lr"), done.get("first_seed", 0)


def is_done(cfg: BaselineConfig, path: Path) -> bool:
    """Whether `path` holds a result of `cfg`'s run (budget, rate, first seed) with its seeds."""
    done = done_config(path)
    return done is not None and (_run_of(done), done["seeds"]) == (
        (cfg.timesteps, cfg.lr, cfg.first_seed), cfg.seeds)


def seeds_to_add(cfg: BaselineConfig, path: Path) -> int:
    """How many seeds `path` already holds of `cfg`'s run when it is the same run (budget,
    rate, first seed) with fewer seeds: the missing ones can be trained alone and merged
    (sb3.merge_results); 0 when there is no such file."""
    done = done_config(path)
    same = done is not None and _run_of(done) == (cfg.timesteps, cfg.lr, cfg.first_seed)
    return done["seeds"] if same and done["seeds"] < cfg.seeds else 0


def run_baselines(only: str | None, dry: bool, runs: list[BaselineConfig] = RUNS, folder: Path | None = None,
                  algos: list[str] | None = None, seed_by_seed: bool = False) -> None:
    """Run every config of `runs` not done yet into `folder`. `seed_by_seed`: train one seed at a time and
    merge each into the result file as it finishes (the long budgets: an hour or more per seed, so that
    a stopped session keeps every finished seed in the committed file, not only in a checkpoint under
    the ignored runs/)."""
    for cfg in runs:
        if (only and cfg.env != only) or (algos and cfg.algo not in algos):
            continue
        path = result_path(cfg, folder)
        if is_done(cfg, path):
            print(f"skip {path.name} (done)", file=sys.stderr)
            continue
        have, todo = _missing(cfg, path)
        if dry:
            print(f"would run {cfg.label()} ({cfg.timesteps:,} steps x {cfg.seeds} seeds"
                  + ("" if cfg.lr is None else f", lr {cfg.lr:g}")
                  + (f"; seeds {todo.first_seed}-{todo.first_seed + todo.seeds - 1} added to the {have} done" if have else "")
                  + ("; seed by seed" if seed_by_seed and todo.seeds > 1 else "")
                  + ")")
            continue
        while seed_by_seed and todo.seeds > 1:  # every seed but the last, each merged as it finishes
            _run_and_write(dataclasses.replace(todo, seeds=1), path, have)
            have, todo = _missing(cfg, path)
        _run_and_write(todo, path, have)


def _missing(cfg: BaselineConfig, path: Path) -> tuple[int, BaselineConfig]:
    """(the seeds of `cfg`'s run that `path` already holds, the run of the missing ones): a result
    with fewer seeds has only the missing ones trained, then merged."""
    have = seeds_to_add(cfg, path)
    return have, dataclasses.replace(cfg, first_seed=cfg.first_seed + have, seeds=cfg.seeds - have)


def _run_and_write(todo: BaselineConfig, path: Path, have: int) -> None:
    """Train `todo` (resuming its checkpoint if there is one) and write it to `path`, merged after
    the `have` seeds that `path` already holds."""
    from mbptt_mjx.baselines.sb3 import merge_results, run_baseline
    from mbptt_mjx.checkpoint import atomic_write_json

    t0 = time.time()
    path.parent.mkdir(parents=True, exist_ok=True)
    ckpt = checkpoint_path(todo, path)
    if ckpt.exists():
        print(f"resume {path.name} from {ckpt.relative_to(ROOT)}", file=sys.stderr)
    r = run_baseline(todo, checkpoint=ckpt, resume=True)
    r["elapsed_s"] = time.time() - t0  # this process's share, when resumed
    if have:
        r = merge_results([json.loads(path.read_text()), r])
        r["elapsed_s"] = sum(p["elapsed_s"] or 0.0 for p in r["merged_from"])
    atomic_write_json(path, r)
    ckpt.unlink(missing_ok=True)
    print(f"{path.name}: {r['final']['mean']:.2f} ± {r['final']['stderr']:.2f} ({r['elapsed_s']:.0f} s)",
          file=sys.stderr)


def bptt_config(task: str):
    """Our organism experiment on `task` beside the baselines: no memory on fixed food, MGU on POE."""
    from mbptt_mjx.experiments.organism import OrganismConfig
    from mbptt_mjx.tasks.organism import OrganismTaskConfig

    return OrganismConfig(task=OrganismTaskConfig(task=task), memory="none" if task == "fixed" else "mgu")


def bptt_train_config(task: str):
    """The TrainConfig of our BPTT beside the baselines: the organism's tuned defaults for `task`,
    fewer iterations, validated every BPTT_EVAL_EVERY iterations, no divergence guard."""
    from mbptt_mjx.experiments.organism import default_train_config

    return dataclasses.replace(default_train_config(bptt_config(task)), iterations=BPTT_ITERATIONS[task],
                               eval_every=BPTT_EVAL_EVERY, rollback=None)


def bptt_settings(task: str) -> dict:
    """The settings of :func:`bptt_train_config` a bptt_<task>.json records, and is rerun when they move."""
    tc = bptt_train_config(task)
    return {"iterations": tc.iterations, "eval_every": tc.eval_every, "batch_size": tc.batch_size, "lr": tc.lr,
            "optimizer": tc.optimizer}


def bptt_is_stale(recorded: dict, task: str) -> bool:
    """True when a bptt_<task>.json was trained with settings other than today's defaults give."""
    # files written before "optimizer" was recorded ran with Adam, the default of their day
    return any(recorded.get(k, "adam" if k == "optimizer" else None) != v for k, v in bptt_settings(task).items())


def run_bptt(task: str) -> dict:
    """Our BPTT on `task` (:func:`bptt_train_config`, 1 seed), validated on the same fixed set
    the baselines are scored on."""
    import jax
    import numpy as np

    from mbptt_mjx.experiments.organism import make_env
    from mbptt_mjx.learn.train import make_train

    cfg = bptt_config(task)
    tc = bptt_train_config(task)
    train = make_train(make_env(cfg), cfg.actor, tc)
    ts = train.init([0])
    val = train.validation_states()
    steps, values, wall = [0], [float(train.validate(ts.params)[0][0])], [0.0]
    train_s = 0.0
    for i in range(tc.iterations // tc.eval_every):
        t0 = time.perf_counter()
        ts, _ = train.chunk(ts, tc.eval_every)
        jax.block_until_ready(ts)
        train_s += time.perf_counter() - t0  # the first chunk includes its compile
        steps.append((i + 1) * tc.eval_every * tc.batch_size * train.horizon)
        values.append(float(np.asarray(train.evaluate(ts.params, val)[0])[0]))
        wall.append(train_s)
    from mbptt_mjx.baselines.sb3 import machine

    return {"task": task, "memory": cfg.memory, **bptt_settings(task),
            "curve": {"env_steps": steps, "value": values, "wall_s": wall},
            "final": values[-1], "machine": machine(),
            "note": "1 seed, the organism's tuned BPTT defaults (docs/organism.md), no divergence guard; "
                    "wall_s includes the first chunk's compile"}


def validation_bound(task: str) -> float:
    """The omniscient organism's mean return on the validation set the curves are scored on (the
    same 10,000 episodes): no policy's validation return can exceed it."""
    import numpy as np

    from mbptt_mjx.experiments.organism import default_train_config, make_env
    from mbptt_mjx.learn.train import make_train
    from mbptt_mjx.tasks.organism import omniscient_returns

    cfg = bptt_config(task)
    train = make_train(make_env(cfg), cfg.actor, default_train_config(cfg))
    return float(np.mean(omniscient_returns(train.env, train.validation_states())))


def plot(task: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    bptt = json.loads((OUT / f"bptt_{task}.json").read_text())
    runs = [json.loads(result_path(c).read_text()) for c in RUNS
            if c.env == "organism" and c.task == task and result_path(c).exists()]
    long = [json.loads(result_path(c, LONG).read_text()) for c in LONG_RUNS
            if c.env == "organism" and c.task == task and result_path(c, LONG).exists()]
    bound = validation_bound(task)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, key, xlabel in ((axes[0], "env_steps", "environment steps"), (axes[1], "wall_s", "training time (s)")):
        b = bptt["curve"]
        ax.plot(b[key], b["value"], "k-", lw=2, label="BPTT (ours)")
        ax.axhline(bound, color="grey", ls="--", lw=1, label=f"omniscient, same episodes: {bound:.2f}")
        if task == "poe":
            ax.axhline(10.73, color="grey", ls=":", lw=1, label="standing still 10.73")
        for r in runs:
            c = r["curve"]
            x = c["env_steps"] if key == "env_steps" else c["wall_s"][0]
            ax.plot(x, c["mean"], label=r["config"]["algo"].upper())
        for r in long:  # every seed's curve (thin) and their mean (dashed)
            c, cfg = r["curve"], r["config"]
            line, = ax.plot(c["env_steps"] if key == "env_steps" else np.mean(c["wall_s"], axis=0), c["mean"], "--",
                            label=f"{cfg['algo'].upper()}, {cfg['timesteps']:,} steps x {cfg['seeds']} "
                                  + ("seeds" if cfg["seeds"] > 1 else "seed (of 3)"))
            for i, values in enumerate(c["per_seed"]):
                ax.plot(c["env_steps"] if key == "env_steps" else c["wall_s"][i], values, "-", lw=0.7, alpha=0.5,
                        color=line.get_color())
        ax.set_xscale("symlog", linthresh=1e4 if key == "env_steps" else 1.0)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("validation return (10,000 fixed episodes)")
        ax.grid(alpha=0.3)
    title = "fixed food, no memory (fig. 4.3)" if task == "fixed" else "POE, MGU memory (fig. 5.4)"
    fig.suptitle(f"{title}: model-free baselines (SB3) vs BPTT, 2-core CPU, one thread")
    fig.tight_layout()
    # beside the plots, not over the baselines' curves
    fig.legend(*axes[0].get_legend_handles_labels(), loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=9)
    fig.savefig(OUT / f"organism_{task}.png", dpi=90, bbox_inches="tight")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--only", choices=["maze", "organism"], help="run only this env's baselines")
    p.add_argument("--dry-run", action="store_true", help="list what would run")
    p.add_argument("--plots-only", action="store_true", help="redraw the organism plots from the files")
    p.add_argument("--long", action="store_true",
                   help="also the long-budget runs (LONG_RUNS: the organism's at 1M steps x 3 seeds, the maze's at "
                        f"{MAZE_LONG_STEPS:,} x 3 on three mazes; hours on this CPU), into "
                        "assets/baselines/long/, one seed at a time, each merged into its file as it finishes")
    p.add_argument("--lr-sweep", action="store_true",
                   help="also the learning-rate sweep (LR_RUNS: POE with MGU at rates "
                        f"{', '.join(f'{r:g}' for r in LR_RATES)}, 90,000 steps x seed 0, about 40 min on one core "
                        "here), into assets/baselines/lr/lr_<rate>/")
    p.add_argument("--algos", type=list_type(str, "agent"), default=None,
                   help=f"run only these agents, comma-separated (from {', '.join(ALGOS)}; e.g. one list per "
                        "core, the BPTT runs and plots come from the process without --algos)")
    args = p.parse_args(argv)
    if args.algos and set(args.algos) - set(ALGOS):
        p.error(f"--algos: unknown agent(s) {', '.join(sorted(set(args.algos) - set(ALGOS)))}; "
                f"choose from {', '.join(ALGOS)}")
    OUT.mkdir(parents=True, exist_ok=True)
    if not args.plots_only:
        run_baselines(args.only, args.dry_run, algos=args.algos)
        if args.long:
            LONG.mkdir(exist_ok=True)
            run_baselines(args.only, args.dry_run, LONG_RUNS, LONG, algos=args.algos, seed_by_seed=True)
        if args.lr_sweep:
            for lr in LR_RATES:
                run_baselines(args.only, args.dry_run, [c for c in LR_RUNS if c.lr == lr], lr_folder(lr),
                              algos=args.algos)
    if args.dry_run or args.only == "maze" or args.algos:
        return 0
    from mbptt_mjx.checkpoint import atomic_write_json

    for task in ("fixed", "poe"):
        path = OUT / f"bptt_{task}.json"
        stale = not path.exists() or bptt_is_stale(json.loads(path.read_text()), task)
        if stale and not args.plots_only:
            atomic_write_json(path, run_bptt(task))
        if path.exists():
            plot(task)
    return 0


if __name__ == "__main__":
    sys.exit(main())
