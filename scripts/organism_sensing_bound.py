"""Upper bounds on what an organism that only senses the food where it stands can score on POE.

The omniscient organism (25.21) knows the pile from the start; a sensing one does not, and its first
reading says nothing of the pile's direction. `mbptt_mjx.tasks.organism_sensing` computes two upper
bounds by giving it more than it can sense: the pile revealed after its first move (chosen knowing
|c| and z), or after its second (chosen knowing also |p_1 - c|, which leaves the pile and its mirror
image). No sensing organism scores more in expectation. With --compare, each committed sweep's
trained seeds are set beside them: their expected score is 25.21 minus their gap to the omniscient
organism on the same fresh episodes (docs/organism.md, "How far from the best a sensing organism can do").

    python scripts/organism_sensing_bound.py --out assets/organism/sensing_bound.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import numpy as np

from mbptt_mjx.commands.options import list_type, positive_float, positive_int
from mbptt_mjx.tasks import organism_sensing as S

DEFAULT_COMPARE = ("assets/organism/sweeps/levers17_cpu_muon_batch200_24k.json",
                   "assets/organism/sweeps/levers20_h100_muon_hidden20x20_lr5e-3_memory32_batch200_48k_unroll30.json")


def compare_rows(paths, expectation: float, bound: float) -> list[dict]:
    """Per committed sweep entry and fresh sample: the seeds' expected score (expectation minus
    the gap to the omniscient organism on that sample) and its distance to `bound`."""
    rows = []
    for path in paths:
        with open(path) as f:
            entries = json.load(f)
        for e in entries:
            for key in sorted(k for k in e if k.startswith("fresh_eval_")):
                ev = e[key]
                gaps = [ev["omniscient_mean"] - s for s in ev["per_seed"]]
                rows.append({
                    "file": path, "entry": e["name"], "sample": key, "seeds": len(gaps),
                    "mean_reward": ev["mean_reward"], "omniscient_mean": ev["omniscient_mean"],
                    "gap_mean": float(np.mean(gaps)), "gap_largest": float(np.max(gaps)),
                    "expected_mean": expectation - float(np.mean(gaps)),
                    "expected_worst_seed": expectation - float(np.max(gaps)),
                    "below_bound": bound - (expectation - float(np.mean(gaps))),
                })
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--radii", type=positive_int, default=160,
                   help="midpoints in the pile's distance for the second-move bound (the omniscient organism "
                        "on this grid shows the grid's error)")
    p.add_argument("--angles", type=positive_int, default=720,
                   help="midpoints in the pile's direction for the second-move bound")
    p.add_argument("--fine-radii", type=positive_int, default=400,
                   help="midpoints in the distance for the first-move bound and the omniscient check")
    p.add_argument("--fine-angles", type=positive_int, default=720,
                   help="midpoints in the direction for the first-move bound and the omniscient check")
    p.add_argument("--first-speeds", type=list_type(positive_float, "speeds"), default="0.001,0.05,0.2",
                   help="speeds of the first move tried by the second-move bound (standing still is always tried)")
    p.add_argument("--first-step", type=positive_float, default=2.5,
                   help="degrees between the first moves tried, over [0, 45] (the square's symmetry repeats them)")
    p.add_argument("--second-step", type=positive_int, default=3,
                   help="degrees between the second moves tried (at speeds 0.1 and 0.2, and standing still)")
    p.add_argument("--compare", nargs="*", default=list(DEFAULT_COMPARE),
                   help="committed sweep JSONs (scripts/sweep_organism.py --fresh) whose seeds to set beside "
                        "the bounds; default: the defaults' ten seeds and the combined levers' ten seeds")
    p.add_argument("--out", help="write the results as JSON (atomically)")
    args = p.parse_args(argv)
    if any(not 0 < s <= 0.2 for s in args.first_speeds):
        p.error(f"--first-speeds must lie in (0, 0.2] (the task's top speed), got {args.first_speeds}")

    task = S.SensingTask()
    first_degrees = np.arange(0, 45 + 1e-9, args.first_step)
    t0 = time.perf_counter()
    omni = S.omniscient_expectation(task, radii=args.fine_radii, angles=args.fine_angles)
    omni_coarse = S.omniscient_expectation(task, radii=args.radii, angles=args.angles)
    first = S.first_move_bound(task, radii=args.fine_radii, angles=args.fine_angles)
    second = S.second_move_bound(task, radii=args.radii, angles=args.angles, first_speeds=args.first_speeds,
                                 first_degrees=first_degrees,
                                 second_degrees=np.arange(0, 360, args.second_step))
    wall = time.perf_counter() - t0
    print(f"omniscient organism (the integral's check): {omni:.4f}")
    print(f"upper bound, the pile revealed after the first move:  {first['bound']:.4f} "
          f"(best first move: standing still at {sum(s == 0 for s in first['best_speed'])} of {len(first['r'])} distances)")
    print(f"upper bound, the pile revealed after the second move: {second['bound']:.4f} (its grid's error: "
          f"the omniscient organism scores {omni_coarse - omni:+.4f} on it)")
    rows = compare_rows(args.compare, omni, second["bound"])
    for r in rows:
        print(f"  {r['entry']} ({r['sample']}, {r['seeds']} seeds): gap to omniscient {r['gap_mean']:.3f} "
              f"(largest {r['gap_largest']:.3f}) -> expected {r['expected_mean']:.3f}, "
              f"{r['below_bound']:.3f} below the second-move bound")
    if args.out:
        from mbptt_mjx.checkpoint import atomic_write_json
        from mbptt_mjx.host import cpu_model

        atomic_write_json(args.out, {
            "command": "python scripts/organism_sensing_bound.py " + " ".join(sys.argv[1:] if argv is None else argv),
            "task": dataclasses.asdict(task), "omniscient_expectation": omni,
            "omniscient_on_second_grid": omni_coarse,
            "first_move_bound": first["bound"], "second_move_bound": second["bound"],
            "first_move_best_speed_by_distance": dict(zip([round(r, 4) for r in first["r"]], first["best_speed"])),
            "second_move_best_first_speed_by_distance": dict(zip([round(r, 4) for r in second["r"]],
                                                                 second["best_first_speed"])),
            "grids": {"fine_radii": args.fine_radii, "fine_angles": args.fine_angles, "radii": args.radii, "angles": args.angles, "first_speeds": args.first_speeds,
                      "first_degrees": first_degrees.tolist(), "second_step_degrees": args.second_step,
                      "first_move_candidates": first["candidates"],
                      "second_move_candidates": [second["first_candidates"], second["second_candidates"]]},
            "trained": rows, "wall_s": wall, "machine": cpu_model()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
