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
    keep_checkpoints: int = 3

    def __post_init__(self):
        for name in ("iterations", "batch_size", "eval_every", "val_episodes"):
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
        self._val_states = None

    # ---- pure pieces -------------------------------------------------------
    def init_one(self, seed_key: jax.Array) -> TrainState:
        k_init, k_train = jax.random.split(seed_key)
        params = init_actor(k_init, self.actor, self.env.obs_size, self.env.action_size)
        if hasattr(self.env, "initial_action_bias"):  # e.g. memory gates that start out retaining
            params[-1]["b"] = params[-1]["b"] + self.env.initial_action_bias()
        return TrainState(params, self.optimizer.init(params), jax.random.key_data(k_train))

    def batch_states(self, key: jax.Array, n: int) -> State:
        """`n` episodes drawn i.i.d. from `key` (validation, evaluation, iid training)."""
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
        keys = jnp.stack([jax.random.key(int(s)) for s in seeds])
        return jax.vmap(self.init_one)(keys)

    def validation_states(self) -> State:
        if self._val_states is None:
            self._val_states = self.batch_states(jax.random.key(self.cfg.val_seed), self.cfg.val_episodes)
        return self._val_states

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
        ts, hist, it = self.init(seeds), History(), 0
        start = time.perf_counter()
        found = ckpt.list_checkpoints(out_dir) if resume and out_dir is not None else []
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
        bar = _progress(total=cfg.iterations, initial=it, enabled=progress)
        warm = self._compile_validation_async(ts.params) if it < cfg.iterations else None
        try:
            while it < cfg.iterations:
                n = min(cfg.eval_every, cfg.iterations - it)
                new_ts, train_ret = self._chunk(ts, n)
                if warm is not None:
                    warm.result()
                    warm = None
                if not all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree_util.tree_leaves(new_ts.params)):
                    raise NonFiniteError(
                        f"parameters became NaN/inf between iterations {it} and {it + n}; "
                        "the last good checkpoint is kept (try a smaller --lr or --grad-clip)"
                    )
                ts, it = new_ts, it + n
                val_r, val_s = self.validate(ts.params)
                hist.iteration.append(it)
                hist.validation_reward.append(val_r.tolist())
                hist.validation_survival.append(val_s.tolist())
                hist.train_return.append(np.asarray(train_ret).tolist())
                hist.wall_time.append(time.perf_counter() - start)
                if out_dir is not None:
                    m = dict(meta or {}, seeds=[int(s) for s in seeds], iteration=it,
                             train=dataclasses.asdict(cfg), actor=dataclasses.asdict(self.actor),
                             history=hist.to_json())
                    ckpt.save(ckpt.checkpoint_path(out_dir, it), ts, m)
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

    def _compile_validation_async(self, params: Any):
        """Compile the validation pass on a background thread while the first
        training chunk compiles: XLA releases the GIL while it compiles, so the
        two compilations overlap (on the MJX body this saves seconds). The
        jit's cache then holds the executable. A failure here is ignored: the
        first real validation compiles again and raises it where it belongs."""
        from concurrent.futures import ThreadPoolExecutor

        states = self.validation_states()

        def compile_():
            try:
                self._validate.lower(params, states).compile()
            except Exception:  # noqa: BLE001 - an optimisation only
                pass

        pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="compile-validation")
        future = pool.submit(compile_)
        pool.shutdown(wait=False)
        return future


def _progress(total: int, initial: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, disable=not enabled, unit="it", desc="bptt", leave=False)


def unstack(tree: Any, i: int) -> Any:
    """The i-th seed's slice of a seed-stacked pytree."""
    return jax.tree_util.tree_map(lambda x: x[i], tree)
