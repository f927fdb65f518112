"""`mbptt baselines run`: a Stable-Baselines3 agent on our maze or organism, scored by our evaluation.

Needs the optional extra ``baselines`` (gymnasium, stable-baselines3, torch:
install torch==2.13.0 first, README). Options come from
:class:`mbptt_mjx.baselines.config.BaselineConfig` (name, choices, help).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

from mbptt_mjx.baselines.config import ALGOS, CELL_NAMES, ENVS, MAZE_MEMORY, BaselineConfig
from mbptt_mjx.commands.common import (CLIError, HelpFormatter, add_field_options, emit_json, log,
                                       positive_int)
from mbptt_mjx.commands.options import field_help, positive_float

OPTIONS = ("maze", "task", "body", "memory_nodes", "action_scale", "timesteps", "seeds", "update_every",
           "val_episodes")
EXTRAS = ("gymnasium", "stable_baselines3", "torch")


def _missing_extras() -> list[str]:
    return [m for m in EXTRAS if importlib.util.find_spec(m) is None]


def cmd_run(args: argparse.Namespace) -> int:
    values = {name: getattr(args, name) for name in ("env", "algo", "memory", "eval_every", "lr") + OPTIONS}
    try:
        cfg = BaselineConfig(**values)
    except ValueError as e:
        raise CLIError(str(e)) from None
    missing = _missing_extras()
    if missing:
        raise CLIError(f"`mbptt baselines` needs {', '.join(missing)}: pip install torch==2.13.0 (the CPU build), "
                       "then pip install -e '.[baselines]' (README)")
    out = Path(args.out) if args.out else None
    if args.resume and out is None:
        raise CLIError("--resume continues the run kept in an --out folder; give --out DIR")
    checkpoint = None
    if out is not None:
        from mbptt_mjx.commands.common import prepare_out_dir

        prepare_out_dir(out)
        checkpoint = out / f"{cfg.label()}.checkpoint.pkl"
        if checkpoint.exists() and not args.resume:
            raise CLIError(f"{str(checkpoint)!r} holds an unfinished run of {cfg.label()}; pass --resume to "
                           "continue it, or choose another --out (nothing was overwritten)")
    from mbptt_mjx.baselines.sb3 import CheckpointRefused, run_baseline
    from mbptt_mjx.checkpoint import CheckpointError

    try:
        result = run_baseline(cfg, progress=not args.no_progress, checkpoint=checkpoint, resume=args.resume)
    except CheckpointRefused as e:  # a checkpoint of another run, or not one at all
        raise CLIError(str(e)) from None
    except CheckpointError as e:  # the checkpoint could not be written (disk full, ...): the last one is kept
        raise CLIError(f"{e}; the run stopped there: pass --resume to continue from the last checkpoint") from None
    f = result["final"]
    log(f"{cfg.label()}: {result['metric']['name']}: {f['mean']:.2f} ± {f['stderr']:.2f} (s.e. over "
        f"{cfg.seeds} seed{'s' * (cfg.seeds > 1)}; per seed {', '.join(f'{v:.2f}' for v in f['per_seed'])})")
    if out is not None:
        from mbptt_mjx.checkpoint import atomic_write_json

        path = out / f"{cfg.label()}.json"
        atomic_write_json(path, result)
        checkpoint.unlink(missing_ok=True)  # the result holds everything the checkpoint did but the agent
        log(f"wrote {path}")
    if args.json:
        emit_json(result)
    return 0


def register(subparsers) -> None:
    """Add the ``baselines`` command group to the top-level ``mbptt`` parser."""
    p = subparsers.add_parser(
        "baselines", help="model-free RL baselines (Stable-Baselines3) on our maze and organism",
        description="Stable-Baselines3 agents on the project's own environments (gymnasium ids mbptt/Maze-v0, "
                    "mbptt/Organism-v0), scored with the project's evaluations so that the numbers sit in the "
                    "same tables as BPTT's and the tabular learners'. Needs the extra `baselines`.")
    sub = p.add_subparsers(dest="baselines_command", metavar="{run}")
    sub.required = True
    docs = field_help(BaselineConfig)
    r = sub.add_parser(
        "run", formatter_class=HelpFormatter, help="train and score one agent over K seeds",
        description="Train --seeds K seeds of one Stable-Baselines3 agent for --timesteps environment steps each "
                    "(one torch thread, CPU), score the frozen deterministic policy with our evaluation (maze: "
                    "accumulated steps to reach every exit, 500 per exit never reached; organism: mean return "
                    "on the trainer's fixed validation set), and report the mean and standard error over seeds "
                    "and the learning curve. Off-policy agents (sac, ddpg, td3) collect in rounds of 3,000 steps "
                    "(the thesis's update interval), so they train a whole number of rounds.")
    r.add_argument("--env", required=True, choices=ENVS, help=docs["env"])
    algos = sorted({a for v in ALGOS.values() for a in v})
    r.add_argument("--algo", required=True, choices=algos, help=docs["algo"])
    r.add_argument("--memory", choices=sorted(set(MAZE_MEMORY + CELL_NAMES)), help=docs["memory"])
    add_field_options(r, BaselineConfig, OPTIONS)
    r.add_argument("--eval-every", type=positive_int, help=docs["eval_every"])
    r.add_argument("--lr", type=positive_float, help=docs["lr"])
    r.add_argument("--out", help="folder for the result file <env>-<...>-<algo>.json (written atomically) and, "
                                 "while the run lasts, its checkpoint <label>.checkpoint.pkl (rewritten "
                                 "atomically after each evaluation and each seed; removed once the result is "
                                 "written)")
    r.add_argument("--resume", action="store_true",
                   help="continue the unfinished run whose checkpoint is in --out, exactly where it was "
                        "written (same options; the result equals an uninterrupted run's)")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.add_argument("--json", action="store_true", help="print the result (schema mbptt-baselines/1) as one JSON "
                                                       "object on stdout")
    r.set_defaults(func=cmd_run)


if __name__ == "__main__":  # pragma: no cover
    sys.exit("run it as `mbptt baselines run`")
