"""Where a warm time-to-target process's seconds go (ad hoc, device session 22)."""
import json, os, sys, time
T0 = float(sys.argv[1]); T = {}
def mark(k): T[k] = round(time.time() - T0, 4)
mark("python_up")
import jax; mark("import_jax")
import jax.numpy as jnp
from mbptt_mjx import compile_cache; mark("import_cache")
compile_cache.enable(sys.argv[2])
body, target, ov = sys.argv[3], float(sys.argv[4]), json.loads(sys.argv[5])
jax.devices(); mark("backend")
jnp.zeros(3).block_until_ready(); mark("first_op")
import dataclasses
from mbptt_mjx.experiments.organism import OrganismConfig, default_train_config, make_env
from mbptt_mjx.learn.fit import fit, stop_at
from mbptt_mjx.learn.train import make_train
mark("import_rest")
actor = dataclasses.replace(OrganismConfig().actor, hidden=tuple(ov.pop("hidden", [20])))
exp = OrganismConfig(body=body, actor=actor, memory_nodes=ov.pop("memory_nodes", 20))
cfg = dataclasses.replace(default_train_config(exp), **ov)
env = make_env(exp); mark("make_env")
train = make_train(env, exp.actor, cfg); mark("make_train")
chunks = []
def timed(name, fn):
    def call(*a):
        t = time.time(); out = jax.block_until_ready(fn(*a)); chunks.append((name, round(t - T0, 4), round(time.time() - t, 4)))
        return out
    return call
orig_init, orig_draw = train.init, train.draw
train = train._replace(chunk=timed("chunk", train.chunk), evaluate=timed("evaluate", train.evaluate),
                       init=timed("init", train.init), draw=timed("draw", train.draw))
def hook(it, _ts, hist):
    v = hist.validation_reward[-1][0]
    if "reached" not in T and v >= target:
        mark("reached"); T["iteration"] = it
    return "reached" in T
fit(train, [0], progress=False, hooks=[hook], precompile=os.environ.get("PRECOMPILE", "1") == "1")
mark("fit_returned")
import mbptt_mjx.learn.fit as _f
print(json.dumps({"code": _f.__file__, "marks": T, "calls": chunks[:16], "n_calls": len(chunks),
                  "chunk_total": sum(c[2] for c in chunks if c[0] == "chunk"),
                  "env": {k: os.environ.get(k) for k in ("XLA_PYTHON_CLIENT_PREALLOCATE", "JAX_PLATFORMS", "XLA_FLAGS", "PRECOMPILE")}}))
