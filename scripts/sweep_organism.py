#!/usr/bin/env python
"""Screen organism training variants: each entry of a JSON spec trains its seeds
(vmapped, like `mbptt organism train --seeds K`) from the tuned defaults with
some fields replaced, and its final validation reward is printed and saved.

A spec is a list of objects::

    {"name": "qmc_bs600",                   # label in the output
     "train": {"sampling": "qmc", "batch_size": 600},  # TrainConfig fields
     "org": {"gate_bias": 2.0},             # OrganismConfig fields (body, memory, ...)
     "task": {"sensor_gain": 20.0},         # OrganismTaskConfig fields
     "actor": {"hidden": [20]},             # ActorConfig fields
     "seeds": [0, 1, 2]}                    # default [0, 1, 2]

Example (the screens of docs/organism.md, "Variants that did not lift the plateau")::

    python scripts/sweep_organism.py assets/organism/sweeps/spec_screen.json --out screen.json
    python scripts/sweep_organism.py spec.json --only 0,3 --out part.json   # a subset (e.g. one per process)
    python scripts/sweep_organism.py spec.json --fresh 20000 --out s.json   # + each seed on 20,000 fresh episodes
    python scripts/sweep_organism.py spec.json --fresh 20000 --fresh-seed 1,2 --out s.json  # + two fresh samples
    python scripts/sweep_organism.py spec.json --stop-at 23.88 --out t.json  # each seed's first 23.88, then stop
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

from mbptt_mjx.commands.options import list_type, nonneg_int, seed


def first_reached(iterations: list[int], validation: list[list[float]], value: float) -> list[int | None]:
    """Per seed, the first iteration at which its validation reward reached `value` (None: never)."""
    firsts = []
    for s in range(len(validation[0])):
        firsts.append(next((it for it, v in zip(iterations, validation) if v[s] >= value), None))
    return firsts


def run_entry(sp: dict, fresh: int = 0, fresh_seeds: tuple[int, ...] = (1,), stop_at: float | None = None) -> dict:
    """Train one spec entry; with `fresh` > 0 also score every seed's final parameters on
    `fresh` new episodes drawn from each of `fresh_seeds` (`mbptt organism eval`'s numbers),
    one key `fresh_eval_<fresh>_seed<s>` per sample. `stop_at`: stop once every seed's
    validation reward has reached it at least once, and record each seed's first iteration
    there (`first_reached`); the `final` rewards are then those of the stop, not of the schedule."""
    import numpy as np

    from mbptt_mjx.experiments.organism import OrganismConfig, default_train_config, make_env
    from mbptt_mjx.learn.fit import fit
    from mbptt_mjx.learn.train import make_train
    from mbptt_mjx.policy import ActorConfig
    from mbptt_mjx.tasks.organism import OrganismTaskConfig

    actor = {**dataclasses.asdict(OrganismConfig().actor), **sp.get("actor", {})}  # the default actor, edited
    actor["hidden"] = tuple(actor["hidden"])
    cfg = OrganismConfig(task=OrganismTaskConfig(**sp.get("task", {})), actor=ActorConfig(**actor),
                         **sp.get("org", {}))
    tc = dataclasses.replace(default_train_config(cfg), **sp.get("train", {}))
    seeds = [int(s) for s in sp.get("seeds", [0, 1, 2])]
    t0 = time.perf_counter()
    train = make_train(make_env(cfg), cfg.actor, tc)
    hooks = []
    if stop_at is not None:
        def reached_by_all(_it, _ts, hist) -> bool:  # every seed has been at stop_at at least once
            return all(f is not None for f in first_reached(hist.iteration, hist.validation_reward, stop_at))
        hooks.append(reached_by_all)
    ts, hist = fit(train, seeds, progress=False, hooks=hooks)
    wall = time.perf_counter() - t0
    final = hist.validation_reward[-1]
    out = {"name": sp["name"], "seeds": seeds, "final": final, "mean": float(np.mean(final)),
           "wall_s": wall, "iteration": hist.iteration,
           "validation_reward": hist.validation_reward, "wall_time": hist.wall_time,
           "rollbacks": hist.rollbacks, "train_config": dataclasses.asdict(tc)}
    if stop_at is not None:
        out["first_reached"] = {"value": stop_at,
                                "iterations": first_reached(hist.iteration, hist.validation_reward, stop_at)}
    if fresh:
        from mbptt_mjx.commands.organism import evaluate

        for s in fresh_seeds:
            out[f"fresh_eval_{fresh}_seed{s}"] = evaluate(train, ts, fresh, s)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", help="JSON file: a list of variants (see above)")
    p.add_argument("--only", type=list_type(nonneg_int, "indices"),
                   help="comma-separated indices of the spec's entries to run (default: all)")
    p.add_argument("--out", help="write the results (a JSON list, rewritten atomically after each entry)")
    p.add_argument("--fresh", type=nonneg_int, default=0, metavar="EPISODES",
                   help="also score each seed's final parameters on this many fresh episodes (default: 0, off)")
    p.add_argument("--fresh-seed", type=list_type(seed, "seeds"), default=(1,), metavar="S[,S...]",
                   help="the fresh episodes' seed, or several comma-separated (one sample each, the same "
                        "training scored on each; default: 1)")
    p.add_argument("--stop-at", type=float, metavar="REWARD",
                   help="stop each entry once every seed's validation reward has reached REWARD, and record "
                        "each seed's first iteration there (default: train the whole schedule)")
    args = p.parse_args(argv)
    try:
        with open(args.spec) as f:
            specs = json.load(f)
        if not isinstance(specs, list) or not all(isinstance(s, dict) and "name" in s for s in specs):
            raise ValueError("the spec must be a JSON list of objects, each with a 'name'")
        idx = args.only if args.only else list(range(len(specs)))
        bad = [i for i in idx if not 0 <= i < len(specs)]
        if bad:
            raise ValueError(f"--only indices {bad} are out of range 0..{len(specs) - 1}")
    except (OSError, ValueError) as e:
        p.error(str(e))
    from mbptt_mjx.bench import device_name

    called = sys.argv if argv is None else ["scripts/sweep_organism.py", *argv]
    results = []
    for i in idx:
        try:
            r = run_entry(specs[i], args.fresh, tuple(args.fresh_seed), args.stop_at)
        except (TypeError, ValueError) as e:
            p.error(f"entry {i} ({specs[i]['name']!r}): {e}")
        r["device"], r["command"] = device_name(), " ".join(["python", *called])  # where and how it ran
        fresh = [(s, r[f"fresh_eval_{args.fresh}_seed{s}"]) for s in args.fresh_seed] if args.fresh else []
        print(f"{r['name']:28s} mean={r['mean']:.3f} per-seed={[round(x, 3) for x in r['final']]} "
              f"wall={r['wall_s']:.1f}s" + "".join(f" fresh seed {s}={f['mean_reward']:.3f} (lowest "
                                                   f"{min(f['per_seed']):.3f})" for s, f in fresh)
              + (f" first {args.stop_at} at {r['first_reached']['iterations']}" if args.stop_at is not None else ""),
              flush=True)
        results.append(r)
        if args.out:
            from mbptt_mjx.checkpoint import atomic_write_json

            atomic_write_json(args.out, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
