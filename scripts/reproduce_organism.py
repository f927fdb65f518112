#!/usr/bin/env python
"""Reproduce the organism's BPTT results of the thesis (figs 4.3, 5.4, 5.6, table 6.1).

Each row is one `mbptt organism train` run of several seeds (run in parallel
processes with ``--jobs``); the script then evaluates every run on a fresh
sample (`mbptt organism eval`) and writes, under ``--out``:

* ``table.md`` / ``table.json``: our numbers beside the thesis's;
* ``fig4_3_fixed.png``, ``fig5_4_poe_mgu.png``, ``fig5_6_ablation.png``,
  ``table6_1_memory.png``: learning curves with 95% bands over seeds;
* ``fig4_4_fixed_paths.png``, ``fig5_5_poe_paths.png``: top-down paths;
* ``runs/<row>/``: every run folder (metrics, checkpoints), resumable.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

# row -> (train options, thesis number or None, label)
ROWS = {
    "fixed_none": (["--task", "fixed", "--memory", "none"], 25.5, "fixed food, no memory (fig 4.3)"),
    "poe_none": (["--memory", "none"], 10.76, "POE, sensor, no memory (table 6.1, fig 5.6)"),
    "poe_identity": (["--memory", "identity"], 17.35, "POE, identity memory (table 6.1)"),
    "poe_mgu": (["--memory", "mgu"], 22.74, "POE, MGU (fig 5.4: ~22.5; table 6.1: 22.74)"),
    "poe_mgu_thesis": (["--memory", "mgu", "--no-shortcuts", "--sensor-gain", "1", "--optimizer", "adam", "--lr", "1e-3",
                        "--schedule", "constant", "--grad-clip", "0", "--batch-size", "100", "--iterations", "10000"],
                       22.74, "POE, MGU, the thesis's actor and optimiser (10,000 iterations)"),
    "poe_gru": (["--memory", "gru"], None, "POE, GRU"),
    "poe_lstm": (["--memory", "lstm"], 23.88, "POE, full LSTM (table 6.1)"),
    "poe_caru": (["--memory", "caru"], 19.56, "POE, CARU (table 6.1)"),
    "poe_nosensor_none": (["--memory", "none", "--no-sensor"], None, "POE, no sensor, no memory (fig 5.6: fails)"),
    "poe_nosensor_mgu": (["--memory", "mgu", "--no-sensor"], None, "POE, no sensor, MGU (not run in the thesis)"),
}


def run(cmd: list[str], log: Path) -> int:
    with open(log, "a") as f:
        return subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT).returncode


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="results/organism", help="results folder")
    p.add_argument("--rows", default=",".join(ROWS), help=f"comma-separated rows from {list(ROWS)}")
    p.add_argument("--body", default="analytic", choices=["analytic", "mjx"])
    p.add_argument("--seeds", type=int, default=10, help="seeds per row")
    p.add_argument("--iterations", type=int, help="iterations per run (default: the tuned default)")
    p.add_argument("--eval-episodes", type=int, default=10_000, help="fresh evaluation episodes per seed")
    p.add_argument("--jobs", type=int, default=1, help="rows trained in parallel processes")
    p.add_argument("--report-only", action="store_true",
                   help="train nothing: evaluate the run folders already under --out and write the report")
    p.add_argument("--extra", default="", help="extra options passed to every `mbptt organism train`")
    args = p.parse_args(argv)
    rows = [r for r in args.rows.split(",") if r]
    for r in rows:
        if r not in ROWS:
            p.error(f"unknown row {r!r}; choose from {list(ROWS)}")
    out = Path(args.out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    mbptt = [sys.executable, "-m", "mbptt_mjx.cli", "organism"]

    def train(row: str) -> tuple[str, int]:
        d = out / "runs" / row
        cmd = [*mbptt, "train", "--body", args.body, *ROWS[row][0], "--seeds", str(args.seeds),
               "--out", str(d), "--no-progress", *args.extra.split()]
        if args.iterations and "--iterations" not in cmd:
            cmd += ["--iterations", str(args.iterations)]
        if (d / "checkpoints").is_dir():
            cmd.append("--resume")
        d.mkdir(parents=True, exist_ok=True)
        print(f"[{row}] {' '.join(cmd[2:])}", file=sys.stderr, flush=True)
        code = run(cmd, d / "train.log")
        print(f"[{row}] finished with exit code {code}", file=sys.stderr, flush=True)
        return row, code

    if args.report_only:
        codes = {r: 0 if (out / "runs" / r / "metrics.json").exists() else 1 for r in rows}
    else:
        with ThreadPoolExecutor(max(1, args.jobs)) as pool:
            codes = dict(pool.map(train, rows))

    results = {}
    for row in rows:
        d = out / "runs" / row
        if codes[row] != 0:
            results[row] = {"error": f"training failed (see {d / 'train.log'})"}
            continue
        ev = subprocess.run([*mbptt, "eval", str(d), "--episodes", str(args.eval_episodes), "--seed", "1", "--json"],
                            capture_output=True, text=True)
        metrics = json.loads((d / "metrics.json").read_text())
        results[row] = {"metrics": metrics, "eval": json.loads(ev.stdout) if ev.returncode == 0 else None}
    write_report(out, rows, results, args)
    return 0 if all(c == 0 for c in codes.values()) else 1


def write_report(out: Path, rows: list[str], results: dict, args) -> None:
    import numpy as np

    from mbptt_mjx import figures
    from mbptt_mjx.bodies.point_mass import PointMassBody
    from mbptt_mjx.tasks.organism import OrganismEnv, expected_omniscient_return, stand_still_return

    bound = expected_omniscient_return(OrganismEnv(PointMassBody()))

    lines = ["| row | thesis | ours: final validation (mean ± 95% CI over seeds) | fresh eval | omniscient on that sample "
             "| best seed | seeds | iterations |",
             "|---|---|---|---|---|---|---|---|"]
    table = {}
    for row in rows:
        r = results[row]
        label, thesis = ROWS[row][2], ROWS[row][1]
        if "error" in r:
            lines.append(f"| {label} | {thesis or '—'} | {r['error']} | | | | | |")
            continue
        per_seed = np.asarray(r["metrics"]["per_seed_final_validation_reward"])
        mean, half = figures.mean_ci95(per_seed[None, :], axis=1)
        ev = r["eval"]
        its = r["metrics"]["curve"]["iteration"][-1]
        thesis_s = f"{thesis}" if thesis is not None else "—"
        ev_s = f"{ev['mean_reward']:.2f} ± {ev['stderr']:.2f}" if ev else "—"
        bound_s = f"{ev['omniscient_mean']:.2f}" if ev else "—"
        table[row] = {"label": label, "thesis": thesis, "validation_mean": float(mean[0]),
                      "validation_ci95": float(half[0]), "per_seed": per_seed.tolist(),
                      "eval_mean": ev and ev["mean_reward"], "eval_stderr": ev and ev["stderr"],
                      "eval_omniscient": ev and ev["omniscient_mean"], "iterations": its,
                      "train_time_s": r["metrics"].get("train_time_s"), "rollbacks": r["metrics"].get("rollback_count"),
                      "machine": r["metrics"].get("machine")}
        lines.append(f"| {label} | {thesis_s} | {mean[0]:.2f} ± {half[0]:.2f} | {ev_s} | {bound_s} | {per_seed.max():.2f} | "
                     f"{len(per_seed)} | {its} |")
    lines.append("")
    lines.append(f"Omniscient upper bound (POE and fixed food): {bound:.2f} on one sample of 200,000 starts "
                 "(its expectation: 25.21, `tasks.organism.expected_omniscient_return`). "
                 f"Standing still on POE: {stand_still_return():.3f}.")
    lines.append(f"Body: {args.body}; validation: the fixed 10,000-episode set; fresh eval: "
                 f"{args.eval_episodes} new episodes (seed 1), ± one standard error.")
    (out / "table.md").write_text("\n".join(lines) + "\n")
    (out / "table.json").write_text(json.dumps(table, indent=2) + "\n")

    def curves(names):
        c = {}
        for n in names:
            if n in rows and "metrics" in results[n]:
                m = results[n]["metrics"]["curve"]
                c[ROWS[n][2].split(" (")[0]] = (m["iteration"], m["validation_reward"])
        return c

    try:
        import matplotlib  # noqa: F401
    except ImportError:
        print("matplotlib is not installed: figures skipped (run again with --report-only)", file=sys.stderr)
        print((out / "table.md").read_text())
        return
    figs = {
        "fig4_3_fixed.png": (["fixed_none"], "Fixed food (fig. 4.3)"),
        "fig5_4_poe_mgu.png": (["poe_mgu", "poe_mgu_thesis"], "POE with MGU memory (fig. 5.4)"),
        "fig5_6_ablation.png": (["poe_mgu", "poe_none", "poe_nosensor_none", "poe_nosensor_mgu"], "Ablation (fig. 5.6)"),
        "table6_1_memory.png": (["poe_none", "poe_identity", "poe_mgu", "poe_gru", "poe_lstm", "poe_caru"],
                                "Memory types (table 6.1)"),
    }
    for name, (names, title) in figs.items():
        c = curves(names)
        if c:
            figures.learning_curve_png(out / name, c, title=f"{title}, {args.body} body",
                                     hlines={f"omniscient bound {bound:.2f}": bound})
    for src, dst in [("fixed_none", "fig4_4_fixed_paths.png"), ("poe_mgu", "fig5_5_poe_paths.png")]:
        f = out / "runs" / src / "trajectories.png"
        if f.exists():
            shutil.copyfile(f, out / dst)
    print((out / "table.md").read_text())


if __name__ == "__main__":
    sys.exit(main())
