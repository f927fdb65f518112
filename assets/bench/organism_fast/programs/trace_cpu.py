"""What the store of traced programs saves on the CPU: the Python tracing and lowering of the MJX
organism's training chunk and validation pass (the GPU setting: a 1 x 64 actor, 32 cells, batch 1,000,
chunks of 125), against loading the same two programs from the store (deserialize, lower the call,
compile it from a warm compilation cache). Each repeat in a fresh process (JAX keeps traced
programs in memory), store and compilation cache in one temporary folder filled by the first process.

    python assets/bench/organism_fast/programs/trace_cpu.py OUT.json [REPEATS]
"""
import json
import os
import subprocess
import sys
import tempfile
import time

CHILD = r'''
import dataclasses, json, sys, time
import jax
from mbptt_mjx import compile_cache
compile_cache.enable(sys.argv[1])
from mbptt_mjx.experiments.organism import OrganismConfig, default_train_config, make_env
from mbptt_mjx.learn import programs
from mbptt_mjx.learn.train import make_train
exp = OrganismConfig(body="mjx", actor=dataclasses.replace(OrganismConfig().actor, hidden=(64,)), memory_nodes=32)
cfg = dataclasses.replace(default_train_config(exp), batch_size=1000, iterations=3000, eval_every=125, lr=0.02)
train = make_train(make_env(exp), exp.actor, cfg)
ts = jax.eval_shape(lambda: jax.vmap(train.init_one)(jax.random.split(jax.random.key(0), 1)))
states = jax.eval_shape(lambda: train.draw(jax.random.key(0), cfg.val_episodes))
out = {}
t = time.perf_counter(); tr = train.chunk.trace(ts, 125); out["chunk_trace_s"] = time.perf_counter() - t
t = time.perf_counter(); tr.lower(); out["chunk_lower_s"] = time.perf_counter() - t
t = time.perf_counter(); tr = train.evaluate.trace(ts.params, states); out["evaluate_trace_s"] = time.perf_counter() - t
t = time.perf_counter(); tr.lower(); out["evaluate_lower_s"] = time.perf_counter() - t
key = {"trace_cpu": 1}
for name, fn, args, like in (("chunk", lambda t: train.chunk(t, 125), (ts,), (ts, 0.0)),
                             ("evaluate", train.evaluate, (ts.params, states), (0.0, 0.0))):
    t = time.perf_counter()
    _, loaded = programs.compiled(fn, args, jax.tree_util.tree_structure(like), name, key)
    out[f"{name}_store_s"], out[f"{name}_store_loaded"] = time.perf_counter() - t, loaded
print(json.dumps(out))
'''


def main():
    out, repeats = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 3
    folder = tempfile.mkdtemp(prefix="trace_cpu_")
    env = dict(os.environ, MBPTT_PROGRAM_CACHE="on")
    rows = []
    for _ in range(repeats + 1):  # the first fills the store and the compilation cache
        r = subprocess.run([sys.executable, "-c", CHILD, folder], capture_output=True, text=True, env=env, check=True)
        rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
    import jax
    result = {"command": " ".join(["python", *sys.argv]), "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
              "machine": "2-core CPU (this project's dev machine)", "load_average_1min": os.getloadavg()[0],
              "jax": jax.__version__, "filling_run": rows[0], "warm_runs": rows[1:]}
    with open(out, "w") as f:
        json.dump(result, f, indent=1)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
