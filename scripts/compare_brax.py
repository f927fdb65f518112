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
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mbptt_mjx.baselines.config import COMPARE_LEARNERS, BraxCompareConfig  # noqa: E402
from mbptt_mjx.commands.options import add_field_options, field_values  # noqa: E402

FIELDS = [f for f in BraxCompareConfig.__dataclass_fields__]


def _targets(text: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError("expected at least one target")
    return values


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
    p.add_argument("--targets", type=_targets, default="20,22,23",
                   help="comma-separated validation rewards to time")
    p.add_argument("--out", help="write the result (JSON) to this file, atomically, after each learner")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object on stdout")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    add_field_options(p.add_argument_group("settings (mbptt_mjx.baselines.config.BraxCompareConfig)"),
                      BraxCompareConfig, FIELDS)
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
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
    from mbptt_mjx.baselines.brax_compare import run_compare
    from mbptt_mjx.checkpoint import atomic_write_json

    command = " ".join(["python", "scripts/compare_brax.py", *(sys.argv[1:] if argv is None else argv)])

    def save(result: dict) -> None:
        result["command"] = command
        if args.out:
            atomic_write_json(args.out, result)

    result = run_compare(cfg, args.only, args.targets, progress=not args.no_progress, on_learner_done=save)
    save(result)
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
