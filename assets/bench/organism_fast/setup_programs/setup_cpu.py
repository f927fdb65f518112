"""The set-up programs of a fit's start (the seeds' initialisation, the draws of the validation and
monitor sets) through the store of traced programs against the plain jitted ones, warm, on this CPU.

For each body: one process fills a fresh compilation cache and store, then `--rounds` warm processes
each time the first call of the plain jitted program (the compilation cache answers its compile; JAX
still traces and lowers it) and of the stored one (loaded, no tracing), alternating which goes first.
`jax.export` is imported and a trivial stored program loaded before any timing (in a fit the first
stored program pays the export machinery's first use either way). A 1 x 64 actor, batch 1,000 and 32 memory cells on both bodies.

    python assets/bench/organism_fast/setup_programs/setup_cpu.py OUT.json [--rounds 3]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

CHILD = r'''
import json, sys, time
import jax, jax.numpy as jnp
from jax import export  # noqa: F401 - imported before any timing
from mbptt_mjx import compile_cache
compile_cache.enable(sys.argv[2])
from mbptt_mjx.experiments.organism import OrganismConfig, make_env
from mbptt_mjx.learn import programs
from mbptt_mjx.learn.train import TrainConfig, make_train
from mbptt_mjx.policy import ActorConfig

body, stored_first = sys.argv[1], sys.argv[3] == "1"
env = make_env(OrganismConfig(body=body, memory_nodes=32))
train = make_train(env, ActorConfig(hidden=(64,)), TrainConfig(batch_size=1000))
store, key = programs.folder(), {"bench": "setup_cpu", "body": body}
i32 = jax.ShapeDtypeStruct((), jnp.int32)

# the export machinery's first use in a process (deserializing, lowering an exported call) costs
# a few tenths of a second once; in a fit the first stored program pays it either way
_warm, _ = programs.compiled(lambda x: x + 1, (i32,), jax.tree_util.tree_structure(0), "warmup", key, store)
jax.block_until_ready(_warm(jnp.int32(1)))

def init(s):
    return jax.vmap(lambda x: train.init_one(jax.random.key(x)))(s)

def timed(f, *a):
    t = time.perf_counter()
    jax.block_until_ready(f(*a))
    return time.perf_counter() - t

def plain():
    return {"init": timed(train.init, [0]), "draw10000": timed(train.draw, jax.random.key(20231), 10000),
            "draw2000": timed(train.draw, jax.random.key(20232), 2000)}

def stored():
    out, loaded = {}, []
    sh = jax.tree_util.tree_structure(jax.eval_shape(lambda: train.init([0])))
    t = time.perf_counter()
    f, ok = programs.compiled(init, (jax.ShapeDtypeStruct((1,), jnp.int32),), sh, "init", key, store)
    jax.block_until_ready(f(jnp.asarray([0], jnp.int32)))
    out["init"] = time.perf_counter() - t; loaded.append(ok)
    for n, seed in ((10000, 20231), (2000, 20232)):
        sh = jax.tree_util.tree_structure(jax.eval_shape(lambda: train.draw(jax.random.key(0), n)))
        t = time.perf_counter()
        f, ok = programs.compiled(lambda s, n=n: train.draw(jax.random.key(s), n), (i32,), sh, f"draw{n}", key, store)
        jax.block_until_ready(f(jnp.int32(seed)))
        out[f"draw{n}"] = time.perf_counter() - t; loaded.append(ok)
    return out, loaded

if stored_first:
    s, loaded = stored(); p = plain()
else:
    p = plain(); s, loaded = stored()
print(json.dumps({"plain_s": p, "stored_s": s, "stored_loaded": loaded, "stored_first": stored_first}))
'''


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    env = dict(os.environ, MBPTT_PROGRAM_CACHE="on", JAX_PLATFORMS="cpu")
    result = {"machine": os.uname().nodename, "cpus": os.cpu_count(), "bodies": {}}
    for body in ("analytic", "mjx"):
        with tempfile.TemporaryDirectory() as cache:
            runs = []
            for r in range(args.rounds + 1):
                out = subprocess.run([sys.executable, "-c", CHILD, body, cache, str(r % 2)], env=env,
                                     capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1]
                runs.append(json.loads(out))
            result["bodies"][body] = {"filling_run": runs[0], "warm_runs": runs[1:]}
            print(body, json.dumps(runs[1:]))
    with open(args.out, "w") as f:
        json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
