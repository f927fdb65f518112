#!/usr/bin/env python
"""How much more a trained bicycle controller's own rides allow, and a controller fitted to that.

A trained controller scores a progress ratio on a fixed set of rides; the kinematic estimate
(`scripts/bicycle_progress_bound.py`) says what a rider that leans in at once could score. This script
separates the two parts of the gap between them: what the bicycle's dynamics cost (time to lean in and
out) and what the learner left. For each ride it adds a correction u_t, one per control step, to the
controller's action (a_t = actor(obs_t) + u_t, the task clipping the sum to its limits as always) and
climbs the ride's own return by gradient ascent through the body (BPTT over the whole ride, Adam, every
ride's corrections its own: the rides share nothing), keeping each ride's best corrections. The best
rides' mean progress ratio is then a score that the body reaches on those very rides: a lower bound on
what a better controller could score there, and its distance to the controller's score is the learner's
share of the gap (docs/bicycle_mjx.md, "What the learner leaves").

With `--distill DIR` it then fits the controller to the corrected rides (their observations and the
actions taken, a supervised fit by Adam) and writes the fitted controller as a run folder: the
trajectory-improvement-then-regression step of PODS (Mora et al., "PODS: Policy Optimization via
Differentiable Simulation", ICML 2021), with the corrections found by BPTT through the body. The fitted
controller is a feedback controller like any trained one: evaluate it on fresh rides (`mbptt bicycle eval
DIR --seed 2`), not on the rides it was fitted to.

The rides are `mbptt bicycle eval`'s: `--rides N` takes its `--episodes N --seed S` sample, so the
controller's numbers here are that command's.

    python scripts/bicycle_open_loop_oracle.py \\
        assets/bicycle/mjx_benchmark_from_scratch/seed0_fine/ckpt_00000020.npz \\
        --rides 100 --iterations 40 --lr 0.005 --out assets/bicycle/mjx_benchmark_open_loop_oracle.json \\
        --save-corrections u.npy --distill runs/distilled
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any, Callable

import numpy as np


def _corrected_steps(env: Any, policy: Callable, params: Any, start: Any, u: Any, remat: bool) -> tuple[Any, tuple]:
    """The one loop of this script: `env` from the State `start` under `policy` plus the corrections `u`
    ((T, action size): step t adds u[t] to the policy's action). Returns the final State and, per step,
    the Trajectory (reward, done), the observation, the action taken clipped to the actor's range [-1, 1]
    (as the task clips it) and whether the ride was still going. `remat`: each control step recomputed in
    the backward pass (as `rollout(..., remat=True)`)."""
    import jax
    import jax.numpy as jnp

    from mbptt_mjx.learn.rollout import Trajectory

    def step(s, u_t):
        a = policy(params, s.obs) + u_t
        n = env.step(s, a)
        return n, (Trajectory(n.reward, n.done), s.obs, jnp.clip(a, -1.0, 1.0), ~s.done)

    return jax.lax.scan(jax.checkpoint(step, prevent_cse=False) if remat else step, start, u)


def corrected_ride(env: Any, policy: Callable, params: Any, start: Any, u: Any) -> tuple[Any, dict]:
    """One ride of :func:`_corrected_steps` (recomputed in the backward pass): its return and
    `experiments.bicycle.ride_outcomes`' outcomes."""
    from mbptt_mjx.experiments.bicycle import ride_outcomes
    from mbptt_mjx.learn.rollout import episode_return, survival

    final, (traj, _, _, _) = _corrected_steps(env, policy, params, start, u, remat=True)
    ret = episode_return(traj)
    return ret, ride_outcomes(env, final, ret, survival(traj), u.shape[0])


def optimise(env: Any, policy: Callable, params: Any, starts: Any, iterations: int, lr: float,
             report: Callable[[int, dict], None] | None = None, every: int = 5) -> dict:
    """Gradient ascent on each ride's return over its corrections (zero at first; Adam at rate `lr`,
    `iterations` updates) from the batched States `starts`. Returns the controller's outcomes (the
    corrections at zero: iteration 0), each ride's best outcomes over the iterations (by return), those best
    corrections, and the history. `report(iteration, row)` is called every `every` iterations and at the end."""
    import jax
    import jax.numpy as jnp
    import optax

    if not (isinstance(iterations, int) and iterations >= 0):
        raise ValueError(f"iterations must be a non-negative integer, got {iterations!r}")
    if not (lr > 0 and np.isfinite(lr)):
        raise ValueError(f"lr must be a positive number, got {lr!r}")
    rides = int(jax.tree_util.tree_leaves(starts)[0].shape[0])
    u = jnp.zeros((rides, env.horizon, env.action_size), jax.tree_util.tree_leaves(params)[0].dtype)

    def loss(u):
        ret, out = jax.vmap(lambda s, c: corrected_ride(env, policy, params, s, c))(starts, u)
        return -jnp.sum(ret), (ret, out)

    grad = jax.jit(jax.value_and_grad(loss, has_aux=True))
    opt = optax.adam(lr)
    update = jax.jit(lambda g, st, u: (lambda up, st2: (optax.apply_updates(u, up), st2))(*opt.update(g, st, u)))
    state = opt.init(u)
    best: dict = {}
    best_u = np.zeros(u.shape, np.float32)
    history = []
    t0 = time.perf_counter()
    for it in range(iterations + 1):
        (_, (ret, out)), g = grad(u)
        ret = np.asarray(ret)
        out = {k: np.asarray(v) for k, v in out.items()}
        better = ret > best["return"] if best else np.ones(rides, bool)
        best_u[better] = np.asarray(u)[better]
        best = {k: np.where(better, v, best.get(k, v)) for k, v in out.items()}
        if it == 0:
            controller = out
        if it % every == 0 or it == iterations:
            row = dict(iteration=it, seconds=time.perf_counter() - t0, mean_return=float(ret.mean()),
                       mean_progress_ratio=float(out["progress_ratio"].mean()),
                       balanced_fraction=float(out["balanced"].mean()),
                       best_mean_return=float(best["return"].mean()),
                       best_mean_progress_ratio=float(best["progress_ratio"].mean()),
                       best_balanced_fraction=float(best["balanced"].mean()))
            history.append(row)
            if report is not None:
                report(it, row)
        if it < iterations:
            u, state = update(g, state, u)
    return dict(controller=controller, best=best, best_corrections=best_u, history=history)


def recorded_rides(env: Any, policy: Callable, params: Any, starts: Any, u: Any) -> tuple[Any, Any, Any]:
    """The rides of :func:`corrected_ride` from the batched `starts` under the corrections `u` ((rides, T,
    action size)), recorded: each step's observation, the action taken (clipped to the actor's range) and
    whether the ride was still going (a ride ended at a fall is frozen: its later steps teach nothing).
    Shapes (rides, T, ...)."""
    import jax

    def ride(s, c):
        return _corrected_steps(env, policy, params, s, c, remat=False)[1][1:]

    return jax.jit(jax.vmap(ride))(starts, u)


def distill(actor: Any, params: Any, obs: Any, actions: Any, alive: Any, steps: int, lr: float) -> tuple[Any, list]:
    """Fit the actor (`policy.apply_actor` with config `actor`, starting from `params`) to `actions` at `obs`
    (the steps where `alive`): full-batch Adam at rate `lr` for `steps` updates on the mean squared error.
    Returns the fitted parameters and the loss before the first update and after every 100th and the last."""
    import jax
    import jax.numpy as jnp
    import optax

    from mbptt_mjx.policy import apply_actor

    if not (isinstance(steps, int) and steps > 0):
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    x = obs.reshape(-1, obs.shape[-1])
    y = actions.reshape(-1, actions.shape[-1])
    w = alive.reshape(-1).astype(y.dtype)

    def loss(p):
        pred = jax.vmap(lambda o: apply_actor(actor, p, o))(x)
        return jnp.sum(w[:, None] * (pred - y) ** 2) / (jnp.sum(w) * y.shape[-1])

    opt = optax.adam(lr)

    @jax.jit
    def update(p, st):
        value, g = jax.value_and_grad(loss)(p)
        up, st = opt.update(g, st, p)
        return optax.apply_updates(p, up), st, value

    p, st = params, opt.init(params)
    losses = []
    for i in range(steps):
        p, st, value = update(p, st)
        if i % 100 == 0:
            losses.append(float(value))
    losses.append(float(loss(p)))
    return p, losses


def main(argv: list[str] | None = None) -> int:
    from mbptt_mjx.commands.options import positive_float, positive_int, seed

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("checkpoint", help="a bicycle run's checkpoint file or run folder (its first seed is used)")
    p.add_argument("--rides", type=positive_int, default=100,
                   help="the first N rides of `mbptt bicycle eval --episodes N --seed SEED`'s sample")
    p.add_argument("--seed", type=seed, default=1, help="the rides' sample (as eval's --seed)")
    p.add_argument("--iterations", type=positive_int, default=40, help="Adam updates of the corrections")
    p.add_argument("--lr", type=positive_float, default=0.005,
                   help="Adam's rate on the corrections, in the actor's output units (torque / 2 N m, lean / 0.02 m)")
    p.add_argument("--every", type=positive_int, default=5, help="report (and write --out) every N updates")
    p.add_argument("--out", help="JSON file for the outcomes (rewritten atomically at every report)")
    p.add_argument("--save-corrections", metavar="FILE.npy",
                   help="also save each ride's best corrections, (rides, steps, 2) float32, at the end")
    p.add_argument("--corrections", metavar="FILE.npy",
                   help="take the corrections from this file (--save-corrections' output for the same checkpoint, "
                        "--rides and --seed) instead of optimising them (then --iterations and --out are not used)")
    p.add_argument("--distill", metavar="DIR",
                   help="fit the controller to the corrected rides (their observations and actions) and write the "
                        "fitted controller as a run folder DIR (a new or empty folder) that `mbptt bicycle eval` "
                        "and `train --init-from` read")
    p.add_argument("--distill-steps", type=positive_int, default=3000, help="full-batch Adam updates of the fit")
    p.add_argument("--distill-lr", type=positive_float, default=1e-3, help="Adam's rate of the fit")
    args = p.parse_args(argv)
    if args.corrections and not args.distill:
        p.error("--corrections is only used by --distill: name the run folder to write")

    import os
    from pathlib import Path

    import jax

    from mbptt_mjx.bodies import randlov as phys
    from mbptt_mjx.checkpoint import atomic_write_json
    from mbptt_mjx.cli import CLIError
    from mbptt_mjx.commands import common
    from mbptt_mjx.commands.bicycle import rebuild
    from mbptt_mjx.experiments.bicycle import check_rides, summarise

    if args.distill and Path(args.distill).exists() and any(Path(args.distill).iterdir()):
        print(f"error: --distill {args.distill}: the folder exists and is not empty: choose a new folder",
              file=sys.stderr)
        return 2
    try:
        train, ts, meta = common.load_checkpoint(args.checkpoint, rebuild)
        check_rides(train.env.body, args.rides, f"--rides {args.rides}")
    except (CLIError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    given = None
    if args.corrections:
        given = np.load(args.corrections)
        want = (args.rides, train.env.horizon, train.env.action_size)
        if given.shape != want:
            print(f"error: --corrections {args.corrections} holds shape {given.shape}; this checkpoint's rides "
                  f"(--rides {args.rides}) need {want}", file=sys.stderr)
            return 2
    env = train.env
    params = jax.tree_util.tree_map(lambda x: x[0], ts.params)
    keys = jax.random.split(jax.random.key(args.seed), args.rides)  # eval's sample: the same keys
    starts = jax.vmap(env.reset)(keys)
    if given is not None:
        return _distill(args, train, meta, params, starts, jax.numpy.asarray(given))
    angles = np.degrees(np.asarray(jax.vmap(lambda s: phys.goal_angle(env.body.bike(s.body), s.task.goal))(starts)))
    head = dict(command=" ".join(["python", "scripts/bicycle_open_loop_oracle.py"] + list(argv or sys.argv[1:])),
                checkpoint=args.checkpoint, checkpoint_iteration=meta["iteration"], body=env.body.name,
                rides=args.rides, seed=args.seed, lr=args.lr, steps=env.horizon,
                machine={**common.machine_info(), "load_average_1min": os.getloadavg()[0]})
    rows: list[dict] = []

    def report(it: int, row: dict) -> None:
        print(f"update {it:4d}: return {row['mean_return']:.3f} (best per ride {row['best_mean_return']:.3f}), "
              f"progress ratio {row['mean_progress_ratio']:.4f} (best {row['best_mean_progress_ratio']:.4f}), "
              f"balanced {row['balanced_fraction']:.2f} (best {row['best_balanced_fraction']:.2f}), "
              f"{row['seconds']:.0f} s", flush=True)
        rows.append(row)
        if args.out:
            atomic_write_json(args.out, dict(head, iterations_done=it, history=rows))

    t0 = time.perf_counter()
    out = optimise(env, train.policy, params, starts, args.iterations, args.lr, report, args.every)
    per_ride = [dict(goal_angle_deg=float(a), controller_progress_ratio=float(c), best_progress_ratio=float(b),
                     controller_return=float(cr), best_return=float(br), best_balanced=bool(bb),
                     mean_abs_correction=[float(x) for x in np.abs(u).mean(axis=0)])
                for a, c, b, cr, br, bb, u in zip(angles, out["controller"]["progress_ratio"],
                                                  out["best"]["progress_ratio"], out["controller"]["return"],
                                                  out["best"]["return"], out["best"]["balanced"],
                                                  out["best_corrections"])]
    summary = {which: {k: summarise(out[which])[k] for k in ("mean_return", "mean_progress_ratio", "balanced_fraction")}
               for which in ("controller", "best")}
    print(f"controller: progress ratio {summary['controller']['mean_progress_ratio']:.4f}; with the best corrections: "
          f"{summary['best']['mean_progress_ratio']:.4f} ({summary['best']['balanced_fraction']:.0%} balanced)")
    if args.save_corrections:
        np.save(args.save_corrections, out["best_corrections"])
    if args.out:
        atomic_write_json(args.out, dict(head, iterations_done=args.iterations, wall_s=time.perf_counter() - t0,
                                         summary=summary, history=out["history"], rides_detail=per_ride))
    if args.distill:
        return _distill(args, train, meta, params, starts, jax.numpy.asarray(out["best_corrections"]))
    return 0


def _distill(args: argparse.Namespace, train: Any, meta: dict, params: Any, starts: Any, u: Any) -> int:
    """--distill: fit the controller to the rides under corrections `u` and write it as a run folder."""
    from pathlib import Path

    from mbptt_mjx.learn.fit import History, save_checkpoint
    from mbptt_mjx.learn.train import start_from

    obs, actions, alive = recorded_rides(train.env, train.policy, params, starts, u)
    fitted, losses = distill(train.actor, params, obs, actions, alive, args.distill_steps, args.distill_lr)
    print(f"distilled: mean squared error {losses[0]:.3g} -> {losses[-1]:.3g} over {args.distill_steps} updates")
    ts = start_from(train.optimizer, train.init([0]), fitted)
    run_meta = {"experiment": "bicycle", "config": meta["config"],
                "distilled_from": dict(checkpoint=args.checkpoint, checkpoint_iteration=meta["iteration"],
                                       corrections=args.corrections or "optimised in this run", rides=args.rides,
                                       seed=args.seed, lr=args.lr, iterations=args.iterations,
                                       distill_steps=args.distill_steps, distill_lr=args.distill_lr,
                                       loss=losses)}
    Path(args.distill).mkdir(parents=True, exist_ok=True)
    save_checkpoint(args.distill, ts, None, History(), 0, [0], train, run_meta)
    print(f"wrote {args.distill} (evaluate: mbptt bicycle eval {args.distill} --episodes 500 --seed 2 --json)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
