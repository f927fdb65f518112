"""Probe: the seed-0 fine controller with its output weights on sin(psi_g) (the goal bearing) scaled by each
factor, on `mbptt bicycle eval`'s 100 rides (seed 1): python gain_scale.py CHECKPOINT 1,1.25,1.5,2,3
Prints: factor, balanced fraction, mean progress ratio, mean return."""
import sys, numpy as np, jax, jax.numpy as jnp
from mbptt_mjx.commands import common
from mbptt_mjx.commands.bicycle import rebuild
from mbptt_mjx.experiments.bicycle import evaluate, summarise
train, ts, meta = common.load_checkpoint(sys.argv[1], rebuild)
params = jax.tree_util.tree_map(lambda x: x[0], ts.params)
keys = jax.random.split(jax.random.key(1), 100)
ks = [float(x) for x in sys.argv[2].split(",")]
def scaled(k):
    p = [dict(l) for l in params]
    w = jnp.asarray(p[-1]["w"]); p[-1]["w"] = w.at[4, :].multiply(k)
    return p
stack = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[scaled(k) for k in ks])
out = jax.jit(lambda ps: jax.lax.map(lambda p: evaluate(train.env, train.policy, p, keys), ps))(stack)
for i, k in enumerate(ks):
    s = summarise(jax.tree_util.tree_map(lambda x: np.asarray(x[i]), out))
    print(k, round(s["balanced_fraction"], 3), round(s["mean_progress_ratio"], 4), round(s["mean_return"], 3))
