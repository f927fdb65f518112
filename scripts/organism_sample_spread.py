"""How much of an organism evaluation is the sample's luck: one trained run scored on many fresh samples.

Issue 17's targets are read on "10 seeds, fresh 20,000-episode samples": every seed >= 23.9 and a mean
>= 24.2. `mbptt organism eval RUN --episodes N --seed S` scores every seed of a run on one sample, the same
episodes for all seeds, so the sample's luck (its piles' heights above all: `organism_height_adjusted.py`)
moves every seed's score together and the mean over seeds carries it whole. This script scores the run on
each of `--samples` (one `mbptt organism eval` per sample seed, the same function) and reports, beside each
sample's numbers, how the two targets fare across samples, and under a second reading of the same words:
each seed on a sample of its own (seed k of the run on the k-th sample of `--own-samples`, fixed before
any of them is drawn), so that the mean over seeds averages ten samples' luck instead of one. Each
sample's mean is also reported with its piles' heights taken out (`mbptt organism eval`'s
`mean_reward_height_adjusted`), and counted against the same line.

    python scripts/organism_sample_spread.py RUN --samples 1-20 --own-samples 11-20 \\
        --out assets/organism/sample_spread/analytic.json --plot assets/organism/sample_spread/analytic.png

RUN: a run folder or checkpoint of `mbptt organism train` (its newest intact checkpoint).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def seed_list(text: str) -> list[int]:
    """"1-20" or "1,2,5" (or both, comma-separated) -> the seeds in the order given; a clear error on
    anything else, a repeated seed included."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-"))
                if hi < lo:
                    raise ValueError
                out.extend(range(lo, hi + 1))
            else:
                out.append(int(part))
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected seeds like 1-20 or 1,2,5, got {text!r}") from None
    if not out or min(out) < 0 or len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(f"expected distinct non-negative seeds, got {text!r}")
    return out


def summarise(rows: list[dict], own: dict[int, int] | None, *, every: float = 23.9, mean_target: float = 24.2) -> dict:
    """The targets across samples. `rows`: one per sample, its ``sample`` seed, ``per_seed`` (every run
    seed's mean return on it) and, optionally, ``mean_reward_height_adjusted`` (its mean over seeds
    with the sample's pile heights taken out); `own`: run seed index -> the sample it is scored on in
    the own-sample reading (None: not asked)."""
    per_sample = {r["sample"]: r["per_seed"] for r in rows}
    means = np.array([np.mean(v) for v in per_sample.values()])
    lows = np.array([np.min(v) for v in per_sample.values()])
    n = len(means)
    out = {
        "samples": n,
        "mean_over_samples": float(means.mean()),
        "sd_of_the_sample_mean": float(means.std(ddof=1)) if n > 1 else None,
        "lowest_sample_mean": float(means.min()),
        "highest_sample_mean": float(means.max()),
        "lowest_seed_anywhere": float(lows.min()),
        f"samples_with_mean_at_least_{mean_target}": int((means >= mean_target).sum()),
        f"samples_with_every_seed_at_least_{every}": int((lows >= every).sum()),
        "samples_meeting_both": int(((means >= mean_target) & (lows >= every)).sum()),
    }
    if all("mean_reward_height_adjusted" in r for r in rows):
        a = np.array([r["mean_reward_height_adjusted"] for r in rows])
        out["height_adjusted"] = {
            "mean_over_samples": float(a.mean()),
            "sd_of_the_sample_mean": float(a.std(ddof=1)) if n > 1 else None,
            "lowest_sample_mean": float(a.min()),
            f"samples_with_mean_at_least_{mean_target}": int((a >= mean_target).sum()),
        }
    if own:
        scores = [per_sample[s][k] for k, s in sorted(own.items())]
        out["own_sample_reading"] = {
            "sample_of_each_seed": [own[k] for k in sorted(own)],
            "per_seed": [float(x) for x in scores],
            "mean": float(np.mean(scores)),
            "lowest_seed": float(np.min(scores)),
            "meets_both": bool(np.mean(scores) >= mean_target and np.min(scores) >= every),
        }
    return out


def plot(path: Path, rows: list[dict], *, title: str, every: float = 23.9, mean_target: float = 24.2) -> Path:
    """Each sample's mean over seeds and its lowest seed against the sample's pile heights, with the
    height-adjusted mean: how much of a sample's score is its luck."""
    from mbptt_mjx import figures

    plt = figures.figure()
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    h = np.array([r["food_height_return_mean"] for r in rows])
    ax.scatter(h, [r["mean_reward"] for r in rows], label="mean over seeds", color="C0")
    ax.scatter(h, [r["lowest_seed"] for r in rows], label="lowest seed", color="C1", marker="v")
    ax.scatter(h, [r["mean_reward_height_adjusted"] for r in rows], label="mean, piles' heights taken out",
               color="C2", marker="s")
    ax.axhline(mean_target, color="C0", ls="--", lw=1, label=f"target for the mean ({mean_target})")
    ax.axhline(every, color="C1", ls=":", lw=1, label=f"target for every seed ({every})")
    ax.set_xlabel("what the sample's pile heights add to every policy's mean return (horizon x mean z)")
    ax.set_ylabel("mean return on the sample")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    return figures.save(fig, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", help="run folder or checkpoint of `mbptt organism train`")
    ap.add_argument("--samples", type=seed_list, default=seed_list("1-20"),
                    help="sample seeds to score the run on, e.g. 1-20 (default: 1-20)")
    ap.add_argument("--own-samples", type=seed_list, default=None,
                    help="the own-sample reading: seed k of the run on the k-th of these samples (as many as the "
                         "run has seeds; each must be among --samples); default: not reported")
    ap.add_argument("--episodes", type=int, default=20_000, help="episodes per sample (default: 20,000)")
    ap.add_argument("--out", type=Path, default=None, help="write the JSON here (atomically)")
    ap.add_argument("--plot", type=Path, default=None,
                    help="write a PNG of each sample's scores against its pile heights here")
    args = ap.parse_args(argv)
    if args.episodes <= 0:
        ap.error(f"--episodes must be positive, got {args.episodes}")

    sys.path.insert(0, str(ROOT))
    from mbptt_mjx.commands import common
    from mbptt_mjx.commands.organism import evaluate, rebuild
    from mbptt_mjx.checkpoint import atomic_write_json

    train, ts, meta = common.load_checkpoint(args.run, rebuild)
    n_seeds = len(meta["seeds"])
    own = None
    if args.own_samples is not None:
        if len(args.own_samples) != n_seeds:
            ap.error(f"--own-samples names {len(args.own_samples)} samples; the run has {n_seeds} seeds")
        missing = sorted(set(args.own_samples) - set(args.samples))
        if missing:
            ap.error(f"--own-samples {missing} are not among --samples")
        own = dict(enumerate(args.own_samples))
    rows = []
    t0 = time.perf_counter()
    for s in args.samples:
        r = evaluate(train, ts, args.episodes, s)
        rows.append({"sample": s, "mean_reward": r["mean_reward"], "lowest_seed": min(r["per_seed"]),
                     "per_seed": r["per_seed"], "stderr": r["stderr"], "omniscient_mean": r["omniscient_mean"],
                     "food_height_return_mean": r["food_height_return_mean"],
                     "mean_reward_height_adjusted": r["mean_reward_height_adjusted"]})
        print(f"sample {s:3d}: mean {r['mean_reward']:.3f}, lowest seed {min(r['per_seed']):.3f}, "
              f"piles' heights {r['food_height_return_mean']:+.3f}", file=sys.stderr)
    result = {"run": str(args.run), "iteration": meta["iteration"], "seeds": meta["seeds"],
              "episodes": args.episodes, "summary": summarise(rows, own), "samples": rows,
              "wall_s": time.perf_counter() - t0,
              "command": "python scripts/organism_sample_spread.py " + " ".join(argv if argv is not None else sys.argv[1:])}
    if args.out:
        atomic_write_json(args.out, result)
    if args.plot:
        plot(args.plot, rows, title=f"{len(rows)} fresh samples of {args.episodes:,} episodes, "
                                    f"{n_seeds} seeds of {args.run}")
    print(json.dumps(result["summary"], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
