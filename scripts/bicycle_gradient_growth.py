#!/usr/bin/env python
"""How fast the BPTT gradient of a bicycle ride grows with its length, body by body.

For each body, `--rides` rides from the task's default starts are run under a
controller that keeps every one of them upright, and the gradient of the
ride's return up to step k with respect to the actor's parameters is taken
for every k in `--marks` (one reverse pass per mark, `jax.jacrev`). The
output lists each ride's gradient norm at each mark, and their median and
largest: where the norm grows by orders of magnitude over a few hundred
steps, a full-horizon gradient is dominated by a few exploding rides and
says little about how to steer (docs/bicycle_mjx.md, "Why BPTT through the
MJX bicycle is hard").

Controllers: on the analytic body the first seed of `--checkpoint` (a run
trained on it; default the committed goal90 run); on an MJX body the linear
roll/steer controller kp = 2, a = 2.5, b = 0.3, kd = 0.3 of
scripts/bicycle_linear_controllers.py (it balances all 16 of its randomised
rides on both MJX bodies), held in the thesis actor's shortcut weights
(`experiments.bicycle.linear_controller_params`). Each MJX body is measured
with each of `--contact-timeconsts` (the tyres' contact stiffness).

    python scripts/bicycle_gradient_growth.py --out assets/bicycle/gradient_growth.json
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mbptt_mjx.commands.options import list_type, positive_float, positive_int  # noqa: E402

KP, A, B, KD = 2.0, 2.5, 0.3, 0.3  # the linear controller (scripts/bicycle_linear_controllers.py's units)


def controller(body: str, checkpoint: str, timeconst: float | None = None):
    """(env, policy, params, what) for `body` (an MJX body's tyre contacts with time constant `timeconst`)."""
    from mbptt_mjx.experiments.bicycle import BicycleConfig, linear_controller_params, linear_gains, make_env
    from mbptt_mjx.policy import apply_actor

    if body == "analytic":
        import jax

        from mbptt_mjx.commands import bicycle as bicycle_cmd
        from mbptt_mjx.commands.common import load_checkpoint

        train, ts, _ = load_checkpoint(checkpoint, lambda meta: bicycle_cmd.rebuild(meta, expect_body="analytic"))
        params = jax.tree_util.tree_map(lambda x: x[0], ts.params)
        return train.env, train.policy, params, f"first seed of {checkpoint}"
    exp = BicycleConfig(body=body, contact_timeconst=timeconst)
    env = make_env(exp)
    params = linear_controller_params(exp, env, linear_gains(KP, A, B, KD))
    return env, (lambda p, o: apply_actor(exp.actor, p, o)), params, \
        f"linear controller kp={KP}, a={A}, b={B}, kd={KD} in the thesis actor"


def growth(body: str, rides: int, steps: int, marks: list[int], checkpoint: str,
           timeconst: float | None = None) -> dict:
    import jax
    import jax.numpy as jnp
    import numpy as np

    from mbptt_mjx.learn.rollout import rollout

    env, policy, params, what = controller(body, checkpoint, timeconst)
    keys = jax.random.split(jax.random.key(3), rides)
    states = jax.vmap(env.reset)(keys)
    at = jnp.asarray(marks) - 1

    def partial_returns(p):  # (rides, marks), and whether each ride stayed up (as `evaluate` counts it)
        final, traj = jax.vmap(lambda s0: rollout(env, policy, p, s0, steps))(states)
        return jnp.cumsum(traj.reward, axis=1)[:, at], final.task.balanced

    t0 = time.perf_counter()
    jac, balanced = jax.jit(jax.jacrev(partial_returns, has_aux=True))(params)
    sq = sum(jnp.sum(leaf ** 2, axis=tuple(range(2, leaf.ndim))) for leaf in jax.tree_util.tree_leaves(jac))
    norms = np.asarray(jnp.sqrt(sq))  # (rides, marks)
    balanced = np.asarray(balanced)
    med = np.median(norms, axis=0)
    dt = float(env.params.dt)
    # the median's growth rate over the marks: a least-squares line through log(median) against time
    rate = float(np.polyfit(np.asarray(marks) * dt, np.log(med), 1)[0])
    return {"body": body, "contact_timeconst": getattr(env.body, "contact_timeconst", None), "controller": what,
            "rides": rides, "steps": steps, "marks": marks,
            "balanced_fraction": float(balanced.mean()), "norms": norms.tolist(),
            "median": med.tolist(), "largest": norms.max(axis=0).tolist(),
            "median_growth_per_s": rate, "wall_s": time.perf_counter() - t0}


def _timeconst(text: str) -> float | None:
    """--contact-timeconsts entry: 'default' (None: the body's own) or a positive time in s."""
    return None if text == "default" else positive_float(text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bodies", default="analytic,mjx-randlov,mjx-benchmark", help="comma-separated bicycle bodies")
    p.add_argument("--rides", type=positive_int, default=8, help="rides per body (the task's default starts, seed 3)")
    p.add_argument("--marks", type=list_type(positive_int, "step counts"), default=[50, 100, 150, 200, 250, 300],
                   help="comma-separated steps k: the gradient of the return up to step k (the last is the ride's "
                        "length; default 50,100,150,200,250,300)")
    p.add_argument("--checkpoint", default=str(ROOT / "assets" / "bicycle" / "goal90"),
                   help="the analytic body's controller: a run folder or checkpoint trained on it")
    p.add_argument("--contact-timeconsts", type=list_type(_timeconst, "time constants ('default' or s)"),
                   default=[None, 0.02],
                   help="MJX bodies: comma-separated tyre contact time constants in s, each a row ('default': "
                        "the body's, 2 timesteps; default default,0.02)")
    p.add_argument("--out", help="write the results as JSON (atomically)")
    args = p.parse_args(argv)
    from mbptt_mjx.experiments.bicycle import BODIES

    bodies = [b for b in args.bodies.split(",") if b]
    bad = [b for b in bodies if b not in BODIES]
    if bad or not bodies:
        p.error(f"unknown body {bad or args.bodies!r}; choose from {', '.join(BODIES)}")
    marks, timeconsts = sorted(set(args.marks)), args.contact_timeconsts
    rows = []
    for body, tc in [(b, t) for b in bodies for t in ([None] if b == "analytic" else timeconsts)]:
        try:
            row = growth(body, args.rides, marks[-1], marks, args.checkpoint, tc)
        except ValueError as e:
            p.error(str(e))
        rows.append(row)
        where = "" if row["contact_timeconst"] is None else f" (contact time constant {row['contact_timeconst']:g} s)"
        print(f"{body}{where}: {row['balanced_fraction']:.0%} of {args.rides} rides balanced; gradient norm at steps "
              f"{marks}: median {[f'{x:.3g}' for x in row['median']]}, largest "
              f"{[f'{x:.3g}' for x in row['largest']]} (median grows {row['median_growth_per_s']:.2f}/s)", flush=True)
    if args.out:
        import os

        from mbptt_mjx.checkpoint import atomic_write_json
        from mbptt_mjx.commands.common import machine_info

        atomic_write_json(args.out, {
            "command": "python scripts/bicycle_gradient_growth.py " + " ".join(sys.argv[1:] if argv is None else argv),
            "machine": {**machine_info(), "load_average_1min": os.getloadavg()[0]}, "bodies": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
