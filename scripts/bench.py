#!/usr/bin/env python
"""Benchmarks of mbptt_mjx, written as one JSON object.

Sections (``--only a,b``; default all that the machine allows):

* ``organism``: control steps/s forward and with gradients, analytic and MJX
  bodies, at several batch sizes (`mbptt_mjx.bench.throughput`; ``--organism-remat``:
  the gradient recomputes each control step; ``--organism-microbatch N``: it is summed
  over parts of N trajectories, as the trainer's ``--microbatch`` does; ``--organism-unroll K``:
  K control steps per loop iteration, as the trainer's ``--unroll``);
* ``mgu_backward``: the analytic organism's forward and gradient time with the MGU's
  written-out backward (the default) against JAX's own derivative of the same
  formula, alternated in one process (`mbptt_mjx.bench.mgu_backward_ab`; at ``--batches``);
* ``breakdown``: where a fresh default POE + MGU run's time goes (the first chunk, the
  evaluations and the rest of the start-up, then per chunk: steps, evaluations, host;
  `mbptt_mjx.bench.breakdown`, ``--breakdown-iterations``);
* ``time_to_target``: the time to a validation reward (POE, MGU, one seed,
  defaults, compile included; `mbptt_mjx.bench.time_to_target`);
* ``startup``: the first chunk of a fresh run (compile included), with and
  without the ahead-of-time compile of `learn.fit` (`mbptt_mjx.bench.startup`);
* ``imports``: a fresh process's imports of numpy, ml_dtypes and jax, JAX's backend start
  and the trainer's imports, in ``--import-repeats`` processes (`mbptt_mjx.bench.imports`);
* ``bicycle``: the bicycle's control steps/s (and, for the MJX bodies,
  `mjx.step` calls/s) forward and with gradients, on ``--bicycle-bodies``
  (analytic, mjx-randlov, mjx-benchmark) at ``--bicycle-batches`` rides of
  ``--bicycle-steps`` control steps (``--bicycle-remat``: the gradient recomputes
  each control step, so that large MJX batches fit; ``--bicycle-microbatch N``: it
  is summed over parts of N rides; ``--bicycle-unroll K``: K control steps per loop
  iteration, as the trainer's ``--unroll``; a row whose gradient does not fit the device's
  memory is recorded as ``skipped``; ``--bicycle-compile-only`` with ``--compile-cache
  DIR``: compile each row's programs into DIR and time nothing, so that one process
  per row fills the cache side by side and a later run times the rows alone);
* ``maze``: wall time of the full tabular table 3.2;
* ``render``: frames per second of `mbptt render`'s organism scene at each
  ``--render-sizes`` (render only, and with the mp4 encoding;
  `mbptt_mjx.bench.render_fps`; needs EGL or OSMesa, and ffmpeg).

Every throughput row has the same keys (`mbptt_mjx.bench`'s docstring).

Example::

    python scripts/bench.py --only organism --json --out results/bench_cpu.json
    # the MJX bicycle on a GPU: fill the cache, one row per process side by side, then time alone
    python scripts/bench.py --only bicycle --bicycle-bodies mjx-randlov --bicycle-batches 1000 \
        --bicycle-remat --bicycle-compile-only --compile-cache /tmp/jaxcache &   # ... one per row; wait
    python scripts/bench.py --only bicycle --bicycle-bodies mjx-randlov,mjx-benchmark \
        --bicycle-batches 100,1000,10000 --bicycle-remat --compile-cache /tmp/jaxcache --out rows.json
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time

from mbptt_mjx.commands.options import list_type, positive_int, seed

SECTIONS = ("organism", "mgu_backward", "breakdown", "time_to_target", "startup", "imports", "bicycle", "maze",
            "render")


def parse_overrides(text: str | None) -> dict:
    """'iterations=2000,sampling=qmc,gate_bias=2,hidden=20x20' -> {name: value} for TrainConfig,
    OrganismConfig and the actor's ActorConfig fields, each value parsed by the type of the
    field's default (a tuple field, the actor's `hidden`: integers joined by 'x')."""
    import dataclasses

    from mbptt_mjx.experiments.organism import OrganismConfig
    from mbptt_mjx.learn.train import TrainConfig
    from mbptt_mjx.policy import ActorConfig

    fields = {f.name: f.default for cls in (TrainConfig, OrganismConfig, ActorConfig) for f in dataclasses.fields(cls)
              if f.name != "actor"}
    out = {}
    for item in filter(None, (text or "").split(",")):
        name, _, value = item.partition("=")
        if name not in fields or not value:
            raise SystemExit(f"bench.py: error: bad override {item!r}; use NAME=VALUE with NAME one of "
                             f"{', '.join(sorted(fields))}")
        default = fields[name]
        if isinstance(default, tuple):
            try:
                out[name] = tuple(int(w) for w in value.split("x"))
            except ValueError:
                raise SystemExit(f"bench.py: error: bad override {item!r}; {name} takes integers joined by 'x', "
                                 f"e.g. {name}=20x20") from None
            continue
        kind = float if isinstance(default, float) or default is None else type(default)
        out[name] = None if value == "none" and default is None else kind(value)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--only", default=",".join(SECTIONS), help=f"comma-separated sections from {SECTIONS}")
    p.add_argument("--batches", default="100,1000,10000", type=list_type(positive_int, "batch sizes"),
                   help="organism batch sizes, comma-separated")
    p.add_argument("--bodies", default="analytic,mjx", help="organism bodies")
    p.add_argument("--bicycle-bodies", default="analytic,mjx-randlov,mjx-benchmark", help="bicycle bodies")
    p.add_argument("--bicycle-batches", default="100", type=list_type(positive_int, "batch sizes"),
                   help="bicycle batch sizes (rides), comma-separated")
    p.add_argument("--bicycle-steps", type=int, default=1000, help="control steps per bicycle ride")
    p.add_argument("--bicycle-remat", action="store_true",
                   help="bicycle rows: the gradient recomputes each control step (rollout's remat)")
    p.add_argument("--organism-remat", action="store_true",
                   help="organism rows: the gradient recomputes each control step (rollout's remat)")
    p.add_argument("--organism-unroll", type=positive_int, default=1, metavar="K",
                   help="organism rows: K control steps per iteration of the rollout's loop (the trainer's "
                        "--unroll)")
    p.add_argument("--organism-microbatch", type=positive_int, default=None, metavar="N",
                   help="organism rows: the gradient is summed over parts of N trajectories (the trainer's "
                        "--microbatch; N divides each batch)")
    p.add_argument("--bicycle-microbatch", type=positive_int, default=None, metavar="N",
                   help="bicycle rows: the gradient is summed over parts of N rides (N divides each batch)")
    p.add_argument("--bicycle-unroll", type=positive_int, default=1, metavar="K",
                   help="bicycle rows: K control steps per iteration of the rollout's loop (the trainer's "
                        "--unroll; 2 runs the MJX bodies' gradient faster on a GPU, for a longer compile)")
    p.add_argument("--target", type=float, action="append",
                   help="time-to-target validation rewards (default 23.88 analytic; 23.0 mjx)")
    p.add_argument("--max-seconds", type=float, default=600, help="give up on a time-to-target after this")
    p.add_argument("--ttt-set", metavar="NAME=VALUE,...",
                   help="time-to-target: replace default TrainConfig, OrganismConfig or actor (ActorConfig) "
                        "fields, e.g. 'iterations=2000,sampling=qmc,gate_bias=2,hidden=20x20' (default: the "
                        "training defaults)")
    p.add_argument("--ttt-seeds", type=list_type(seed, "seeds"), default=(0,), metavar="S[,S...]",
                   help="time-to-target: one row per seed (each its own run; with --ttt-cache each seed gets "
                        "its own cache folder, so every seed's 'cold' row is cold) (default: 0)")
    p.add_argument("--ttt-cache", metavar="MODES",
                   help="time-to-target: run each row in a fresh process with JAX's persistent compilation "
                        "cache, once per comma-separated mode: 'cold' (an empty folder), 'warm' (the folder the "
                        "cold run filled), 'off' (no cache); e.g. 'off,cold,warm' (default: in this process, "
                        "no cache)")
    p.add_argument("--compile-cache", metavar="DIR",
                   help="keep this process's compiled programs in DIR (JAX's persistent compilation cache), so "
                        "that a later bench run of the same rows loads them instead of compiling them (the "
                        "MJX bicycle's gradient compiles for minutes on a GPU); throughput rows time compiled "
                        "programs only, so the cache changes their start-up, not their numbers; the "
                        "in-process time-to-target rows include compiling, so with a filled DIR they are "
                        "warm-cache rows (the result's 'compile_cache' names DIR) (default: no cache)")
    p.add_argument("--bicycle-compile-only", action="store_true",
                   help="bicycle rows: compile each row's forward and gradient programs into --compile-cache "
                        "and time nothing (each row gives its compile seconds): several such processes, one "
                        "row each, fill the cache side by side on a GPU machine's CPU cores (none preallocates "
                        "the GPU's memory: XLA_PYTHON_CLIENT_PREALLOCATE=false unless set); a later run of "
                        "the same rows loads the programs and times them alone")
    p.add_argument("--breakdown-iterations", type=int, default=1500, help="breakdown: iterations of the run")
    p.add_argument("--import-repeats", type=int, default=5, help="imports: fresh processes timed (default: 5)")
    p.add_argument("--maze-trials", type=int, default=10)
    p.add_argument("--maze-episodes", type=int, default=100_000)
    p.add_argument("--render-sizes", default="320x240,640x480", help="render: frame sizes WIDTHxHEIGHT")
    p.add_argument("--malloc", choices=("huge-pages", "default"), default="huge-pages",
                   help="'huge-pages' (default): run, as the mbptt commands do, with glibc asked to back large "
                        "allocations with transparent huge pages (the script restarts itself once under "
                        "GLIBC_TUNABLES=glibc.malloc.hugetlb=1 where the kernel's mode is 'madvise': "
                        "mbptt_mjx.host.huge_pages_environ; without them every call of a large gradient faults "
                        "its buffer's 4 kB pages in again); 'default': glibc's own settings, for comparison. "
                        "The result's 'malloc' says which applied; time-to-target processes inherit it")
    p.add_argument("--note", metavar="TEXT",
                   help="what the machine was doing besides (other jobs, pinning, load): written into the "
                        "result and each time-to-target row, whose table shows it")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object on stdout")
    p.add_argument("--out", help="also write the JSON object to this file")
    args = p.parse_args(argv)
    only = [s for s in args.only.split(",") if s]
    bad = [s for s in only if s not in SECTIONS]
    if bad:
        p.error(f"unknown section(s) {bad}; choose from {SECTIONS}")
    if args.bicycle_compile_only:
        if not args.compile_cache:
            p.error("--bicycle-compile-only keeps the compiled programs in --compile-cache DIR: name the folder")
        # compile-only processes run side by side and allocate nothing for the rides: none may take
        # JAX's default 75% of a GPU's memory (six on one H100 did, and three aborted at start)
        os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    modes = [m for m in (args.ttt_cache or "").split(",") if m]
    if set(modes) - {"cold", "warm", "off"}:
        p.error(f"--ttt-cache: modes are cold, warm and off, got {args.ttt_cache!r}")

    from mbptt_mjx.host import huge_pages_on, reexec_with_huge_pages, thp_mode

    if args.malloc == "default" and huge_pages_on():
        p.error("--malloc default: this process was started with huge pages (GLIBC_TUNABLES); unset them")
    if args.malloc == "huge-pages" and argv is None:  # this script as its own process: nothing done yet
        reexec_with_huge_pages()
    result: dict = {"python": sys.version.split()[0], "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
                    "command": "python scripts/bench.py " + shlex.join(sys.argv[1:] if argv is None else argv)}
    result["malloc"] = "huge-pages" if huge_pages_on() else "default"
    result["transparent_huge_pages"] = thp_mode()  # the kernel's mode: with "always" every process has them
    if args.note:
        result["note"] = args.note

    def checkpoint_partial() -> None:  # a killed run keeps the sections it finished
        if args.out:
            from mbptt_mjx.checkpoint import atomic_write_json

            atomic_write_json(args.out, result)

    from mbptt_mjx import bench

    if set(only) & {"organism", "mgu_backward", "breakdown", "time_to_target", "startup", "bicycle"}:
        import jax

        result.update(jax=jax.__version__, device=bench.device_name())
        if args.compile_cache:
            from mbptt_mjx import compile_cache

            result["compile_cache"] = str(compile_cache.enable(args.compile_cache))
    if "organism" in only:
        result["organism"] = bench.bench_rows("organism", args.bodies.split(","), args.batches,
                                              remat=args.organism_remat, microbatch=args.organism_microbatch,
                                              unroll=args.organism_unroll)
        checkpoint_partial()
    if "mgu_backward" in only:
        result["mgu_backward"] = bench.mgu_backward_ab(args.batches)
        checkpoint_partial()
    if "breakdown" in only:
        result["breakdown"] = bench.breakdown(args.breakdown_iterations)
        checkpoint_partial()
    if "time_to_target" in only:
        bodies = args.bodies.split(",")
        targets = args.target or [23.88 if b == "analytic" else 23.0 for b in bodies]
        overrides = parse_overrides(args.ttt_set)
        if not args.ttt_cache:
            result["time_to_target"] = [bench.time_to_target(t, b, args.max_seconds, overrides, seed=s)
                                        for b, t in zip(bodies, targets) for s in args.ttt_seeds]
        else:
            import tempfile

            result["time_to_target"] = []
            for b, t in zip(bodies, targets):
                for s in args.ttt_seeds:
                    with tempfile.TemporaryDirectory(prefix="mbptt-jax-cache-") as folder:
                        for mode in modes:  # 'warm' uses what the 'cold' (or an earlier 'warm') run kept
                            result["time_to_target"].append(bench.time_to_target_process(
                                t, b, args.max_seconds, overrides, None if mode == "off" else folder,
                                None if mode == "off" else mode, seed=s))
                            checkpoint_partial()
        if args.note:
            for row in result["time_to_target"]:
                row["note"] = args.note
        checkpoint_partial()
    if "startup" in only:
        # alternated, so that a busy machine slows both alike
        result["startup"] = [bench.startup(b, pre, repeats=1) for _ in range(3)
                             for b in args.bodies.split(",") for pre in (True, False)]
        checkpoint_partial()
    if "imports" in only:
        result["imports"] = bench.imports(args.import_repeats)
        checkpoint_partial()
    if "bicycle" in only:
        # batch-major, each row written as it is done: a killed run keeps the rows it finished
        result["bicycle"] = []
        for n in args.bicycle_batches:
            for b in [b for b in args.bicycle_bodies.split(",") if b]:
                try:
                    row = bench.throughput("bicycle", b, n, steps=args.bicycle_steps, min_time=float("inf"),
                                           max_repeats=3, remat=args.bicycle_remat,
                                           microbatch=args.bicycle_microbatch, unroll=args.bicycle_unroll,
                                           compile_only=args.bicycle_compile_only)
                except Exception as e:  # a batch this machine can't step, or whose gradient outgrows its memory
                    if not isinstance(e, ValueError) and "RESOURCE_EXHAUSTED" not in str(e):
                        raise
                    row = {"system": "bicycle", "body": b, "batch": n, "steps": args.bicycle_steps,
                           "remat": args.bicycle_remat, "microbatch": args.bicycle_microbatch,
                           "unroll": args.bicycle_unroll, "device": bench.device_name(),
                           "skipped": str(e).splitlines()[0][:500]}
                result["bicycle"].append(row)
                checkpoint_partial()
    if "maze" in only:
        result["maze"] = bench.maze_table(trials=args.maze_trials, episodes=args.maze_episodes)
        checkpoint_partial()
    if "render" in only:
        sizes = [tuple(int(v) for v in s.lower().split("x")) for s in args.render_sizes.split(",") if s]
        result["render"] = [bench.render_fps(w, h) for w, h in sizes]
    checkpoint_partial()
    print(json.dumps(result, indent=None if args.json else 2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
