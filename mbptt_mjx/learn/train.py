"""BPTT as pure functions: :func:`make_train` -> init / chunk / evaluate, vmapped over seeds.

The loss is minus the mean return of a batch of scanned rollouts
(:func:`~mbptt_mjx.learn.rollout.rollout`); gradients flow through the
environment step and the memory cells inside it. Several seeds train in
lock-step: every function of :class:`Train` takes and returns seed-stacked
pytrees (``vmap`` over the leading axis), as in purejaxrl's ``make_train``.
Nothing here writes files or keeps a loop: :mod:`mbptt_mjx.learn.fit` does.

Data parallel: the trajectory batch (training and validation) is sharded over
a 1-D device mesh with `jax.sharding`; parameters are replicated and the
compiler inserts the gradient reduction. The same code runs on one device or
many (`devices`: how many of `jax.devices()`, default all).
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mbptt_mjx.env import Env, State
from mbptt_mjx.learn.config import OPTIMIZER_NAMES, TrainConfig, check_microbatch
from mbptt_mjx.learn.rollout import Policy, episode_return, rollout, survival
from mbptt_mjx.policy import ActorConfig, apply_actor, init_actor

def muon(learning_rate) -> optax.GradientTransformation:
    """Muon (Jordan et al. 2024; `optax.contrib.muon`): each weight matrix's update is its Nesterov
    momentum made (nearly) orthogonal by five Newton-Schulz iterations, so that every direction of the
    matrix moves at the same rate; the leaves that are not matrices (biases), and matrices with no
    entries (an actor with no inputs: POE without sensor and memory), take Adam's step at the same
    learning rate (optax's muon would divide by their fan-in of 0)."""
    def matrices(params):
        return jax.tree_util.tree_map(
            lambda x: optax.contrib.MuonDimensionNumbers() if x.ndim == 2 and min(x.shape) > 0 else None, params)

    return optax.contrib.muon(learning_rate, muon_weight_dimension_numbers=matrices)


OPTIMIZERS = {"adam": optax.adam, "adamw": optax.adamw, "sgd": optax.sgd, "muon": muon}
assert tuple(OPTIMIZERS) == OPTIMIZER_NAMES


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


def start_from(optimizer: optax.GradientTransformation, ts: TrainState, params: Any) -> TrainState:
    """The seed-stacked `ts` with `params` (one seed's, the same structure and shapes as a seed's
    parameters) as every seed's parameters and a fresh optimizer state for them; the seeds' keys are
    kept, so their batches still differ. A run that starts from parameters trained elsewhere (another
    horizon, another body) instead of its initialisation. ValueError naming the first mismatch."""
    ref = jax.tree_util.tree_map(lambda x: x[0], ts.params)
    if jax.tree_util.tree_structure(params) != jax.tree_util.tree_structure(ref):
        raise ValueError("the parameters to start from are not this actor's (their structure differs)")
    for (path, new), old in zip(jax.tree_util.tree_leaves_with_path(params), jax.tree_util.tree_leaves(ref)):
        if np.shape(new) != np.shape(old):
            raise ValueError(f"the parameters to start from are not this actor's: {jax.tree_util.keystr(path)} "
                             f"has shape {np.shape(new)}, this actor's {np.shape(old)}")
    stacked = jax.tree_util.tree_map(lambda new, old: jnp.broadcast_to(jnp.asarray(new, old.dtype), old.shape),
                                     params, ts.params)
    return TrainState(stacked, jax.vmap(optimizer.init)(stacked), ts.key)


class Train(NamedTuple):
    """The pure pieces of one BPTT set-up (built by :func:`make_train`).

    Seed-stacked (leading axis = seeds): `init`, `chunk`, `evaluate`.
    Unbatched over seeds: `init_one`, `update`, `returns` (one seed's params).
    """

    env: Env
    actor: ActorConfig
    cfg: TrainConfig
    horizon: int
    mesh: Any  # jax.sharding.Mesh, axis "batch"
    policy: Policy  # (params, obs) -> action
    optimizer: optax.GradientTransformation
    init: Callable[[Sequence[int]], TrainState]  # seeds -> stacked TrainStates; seed s starts from key(s)
    init_one: Callable[[jax.Array], TrainState]  # one seed's key -> TrainState
    init_seeds: Callable[[jax.Array], TrainState]  # int32 seeds (S,) -> stacked TrainStates (traceable; `init` compiles it)
    draw: Callable[[jax.Array, int], State]  # (key, n) -> n episodes drawn i.i.d.
    fixed_set: Callable[..., State]  # (seed, n[, draw_with]) -> n episodes drawn from seed, drawn once and kept
    train_states: Callable[[jax.Array], State]  # key -> one training batch (cfg.sampling)
    returns: Callable[[Any, State], tuple[jax.Array, jax.Array]]  # (params, states) -> (return, survival) per episode
    update: Callable[[TrainState], tuple[TrainState, jax.Array]]  # one gradient step -> (state, mean train return)
    chunk: Callable[[TrainState, int], tuple[TrainState, jax.Array]]  # n steps of every seed (compiled, n static)
    evaluate: Callable[[Any, State], tuple[jax.Array, jax.Array]]  # per seed (mean return, mean survival)

    def validation_states(self) -> State:
        return self.fixed_set(self.cfg.val_seed, self.cfg.val_episodes)

    def monitor_states(self) -> State:
        """The divergence guard's fixed set (cfg.monitor_seed): never the validation set,
        so that the reported validation reward is not selected on."""
        return self.fixed_set(self.cfg.monitor_seed, self.cfg.monitor_episodes)

    def validate(self, params: Any) -> tuple[np.ndarray, np.ndarray]:
        """Per-seed (mean return, mean survival) on the fixed validation set."""
        r, s = self.evaluate(params, self.validation_states())
        return np.asarray(r), np.asarray(s)


def batch_mesh(devices: int | None = None):
    """A 1-D device mesh (axis "batch") over the first `devices` devices (None: all)."""
    from jax.sharding import Mesh

    avail = jax.devices()
    n = len(avail) if devices is None else int(devices)
    if not 1 <= n <= len(avail):
        raise ValueError(f"devices must be between 1 and {len(avail)} (the devices JAX sees), got {devices}")
    return Mesh(np.array(avail[:n]), ("batch",))


def qmc_points(dims: int, n: int) -> np.ndarray:
    """The fixed scrambled Sobol set (n, dims) that every "qmc" batch shifts."""
    import warnings

    from scipy.stats import qmc

    with warnings.catch_warnings():  # n need not be a power of 2 for an unbiased rotated set
        warnings.simplefilter("ignore")
        pts = qmc.Sobol(dims, scramble=True, seed=0).random(n)
    return pts.astype(np.float32)


def sum_over_microbatches(fn: Callable[[Any, State], Any], params: Any, states: State,
                          microbatch: int | None) -> Any:
    """`fn(params, part)` summed over the batch `states` split into parts of `microbatch` trajectories,
    in one scan (the first part starts the sum), or `fn(params, states)` itself when `microbatch` is
    None or the whole batch. With `fn` a gradient of a sum over the batch (divided by the whole batch's
    size), this is the batch's gradient with only one part's intermediates alive at a time."""
    n_total = jax.tree_util.tree_leaves(states)[0].shape[0]
    if check_microbatch(microbatch, n_total) in (None, n_total):
        return fn(params, states)
    parts = jax.tree_util.tree_map(lambda x: x.reshape((n_total // microbatch, microbatch) + x.shape[1:]), states)
    first = fn(params, jax.tree_util.tree_map(lambda x: x[0], parts))

    def add(acc, part):
        return jax.tree_util.tree_map(jnp.add, acc, fn(params, part)), None

    return jax.lax.scan(add, first, jax.tree_util.tree_map(lambda x: x[1:], parts))[0]


def int32_seeds(seeds: Sequence[int]) -> jax.Array | None:
    """`seeds` as one int32 array for `Train.init_seeds`, or None when one lies outside [0, 2^31)."""
    seeds = [int(s) for s in seeds]
    return jnp.asarray(seeds, jnp.int32) if all(0 <= s < 2**31 for s in seeds) else None


def make_train(env: Env, actor: ActorConfig, cfg: TrainConfig, horizon: int | None = None,
               devices: int | None = None) -> Train:
    """The pure BPTT functions for `env`, `actor` and `cfg` (see :class:`Train`)."""
    horizon = int(horizon or env.horizon)
    mesh = batch_mesh(devices)
    n_dev = mesh.devices.size
    for name in ("batch_size", "val_episodes"):
        if getattr(cfg, name) % n_dev:
            raise ValueError(f"{name.replace('_', '-')} {getattr(cfg, name)} must be a multiple of "
                             f"the number of devices ({n_dev})")
    if cfg.sampling == "qmc" and not hasattr(env, "start_dims"):
        raise ValueError(f"sampling 'qmc' needs an env with a unit-cube start space (start_dims, "
                         f"reset_uniform); {type(env).__name__} has none: use sampling 'iid'")
    qmc = qmc_points(env.start_dims, cfg.batch_size) if cfg.sampling == "qmc" else None
    optimizer = make_optimizer(cfg)

    def policy(params, obs):
        return apply_actor(actor, params, obs)

    def shard(states: State, n: int) -> State:
        if n_dev == 1 or n % n_dev:
            return states
        from jax.sharding import NamedSharding, PartitionSpec

        batch = NamedSharding(mesh, PartitionSpec("batch"))
        return jax.tree_util.tree_map(lambda x: jax.lax.with_sharding_constraint(x, batch), states)

    def init_one(seed_key: jax.Array) -> TrainState:
        k_init, k_train = jax.random.split(seed_key)
        params = init_actor(k_init, actor, env.obs_size, env.action_size)
        if hasattr(env, "initial_action_bias"):  # e.g. memory gates that start out retaining
            params[-1]["b"] = params[-1]["b"] + env.initial_action_bias()
        return TrainState(params, optimizer.init(params), jax.random.key_data(k_train))

    def draw_states(key: jax.Array, n: int) -> State:
        return shard(jax.vmap(env.reset)(jax.random.split(key, n)), n)

    # Set-up runs compiled too: dispatched op by op, initialising the params and
    # drawing the validation set cost seconds on a GPU (each op compiles alone).
    draw_jit = jax.jit(draw_states, static_argnums=1)

    def draw(key: jax.Array, n: int) -> State:
        return draw_jit(key, int(n))

    def train_states(key: jax.Array) -> State:
        """One training batch. "qmc": a fixed scrambled Sobol point set of the env's
        start space, shifted by one uniform offset per batch modulo 1 (a
        Cranley-Patterson rotation): every batch is an unbiased sample of the
        task, with far less spread over the start space than i.i.d. draws."""
        n = cfg.batch_size
        if cfg.sampling == "iid":
            return draw(key, n)
        u = jnp.mod(qmc + jax.random.uniform(key, (env.start_dims,)), 1.0)
        return shard(jax.vmap(env.reset_uniform)(u), n)

    def returns(params: Any, states: State) -> tuple[jax.Array, jax.Array]:
        def one(s):
            _, traj = rollout(env, policy, params, s, horizon, truncate=cfg.truncate, remat=cfg.remat,
                              unroll=cfg.unroll)
            return episode_return(traj), survival(traj)

        return jax.vmap(one)(states)

    def loss(params: Any, states: State) -> tuple[jax.Array, jax.Array]:
        """Minus the batch's mean return; for a microbatch its share of it (its sum over the batch's size)."""
        ret, _ = returns(params, states)
        mean = jnp.mean(ret) if ret.shape[0] == cfg.batch_size else jnp.sum(ret) / cfg.batch_size
        return -mean, mean

    grad = jax.grad(loss, has_aux=True)

    def update(ts: TrainState) -> tuple[TrainState, jax.Array]:
        key, k_batch = jax.random.split(jax.random.wrap_key_data(ts.key))
        grads, mean_return = sum_over_microbatches(grad, ts.params, train_states(k_batch), cfg.microbatch)
        updates, opt_state = optimizer.update(grads, ts.opt_state, ts.params)
        params = optax.apply_updates(ts.params, updates)
        return TrainState(params, opt_state, jax.random.key_data(key)), mean_return

    def chunk_one(ts: TrainState, n: int) -> tuple[TrainState, jax.Array]:
        ts, rets = jax.lax.scan(lambda s, _: update(s), ts, None, length=n)
        return ts, jnp.mean(rets)

    def evaluate_one(params: Any, states: State) -> tuple[jax.Array, jax.Array]:
        ret, surv = returns(params, states)
        return jnp.mean(ret), jnp.mean(surv)

    def init_seeds(seeds: jax.Array) -> TrainState:
        return jax.vmap(lambda seed: init_one(jax.random.key(seed)))(seeds)

    init_jit = jax.jit(init_seeds)

    def init(seeds: Sequence[int]) -> TrainState:
        as_int32 = int32_seeds(seeds)
        if as_int32 is not None:  # one compiled call
            return init_jit(as_int32)
        return jax.vmap(init_one)(jnp.stack([jax.random.key(int(s)) for s in seeds]))

    cache: dict[tuple[int, int], State] = {}

    def fixed_set(seed: int, n: int, draw_with: Callable[[int], State] | None = None) -> State:
        if (seed, n) not in cache:  # `draw_with(seed)`: the same draw by another program (fit's stored one)
            cache[seed, n] = draw(jax.random.key(seed), n) if draw_with is None else draw_with(seed)
        return cache[seed, n]

    return Train(
        env=env, actor=actor, cfg=cfg, horizon=horizon, mesh=mesh, policy=policy, optimizer=optimizer,
        init=init, init_one=init_one, init_seeds=init_seeds, draw=draw, fixed_set=fixed_set, train_states=train_states,
        returns=returns, update=update,
        chunk=jax.jit(jax.vmap(chunk_one, in_axes=(0, None)), static_argnums=1),
        evaluate=jax.jit(jax.vmap(evaluate_one, in_axes=(0, None))),
    )


# ---- the divergence guard, as a pure state and update ----------------------------
class GuardState(NamedTuple):
    """Each seed's best TrainState so far and its monitor score (TrainConfig.rollback)."""

    best: TrainState  # seed-stacked
    best_value: np.ndarray  # (S,) monitor return of `best`; -inf before the first score


def guard_init(ts: TrainState) -> GuardState:
    n_seeds = int(jax.tree_util.tree_leaves(ts.params)[0].shape[0])
    return GuardState(ts, np.full(n_seeds, -np.inf))


def guard_update(gs: GuardState, ts: TrainState, score: np.ndarray, drop: float
                 ) -> tuple[GuardState, TrainState, np.ndarray, np.ndarray]:
    """One check of the divergence guard after a chunk: (guard, state, score, fell).

    BPTT at a high learning rate sometimes throws a seed out of a good basin
    (e.g. back to the organism's stand-still return) from which it recovers
    slowly or never. A seed whose monitor `score` is more than `drop` below its
    best gets back the floating-point leaves of its best TrainState
    (parameters, Adam moments), while integer leaves (step counts, so the
    schedule goes on) and its RNG key (so the next batches differ) stay
    current; its score is then its best one. `fell` (S,) says which seeds
    were restored.
    """
    score = np.asarray(score)
    fell = score < gs.best_value - drop
    ts = _where_seeds_compiled(fell, gs.best, ts, floats_only=True)
    score = np.where(fell, gs.best_value, score)
    better = score > gs.best_value
    gs = GuardState(_where_seeds_compiled(better, ts, gs.best), np.where(better, score, gs.best_value))
    return gs, ts, score, fell


def where_seeds(mask: np.ndarray, a: Any, b: Any, floats_only: bool = False) -> Any:
    """Seed-stacked tree: seed k from `a` where mask[k], else from `b` (with
    `floats_only`, integer leaves always from `b`)."""
    m = jnp.asarray(mask)

    def pick(x, y):
        if floats_only and not jnp.issubdtype(x.dtype, jnp.floating):
            return y
        return jnp.where(m.reshape(m.shape + (1,) * (x.ndim - 1)), x, y)

    return jax.tree_util.tree_map(pick, a, b)


# The guard's picks as one compiled call each: leaf by leaf, op by op, the two picks after every
# chunk would each dispatch (and at start-up compile or load) a program per leaf.
_where_seeds_compiled = jax.jit(where_seeds, static_argnames="floats_only")


def unstack(tree: Any, i: int) -> Any:
    """The i-th seed's slice of a seed-stacked pytree."""
    return jax.tree_util.tree_map(lambda x: x[i], tree)
