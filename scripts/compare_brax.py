#!/usr/bin/env python
"""Brax APG and Brax PPO beside our BPTT on the POE task, on this machine, in one run (issue 15).

Trains each learner one after the other on the organism's POE task (MGU
memory; the MJX body by default) and reports, for the validation rewards
--targets (default 20, 22, 23), the wall-clock time from the learner's start
(compile included) and the environment steps at its first validation that
reached them. Every learner is scored on the BPTT trainer's fixed validation
set (10,000 episodes, seed 20231). mbptt_mjx/baselines/brax_compare.py says
what each learner is given; docs/baselines.md has the measured numbers.

Needs Brax (the optional extra `brax`; docs/baselines.md says how to install it
without moving jax or mujoco). Runs on the CPU or on one GPU alike (JAX picks
the device; Brax is held to one device).

    python scripts/compare_brax.py --out assets/baselines/compare_brax_cpu.json
    python scripts/compare_brax.py --only bptt,apg --budget-s 120 --body analytic
    python scripts/compare_brax.py --plot assets/baselines/compare_brax_cpu.json   # redraw its plot

With --out X.json the curves are also drawn into X.png (validation return
against environment steps and against wall-clock time, every learner on one
plot), after each learner.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mbptt_mjx.baselines.config import COMPARE_LEARNERS, BraxCompareConfig  # noqa: E402
from mbptt_mjx.commands.options import add_field_options, field_values, finite_float, list_type  # noqa: E402

FIELDS = [f for f in BraxCompareConfig.__dataclass_fields__]


def _learners(text: str) -> list[str]:
    names = [x.strip() for x in text.split(",") if x.strip()]
    bad = [x for x in names if x not in COMPARE_LEARNERS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown learner(s) {bad or [text]}; choose from "
                                         f"{', '.join(COMPARE_LEARNERS)}")
    return names


class _Help(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """The docstring as written, and every option's default in --help."""


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=_Help)
    p.add_argument("--only", type=_learners, default=",".join(COMPARE_LEARNERS),
                   help="comma-separated learners to train, in this order")
    p.add_argument("--targets", type=list_type(finite_float, "validation rewards"), default="20,22,23",
                   help="comma-separated validation rewards to time")
    p.add_argument("--out", help="write the result (JSON) to this file, atomically, after each learner")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object on stdout")
    p.add_argument("--plot", metavar="RESULT_JSON",
                   help="train nothing: draw RESULT_JSON's curves into the .png beside it, and exit")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    p.add_argument("--compile-cache", metavar="DIR",
                   help="keep every learner's compiled programs in JAX's persistent cache in DIR, and load them "
                        "from there (default: off, so that each learner compiles from scratch; a second run "
                        "with the same DIR times warm starts of all of them; the result records the folder "
                        "and how many programs it held at the start)")
    add_field_options(p.add_argument_group("settings (mbptt_mjx.baselines.config.BraxCompareConfig)"),
                      BraxCompareConfig, FIELDS)
    return p.parse_args(argv)


LABELS = {"bptt": "BPTT (ours)", "apg": "Brax APG", "ppo": "Brax PPO"}


def on_log_axis(xs, ys) -> tuple[list, list]:
    """The points of a curve a log x axis can show: a log axis has no place for x = 0 (the untrained
    actor's validation at 0 steps), and matplotlib would clip it to a tiny x and draw a false plateau
    from the axis's edge to the first real point."""
    kept = [(x, y) for x, y in zip(xs, ys) if x > 0]
    return [x for x, _ in kept], [y for _, y in kept]


def plot(result: dict, path: Path) -> None:
    """Every learner's validation curve against environment steps and against wall-clock time
    (compile included, validation excluded), with the targets and the standing-still return."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, key, xlabel in ((axes[0], "env_steps", "environment steps"),
                            (axes[1], "train_s", "wall-clock time from the learner's start (s)")):
        for name, r in result["learners"].items():
            c = r["curve"]
            ax.plot(*on_log_axis(c[key], c["value"]), lw=2 if name == "bptt" else 1.2, label=LABELS.get(name, name))
        for t in result["targets"]:
            ax.axhline(t, color="grey", ls=":", lw=0.8)
        ax.axhline(10.73, color="grey", ls="--", lw=0.8, label="standing still 10.73")
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # no crowded minor labels
        if key == "train_s":  # seconds as plain numbers at 1, 3, 10, 30, ...
            ax.xaxis.set_major_locator(matplotlib.ticker.LogLocator(subs=(1.0, 3.0)))
            ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"validation return ({result['metric']['val_episodes']:,} fixed episodes)")
        ax.grid(alpha=0.3)
    axes[0].legend()
    m = result["machine"]
    where = m["device"] if not m["device"].startswith("cpu") else f"the {m['cpu_count']}-core CPU ({m['cpu']})"
    seeds = sorted(set(result["seeds"].values()))
    fig.suptitle(f"POE + {result['memory'].upper()}, {result['body']} body: BPTT and Brax on {where}, "
                 f"seed{'s' * (len(seeds) > 1)} {', '.join(map(str, seeds))}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    if args.plot:
        src = Path(args.plot)
        try:
            result = json.loads(src.read_text())
            plot(result, src.with_suffix(".png"))
        except (OSError, ValueError, KeyError) as e:
            print(f"compare_brax.py: error: cannot plot {str(src)!r} ({type(e).__name__}: {e})", file=sys.stderr)
            return 2
        return 0
    try:
        cfg = BraxCompareConfig(**field_values(args, BraxCompareConfig, FIELDS))
    except ValueError as e:
        print(f"compare_brax.py: error: {e}", file=sys.stderr)
        return 2
    try:
        import brax  # noqa: F401
    except ImportError:
        print("compare_brax.py: error: Brax is not installed; see docs/baselines.md (the extra `brax`)",
              file=sys.stderr)
        return 2
    from mbptt_mjx import compile_cache
    from mbptt_mjx.baselines.brax_compare import run_compare
    from mbptt_mjx.checkpoint import atomic_write_json

    cache = None
    if args.compile_cache:
        try:
            folder = compile_cache.enable(args.compile_cache)
        except OSError as e:
            print(f"compare_brax.py: error: cannot use {args.compile_cache!r} as the compilation cache ({e})",
                  file=sys.stderr)
            return 2
        cache = {"dir": str(folder), "entries_at_start": compile_cache.entries(folder)}

    command = " ".join(["python", "scripts/compare_brax.py", *(sys.argv[1:] if argv is None else argv)])

    def save(result: dict) -> None:
        result["command"] = command
        result["compile_cache"] = cache
        if args.out:
            atomic_write_json(args.out, result)
            plot(result, Path(args.out).with_suffix(".png"))

    result = run_compare(cfg, args.only, args.targets, progress=not args.no_progress, on_learner_done=save)
    save(result)
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
