"""Where the MJX bicycle's forward and gradient spend their device time: one bench row
(`mbptt_mjx.bench.throughput`, the committed rollout with remat) whose timed calls each run once
under `jax.profiler.trace`; the traces are summed per GPU stream line and per kernel into one JSON file.

    python3 profile38.py BODY RIDES STEPS OUT.json [CACHE]

(a compile-only `variant.py V0 BODY RIDES STEPS X compile CACHE` first makes the row load its programs.)"""
import collections, glob, json, os, sys, tempfile, time

import jax
from jax.profiler import ProfileData

from mbptt_mjx import bench, compile_cache

body, rides, steps, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
if len(sys.argv) > 5:
    compile_cache.enable(sys.argv[5])
traces = {}


def summarise(path: str) -> dict:
    """Per plane and line: events, busy time, span; the top kernels (XLA's fusion names) by total time."""
    data = ProfileData.from_file(path)
    planes = []
    for plane in data.planes:
        lines = []
        for line in plane.lines:
            events = list(line.events)
            if not events:
                continue
            by_name = collections.Counter()
            counts = collections.Counter()
            start = min(e.start_ns for e in events)
            end = max(e.start_ns + e.duration_ns for e in events)
            for e in events:
                by_name[e.name] += e.duration_ns
                counts[e.name] += 1
            lines.append({"line": line.name, "events": len(events), "busy_ms": sum(by_name.values()) / 1e6,
                          "span_ms": (end - start) / 1e6,
                          "top": [[n[:120], t / 1e6, counts[n]] for n, t in by_name.most_common(40)]})
        if lines:
            planes.append({"plane": plane.name, "lines": lines})
    return {"planes": planes}


def profiled(fn, min_time, max_repeats):
    """bench.best_seconds's place: the time of one traced call (after the row's warm-up call)."""
    name = "forward" if not traces else "grad"
    d = tempfile.mkdtemp(prefix=f"trace_{name}_")
    jax.block_until_ready(fn())
    with jax.profiler.trace(d):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        dt = time.perf_counter() - t0
    files = glob.glob(os.path.join(d, "**", "*.xplane.pb"), recursive=True)
    traces[name] = {"traced_call_s": dt, **(summarise(files[0]) if files else {"error": f"no trace in {d}"})}
    return dt


bench.best_seconds = profiled
row = bench.throughput("bicycle", body, rides, steps=steps, remat=True)
row["traces"] = traces
json.dump(row, open(out, "w"), indent=1)
for name, t in traces.items():
    print(name, "%.3f s" % t["traced_call_s"])
    for p in t.get("planes", []):
        for ln in p["lines"]:
            print(" ", p["plane"][:40], ln["line"][:40], ln["events"], "busy %.1f ms span %.1f ms" % (ln["busy_ms"], ln["span_ms"]))
