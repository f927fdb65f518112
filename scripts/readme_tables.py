#!/usr/bin/env python
"""Write the README's results tables from the result files committed under assets/.

Each table sits in README.md between ``<!-- generated: NAME -->`` and
``<!-- end: NAME -->``; this script rewrites what is between them from the
files named in TABLES (so a table cannot drift from its file), and with
``--check`` only says whether the README is up to date (exit 1 if not;
`tests/test_readme.py` runs it).

    python scripts/readme_tables.py            # rewrite README.md
    python scripts/readme_tables.py --check    # exit 1 if a table differs
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ASSETS = ROOT / "assets"


def _load(rel: str):
    return json.loads((ASSETS / rel).read_text())


def machine(device: str | dict | None) -> str:
    """A short machine name from a result's device string or metrics.json's machine record."""
    recorded_isa = cores = None
    if isinstance(device, dict):
        recorded_isa, cores = device.get("vector_isa"), device.get("cpu_count")
        device = device.get("device", "")
    d = (device or "").lower()
    if "h100" in d:
        return "H100"
    if "h200" in d:
        return "H200"
    if d.startswith("cpu"):
        name = "2-core CPU" if "2 cores" in d or d == "cpu" or cores == 2 else device
        # the widest vector extension, where the result records it (host.cpu_vector_isa): the same
        # 2-core machine came as an AVX-512 host and later an AVX2 one, and their timings differ
        isa = next((label for key, label in (("avx512", "AVX-512"), ("avx2", "AVX2")) if key in (recorded_isa or d)), None)
        return f"{name} ({isa})" if isa and name == "2-core CPU" else name
    return device or "—"


def _num(x, fmt=".2f"):
    return "—" if x is None else format(x, fmt)


def organism_table(rel: str) -> str:
    """The table 6.1 reproduction of `reproduce_organism.py` (its table.json)."""
    t = _load(rel)
    lines = ["| row | thesis | ours: validation (mean ± 95% CI over seeds) | worst seed | best seed | fresh eval "
             "(± s.e.) | omniscient on that sample | seeds | iterations | rollbacks | training time | machine |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in t.values():
        seeds = r["per_seed"]
        tt = r.get("train_time_s")
        lines.append(
            f"| {r['label']} | {r['thesis'] if r['thesis'] is not None else '—'} | "
            f"{r['validation_mean']:.2f} ± {r['validation_ci95']:.2f} | {min(seeds):.2f} | {max(seeds):.2f} | "
            f"{_num(r['eval_mean'])} ± {_num(r['eval_stderr'])} | {_num(r['eval_omniscient'])} | {len(seeds)} | "
            f"{r['iterations']:,} | {r.get('rollbacks', '—') if r.get('rollbacks') is not None else '—'} | "
            f"{'—' if tt is None else f'{tt / 60:.1f} min'} | {machine(r.get('machine')) if r.get('machine') else '—'} |")
    return "\n".join(lines)


# first file first: bench_gpu_h100.json also holds MJX rows of the earlier body (velocity servo, 2 substeps);
# bench_cpu_organism_2cores*.json (2026-12-22, the written-out MGU backward) replace bench_cpu.json's organism rows
# (..._avx2_round1.json: the same command on the later AVX2 host, rows of their own machine),
# organism_h100_levers/ (2026-12-22, the same code on one H100) bench_gpu_h100.json's
# bicycle_mjx_gpu_ratio/ (2026-12-24, the committed rollout, one H100 and one H200; its h200.json after
# bicycle_mjx_cse/h200.json, so that the earlier 1,000-ride run stays the one shown; README.md there has every run)
THROUGHPUT_FILES = ["bench/organism_fast/sparse_mjx/call3_h100/thr_mjx_sparse_b1000.json",
                    "bench/organism_fast/sparse_mjx/call3_h100/thr_mjx_dense_b1000.json",
                    "bench/organism_fast/sparse_mjx/call2_h200/thr_mjx_sparse_b1000.json",
                    "bench/organism_fast/sparse_mjx/call2_h200/thr_mjx_dense_b1000.json",
                    "bench/bicycle_mjx_gpu_ratio/h100_factorisations.json", "bench/bicycle_mjx_gpu_ratio/h100_randlov.json",
                    "bench/bicycle_mjx_gpu_ratio/h100_unroll2.json", "bench/bicycle_mjx_gpu_ratio/h100.json", "bench/bicycle_mjx_cse/h200.json",
                    "bench/bicycle_mjx_gpu_ratio/h200.json", "bench/bicycle_mjx_cse/h200_barriers.json",
                    "bench/bicycle_mjx_unrolled/h100_1000.json", "bench/bicycle_mjx_unrolled/h100_10000.json",
                    "bench/bicycle_mjx_unrolled/h100_before_1000.json", "bench/bicycle_mjx_unrolled/cpu_after.json",
                    "bench/bicycle_mjx_unrolled/cpu_before.json",
                    "bench/organism_h100_levers/organism_h100_unroll1.json",
                    "bench/organism_h100_levers/organism_h100_unroll30.json",
                    "bench/bicycle_mjx_h100/remat.json", "bench/bicycle_mjx_h100/remat_10000.json",
                    "bench/organism_gradient_cpu/round1_huge-pages.json",
                    "bench/organism_gradient_cpu/round1_before_46163da.json",
                    "bench/bench_cpu_organism_2cores_avx2_round1.json",
                    "bench/bench_cpu_organism_2cores.json", "bench/bench_cpu_organism_2cores_microbatch250.json",
                    "bench/bench_cpu.json", "bench/bench_bicycle_mjx_cpu.json", "bench/bicycle_mjx_cpu_parts/cpu_1000_10000.json", "bench/bench_gpu_h100_mjx.json", "bench/bench_gpu_h100.json",
                    "bench/bicycle_mjx_h200/remat.json", "bench/bicycle_mjx_h200/plain.json"]


# the MJX bicycle's rows timed with the code before 2026-12-24: its substeps in a loop and four line-search
# steps (docs/bicycle_mjx.md, "The gradient at 4x a forward step")
LOOPED_BICYCLE_FILES = {"bench/bicycle_mjx_unrolled/h100_before_1000.json", "bench/bicycle_mjx_unrolled/cpu_before.json",
                        "bench/bicycle_mjx_h100/remat.json", "bench/bicycle_mjx_h100/remat_10000.json",
                        "bench/bench_bicycle_mjx_cpu.json", "bench/bicycle_mjx_h200/remat.json",
                        "bench/bicycle_mjx_h200/plain.json"}
# the MJX bicycle's remat rows timed with unrolled substeps but still with JAX's CSE barriers around each
# recomputed step (the rollout before 2026-12-24 04:50; docs/bicycle_mjx.md, "Without the CSE barriers"; the
# looped rows above had them too, and keep the older label): the stored gradient has none
BARRIER_BICYCLE_FILES = {"bench/bicycle_mjx_cse/h200_barriers.json", "bench/bicycle_mjx_unrolled/h100_1000.json",
                         "bench/bicycle_mjx_unrolled/h100_10000.json"}


# the MJX bicycle's remat rows timed with today's rollout, which keeps the factorisations for the backward pass
# (rollout.keep_factorisations; docs/bicycle_mjx.md, "Keeping the factorisations"); every other file's remat
# rows recomputed them
KEPT_FACTORISATION_FILES = {"bench/bicycle_mjx_gpu_ratio/h100_factorisations.json",
                            "bench/bicycle_mjx_gpu_ratio/h100_randlov.json", "bench/bicycle_mjx_gpu_ratio/h100_unroll2.json",
                            "bench/bicycle_mjx_cpu_parts/cpu_1000_10000.json"}


# the MJX organism's rows timed with models/organism.xml's mass matrix on MJX's sparse path (jacobian="sparse",
# 2026-12-25; docs/mjx_organism.md, "The mass matrix through MJX's sparse path"); every earlier file's MJX organism
# rows ran the dense one, factorised by LAPACK or cuSOLVER custom calls
SPARSE_ORGANISM_FILES = {"bench/organism_fast/sparse_mjx/call3_h100/thr_mjx_sparse_b1000.json",
                         "bench/organism_fast/sparse_mjx/call2_h200/thr_mjx_sparse_b1000.json"}


# the analytic organism's rows timed with the code before huge pages and the recomputed actor, on the
# host of the rows after them (docs/organism.md, "The gradient's page faults")
BEFORE_HUGE_PAGES_FILES = {"bench/organism_gradient_cpu/round1_before_46163da.json"}


def code_label(rel: str, row: dict) -> str:
    """Which earlier code of the MJX bicycle's gradient, or of the MJX organism's model, or of the analytic
    organism's gradient, a row of file `rel` timed ("" for today's)."""
    if rel in BEFORE_HUGE_PAGES_FILES:
        return "before huge pages (46163da)"
    if row["system"] == "organism" and row["body"] == "mjx":
        return "" if rel in SPARSE_ORGANISM_FILES else "dense mass matrix (before 2026-12-25)"
    if not row["body"].startswith("mjx-"):
        return ""
    if rel in LOOPED_BICYCLE_FILES:
        return "loops (before 2026-12-24)"
    if not row.get("remat") or rel in KEPT_FACTORISATION_FILES:
        return ""
    return "CSE barriers (76570cb)" if rel in BARRIER_BICYCLE_FILES else "factorisations recomputed (601e731)"


def throughput_table() -> str:
    lines = ["| system | body | batch | steps | machine | gradient | control steps/s forward | control steps/s with grad "
             "| grad / forward | `mjx.step` calls/s with grad | file |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    seen = set()
    for rel in THROUGHPUT_FILES:
        d = _load(rel)
        for r in d.get("organism", []) + d.get("bicycle", []):
            if "skipped" in r or r.get("compiled_only"):  # did not fit the device's memory; timed nothing
                continue
            older = code_label(rel, r)
            key = (r["system"], r["body"], r["batch"], r["steps"], machine(r["device"]), bool(r.get("remat")),
                   r.get("microbatch"), r.get("unroll", 1), older)
            if key in seen:  # the first file that has a row wins (the newer, dedicated run)
                continue
            seen.add(key)
            phys = r["physics_steps_per_s_grad"]
            grad = "remat" if r.get("remat") else "stored"
            if r.get("forward_microbatch"):
                grad += f", both passes in parts of {r['forward_microbatch']:,}"
            elif r.get("microbatch"):
                grad += f", parts of {r['microbatch']:,}"
            if r.get("unroll", 1) > 1:
                grad += f", unroll {r['unroll']}"
            if older:
                grad += f", {older}"
            lines.append(f"| {r['system']} | {r['body']} | {r['batch']:,} | {r['steps']:,} | {machine(r['device'])} | "
                         f"{grad} | {r['control_steps_per_s_forward']:.2e} | {r['control_steps_per_s_grad']:.2e} | "
                         f"{r['grad_over_forward']:.2f} | {'' if phys is None else f'{phys:.2e}'} | `{rel}` |")
    lines += ["", "gradient: \"stored\" keeps every control step's intermediate values for the backward pass; "
                  "\"remat\" (`--bicycle-remat`, `--organism-remat`) recomputes each control step in the backward "
                  "pass instead (all of it but its factorisations and triangular solves, which are kept), so that large MJX "
                  "batches fit; \"both passes in parts of N\": a CPU row of more MJX bicycle rides than one compiled call "
                  "takes there (512: docs/bicycle_mjx.md, \"Known problems\"), forward and gradient summed over parts of N "
                  "rides in one scan; \"unroll K\" (`--organism-unroll`, `--bicycle-unroll`, the trainer's "
                  "`--unroll`) runs K control steps per iteration of the rollout's loop; \"loops (before 2026-12-24)\": the "
                  "MJX bicycle as it was before its substeps were unrolled and its line search cut to one step "
                  "(docs/bicycle_mjx.md, \"The gradient at 4x a forward step\"); \"CSE barriers (76570cb)\": the "
                  "rollout's recomputed steps still fenced by JAX's CSE barriers, as before 2026-12-24 "
                  "(docs/bicycle_mjx.md, \"Without the CSE barriers\"); \"factorisations recomputed (601e731)\": the "
                  "remat rollout as it was before it kept the Cholesky factorisations and triangular solves for the "
                  "backward pass (docs/bicycle_mjx.md, \"Keeping the factorisations\"); \"dense mass matrix (before "
                  "2026-12-25)\": the MJX organism before its model's mass matrix moved to MJX's sparse path "
                  "(docs/mjx_organism.md, \"The mass matrix through MJX's sparse path\"); \"before huge pages (46163da)\": the "
                  "analytic organism before glibc was asked for huge pages for XLA's temporaries and before the actor was "
                  "recomputed in the backward pass, with each pass timed in its own block of repeats "
                  "(docs/organism.md, \"The gradient's page faults\")."]
    return "\n".join(lines)


def time_to_target_table() -> str:
    lines = ["| body | target | machine | seconds | at iteration | settings | note | file |",
             "|---|---|---|---|---|---|---|---|"]
    runs = [(r, "bench/ttt_cpu.json") for r in _load("bench/ttt_cpu.json")["time_to_target"]]
    for rel in ("bench/issue17_old_cpu.json", "bench/issue17_cpu.json"):  # one loaded core, old vs new code
        runs += [(r, rel) for r in _load(rel)["time_to_target"]]
    for m in _load("bench/ttt_mjx_gpu.json")["machines"].values():
        runs += [(r, "bench/ttt_mjx_gpu.json") for r in m["runs"]]
    for rel in ("bench/ttt_h200.json", "bench/ttt_h100.json", "bench/ttt_cpu_muon.json",
                "bench/ttt_cpu_muon_batch200.json", "bench/ttt_h100_muon.json", "bench/ttt_h100_muon_batch1000.json",
                "bench/ttt_h100_muon_batch3000.json", "bench/ttt_cpu_muon_200x24k.json",
                "bench/ttt_cpu_2cores_200x24k.json", "bench/ttt_cpu_2cores_200x24k_round2.json",
                # the other GPU levers of that day (organism_h100_levers/): docs/organism.md
                "bench/ttt_h100_200x24k.json", "bench/organism_h100_levers/ttt_h100_unroll30.json",
                # the time-to-target setting of 2026-12-23 (docs/organism.md, "Faster to 23.88")
                "bench/organism_fast/ttt_cpu_defaults_seed0.json", "bench/organism_fast/ttt_cpu_fast_seeds0-2.json",
                "bench/organism_fast/ttt_h100_defaults_seed0.json", "bench/organism_fast/ttt_h100_fast_unroll5_seeds0-4.json",
                "bench/organism_fast/ttt_h100_fast_unroll5_noprealloc_seeds0-2.json",
                "bench/organism_fast/ttt_h100_mjx_fast_noprealloc_seeds0-2.json",
                # batch 1,000 at lr 2e-2 on a GPU (docs/organism.md, "Faster to 23.88 on a GPU"); one
                # machine per call, each with its baseline (call 3 ran a variant not kept: not here)
                "bench/organism_fast/gpu_screen_h100/call1_ttt_setting.json",
                "bench/organism_fast/gpu_screen_h100/call1_ttt_batch1000_lr2e-2.json",
                "bench/organism_fast/gpu_screen_h100/call2_ttt_setting.json",
                "bench/organism_fast/gpu_screen_h100/call2_ttt_batch1000_lr2e-2.json",
                # 64 memory cells with the GPU setting on one H100, and the MJX organism's mass matrix dense
                # against sparse on one H200 and one H100 (docs/organism.md, "64 cells on one H100, and the MJX body's sparse mass matrix")
                "bench/organism_fast/sparse_mjx/call1_h100/a64_s0.json",
                "bench/organism_fast/sparse_mjx/call1_h100/a64_s1.json",
                "bench/organism_fast/sparse_mjx/call1_h100/a64_s2.json",
                "bench/organism_fast/sparse_mjx/call2_h200/mjx_dense_s1.json",
                "bench/organism_fast/sparse_mjx/call2_h200/mjx_sparse_s1.json",
                "bench/organism_fast/sparse_mjx/call2_h200/mjx_sparse_s0.json",
                "bench/organism_fast/sparse_mjx/call3_h100/mjx_dense_s0.json",
                "bench/organism_fast/sparse_mjx/call3_h100/mjx_sparse_s0.json",
                # the store of traced programs on and off, one H200 and one H100 (docs/organism.md, "Traced
                # programs on disk")
                *(f"bench/organism_fast/programs/call1_h200/{b}_{s}_s{k}.json" for b in ("mjx", "a64")
                  for k in range(3) for s in ("on", "off") if (b, s, k) != ("a64", "off", 2)),
                *(f"bench/organism_fast/programs/call2_h100/{b}_{s}_s{k}.json" for b in ("mjx", "a64")
                  for k in range(3) for s in ("on", "off") if s == "on" or k == 0),
                # the set-up programs in the store too, against the code before them, two H100s
                # (docs/organism.md, "The set-up programs in the store too")
                *(f"bench/organism_fast/setup_programs/call{n}_h100/{b}_{c}_s{k}.json" for n in (1, 2)
                  for b in ("mjx", "a64") for k in range(3) for c in ("new", "old") if c == "new" or k == 0),
                # huge pages and the recomputed actor against the code before them, both cores of the 2-core CPU
                # (docs/organism.md, "The gradient's page faults")
                *(f"bench/organism_gradient_cpu/ttt/round{k}{c}.json" for k in (1, 2) for c in ("_before_46163da", "")),
                # the final code on one H100, seeds 0-2, seed 0 against the code before (docs/organism.md,
                # "The final code on one H100")
                *(f"bench/organism_gradient_cpu/gpu/{f}.json" for f in (
                    "call4_h100/a64_new_s0", "call4_h100/a64_old_s0", "call4_h100/mjx_new_s0", "call4_h100/mjx_old_s0",
                    "call4_h100/a64_new_s1", "call5_h100/a64_new_s2", "call5_h100/mjx_new_s1", "call5_h100/mjx_new_s2"))):
        runs += [(r, rel) for r in _load(rel)["time_to_target"]]
    for r, rel in runs:
        o = r.get("overrides") or {}
        # the defaults of a row's day: rows without "optimizer" predate muon (Adam), rows without
        # "batch_size" the 200 x 24,000 schedule (300 x 10,000); an override wins over both
        ran = {"optimizer": r.get("optimizer", "adam"), "batch_size": r.get("batch_size", 300),
               "iterations": r.get("iterations", 10_000), **o}
        what = f" ({ran['optimizer']}, {ran['batch_size']:,} x {ran['iterations']:,})"
        settings = "training defaults" + what if not o else ", ".join(f"{k}={v}" for k, v in o.items()) + what
        note = r.get("note", "")
        if r.get("compile_cache") and "compile cache" not in note:
            note += f"; compile cache {r['compile_cache']}"
        for k, v in (r.get("xla_environment") or {}).items():  # set for the process: part of what ran
            note += f"; {k}={v}"
        if r.get("program_store") is not None:  # mbptt_mjx.learn.programs (rows since 2026-12-25)
            note += f"; store of traced programs on, {r['program_store']['entries_at_start']} kept at the start"
        if r.get("malloc") == "huge-pages":  # glibc asked for transparent huge pages (rows since 2026-12-25)
            note += "; huge pages"
        if r.get("process_seconds") and "from process launch" not in note and "process's start" not in note:
            note += f"; {r['process_seconds']:.1f} s from process launch"
        lines.append(f"| {r['body']} | {r['target']} | {machine(r['device'])} | "
                     f"{_num(r['seconds'], '.1f') if r['seconds'] is not None else 'not reached'} | "
                     f"{_num(r['iteration'], ',')} | {settings} | {note} | `{rel}` |")
    return "\n".join(lines)


def maze_table() -> str:
    sys.path.insert(0, str(ROOT))
    from mbptt_mjx.maze import MAZES, optimal_tour
    from mbptt_mjx.maze.table import THESIS

    d = _load("bench/maze_cpu.json")["maze"]
    res = d["results"]
    lines = ["| maze | optimal tour | memory Q (ours / thesis) | plain Q (ours / thesis) | wall follower (ours / thesis) |",
             "|---|---|---|---|---|"]
    for name, maze in MAZES.items():
        cells = []
        for algo in ("q-memory", "q", "wall-follower"):
            r, th = res[name][algo], THESIS[name][algo]
            cells.append(f"{r['mean']:.1f} ± {r['stderr']:.1f} / {th[0]:g}")
        lines.append(f"| {name.replace('_', ' ')} | {optimal_tour(maze)} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(f"{d['trials']} trials x {d['episodes']:,} episodes, {d['processes']} processes, "
                 f"{d['wall_s']:.0f} s for the full table (`assets/bench/maze_cpu.json`).")
    return "\n".join(lines)


def bicycle_table() -> str:
    base = ASSETS / "bicycle" / "goal90"
    train = json.loads((base / "metrics.json").read_text())
    near = json.loads((base / "eval_goal90.json").read_text())
    far = json.loads((base / "eval_1km.json").read_text())
    per = lambda res, k: ", ".join(f"{s[k]:.3f}" for s in res["per_seed"])  # noqa: E731
    seeds = len(train["per_seed_final_validation_reward"])
    return "\n".join([
        f"| check ({seeds} seeds, {train['curve']['iteration'][-1]} iterations, trained in "
        f"{train['train_time_s'] / 60:.1f} min on the {machine(train['machine'])}) | target | measured (per seed) |",
        "|---|---|---|",
        f"| rides balanced for {near['steps']:,} steps, goals {near['goal_distance']:g} m away up to "
        f"{near['goal_angle']:g} deg off ({seeds} x {near['episodes']} rides) | >= 95% | "
        f"{100 * near['balanced_fraction']:.1f}% ({per(near, 'balanced_fraction')}) |",
        f"| mean progress ratio, same rides | >= 0.9 | {near['mean_progress_ratio']:.3f} ({per(near, 'mean_progress_ratio')}) |",
        f"| Randløv's long task: {far['goal_distance'] / 1000:g} km goal, {far['goal_radius']:g} m radius, random "
        f"initial heading, {far['steps']:,} steps ({seeds} x {far['episodes']} rides) | >= 90% | "
        f"{100 * far['goal_reached_fraction']:.1f}% ({per(far, 'goal_reached_fraction')}) |",
    ])


def whipple_table() -> str:
    """The MuJoCo benchmark bicycle against the Whipple benchmark (`mbptt bicycle whipple`)."""
    d = _load("bicycle/whipple.json")
    ref, mj, pub, cmp = d["reference"], d["mujoco"], d["published"], d["comparison"]
    worst = max(abs(x) for pair in cmp["eigenvalue_part_relative_error_5"] for x in pair if x is not None)
    return "\n".join([
        "| quantity | published (Meijaard et al. 2007) | our linear reference | MuJoCo model | MuJoCo - published |",
        "|---|---|---|---|---|",
        f"| weave speed (m/s) | {pub['weave_speed']} | {ref['weave_speed']:.6f} | {mj['weave_speed']:.4f} | "
        f"{mj['weave_speed'] - pub['weave_speed']:+.4f} |",
        f"| capsize speed (m/s) | {pub['capsize_speed']} | {ref['capsize_speed']:.6f} | {mj['capsize_speed']:.4f} | "
        f"{mj['capsize_speed'] - pub['capsize_speed']:+.4f} |",
        f"| eigenvalues at 5 m/s, largest relative error of a real or imaginary part | | | | {100 * worst:.1f}% |",
    ])


def compare_table(rel: str = "bicycle/compare/compare.json", cases: tuple[str, ...] | None = None) -> str:
    """The analytic against the MJX (randlov) bicycle (`mbptt bicycle compare`): the rows of `cases`
    (None: all) of the file `rel`."""
    d = _load(rel)
    lines = ["| case | fell after (analytic) | fell after (MJX) | RMS roll difference (rad) | largest path deviation (m) "
             "| compared steps |", "|---|---|---|---|---|---|"]

    def fell(x):
        return "never" if x is None else f"{x:.2f} s"

    for case, r in d["cases"].items():
        if cases is not None and case not in cases:
            continue
        label = {"torque": f"torque T = {r.get('torque')} N m", "lean": f"lean d = {r.get('lean')} m",
                 "roll": f"initial roll {r.get('omega0')} rad",
                 "controller": f"trained controller ({r.get('trained_on')} body)"}.get(case, case)
        tf = r["time_to_fall_s"]
        lines.append(f"| {label} | {fell(tf['analytic'])} | {fell(tf['mujoco'])} | {r['rms_roll_difference_rad']:.4f} | "
                     f"{r['max_path_deviation_m']:.3f} | {r['compared_steps']} |")
    return "\n".join(lines)


def render_table() -> str:
    rows = _load("bench/render_cpu.json")["render"]
    lines = ["| size | camera | frames/s, render only | frames/s, render + encode | GL | machine (1-min load) |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['width']}x{r['height']} | {r['camera']} | {r['frames_per_s_render']:.1f} | "
                     f"{r['frames_per_s_render_and_encode']:.1f} | {r['backend']} | {machine(r['device'])} "
                     f"({r['load_average_1min']:.1f}) |")
    return "\n".join(lines)


def _baselines(env: str) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((ASSETS / "baselines").glob(f"{env}-*.json"))]


def baselines_maze_table() -> str:
    """Table 3.2's PPO/A2C/DQN rows rerun (scripts/reproduce_baselines.py, assets/baselines/maze-*.json)."""
    sys.path.insert(0, str(ROOT))
    from mbptt_mjx.maze import MAZES, optimal_tour
    from mbptt_mjx.maze.table import THESIS, THESIS_RL

    runs = {(r["config"]["maze"], r["config"]["memory"], r["config"]["algo"]): r for r in _baselines("maze")}
    algos = ("ppo", "a2c", "dqn")
    lines = ["| maze | memory | optimal tour | tabular Q, same observation (ours) | " + " | ".join(f"{a.upper()} (ours / thesis)"
                                                                     for a in algos) + " |",
             "|---|---|---|---|" + "---|" * len(algos)]
    tabular = _load("bench/maze_cpu.json")["maze"]["results"]
    budgets = set()
    for name in MAZES:
        for mem in ("table", "none"):
            if not any((name, mem, a) in runs for a in algos):
                continue
            cells = []
            for a in algos:
                r, th = runs.get((name, mem, a)), THESIS_RL[name][(a, mem)]
                if r is None:
                    cells.append(f"— / {th[0]:g}")
                    continue
                budgets.add((r["config"]["timesteps"], r["config"]["seeds"]))
                cells.append(f"{r['final']['mean']:.1f} ± {r['final']['stderr']:.1f} / {th[0]:g}")
            q = tabular[name]["q-memory" if mem == "table" else "q"]
            lines.append(f"| {name.replace('_', ' ')} | {'C[y,x,:] observed' if mem == 'table' else 'none'} | "
                         f"{optimal_tour(MAZES[name])} | {q['mean']:.1f} | " + " | ".join(cells) + " |")
    budget = ", ".join(f"{t:,} environment steps x {k} seeds" for t, k in sorted(budgets))
    lines += ["", f"Accumulated steps to reach every exit with the frozen deterministic policy (500 per exit not "
                  f"reached); mean ± s.e. over seeds. Ours: {budget} per agent (the thesis: 10 trials x 100,000 "
                  f"episodes, up to 50M steps); tabular Q: memory Q-learning with the memory, plain Q-learning without (the table above)."]
    return "\n".join(lines)


def _first_reaching(curve: dict, value: float, key: str):
    for x, v in zip(curve[key], curve["value"]):
        if v >= value:
            return x
    return None


def bc_first(b: dict) -> float:
    return b["curve"]["value"][0]


def baselines_organism_table() -> str:
    """The organism's baselines beside BPTT on the same validation set (assets/baselines/organism-*.json):
    every agent's budget, its seeds' mean, spread and worst seed, and how soon BPTT matches the mean."""
    lines = ["| task | agent | env steps x seeds | training time per seed | validation return: mean ± s.e. "
             "over seeds | worst seed | BPTT: steps to match the mean | BPTT: time to match it | "
             "BPTT at its end (steps, time) |", "|---|---|---|---|---|---|---|---|---|"]
    seeds = set()
    for task, title in (("fixed", "fixed food, no memory"), ("poe", "POE, MGU")):
        bpath = ASSETS / "baselines" / f"bptt_{task}.json"
        b = json.loads(bpath.read_text()) if bpath.exists() else None
        for r in (r for r in _baselines("organism") if r["config"]["task"] == task):
            f, cfg, times = r["final"], r["config"], r["train_time_s"]
            seeds.add(cfg["seeds"])
            se = f["details"][0]["stderr_over_episodes"] if len(f["per_seed"]) == 1 else f["stderr"]
            span = f"{times[0]:.0f} s" if len(times) == 1 else f"{min(times):.0f}-{max(times):.0f} s"
            row = (f"| {title} | {cfg['algo'].upper()} | {cfg['timesteps']:,} x {cfg['seeds']} | {span} | "
                   f"{f['mean']:.2f} ± {se:.2f} | {min(f['per_seed']):.2f} |")
            if b is None:
                lines.append(row + " — | — | — |")
                continue
            steps, secs = (_first_reaching(b["curve"], f["mean"], k) for k in ("env_steps", "wall_s"))
            bc = b["curve"]
            if steps == 0:  # BPTT's untrained actor already scores higher
                reach = (f"0 (its untrained actor: {bc_first(b):.2f})", "0 s")
            else:
                reach = ("not reached" if steps is None else f"{steps:,}", "—" if secs is None else f"{secs:.1f} s")
            lines.append(row + f" {reach[0]} | {reach[1]} | {b['final']:.2f} "
                         f"({bc['env_steps'][-1]:,}, {bc['wall_s'][-1]:.0f} s) |")
    spread = "± its s.e. over episodes (1 seed)" if seeds == {1} else "± the standard error over seeds"
    lines += ["", f"Mean return of the deterministic policy on the trainer's fixed validation set (10,000 episodes, "
                  f"seed 20231), {spread}; every agent has the same budget. BPTT: our trainer's tuned defaults, "
                  "1 seed, validated every 10 updates (its time includes compiling). One torch thread on one core "
                  "of the 2-core CPU; the thesis's budgets were far larger (`assets/baselines/`, docs/baselines.md)."]
    return "\n".join(lines)


def minutes_range(seconds: list[float]) -> str:
    """'24-27' (min-max in minutes), or '56' when they round alike (one seed)."""
    lo, hi = f"{min(seconds) / 60:.0f}", f"{max(seconds) / 60:.0f}"
    return lo if lo == hi else f"{lo}-{hi}"


def baselines_long_table() -> str:
    """The long-budget baselines (scripts/reproduce_baselines.py --long, assets/baselines/long/organism-*.json):
    every seed's final score, their spread and the worst seed, beside BPTT's end."""
    lines = ["| task | agent | env steps x seeds | training time per seed | final validation return: mean ± s.e. "
             "over seeds | worst seed | the mean curve: untrained, best after (at env steps) | BPTT at its end (steps, time) |",
             "|---|---|---|---|---|---|---|---|"]
    titles = {"fixed": "fixed food, no memory", "poe": "POE, MGU"}
    for path in sorted((ASSETS / "baselines" / "long").glob("organism-*.json")):
        r = json.loads(path.read_text())
        cfg, f, c = r["config"], r["final"], r["curve"]
        b = json.loads((ASSETS / "baselines" / f"bptt_{cfg['task']}.json").read_text())
        best = max(range(1, len(c["mean"])), key=lambda i: c["mean"][i])  # after the untrained point
        times = r["train_time_s"]
        score = f"{f['mean']:.2f} ± {f['stderr']:.2f}" if cfg["seeds"] > 1 else f"{f['mean']:.2f} (one seed)"
        lines.append(f"| {titles[cfg['task']]} | {cfg['algo'].upper()} | {cfg['timesteps']:,} x {cfg['seeds']} | "
                     f"{minutes_range(times)} min | {score} | "
                     f"{min(f['per_seed']):.2f} | {c['mean'][0]:.2f}, {c['mean'][best]:.2f} ({c['env_steps'][best]:,}) | "
                     f"{b['final']:.2f} ({b['curve']['env_steps'][-1]:,}, {b['curve']['wall_s'][-1]:.0f} s) |")
    lines += ["", "1M environment steps per seed: mean return of the deterministic policy on the same "
                  "validation set (10,000 episodes, seed 20231); ± the standard error over seeds. Standing still "
                  "scores 10.73 on POE. One torch thread on one core of the shared 2-core CPU "
                  "(`assets/baselines/long/`, docs/baselines.md)."]
    return "\n".join(lines)


# the mazes of scripts/reproduce_baselines.py's maze LONG_RUNS (every agent, the memory observed)
MAZE_LONG_MAZES = ("long_corridor", "cross", "complex_looped")


def baselines_maze_long_table() -> str:
    """The maze's long budgets (scripts/reproduce_baselines.py --long, assets/baselines/long/maze-*.json) beside
    the same agent's 30,000-step run: every seed's tour, their mean and the worst seed, and where the mean curve
    was at its best."""
    sys.path.insert(0, str(ROOT))
    from mbptt_mjx.maze import MAZES, optimal_tour

    short = {(r["config"]["maze"], r["config"]["memory"], r["config"]["algo"]): r for r in _baselines("maze")}
    lines = ["| maze | agent | optimal tour | env steps x seeds | training time per seed | tour: mean ± s.e. over "
             "seeds | every seed | the mean curve's best (at env steps) | at 30,000 steps x 3 seeds |",
             "|---|---|---|---|---|---|---|---|---|"]
    runs = sorted(((json.loads(p.read_text()), p.name) for p in (ASSETS / "baselines" / "long").glob("maze-*.json")),
                  key=lambda rn: (list(MAZES).index(rn[0]["config"]["maze"]), rn[1]))
    for r, _ in runs:
        cfg, f, c = r["config"], r["final"], r["curve"]
        best = min(range(len(c["mean"])), key=lambda i: c["mean"][i])
        before = short.get((cfg["maze"], cfg["memory"], cfg["algo"]))
        score = f"{f['mean']:.1f} ± {f['stderr']:.1f}" if cfg["seeds"] > 1 else f"{f['mean']:.1f} (one seed)"
        lines.append(f"| {cfg['maze'].replace('_', ' ')} | {cfg['algo'].upper()} | {optimal_tour(MAZES[cfg['maze']])} | "
                     f"{cfg['timesteps']:,} x {cfg['seeds']} | {minutes_range(r['train_time_s'])} min | {score} | "
                     f"{', '.join(f'{v:g}' for v in f['per_seed'])} | {c['mean'][best]:.1f} ({c['env_steps'][best]:,}) | "
                     + (f"{before['final']['mean']:.1f} ± {before['final']['stderr']:.1f} |" if before else "— |"))
    done = {(r["config"]["maze"], r["config"]["algo"]) for r, _ in runs}
    missing = [f"{m.replace('_', ' ')} {a.upper()}" for m in MAZE_LONG_MAZES for a in ("ppo", "a2c", "dqn")
               if (m, a) not in done]
    lines += ["", "The memory observed (C[y,x,:]); accumulated steps to reach every exit with the frozen deterministic "
                  "policy (500 per exit not reached, lower is better). Ten times the main table's budget on the three "
                  "mazes where an agent with the memory had not reached the optimal tour at 30,000 steps (long "
                  "corridor, cross, complex looped)"
                  + ("; a row with fewer than 3 seeds has only those yet" if any(r["config"]["seeds"] < 3 for r, _ in runs)
                     else "") + (f"; not run yet: {', '.join(missing)}" if missing else "") + ". One torch thread on one "
                  "core of the shared 2-core CPU (`assets/baselines/long/`, docs/baselines.md)."]
    return "\n".join(lines)


def baselines_lr_table() -> str:
    """The learning-rate sweep (scripts/reproduce_baselines.py --lr-sweep, assets/baselines/lr/lr_<rate>/):
    each agent's seed 0 on POE at each rate, beside seed 0 of its main run (the thesis's 1e-3)."""
    runs: dict[str, dict[float, dict]] = {}
    for path in sorted((ASSETS / "baselines" / "lr").glob("lr_*/organism-*.json")):
        r = json.loads(path.read_text())
        runs.setdefault(r["config"]["algo"], {})[r["config"]["lr"]] = r
    rates = sorted({lr for by_rate in runs.values() for lr in by_rate} | {1e-3})
    lines = ["| agent | " + " | ".join(f"lr {lr:g}{' (the main run)' if lr == 1e-3 else ''}: final (best)"
                                       for lr in rates) + " |", "|---|" + "---|" * len(rates)]
    for algo in ("sac", "td3", "ddpg", "ppo", "a2c"):
        main = next(r for r in _baselines("organism") if r["config"]["task"] == "poe" and r["config"]["algo"] == algo)
        cells = []
        for lr in rates:
            # at 1e-3, seed 0 of the main run: the same seed and settings but for the rate
            r = main if lr == 1e-3 else runs.get(algo, {}).get(lr)
            if r is None:
                cells.append("not run")
                continue
            curve = r["curve"]["per_seed"][0]
            cells.append(f"{r['final']['per_seed'][0]:.2f} ({max(curve[1:]):.2f})")
        lines.append(f"| {algo.upper()} | " + " | ".join(cells) + " |")
    lines += ["", "POE with MGU memory, 90,000 environment steps, seed 0, every other setting the main table's; "
                  "final: the validation return at the end; best: the highest validation during training "
                  "(every 9,000 steps, the untrained policy left out). Standing still scores 10.73 "
                  "(`assets/baselines/lr/`, docs/baselines.md)."]
    return "\n".join(lines)


BRAX_LEARNERS = {"bptt": "BPTT (ours)", "apg": "Brax APG", "ppo": "Brax PPO"}


def brax_compare_table() -> str:
    """Brax APG and PPO beside our BPTT (scripts/compare_brax.py, assets/baselines/compare_brax_*.json)."""
    from mbptt_mjx.baselines.config import BraxCompareConfig

    # an APG row timed with another gradient window than today's default (tuned: docs/baselines.md, "Tuning
    # APG"; the comparison's runs before the tuning used 60) says so
    default_window = BraxCompareConfig().apg_horizon
    files = sorted((ASSETS / "baselines").glob("compare_brax_*.json"))
    runs = [(p, json.loads(p.read_text())) for p in files]
    targets = sorted({t for _, r in runs for t in r["targets"]})
    bodies = sorted({"MJX" if r["body"] == "mjx" else r["body"] for _, r in runs})
    lines = ["| learner | machine (load) | seed | " + " | ".join(f"to {t:g}: time, env steps" for t in targets)
             + " | best (env steps) | stopped | file |", "|---|---|---|" + "---|" * len(targets) + "---|---|---|"]
    for p, r in runs:
        for name, x in r["learners"].items():
            cells = []
            for t in targets:
                hit = x["reached"].get(f"{t:g}")
                cells.append("not reached" if hit is None else f"{hit['train_s']:.1f} s, {hit['env_steps'] / 1e6:.1f}M")
            best = x["best"]
            load = f"{x['loadavg_start'][0]:.1f}-{x['loadavg_end'][0]:.1f}"
            where = machine(r["machine"])
            opt = (x.get("settings") or {}).get("optimizer") if name == "bptt" else None
            label = BRAX_LEARNERS[name] + (f", {opt}" if opt else "")
            window = (x.get("settings") or {}).get("horizon_length") if name == "apg" else None
            if window is not None and window != default_window:
                label += f", windows of {window} steps"
            if "_warm" in p.stem or (r.get("compile_cache") or {}).get("entries_at_start", 0) > 0:
                label += ", warm compile cache"
            lines.append(f"| {label} | {where} ({load}) | {r['config']['seed']} | " + " | ".join(cells)
                         + f" | {best['value']:.2f} ({best['env_steps'] / 1e6:.1f}M) | {x['stopped']} | "
                         f"`baselines/{p.name}` |")
    lines += ["", "Time from each learner's start (building its env and every compile included, its validations "
                  "excluded) to its first validation at or above the target, on the fixed 10,000-episode "
                  f"validation set (seed 20231); POE with MGU memory on the {'/'.join(bodies)} body; load: the "
                  "machine's 1-minute load average at the learner's start and end (the machine is shared). "
                  "docs/baselines.md has the settings and what was tried."]
    return "\n".join(lines)


TABLES = {
    "organism": lambda: organism_table("organism/table.json"),
    "organism_mjx": lambda: organism_table("organism_mjx/table.json"),
    "throughput": throughput_table,
    "time_to_target": time_to_target_table,
    "maze": maze_table,
    "bicycle": bicycle_table,
    "whipple": whipple_table,
    "compare": compare_table,
    "compare_mjx_trained": lambda: compare_table("bicycle/compare_mjx_trained/compare.json", ("controller",)),
    "render": render_table,
    "baselines_maze": baselines_maze_table,
    "baselines_organism": baselines_organism_table,
    "baselines_long": baselines_long_table,
    "baselines_maze_long": baselines_maze_long_table,
    "baselines_lr": baselines_lr_table,
    "baselines_brax": brax_compare_table,
}
BLOCK = re.compile(r"(<!-- generated: (\w+) -->\n)(.*?)(<!-- end: \2 -->)", re.S)


def render(readme: str) -> str:
    def sub(m):
        name = m.group(2)
        if name not in TABLES:
            raise SystemExit(f"readme_tables.py: README names an unknown table {name!r}; known: {', '.join(TABLES)}")
        return m.group(1) + TABLES[name]() + "\n" + m.group(4)

    return BLOCK.sub(sub, readme)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--check", action="store_true", help="change nothing; exit 1 if a README table differs")
    p.add_argument("--readme", default=str(ROOT / "README.md"), help="the README to check or rewrite")
    args = p.parse_args(argv)
    path = Path(args.readme)
    old = path.read_text()
    new = render(old)
    if args.check:
        if new != old:
            names = [m.group(2) for m in BLOCK.finditer(old)
                     if m.group(0) not in new]
            print(f"README tables out of date: {', '.join(names) or '?'} (run python scripts/readme_tables.py)",
                  file=sys.stderr)
            return 1
        return 0
    path.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
