"""The committed POE evaluations with their samples' pile heights taken out.

Every POE reward is d = z + exp(-|p - c|^2 / 8), so an episode's pile height z adds
horizon x z to every policy's return, whatever the organism does (the omniscient
organism's included), and a fresh sample's mean return carries horizon x mean(z): luck
common to every policy, of standard error 0.06 on 20,000 episodes. `mbptt organism eval`
now reports the mean without it (`mean_reward_height_adjusted`); this script adds the
same numbers to the evaluations committed before it, by drawing each record's sample
again (the same `--seed` and episodes draw the same piles: each record's omniscient mean
is recomputed and must match, else the record is skipped and says why).

    python scripts/organism_height_adjusted.py --out assets/organism/height_adjusted.json
"""

from __future__ import annotations

import argparse
import glob
import json
import re
import sys
from functools import lru_cache

import numpy as np

DEFAULT_GLOBS = ("assets/organism/sweeps/*.json", "assets/organism_mjx/eval_*.json", "assets/organism_mjx/*/eval_*.json")
EVAL_KEYS = {"per_seed", "omniscient_mean"}


@lru_cache(maxsize=None)
def sample(episodes: int, seed: int) -> tuple[float, float]:
    """(mean of horizon x z, omniscient mean) of the POE sample that `mbptt organism eval
    --episodes N --seed S` draws with the thesis's task (the body and memory draw nothing)."""
    import jax

    from mbptt_mjx.experiments.organism import OrganismConfig, make_env
    from mbptt_mjx.learn.train import TrainConfig, make_train
    from mbptt_mjx.tasks.organism import food_height_returns, omniscient_returns

    exp = OrganismConfig()
    env = make_env(exp)
    states = make_train(env, exp.actor, TrainConfig()).draw(jax.random.key(seed), episodes)  # the eval's own draw
    return (float(np.asarray(food_height_returns(env, states)).mean()),
            float(np.asarray(omniscient_returns(env, states)).mean()))


def adjust(record: dict) -> dict:
    """The record's per-seed means without its sample's pile heights, or why not."""
    height, omniscient = sample(int(record["episodes"]), int(record["seed"]))
    if abs(omniscient - record["omniscient_mean"]) > 1e-3:
        return {"skipped": f"its omniscient mean {record['omniscient_mean']:.4f} is not the redrawn sample's "
                           f"{omniscient:.4f}: another task law or horizon"}
    per_seed = np.asarray(record["per_seed"]) - height
    return {"food_height_return_mean": height,
            "mean_reward": float(np.mean(record["per_seed"])), "lowest_seed": float(np.min(record["per_seed"])),
            "mean_reward_height_adjusted": float(per_seed.mean()),
            "lowest_seed_height_adjusted": float(per_seed.min()),
            "omniscient_mean_height_adjusted": omniscient - height}


def records(path: str):
    """(entry, sample key, evaluation) of every evaluation in a committed JSON file: a sweep's
    entries' `fresh_eval_<N>_seed<S>` results (a list of entries, or a dict holding them under
    "results", the older layout), or an `mbptt organism eval --json` output. A result that does not
    record its episodes and seed takes them from its key."""
    with open(path) as f:
        data = json.load(f)
    if isinstance(data, dict) and EVAL_KEYS | {"episodes", "seed"} <= set(data):
        yield "", f"fresh_eval_{data['episodes']}_seed{data['seed']}", data
        return
    entries = data.get("results", []) if isinstance(data, dict) else data
    for e in entries if isinstance(entries, list) else []:
        if not isinstance(e, dict):
            continue
        for key in sorted(k for k in e if k.startswith("fresh_eval_")):
            m = re.fullmatch(r"fresh_eval_(\d+)_seed(\d+)", key)
            ev = e[key]
            if m and isinstance(ev, dict) and EVAL_KEYS <= set(ev):
                yield e.get("name", ""), key, {"episodes": int(m[1]), "seed": int(m[2]), **ev}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("paths", nargs="*", help=f"JSON files to read (default: {' '.join(DEFAULT_GLOBS)})")
    p.add_argument("--out", help="write the rows and the samples as one JSON file")
    args = p.parse_args(argv)
    paths = args.paths or sorted(f for g in DEFAULT_GLOBS for f in glob.glob(g))
    rows, drawn = [], set()
    for path in paths:
        try:
            found = list(records(path))
        except (OSError, json.JSONDecodeError) as e:
            print(f"error: cannot read {path}: {e}", file=sys.stderr)
            return 2
        rows += [{"file": path, "entry": name, "sample": key, **adjust(ev)} for name, key, ev in found]
        drawn |= {(int(ev["episodes"]), int(ev["seed"])) for _, _, ev in found}
    samples = {f"{n}_seed{s}": dict(zip(("food_height_return_mean", "omniscient_mean"), sample(n, s)))
               for n, s in sorted(drawn)}
    print("| file | entry | sample | mean (lowest seed) | heights out: mean (lowest seed) |")
    print("|---|---|---|---|---|")
    for r in rows:
        if "skipped" in r:
            print(f"| {r['file']} | {r['entry']} | {r['sample']} | skipped: {r['skipped']} | |")
        else:
            print(f"| {r['file']} | {r['entry']} | {r['sample']} | {r['mean_reward']:.3f} ({r['lowest_seed']:.3f}) | "
                  f"{r['mean_reward_height_adjusted']:.3f} ({r['lowest_seed_height_adjusted']:.3f}) |")
    if args.out:
        from mbptt_mjx.checkpoint import atomic_write_json

        atomic_write_json(args.out, {"samples": samples, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
