"""BPTT through a differentiable environment: one rollout core, one trainer.

* :func:`rollout` is the only rollout loop of the project (training,
  validation, evaluation, plots and videos all call it).
* The loss is minus the mean return of a batch of scanned rollouts; gradients
  flow through the environment step (and the memory cells inside it).
* :class:`Trainer` trains several seeds at once (``vmap`` over stacked params)
  in compiled chunks of iterations (``lax.scan``), validates every chunk on a
  fixed held-out set, and checkpoints atomically (see :mod:`checkpoint`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Any, Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mbptt_mjx import checkpoint as ckpt
from mbptt_mjx.envs.base import State
from mbptt_mjx.policy import ActorConfig, apply_actor, init_actor

Policy = Callable[[Any, jax.Array], jax.Array]  # (params, obs) -> action


class NonFiniteError(RuntimeError):
    """Training produced NaN/inf; the last good checkpoint is kept."""


class Trajectory(NamedTuple):
    reward: jax.Array  # (T,) reward of each step
    done: jax.Array  # (T,) episode over after the step
    state: Any = None  # (T, ...) States after each step, when recorded


def rollout(
    env: Any,
    policy: Policy,
    params: Any,
    state: State,
    horizon: int,
    *,
    record: bool = False,
    truncate: int | None = None,
) -> tuple[State, Trajectory]:
    """Run one episode of `horizon` control steps from `state` (unbatched).

    `truncate=W` cuts the gradient between windows of W steps (truncated BPTT;
    the forward pass is unchanged). With `record` the trajectory holds every
    State after each step.
    """

    def step(s: State, _):
        nxt = env.step(s, policy(params, s.obs))
        return nxt, Trajectory(nxt.reward, nxt.done, nxt if record else None)

    if truncate is None or truncate >= horizon:
        return jax.lax.scan(step, state, None, length=horizon)
    if horizon % truncate:
        raise ValueError(f"horizon {horizon} must be a multiple of the truncation window {truncate}")

    def window(s: State, _):
        s, traj = jax.lax.scan(step, jax.lax.stop_gradient(s), None, length=truncate)
        return s, traj

    final, traj = jax.lax.scan(window, state, None, length=horizon // truncate)
    return final, jax.tree_util.tree_map(lambda x: x.reshape((horizon,) + x.shape[2:]), traj)


def episode_return(traj: Trajectory) -> jax.Array:
    return jnp.sum(traj.reward, axis=0)


def survival(traj: Trajectory) -> jax.Array:
    """Steps taken before the episode ended (the horizon if it never did)."""
    return jnp.sum(1 - traj.done.astype(jnp.int32), axis=0) + jnp.any(traj.done, axis=0)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    iterations: int = 3000  # parameter updates
    batch_size: int = 100  # trajectories per update
    lr: float = 1e-3  # peak learning rate
    optimizer: str = "adam"  # "adam", "adamw", "sgd"
    schedule: str = "constant"  # "constant", "cosine" (decay to lr_final_ratio*lr)
    lr_final_ratio: float = 0.01  # cosine: final lr / peak lr
    warmup: int = 0  # linear warm-up iterations
    grad_clip: float | None = None  # clip the gradient's global norm
    eval_every: int = 250  # iterations per compiled chunk, validate after each
    val_episodes: int = 10_000  # held-out validation episodes (fixed by val_seed)
    val_seed: int = 20231  # the same validation set for every run
    truncate: int | None = None  # truncated-BPTT window (None: full BPTT)
    sampling: str = "iid"  # training starts: "iid" or "qmc" (randomly shifted scrambled Sobol points)
    # Divergence guard: after each chunk every seed is scored on a fixed *monitor* set
    # (not the validation set); a seed whose score fell more than `rollback` below its
    # best so far gets its best parameters and optimiser moments back (see Trainer.fit).
    rollback: float | None = None
    monitor_episodes: int = 2000
    monitor_seed: int = 20232
    keep_checkpoints: int = 3

    def __post_init__(self):
        for name in ("iterations", "batch_size", "eval_every", "val_episodes", "monitor_episodes"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v <= 0:
                raise ValueError(f"{name.replace('_', '-')} must be a positive integer, got {v!r}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"lr must be a positive number, got {self.lr!r}")
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"unknown optimizer {self.optimizer!r}; choose one of {', '.join(OPTIMIZERS)}")
        if self.schedule not in ("constant", "cosine"):
            raise ValueError(f"unknown schedule {self.schedule!r}; choose 'constant' or 'cosine'")
        if self.grad_clip is not None and not self.grad_clip > 0:
            raise ValueError(f"grad-clip must be positive, got {self.grad_clip!r}")
        if self.sampling not in SAMPLINGS:
            raise ValueError(f"unknown sampling {self.sampling!r}; choose one of {', '.join(SAMPLINGS)}")
        if self.rollback is not None and not (self.rollback > 0 and math.isfinite(self.rollback)):
            raise ValueError(f"rollback must be a positive drop of the monitor return (or None: off), got {self.rollback!r}")
        if self.truncate is not None and self.truncate <= 0:
            raise ValueError(f"truncate must be a positive window, got {self.truncate!r}")


SAMPLINGS = ("iid", "qmc")
OPTIMIZERS = {"adam": optax.adam, "adamw": optax.adamw, "sgd": optax.sgd}


def make_optimizer(cfg: TrainConfig) -> optax.GradientTransformation:
    if cfg.schedule == "cosine":
        lr = optax.warmup_cosine_decay_schedule(
            0.0 if cfg.warmup else cfg.lr, cfg.lr, max(cfg.warmup, 1),
            max(cfg.iterations, 2), end_value=cfg.lr * cfg.lr_final_ratio,
        )
    elif cfg.warmup:
        lr = optax.linear_schedule(0.0, cfg.lr, cfg.warmup)
    else:
        lr = cfg.lr
    chain = [optax.clip_by_global_norm(cfg.grad_clip)] if cfg.grad_clip else []
    return optax.chain(*chain, OPTIMIZERS[cfg.optimizer](lr))


class TrainState(NamedTuple):
    params: Any
    opt_state: Any
    key: jax.Array  # (2,) uint32 raw key data, so checkpoints stay plain arrays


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


def batch_mesh(devices: int | None = None):
    """A 1-D device mesh (axis "batch") over the first `devices` devices (None: all)."""
    from jax.sharding import Mesh

    avail = jax.devices()
    n = len(avail) if devices is None else int(devices)
    if not 1 <= n <= len(avail):
        raise ValueError(f"devices must be between 1 and {len(avail)} (the devices JAX sees), got {devices}")
    return Mesh(np.array(avail[:n]), ("batch",))


class Trainer:
    """BPTT trainer for one env and actor; several seeds trained in lock-step.

    Data parallel: the trajectory batch (training and validation) is sharded
    over a 1-D device mesh with `jax.sharding`; parameters are replicated and
    the compiler inserts the gradient reduction. The same code runs on one
    device or many (`devices`: how many of `jax.devices()`, default all).
    """

    def __init__(self, env: Any, actor: ActorConfig, cfg: TrainConfig, horizon: int | None = None,
                 devices: int | None = None):
        self.env, self.actor, self.cfg = env, actor, cfg
        self.horizon = int(horizon or env.horizon)
        self.mesh = batch_mesh(devices)
        n_dev = self.mesh.devices.size
        for name in ("batch_size", "val_episodes"):
            if getattr(cfg, name) % n_dev:
                raise ValueError(f"{name.replace('_', '-')} {getattr(cfg, name)} must be a multiple of "
                                 f"the number of devices ({n_dev})")
        if cfg.sampling == "qmc" and not hasattr(env, "start_dims"):
            raise ValueError(f"sampling 'qmc' needs an env with a unit-cube start space (start_dims, "
                             f"reset_uniform); {type(env).__name__} has none: use sampling 'iid'")
        self._qmc = self._qmc_points() if cfg.sampling == "qmc" else None
        self.optimizer = make_optimizer(cfg)
        self.policy: Policy = lambda params, obs: apply_actor(actor, params, obs)
        self._chunk = jax.jit(jax.vmap(self._chunk_one, in_axes=(0, None)), static_argnums=1)
        self._validate = jax.jit(jax.vmap(self._evaluate, in_axes=(0, None)))
        # Set-up runs compiled too: dispatched op by op, initialising the params and
        # drawing the validation set cost seconds on a GPU (each op compiles alone).
        self._init = jax.jit(jax.vmap(lambda seed: self.init_one(jax.random.key(seed))))
        self._draw = jax.jit(self._draw_states, static_argnums=1)
        self._fixed_sets: dict[tuple[int, int], State] = {}

    # ---- pure pieces -------------------------------------------------------
    def init_one(self, seed_key: jax.Array) -> TrainState:
        k_init, k_train = jax.random.split(seed_key)
        params = init_actor(k_init, self.actor, self.env.obs_size, self.env.action_size)
        if hasattr(self.env, "initial_action_bias"):  # e.g. memory gates that start out retaining
            params[-1]["b"] = params[-1]["b"] + self.env.initial_action_bias()
        return TrainState(params, self.optimizer.init(params), jax.random.key_data(k_train))

    def batch_states(self, key: jax.Array, n: int) -> State:
        """`n` episodes drawn i.i.d. from `key` (validation, evaluation, iid training)."""
        return self._draw(key, int(n))

    def _draw_states(self, key: jax.Array, n: int) -> State:
        return self._shard(jax.vmap(self.env.reset)(jax.random.split(key, n)), n)

    def train_states(self, key: jax.Array) -> State:
        """One training batch. "qmc": a fixed scrambled Sobol point set of the env's
        start space, shifted by one uniform offset per batch modulo 1 (a
        Cranley-Patterson rotation): every batch is an unbiased sample of the
        task, with far less spread over the start space than i.i.d. draws."""
        n = self.cfg.batch_size
        if self.cfg.sampling == "iid":
            return self.batch_states(key, n)
        u = jnp.mod(self._qmc + jax.random.uniform(key, (self.env.start_dims,)), 1.0)
        return self._shard(jax.vmap(self.env.reset_uniform)(u), n)

    def _qmc_points(self) -> np.ndarray:
        """The fixed scrambled Sobol set (batch_size, start_dims) that every "qmc" batch shifts."""
        import warnings

        from scipy.stats import qmc

        with warnings.catch_warnings():  # n need not be a power of 2 for an unbiased rotated set
            warnings.simplefilter("ignore")
            pts = qmc.Sobol(self.env.start_dims, scramble=True, seed=0).random(self.cfg.batch_size)
        return pts.astype(np.float32)

    def _shard(self, states: State, n: int) -> State:
        if self.mesh.devices.size == 1 or n % self.mesh.devices.size:
            return states
        from jax.sharding import NamedSharding, PartitionSpec

        batch = NamedSharding(self.mesh, PartitionSpec("batch"))
        return jax.tree_util.tree_map(lambda x: jax.lax.with_sharding_constraint(x, batch), states)

    def returns(self, params: Any, states: State) -> tuple[jax.Array, jax.Array]:
        """(return, survival) of each episode started from the batched `states`."""

        def one(s):
            _, traj = rollout(self.env, self.policy, params, s, self.horizon, truncate=self.cfg.truncate)
            return episode_return(traj), survival(traj)

        return jax.vmap(one)(states)

    def loss(self, params: Any, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        ret, _ = self.returns(params, self.train_states(key))
        mean = jnp.mean(ret)
        return -mean, mean

    def update(self, ts: TrainState) -> tuple[TrainState, jax.Array]:
        key, k_batch = jax.random.split(jax.random.wrap_key_data(ts.key))
        grads, mean_return = jax.grad(self.loss, has_aux=True)(ts.params, k_batch)
        updates, opt_state = self.optimizer.update(grads, ts.opt_state, ts.params)
        params = optax.apply_updates(ts.params, updates)
        return TrainState(params, opt_state, jax.random.key_data(key)), mean_return

    def _chunk_one(self, ts: TrainState, n: int) -> tuple[TrainState, jax.Array]:
        ts, rets = jax.lax.scan(lambda s, _: self.update(s), ts, None, length=n)
        return ts, jnp.mean(rets)

    def _evaluate(self, params: Any, states: State) -> tuple[jax.Array, jax.Array]:
        ret, surv = self.returns(params, states)
        return jnp.mean(ret), jnp.mean(surv)

    # ---- driver ------------------------------------------------------------
    def init(self, seeds: Sequence[int]) -> TrainState:
        """Seed-stacked initial TrainStates; seed s starts from `jax.random.key(s)`."""
        seeds = [int(s) for s in seeds]
        if all(0 <= s < 2**31 for s in seeds):  # one compiled call
            return self._init(jnp.asarray(seeds, jnp.int32))
        return jax.vmap(self.init_one)(jnp.stack([jax.random.key(s) for s in seeds]))

    def _fixed_set(self, seed: int, n: int) -> State:
        """`n` episodes drawn from `seed`, drawn once and kept."""
        if (seed, n) not in self._fixed_sets:
            self._fixed_sets[seed, n] = self.batch_states(jax.random.key(seed), n)
        return self._fixed_sets[seed, n]

    def validation_states(self) -> State:
        return self._fixed_set(self.cfg.val_seed, self.cfg.val_episodes)

    def monitor_states(self) -> State:
        """The divergence guard's fixed set (cfg.monitor_seed): never the validation set,
        so that the reported validation reward is not selected on."""
        return self._fixed_set(self.cfg.monitor_seed, self.cfg.monitor_episodes)

    def validate(self, params: Any) -> tuple[np.ndarray, np.ndarray]:
        """Per-seed (mean return, mean survival) on the fixed validation set."""
        r, s = self._validate(params, self.validation_states())
        return np.asarray(r), np.asarray(s)

    def fit(
        self,
        seeds: Sequence[int],
        *,
        out_dir: str | Path | None = None,
        meta: dict | None = None,
        resume: bool = False,
        progress: bool = True,
        callback: Callable[[int, History], None] | None = None,
        stop_at: float | None = None,
    ) -> tuple[TrainState, History]:
        """Train all `seeds` for cfg.iterations; checkpoint every chunk into `out_dir`.

        `stop_at`: stop early once every seed's validation reward reaches it.
        `meta` is stored in each checkpoint (what is needed to rebuild the run).
        """
        cfg = self.cfg
        found = ckpt.list_checkpoints(out_dir) if resume and out_dir is not None else []
        # A fresh run compiles its first chunk and the validation pass on background
        # threads from abstract shapes, while this thread initialises the seeds and
        # draws the validation sets (on one device; otherwise everything compiles on first use).
        pre = _Precompiled(self, len(seeds)) if not found and self.mesh.devices.size == 1 else None
        ts, hist, it = self.init(seeds), History(), 0
        start = time.perf_counter()
        if found:
            path = found[-1]
            info = ckpt.load_meta(path)
            if list(info.get("seeds", [])) != [int(s) for s in seeds]:
                raise ckpt.CheckpointError(
                    f"cannot resume {str(path)!r}: it trained seeds {info.get('seeds')}, not {list(seeds)}"
                )
            ts = ckpt.load(path, ts)
            hist = History(**info["history"])
            it = int(info["iteration"])
            start -= hist.wall_time[-1] if hist.wall_time else 0.0
        guard = None
        if cfg.rollback is not None:
            guard = _Guard(cfg.rollback, ts)
            if found:
                guard.restore(ckpt.load_extra(found[-1], ts), info.get("guard_best"))
        chunk = pre.chunk if pre is not None else self._chunk
        evaluate = pre.evaluate if pre is not None else self._validate
        bar = _progress(total=cfg.iterations, initial=it, enabled=progress)
        try:
            while it < cfg.iterations:
                n = min(cfg.eval_every, cfg.iterations - it)
                new_ts, train_ret = chunk(ts, n)
                if not all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree_util.tree_leaves(new_ts.params)):
                    raise NonFiniteError(
                        f"parameters became NaN/inf between iterations {it} and {it + n}; "
                        "the last good checkpoint is kept (try a smaller --lr or --grad-clip)"
                    )
                ts, it = new_ts, it + n
                if guard is not None:
                    ts, mon = guard.check(ts, np.asarray(evaluate(ts.params, self.monitor_states())[0]), it, hist)
                    hist.monitor_reward.append(mon.tolist())
                val_r, val_s = (np.asarray(x) for x in evaluate(ts.params, self.validation_states()))
                hist.iteration.append(it)
                hist.validation_reward.append(val_r.tolist())
                hist.validation_survival.append(val_s.tolist())
                hist.train_return.append(np.asarray(train_ret).tolist())
                hist.wall_time.append(time.perf_counter() - start)
                if out_dir is not None:
                    m = dict(meta or {}, seeds=[int(s) for s in seeds], iteration=it,
                             train=dataclasses.asdict(cfg), actor=dataclasses.asdict(self.actor),
                             history=hist.to_json())
                    if guard is not None:
                        m["guard_best"] = guard.best_value.tolist()
                    ckpt.save(ckpt.checkpoint_path(out_dir, it), ts, m,
                              extra=None if guard is None else guard.best)
                    ckpt.prune(out_dir, cfg.keep_checkpoints)
                bar.update(n)
                bar.set_postfix(val=f"{val_r.mean():.3f}", best=f"{val_r.max():.3f}")
                if callback is not None:
                    callback(it, hist)
                if stop_at is not None and np.all(val_r >= stop_at):
                    break
        finally:
            bar.close()
        return ts, hist


class _Precompiled:
    """The first training chunk and the validation (and monitor) passes of a fresh
    `Trainer.fit`, compiled ahead of time on background threads from abstract
    shapes. XLA releases the GIL while it compiles, so this overlaps with the
    seeds' initialisation, the drawing of the validation sets and each other (on
    the MJX body on a GPU that is seconds of start-up), and the executables run
    without any tracing later. A compile that fails here is not raised: the
    plain jitted function then compiles again and raises it where it belongs."""

    def __init__(self, trainer: "Trainer", n_seeds: int):
        from concurrent.futures import ThreadPoolExecutor

        cfg, tr = trainer.cfg, trainer
        self.trainer, self.n = tr, min(cfg.eval_every, cfg.iterations)
        ts = jax.eval_shape(tr._init, jax.ShapeDtypeStruct((n_seeds,), jnp.int32))
        sizes = {cfg.val_episodes} | ({cfg.monitor_episodes} if cfg.rollback is not None else set())
        pool = ThreadPoolExecutor(max_workers=1 + len(sizes), thread_name_prefix="precompile")
        self._chunk = pool.submit(lambda: tr._chunk.lower(ts, self.n).compile())
        self._eval = {}
        for size in sizes:  # the pass depends on the set's size only, not on its seed
            states = jax.eval_shape(lambda size=size: tr._draw_states(jax.random.key(0), size))
            self._eval[size] = pool.submit(lambda states=states: tr._validate.lower(ts.params, states).compile())
        pool.shutdown(wait=False)

    @staticmethod
    def _get(future):
        try:
            return future.result()
        except Exception:  # noqa: BLE001 - fall back to the jitted function
            return None

    def chunk(self, ts: TrainState, n: int):
        exe = self._get(self._chunk) if n == self.n else None
        return exe(ts) if exe is not None else self.trainer._chunk(ts, n)

    def evaluate(self, params: Any, states: State):
        n = int(jax.tree_util.tree_leaves(states)[0].shape[0])
        exe = self._get(self._eval[n]) if n in self._eval else None
        return exe(params, states) if exe is not None else self.trainer._validate(params, states)


class _Guard:
    """Divergence guard of `Trainer.fit` (TrainConfig.rollback).

    BPTT at a high learning rate sometimes throws a seed out of a good basin
    (e.g. back to the organism's stand-still return) from which it recovers
    slowly or never. After every chunk each seed is scored on the fixed monitor
    set; a seed more than `drop` below its best score gets back the
    floating-point leaves of its best TrainState (parameters, Adam moments),
    while integer leaves (step counts, so the schedule goes on) and its RNG key
    (so the next batches differ) stay current. The best state travels in the
    checkpoints, so a resumed run continues exactly.
    """

    def __init__(self, drop: float, ts: TrainState):
        self.drop = float(drop)
        n_seeds = int(jax.tree_util.tree_leaves(ts.params)[0].shape[0])
        self.best, self.best_value = ts, np.full(n_seeds, -np.inf)

    def restore(self, best: TrainState | None, best_value: list[float] | None) -> None:
        """Continue from a checkpoint's saved best state (a run saved without the guard has none)."""
        if best is not None and best_value is not None:
            self.best, self.best_value = best, np.asarray(best_value, float)

    def check(self, ts: TrainState, score: np.ndarray, it: int, hist: History) -> tuple[TrainState, np.ndarray]:
        fell = score < self.best_value - self.drop
        if fell.any():
            hist.rollbacks.extend([it, int(k), float(score[k])] for k in np.flatnonzero(fell))
            ts = _where_seeds(fell, self.best, ts, floats_only=True)
            score = np.where(fell, self.best_value, score)
        better = score > self.best_value
        if better.any():
            self.best = _where_seeds(better, ts, self.best)
            self.best_value = np.where(better, score, self.best_value)
        return ts, score


def _where_seeds(mask: np.ndarray, a: Any, b: Any, floats_only: bool = False) -> Any:
    """Seed-stacked tree: seed k from `a` where mask[k], else from `b` (with
    `floats_only`, integer leaves always from `b`)."""
    m = jnp.asarray(mask)

    def pick(x, y):
        if floats_only and not jnp.issubdtype(x.dtype, jnp.floating):
            return y
        return jnp.where(m.reshape(m.shape + (1,) * (x.ndim - 1)), x, y)

    return jax.tree_util.tree_map(pick, a, b)


def _progress(total: int, initial: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, disable=not enabled, unit="it", desc="bptt", leave=False)


def unstack(tree: Any, i: int) -> Any:
    """The i-th seed's slice of a seed-stacked pytree."""
    return jax.tree_util.tree_map(lambda x: x[i], tree)
