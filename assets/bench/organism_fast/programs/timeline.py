"""Where a warm time-to-target run spends its seconds (a one-off driver over the real trainer, for the
device calls of 2026-12-25's second session): `bench.time_to_target` in this process with marks
(seconds from this process's first line) at every stage: imports, the env and trainer, the seeds'
initialisation, every fixed set's drawing, every load of a precompiled program (the store's and the
compilation cache's), and the end of every chunk with its validation. Each call blocks until its
results are ready, so a mark is when that stage finished. Prints one JSON object.

    python timeline.py CACHE_DIR BODY SETTINGS_JSON [TARGET]
"""
import json
import sys
import time

T0 = time.perf_counter()
marks = []


def mark(what):
    marks.append([round(time.perf_counter() - T0, 3), what])


import jax  # noqa: E402

mark("import jax")
from mbptt_mjx import bench, compile_cache  # noqa: E402
import mbptt_mjx.learn.fit as F  # noqa: E402
import mbptt_mjx.learn.train as T  # noqa: E402

compile_cache.enable(sys.argv[1])
mark("import mbptt_mjx")
make_train = T.make_train


def timed(fn, name):
    def call(*a, **k):
        mark(f"{name} start")
        out = jax.block_until_ready(fn(*a, **k))
        mark(f"{name} done")
        return out
    return call


def traced_make_train(*a, **k):
    mark("env built; make_train start")
    tr = make_train(*a, **k)
    mark("make_train done")
    return tr._replace(init=timed(tr.init, "init"), fixed_set=timed(tr.fixed_set, "fixed_set"))


T.make_train = traced_make_train
get = F._Precompiled._get
F._Precompiled._get = lambda self, k: timed(lambda: get(self, k), f"program {k}")()
chunk = F._Precompiled.chunk
F._Precompiled.chunk = lambda self, ts, n: timed(lambda: chunk(self, ts, n), "chunk")()
row = bench.time_to_target(float(sys.argv[4]) if len(sys.argv) > 4 else 23.0, sys.argv[2], 60.0,
                           json.loads(sys.argv[3]))
mark("end")
print(json.dumps({"row": row, "marks": marks}))
