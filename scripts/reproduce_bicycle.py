"""Regenerate thesis figs 4.5 and 4.6 for the analytic bicycle, plus a results table.

Fig. 4.5: the tanh wrapper vs none, with and without early termination (|omega|
>= pi/9), K seeds trained by BPTT; validation curves of the mean tanh-wrapped
return and the mean survival time with 95% bands over seeds, and (dashed) the
code's logged quantity, the batch maximum. Fig. 4.6: paths to the goals and the
roll traces of rides of the trained actors (no tanh vs tanh, no early
termination). The table (markdown) gives the final numbers and the issue's
targets: balanced fraction and mean progress ratio on fresh rides (goals 30 m
away, up to --goal-angle degrees off), and Randløv's long task (goal 1 km away,
radius 10 m, random initial headings, 60,000 steps).

    python scripts/reproduce_bicycle.py --out results/bicycle            # thesis settings
    python scripts/reproduce_bicycle.py --seeds 3 --iterations 300 ...   # a smaller run

Everything runs through the library (mbptt_mjx.experiments.bicycle, mbptt_mjx.learn).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import jax
import numpy as np

from mbptt_mjx import checkpoint as ckpt
from mbptt_mjx import figures
from mbptt_mjx.experiments import bicycle as B
from mbptt_mjx.learn.fit import fit
from mbptt_mjx.learn.rollout import rollout
from mbptt_mjx.learn.train import make_train, unstack
from mbptt_mjx.tasks.bicycle import BicycleTaskConfig

VARIANTS = {  # name -> (tanh, terminate)
    "tanh": (True, False),
    "no-tanh": (False, False),
    "tanh+terminate": (True, True),
    "no-tanh+terminate": (False, True),
}
LABELS = {"tanh": "tanh, no early termination", "no-tanh": "no tanh, no early termination",
          "tanh+terminate": "tanh, early termination", "no-tanh+terminate": "no tanh, early termination"}


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="results/bicycle", help="folder for PNGs, table.md, results.json, runs/")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--iterations", type=int, default=1000)
    p.add_argument("--batch-size", type=int, default=100)
    p.add_argument("--lr", type=float, default=1e-2)
    p.add_argument("--grad-clip", type=float, default=1.0, help="global-norm clip; 0: none (the thesis's code)")
    p.add_argument("--eval-every", type=int, default=50)
    p.add_argument("--val-episodes", type=int, default=100)
    p.add_argument("--goal-angle", type=float, default=90.0, help="training/eval goals up to this many degrees off")
    p.add_argument("--eval-episodes", type=int, default=1000, help="fresh rides for the target numbers")
    p.add_argument("--long-episodes", type=int, default=100, help="rides of the 1 km task (0: skip)")
    p.add_argument("--long-steps", type=int, default=60_000)
    p.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated subset of the variants")
    p.add_argument("--train-only", action="store_true",
                   help="train (or resume) the variants and stop: no figures, targets or table. Variants trained "
                   "in parallel processes this way, into one --out, are reported by a last run without it")
    return p.parse_args(argv)


def train_variant(name: str, args, out: Path) -> dict:
    tanh, terminate = VARIANTS[name]
    exp = B.BicycleConfig(task=BicycleTaskConfig(tanh=tanh, terminate=terminate, goal_angle=args.goal_angle))
    cfg = dataclasses.replace(B.default_train_config(exp), iterations=args.iterations, batch_size=args.batch_size,
                              lr=args.lr, grad_clip=args.grad_clip or None, eval_every=args.eval_every,
                              val_episodes=args.val_episodes)
    env = B.make_env(exp)
    trainer = make_train(env, exp.actor, cfg)
    seeds = list(range(args.seeds))
    run_dir = out / "runs" / name
    val_keys = jax.random.split(jax.random.key(cfg.val_seed), cfg.val_episodes)
    val = jax.jit(jax.vmap(lambda p: B.evaluate(env, trainer.policy, p, val_keys)))
    template = trainer.init(seeds)
    # survival: steps before the ride ended (early termination) or, without
    # termination, before the bike first fell (|omega| > pi/15)
    curve = {"iteration": [], "tanh_return": [], "survival": [], "max_tanh_return": [], "max_survival": [],
             "balanced": [], "wall_s": []}
    surv_key = "survival" if terminate else "upright_steps"
    t0 = time.perf_counter()

    def record(it, ts_params):
        o = jax.tree_util.tree_map(np.asarray, val(ts_params))  # (K, N)
        curve["iteration"].append(it)
        curve["tanh_return"].append(o["tanh_return"].mean(1).tolist())
        curve["survival"].append(o[surv_key].mean(1).tolist())
        curve["max_tanh_return"].append(o["tanh_return"].max(1).tolist())
        curve["max_survival"].append(o[surv_key].max(1).tolist())
        curve["balanced"].append(o["balanced"].mean(1).tolist())
        curve["wall_s"].append(time.perf_counter() - t0)
        print(f"[{name}] it {it}: tanh return {np.mean(curve['tanh_return'][-1]):.2f}, "
              f"survival {np.mean(curve['survival'][-1]):.0f}, balanced {np.mean(curve['balanced'][-1]):.2f} "
              f"({curve['wall_s'][-1]:.0f} s)", flush=True)

    resume = (run_dir / "checkpoints").exists()
    saved = run_dir / "curve.json"  # written at every validation, so an interrupted run keeps its curve
    if resume and saved.exists():
        curve.update(json.loads(saved.read_text()))
    if not curve["iteration"]:
        record(0, template.params)

    def hook(it, ts, _hist):
        if curve["iteration"] and it <= curve["iteration"][-1]:
            return  # already recorded before an interruption
        record(it, ts.params)
        ckpt.atomic_write_json(saved, curve)

    ts, _ = fit(trainer, seeds, out_dir=run_dir, meta={"experiment": "bicycle", "config": exp.to_json()},
                progress=False, hooks=[hook], resume=resume)
    return {"name": name, "exp": exp, "trainer": trainer, "ts": ts, "curve": curve, "run_dir": str(run_dir)}


def band(x):
    m, h = figures.mean_ci95(np.asarray(x, float), axis=1)  # (points, seeds): Student-t band over seeds
    return m, m - h, m + h


def fig_4_5(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    for row, terminate in enumerate((False, True)):
        for res in results:
            tanh, term = VARIANTS[res["name"]]
            if term != terminate:
                continue
            c = res["curve"]
            colour = "tab:blue" if tanh else "tab:red"
            label = "tanh wrapper" if tanh else "no tanh wrapper"
            for col, (key, mkey) in enumerate((("tanh_return", "max_tanh_return"), ("survival", "max_survival"))):
                ax = axes[row, col]
                m, lo, hi = band(c[key])
                ax.plot(c["iteration"], m, color=colour, label=f"{label}: mean")
                ax.fill_between(c["iteration"], lo, hi, color=colour, alpha=0.2)
                ax.plot(c["iteration"], np.mean(c[mkey], 1), color=colour, ls="--", lw=1,
                        label=f"{label}: batch max (code's log)")
        title = "early termination at |omega| >= pi/9" if terminate else "no early termination (omega clipped to +-pi/2)"
        axes[row, 0].set_title(f"({'ab'[row]}) {title}", fontsize=10, loc="left")
        axes[row, 0].set_ylabel("tanh-wrapped return")
        axes[row, 1].set_ylabel("survival: steps before the reset" if terminate
                                else "steps before falling (|omega| > pi/15)")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("iteration")
    axes[0, 0].legend(fontsize=7)
    k = len(results[0]["curve"]["tanh_return"][0])
    fig.suptitle(f"Fig. 4.5 (analytic bicycle): validation means over {k} seeds, 95% bands", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def rides(res: dict, n: int, seed: int, steps: int = 1000):
    """(front paths (n, T+1, 2), omega (n, T+1), goals (n, 2)) of the best seed's actor."""
    import jax.numpy as jnp

    trainer = res["trainer"]
    best = int(np.argmax(res["curve"]["tanh_return"][-1]))
    params = unstack(res["ts"].params, best)
    env = trainer.env
    starts = jax.vmap(env.reset)(jax.random.split(jax.random.key(seed), n))

    def one(s):
        _, traj = rollout(env, trainer.policy, params, s, steps, record=True)
        b = traj.state.body
        path = jnp.concatenate([s.body.front[None], b.front])
        om = jnp.concatenate([s.body.omega[None], b.omega])
        return path, om

    path, om = jax.jit(jax.vmap(one))(starts)
    return np.asarray(path), np.asarray(om), np.asarray(starts.task.goal)


def fig_4_6(results: dict, path: Path, n: int = 8) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 9))
    colours = plt.cm.tab10(np.arange(n) % 10)
    for col, name in enumerate(("no-tanh", "tanh")):
        if name not in results:
            continue
        paths, om, goals = rides(results[name], n, seed=46)
        ax, axr = axes[0, col], axes[1, col]
        for i in range(n):
            ax.plot(paths[i, :, 0], paths[i, :, 1], color=colours[i], lw=1.2)
            ax.plot(*goals[i], marker="x", color=colours[i], ms=9, mew=2)
            axr.plot(np.degrees(om[i]), color=colours[i], lw=1)
        ax.plot(0, 0, "ko", ms=4)
        ax.set_aspect("equal")
        ax.set_title(f"({'ac'[col]}) paths, {LABELS[name]}", fontsize=10, loc="left")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        axr.set_title(f"({'bd'[col]}) roll omega, {LABELS[name]}", fontsize=10, loc="left")
        axr.axhline(12, color="k", ls=":", lw=0.8)
        axr.axhline(-12, color="k", ls=":", lw=0.8)
        axr.set_xlabel("step t (0.01 s)")
        axr.set_ylabel("omega (degrees; dotted: fallen at 12)")
        for a in (ax, axr):
            a.grid(alpha=0.3)
    fig.suptitle("Fig. 4.6 (analytic bicycle): rides of the best seed to goals 30 m away (x)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def targets(res: dict, args) -> dict:
    """Fresh-ride numbers of every seed of a variant, on the training task and on the 1 km task."""
    from mbptt_mjx.commands.bicycle import evaluate_checkpoint

    trainer, ts = res["trainer"], res["ts"]
    short = evaluate_checkpoint(trainer, ts, args.eval_episodes, seed=2024)
    out = {"goal_30m": {k: short[k] for k in ("balanced_fraction", "mean_progress_ratio", "goal_reached_fraction")},
           "goal_30m_per_seed": [{k: s[k] for k in ("balanced_fraction", "mean_progress_ratio")}
                                 for s in short["per_seed"]]}
    if args.long_episodes:
        long_exp = dataclasses.replace(res["exp"], task=dataclasses.replace(
            res["exp"].task, goal_distance=1000.0, goal_radius=10.0, goal_angle=180.0, horizon=args.long_steps))
        long_trainer = make_train(B.make_env(long_exp), long_exp.actor, trainer.cfg)
        t = time.perf_counter()
        lg = evaluate_checkpoint(long_trainer, ts, args.long_episodes, seed=1998)
        out["goal_1km"] = {k: lg[k] for k in ("balanced_fraction", "goal_reached_fraction")}
        out["goal_1km_per_seed"] = [s["goal_reached_fraction"] for s in lg["per_seed"]]
        out["goal_1km_eval_s"] = time.perf_counter() - t
    return out


def table(results: list[dict], tgt: dict, args) -> str:
    k = args.seeds
    lines = [
        f"Analytic bicycle, {k} seeds x {args.iterations} iterations x batch {args.batch_size} x 1000 steps, "
        f"Adam lr {args.lr:g}, grad clip {args.grad_clip or 'none'}; goals 30 m away up to {args.goal_angle:g} deg off. "
        f"Validation: {args.val_episodes} fixed rides; targets: {args.eval_episodes} fresh rides per seed.",
        "",
        "| variant | tanh return (mean +- 95%) | survival (steps) | balanced | progress ratio | 1 km goal reached |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for res in results:
        c = res["curve"]
        m, lo, hi = band(c["tanh_return"])
        s = np.mean(c["survival"][-1])
        t = tgt.get(res["name"], {})
        g = t.get("goal_30m", {})
        lk = t.get("goal_1km", {})
        lines.append(
            f"| {LABELS[res['name']]} | {m[-1]:.2f} +- {hi[-1] - m[-1]:.2f} | {s:.0f} | "
            f"{g.get('balanced_fraction', float('nan')):.3f} | {g.get('mean_progress_ratio', float('nan')):.3f} | "
            + (f"{lk['goal_reached_fraction']:.3f} |" if lk else "- |"))
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    args = parse(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    names = [n.strip() for n in args.variants.split(",") if n.strip()]
    bad = [n for n in names if n not in VARIANTS]
    if bad:
        raise SystemExit(f"unknown variant {bad[0]!r}; choose from {list(VARIANTS)}")
    print(f"devices: {jax.devices()}", flush=True)
    results = [train_variant(n, args, out) for n in names]
    if args.train_only:
        return 0
    fig_4_5(results, out / "fig4_5.png")
    by_name = {r["name"]: r for r in results}
    fig_4_6(by_name, out / "fig4_6.png")
    tgt = {}
    for r in results:
        tgt[r["name"]] = targets(r, args)
        print(f"[{r['name']}] targets: {json.dumps(tgt[r['name']])}", flush=True)
    md = table(results, tgt, args)
    (out / "table.md").write_text(md)
    ckpt.atomic_write_json(out / "results.json", {
        "args": vars(args), "device": f"{jax.devices()[0].platform}: {jax.devices()[0].device_kind}",
        "curves": {r["name"]: r["curve"] for r in results}, "targets": tgt})
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
