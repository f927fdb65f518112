"""The driver loop of BPTT training: compiled chunks, validation, the divergence
guard, checkpoints and resume, and hooks.

:func:`fit` is short on purpose: every chunk it runs ``train.chunk``, checks the
parameters are finite, applies the guard (:func:`~mbptt_mjx.learn.train.guard_update`),
validates on the fixed set, saves a checkpoint (atomically, see
:mod:`mbptt_mjx.checkpoint`) and calls each hook with
``(iteration, train_state, history)``; a hook that returns True stops the run.
Progress bars, metrics files and early stopping are hooks.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mbptt_mjx import checkpoint as ckpt
from mbptt_mjx.env import State
from mbptt_mjx.learn import programs
from mbptt_mjx.learn.train import GuardState, Train, TrainState, guard_init, guard_update, int32_seeds, start_from

Hook = Callable[[int, TrainState, "History"], "bool | None"]  # True: stop after this chunk


class NonFiniteError(RuntimeError):
    """Training produced NaN/inf; the last good checkpoint (if any) is kept."""


@dataclasses.dataclass
class History:
    iteration: list[int] = dataclasses.field(default_factory=list)
    validation_reward: list[list[float]] = dataclasses.field(default_factory=list)  # [point][seed]
    validation_survival: list[list[float]] = dataclasses.field(default_factory=list)
    train_return: list[list[float]] = dataclasses.field(default_factory=list)
    wall_time: list[float] = dataclasses.field(default_factory=list)  # seconds since start
    # divergence guard (cfg.rollback): monitor-set return per point per seed (after any
    # rollback), and [iteration, seed, return that triggered it] of every rollback
    monitor_reward: list[list[float]] = dataclasses.field(default_factory=list)
    rollbacks: list[list[float]] = dataclasses.field(default_factory=list)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


@jax.jit
def all_finite(tree: Any) -> jax.Array:
    """Whether every element of every leaf of `tree` is finite: one compiled call (leaf by
    leaf, each check would dispatch, and at start-up compile or load, programs of its own)."""
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)]))


def stop_at(value: float) -> Hook:
    """Early stopping: stop once every seed's last validation reward reaches `value`."""

    def hook(_it: int, _ts: TrainState, hist: History) -> bool:
        return bool(np.all(np.asarray(hist.validation_reward[-1]) >= value))

    return hook


class ProgressBar:
    """A tqdm bar on stderr, advanced by each chunk (a hook; `close` ends it)."""

    def __init__(self, total: int, initial: int = 0, enabled: bool = True):
        from tqdm.auto import tqdm

        self.bar = tqdm(total=total, initial=initial, disable=not enabled, unit="it", desc="bptt", leave=False)
        self.it = initial

    def __call__(self, it: int, _ts: TrainState, hist: History) -> None:
        self.bar.update(it - self.it)
        self.it = it
        val = np.asarray(hist.validation_reward[-1])
        self.bar.set_postfix(val=f"{val.mean():.3f}", best=f"{val.max():.3f}")

    def close(self) -> None:
        self.bar.close()


def fit(
    train: Train,
    seeds: Sequence[int],
    *,
    out_dir: str | Path | None = None,
    meta: dict | None = None,
    resume: bool = False,
    hooks: Sequence[Hook] = (),
    progress: bool = True,
    precompile: bool = False,
    start_params: Any = None,
    program_key: Any = None,
) -> tuple[TrainState, History]:
    """Train all `seeds` for cfg.iterations; checkpoint every chunk into `out_dir`.

    `meta` is stored in each checkpoint (what is needed to rebuild the run);
    `resume` continues from `out_dir`'s newest intact checkpoint (newer corrupt
    ones are renamed *.corrupt), to the same result as an uninterrupted run.
    `start_params` (one seed's parameters): a fresh run starts every seed from them, with a fresh
    optimizer state (:func:`~mbptt_mjx.learn.train.start_from`); a resumed run ignores them (its
    checkpoint holds where it is). With the divergence guard on, such a start is also the guard's
    first best state, scored on the monitor set before the first update: a run from a good
    controller is rolled back to it, not only to states it reached later.
    `precompile` (opt-in; the time-to-target benchmark uses it): compile the
    start's programs of a fresh run (the seeds' initialisation, the fixed sets' draws, the
    first chunk, the validation passes) ahead of time, on
    background threads (see :class:`_Precompiled`). On the 2-core CPU it does
    not pay (`assets/bench/startup_cpu.json`: the analytic body's first chunk
    0.3-0.6 s slower with it, the MJX body's 1.6-4.4 s faster in two of three
    pairs and slower in the third).
    `program_key` (opt-in; JSON-able: what the env is, e.g. the experiment's configuration, which
    `train` cannot say itself): with it, and JAX's persistent compilation cache on, those
    programs of the start are kept traced on disk
    (:mod:`mbptt_mjx.learn.programs`), and a later run with the same key, settings, code and
    versions loads them instead of tracing them again (seconds through `mjx.step`).
    """
    cfg = train.cfg
    path, skipped = None, []
    if resume and out_dir is not None and ckpt.list_checkpoints(out_dir):
        path, skipped = ckpt.latest_intact(out_dir)  # newer corrupt ones are set aside as *.corrupt below
    store = None if program_key is None else programs.folder()  # None: no store for this run
    pre = (_Precompiled(train, len(seeds), program_key, store, background=precompile)
           if (precompile or store is not None) and path is None and train.mesh.devices.size == 1 else None)
    ts = pre.init(seeds) if pre is not None else train.init(seeds)
    hist, it, arrays, info = History(), 0, {}, {}
    fixed_set = pre.fixed_set if pre is not None else train.fixed_set

    def monitor_states() -> State:
        return fixed_set(cfg.monitor_seed, cfg.monitor_episodes)

    def validation_states() -> State:
        return fixed_set(cfg.val_seed, cfg.val_episodes)

    if start_params is not None and path is None:
        ts = start_from(train.optimizer, ts, start_params)
    start = time.perf_counter()
    if path is not None:
        arrays, info = ckpt.read(path)  # read and verified once; state and guard come from it
        if list(info.get("seeds", [])) != [int(s) for s in seeds]:
            raise ckpt.CheckpointError(
                f"cannot resume {str(path)!r}: it trained seeds {info.get('seeds')}, not {list(seeds)}"
            )
        ts = ckpt.pour(path, arrays, ts)
        for p, _ in skipped:
            ckpt.quarantine(p)
        hist = History(**info["history"])
        it = int(info["iteration"])
        start -= hist.wall_time[-1] if hist.wall_time else 0.0
    guard = None if cfg.rollback is None else _resumed_guard(ts, path, arrays, info)
    chunk = pre.chunk if pre is not None else train.chunk
    evaluate = pre.evaluate if pre is not None else train.evaluate
    if guard is not None and start_params is not None and path is None:  # the start is the first best
        guard = GuardState(ts, np.asarray(evaluate(ts.params, monitor_states())[0], float))
    bar = ProgressBar(cfg.iterations, it, enabled=progress)
    hooks = [bar, *hooks]
    try:
        while it < cfg.iterations:
            n = min(cfg.eval_every, cfg.iterations - it)
            new_ts, train_ret = chunk(ts, n)
            if not bool(all_finite(new_ts.params)):
                saved = out_dir is not None and ckpt.list_checkpoints(out_dir)
                kept = "the last good checkpoint is kept" if saved else "no checkpoint had been written yet"
                raise NonFiniteError(f"parameters became NaN/inf between iterations {it} and {it + n}; "
                                     f"{kept} (try a smaller --lr or --grad-clip)")
            ts, it = new_ts, it + n
            if guard is not None:
                raw = np.asarray(evaluate(ts.params, monitor_states())[0])
                guard, ts, score, fell = guard_update(guard, ts, raw, cfg.rollback)
                hist.rollbacks.extend([it, int(k), float(raw[k])] for k in np.flatnonzero(fell))
                hist.monitor_reward.append(score.tolist())
            val_r, val_s = (np.asarray(x) for x in evaluate(ts.params, validation_states()))
            hist.iteration.append(it)
            hist.validation_reward.append(val_r.tolist())
            hist.validation_survival.append(val_s.tolist())
            hist.train_return.append(np.asarray(train_ret).tolist())
            hist.wall_time.append(time.perf_counter() - start)
            if out_dir is not None:
                save_checkpoint(out_dir, ts, guard, hist, it, seeds, train, meta)
            stop = [bool(h(it, ts, hist)) for h in hooks]
            if any(stop):
                break
    finally:
        for h in hooks:
            if hasattr(h, "close"):
                h.close()
    return ts, hist


def _resumed_guard(ts: TrainState, path: Path | None, arrays: dict, info: dict) -> GuardState:
    """A fresh guard, or the one saved with the checkpoint being resumed (`path`, its
    `arrays` and metadata `info`; a run saved without the guard has none)."""
    if path is not None and info.get("guard_best") is not None and ckpt.has_extra(arrays):
        return GuardState(ckpt.pour(path, arrays, ts, prefix="extra_"), np.asarray(info["guard_best"], float))
    return guard_init(ts)


def save_checkpoint(out_dir: str | Path, ts: TrainState, guard: GuardState | None, hist: History, it: int,
                    seeds: Sequence[int], train: Train, meta: dict | None) -> None:
    """Write iteration `it`'s checkpoint of a run into `out_dir` (atomically) with the metadata a resume,
    `--init-from` and `eval` read back, and prune the older ones (the one writer of a run checkpoint)."""
    m = dict(meta or {}, seeds=[int(s) for s in seeds], iteration=it, train=dataclasses.asdict(train.cfg),
             actor=dataclasses.asdict(train.actor), history=hist.to_json())
    if guard is not None:
        m["guard_best"] = guard.best_value.tolist()
    ckpt.save(ckpt.checkpoint_path(out_dir, it), ts, m, extra=None if guard is None else guard.best)
    ckpt.prune(out_dir, train.cfg.keep_checkpoints)


class _Precompiled:
    """The programs of a fresh `fit`'s start, compiled from abstract shapes: the seeds'
    initialisation, the drawing of the fixed validation (and monitor) sets, the first
    training chunk and the validation (and monitor) passes. Ahead of time on background
    threads (`background`: XLA releases the GIL while it compiles, so they overlap with each
    other; on the MJX body on a GPU that is seconds of start-up), else at their first call;
    the executables then run without any tracing. With a `store` folder, through the store of
    traced programs (:mod:`mbptt_mjx.learn.programs`) there, keyed by `program_key` and the
    trainer's settings. A compile that fails here is not raised: the plain jitted function
    then compiles again and raises it where it belongs (a failure of the store alone is
    warned about). Each program computes what the plain one does: on the CPU bit for bit (a
    test); on a GPU XLA may fuse a stored program apart from the function that called the plain
    one, so its last bits can differ and a seed can take another path (docs/organism.md)."""

    def __init__(self, train: Train, n_seeds: int, program_key: Any = None, store: Path | None = None,
                 background: bool = True):
        from concurrent.futures import ThreadPoolExecutor

        cfg = train.cfg
        self.train, self.n = train, min(cfg.eval_every, cfg.iterations)
        seeds_like = jax.ShapeDtypeStruct((n_seeds,), jnp.int32)
        ts = jax.eval_shape(train.init_seeds, seeds_like)
        key = None if store is None else {
            "caller": program_key, "train": dataclasses.asdict(cfg), "actor": dataclasses.asdict(train.actor),
            "horizon": train.horizon}

        def build(name: str, lower: Callable[[], Any], fn: Callable, args: tuple, out_like: Any):
            """`lower()` compiled; with a key, `fn(*args)` through the store instead."""
            def compile_it():
                if key is not None:
                    try:
                        return programs.compiled(fn, args, jax.tree_util.tree_structure(out_like), name, key,
                                                 store)[0]
                    except Exception as e:  # noqa: BLE001 - the store failed: compile as without it
                        import warnings

                        warnings.warn(f"the store of traced programs could not keep {name!r} "
                                      f"({type(e).__name__}: {e}); compiling it without the store", stacklevel=2)
                return lower().compile()
            return compile_it

        n = self.n
        self._todo = {
            "init": build("init", lambda: jax.jit(train.init_seeds).lower(seeds_like), train.init_seeds,
                          (seeds_like,), ts),
            "chunk": build(f"chunk{n}", lambda: train.chunk.lower(ts, n), lambda t: train.chunk(t, n), (ts,), (ts, 0.0)),
        }
        sizes = {cfg.val_episodes} | ({cfg.monitor_episodes} if cfg.rollback is not None else set())
        seed_like = jax.ShapeDtypeStruct((), jnp.int32)
        for size in sizes:  # a pass depends on the set's size only, not on its seed; a draw takes the seed
            states = jax.eval_shape(lambda size=size: train.draw(jax.random.key(0), size))
            self._todo[size] = build(f"evaluate{size}", lambda states=states: train.evaluate.lower(ts.params, states),
                                     train.evaluate, (ts.params, states), (0.0, 0.0))

            def draw(seed: jax.Array, size: int = size) -> State:
                return train.draw(jax.random.key(seed), size)

            self._todo["draw", size] = build(f"draw{size}", lambda draw=draw: jax.jit(draw).lower(seed_like), draw,
                                             (seed_like,), states)
        self._futures, self._done = None, {}
        if background:
            pool = ThreadPoolExecutor(max_workers=len(self._todo), thread_name_prefix="precompile")
            self._futures = {k: pool.submit(f) for k, f in self._todo.items()}
            pool.shutdown(wait=False)

    def _get(self, k):
        """The executable `k` ("init", "chunk", a set's size for its pass, ("draw", size)), or None (then
        the jitted function runs)."""
        if self._futures is not None:
            try:
                return self._futures[k].result()
            except Exception:  # noqa: BLE001 - fall back to the jitted function
                return None
        if k not in self._done:  # built at its first use
            try:
                self._done[k] = self._todo[k]()
            except Exception:  # noqa: BLE001
                self._done[k] = None
        return self._done[k]

    def init(self, seeds: Sequence[int]) -> TrainState:
        as_int32 = int32_seeds(seeds)
        exe = self._get("init") if as_int32 is not None else None
        return exe(as_int32) if exe is not None else self.train.init(seeds)

    def fixed_set(self, seed: int, n: int) -> State:
        def draw_with(s: int) -> State:  # only when the trainer has not kept this set yet
            exe = self._get(("draw", n)) if ("draw", n) in self._todo else None
            return exe(jnp.int32(s)) if exe is not None else self.train.draw(jax.random.key(s), n)

        return self.train.fixed_set(seed, n, draw_with)

    def chunk(self, ts: TrainState, n: int):
        exe = self._get("chunk") if n == self.n else None
        return exe(ts) if exe is not None else self.train.chunk(ts, n)

    def evaluate(self, params: Any, states: State):
        n = int(jax.tree_util.tree_leaves(states)[0].shape[0])
        exe = self._get(n) if n in self._todo else None
        return exe(params, states) if exe is not None else self.train.evaluate(params, states)
