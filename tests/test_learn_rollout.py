"""The rollout core's gradients: truncated BPTT really cuts the gradient at
each window boundary, and every memory cell is differentiated correctly
through a whole rollout (finite differences), and freezes once an episode is over.

The suite runs in float64 (tests/conftest.py).
"""

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest

from mbptt_mjx.env import replace
from mbptt_mjx.experiments.organism import OrganismConfig, make_env
from mbptt_mjx.learn.rollout import rollout
from mbptt_mjx.policy import ActorConfig, apply_actor, init_actor

H, W = 12, 4  # horizon, truncation window


def _setup(memory: str, nodes: int = 3, task: str = "poe", hidden=(6,)):
    from mbptt_mjx.tasks.organism import OrganismTaskConfig

    cfg = OrganismConfig(task=OrganismTaskConfig(task=task), memory=memory, memory_nodes=nodes,
                         actor=ActorConfig(hidden=hidden))
    env = make_env(cfg)
    params = init_actor(jax.random.key(1), cfg.actor, env.obs_size, env.action_size)
    # a larger output scale than the default init, so that gates and memory really move
    params = jax.tree_util.tree_map(lambda x: 3.0 * x, params)
    policy = lambda p, o: apply_actor(cfg.actor, p, o)  # noqa: E731
    return env, params, policy


@pytest.fixture(scope="module")
def mgu():
    env, params, policy = _setup("mgu")
    states = jax.vmap(env.reset)(jax.random.split(jax.random.key(9), 4))
    return env, params, policy, states


def _windowed_oracle(env, policy, params, s0, horizon, window):
    """The truncated gradient written out by hand: run the windows one by one in
    Python; each window starts from a *constant* copy of the state the previous
    window reached, and its rewards are differentiated w.r.t. the parameters."""

    def window_return(p, s):
        _, traj = rollout(env, policy, p, s, window)
        return traj.reward.sum()

    total = jax.tree_util.tree_map(jnp.zeros_like, params)
    s = s0
    for _ in range(horizon // window):
        g = jax.grad(window_return)(params, s)
        total = jax.tree_util.tree_map(jnp.add, total, g)
        s, _ = rollout(env, policy, params, s, window)
        s = jax.tree_util.tree_map(np.asarray, s)  # plain arrays: no path for a gradient
    return total


def test_truncated_gradient_equals_the_sum_of_independent_windows(mgu):
    """Catches a truncation that does not cut (stop_gradient missing or on the
    wrong value), a cut at the wrong place (every step, or only once), and a
    window whose rewards are dropped from the loss: the gradient must equal
    the hand-written sum over windows, and differ from the full gradient."""
    env, params, policy, states = mgu

    def ret(p, s, truncate):
        return rollout(env, policy, p, s, H, truncate=truncate)[1].reward.sum()

    flat = lambda t: jax.flatten_util.ravel_pytree(t)[0]  # noqa: E731
    for i in range(2):
        s0 = jax.tree_util.tree_map(lambda x: x[i], states)
        cut = flat(jax.grad(ret)(params, s0, W))
        want = flat(_windowed_oracle(env, policy, params, s0, H, W))
        full = flat(jax.grad(ret)(params, s0, None))
        np.testing.assert_allclose(np.asarray(cut), np.asarray(want), rtol=1e-9, atol=1e-12)
        # the cut matters here: the full gradient is far from the truncated one
        assert float(jnp.linalg.norm(full - cut)) > 0.05 * float(jnp.linalg.norm(full))
        # truncate >= horizon is full BPTT
        np.testing.assert_allclose(np.asarray(flat(jax.grad(ret)(params, s0, H))), np.asarray(full), rtol=1e-12)


def test_truncated_gradient_does_not_reach_the_start_state_past_the_first_window(mgu):
    """Catches a gradient that leaks across a boundary: the rewards of windows
    2 and 3 must have exactly zero gradient w.r.t. the start position (they
    depend on it without truncation)."""
    env, params, policy, states = mgu
    s0 = jax.tree_util.tree_map(lambda x: x[0], states)

    def window_rewards(pos, k, truncate=W):
        traj = rollout(env, policy, params, replace(s0, body=pos), H, truncate=truncate)[1]
        return traj.reward[k * W:(k + 1) * W].sum()

    pos = jnp.array([0.3, -0.2])
    for k in (1, 2):
        np.testing.assert_array_equal(np.asarray(jax.grad(window_rewards)(pos, k)), [0.0, 0.0])
        # without truncation the same rewards do depend on the start
        assert float(jnp.abs(jax.grad(window_rewards)(pos, k, None)).max()) > 1e-4


def test_truncation_at_or_beyond_the_horizon_is_plain_bptt_down_to_the_start_state(mgu):
    """truncate >= horizon leaves no window boundary, so nothing is cut: even the
    gradient w.r.t. the start state is the untruncated one (catches `>=` made `>`,
    which sends truncate == horizon through the windowed path and cuts it there)."""
    env, params, policy, states = mgu
    s0 = jax.tree_util.tree_map(lambda x: x[0], states)

    def first_rewards(pos, truncate):
        return rollout(env, policy, params, replace(s0, body=pos), H, truncate=truncate)[1].reward[:W].sum()

    pos = jnp.array([0.3, -0.2])
    full = np.asarray(jax.grad(first_rewards)(pos, None))
    assert np.abs(full).max() > 1e-4
    for truncate in (H, 2 * H):
        np.testing.assert_allclose(np.asarray(jax.grad(first_rewards)(pos, truncate)), full, rtol=1e-12)


CELLS = ["identity", "mgu", "gru", "lstm", "caru"]


@pytest.mark.parametrize("memory", CELLS)
def test_every_memory_cell_gradient_matches_central_finite_differences(memory):
    """Catches a wrong cell update whose forward value looks plausible but whose
    gradient path is broken (e.g. a stop_gradient or a detached carry inside the
    cell, a gate applied twice): BPTT through 10 steps of each cell inside the
    organism step must match central finite differences in float64."""
    env, params, policy = _setup(memory, nodes=2, hidden=(4,))
    states = jax.vmap(env.reset)(jax.random.split(jax.random.key(3), 3))

    def mean_return(p):
        return jnp.mean(jax.vmap(lambda s: rollout(env, policy, p, s, 10)[1].reward.sum())(states))

    flat, unravel = jax.flatten_util.ravel_pytree(params)
    f = jax.jit(lambda x: mean_return(unravel(x)))
    g = jax.jit(jax.grad(lambda x: mean_return(unravel(x))))(flat)
    rng = np.random.default_rng(0)
    for _ in range(3):  # random directions: every parameter at once
        d = jnp.asarray(rng.normal(size=flat.size))
        fd = (f(flat + 1e-6 * d) - f(flat - 1e-6 * d)) / 2e-6
        np.testing.assert_allclose(float(g @ d), float(fd), rtol=1e-6, atol=1e-9)
    assert float(jnp.linalg.norm(g)) > 1e-3


@pytest.mark.parametrize("memory", ["mgu", "lstm"])
def test_memory_freezes_once_the_episode_is_over(memory):
    """Catches a memory wrapper that keeps updating the carry after `done`
    (the freeze removed, or keyed on the wrong step): stepping past the
    horizon must leave the carry, and the h part of the observation, as they
    were at the last step, while before that they change."""
    env, params, policy = _setup(memory, nodes=3, task="fixed")
    s = env.reset(jax.random.key(0))
    horizon = env.horizon
    _, traj = rollout(env, policy, params, s, horizon + 6, record=True)
    carry = np.concatenate([np.asarray(x) for x in jax.tree_util.tree_leaves(traj.state.memory)], axis=1)
    done = np.asarray(traj.done)
    assert done[horizon - 1] and not done[horizon - 2]
    assert np.abs(np.diff(carry[:horizon], axis=0)).max() > 1e-3  # alive: it changes
    np.testing.assert_array_equal(carry[horizon:], np.broadcast_to(carry[horizon - 1], carry[horizon:].shape))
    h = np.asarray(traj.state.obs)[:, -3:]
    np.testing.assert_array_equal(h[horizon:], np.broadcast_to(h[horizon - 1], h[horizon:].shape))


def test_every_cell_carries_its_own_name_and_width():
    """Catches a cell built under another name or with another number of actor
    outputs per node, or whose update breaks the carry (mutation testing found
    no test reading them for the cells without a retain gate, and none calling
    the none cell's update): the name is what configs, checkpoints and
    `retain_bias` look the cell up by."""
    from mbptt_mjx.memory import CELLS, make_cell

    widths = {"none": 0, "identity": 1, "mgu": 2, "gru": 3, "caru": 3, "lstm": 4}
    assert set(CELLS) == set(widths)
    for name, k in widths.items():
        cell = make_cell(name)
        assert (cell.name, cell.k) == (name, k)
        # the MemoryCell contract, also where MemoryEnv never calls it (none: m = 0)
        carry = cell.init(3)
        new = cell.update(carry, jnp.zeros((k * 3,)))
        assert jax.tree_util.tree_structure(new) == jax.tree_util.tree_structure(carry)
        for a, b in zip(jax.tree_util.tree_leaves(new), jax.tree_util.tree_leaves(carry)):
            assert np.shape(a) == np.shape(b)
        assert np.shape(cell.read(new)) == ((3,) if k else (0,))


def test_return_and_survival_reduce_over_the_leading_time_axis_only():
    """Catches a reduction over every axis (it survived mutation testing: the
    rollout core only ever passes one episode's (T,) rewards): for a time-major
    batch (T, B) both give one value per episode."""
    from mbptt_mjx.learn.rollout import Trajectory, episode_return, survival

    reward = jnp.asarray([[1.0, 10.0], [2.0, 20.0], [3.0, 30.0]])  # (T=3, B=2)
    done = jnp.asarray([[False, False], [True, False], [True, False]])
    traj = Trajectory(reward, done)
    np.testing.assert_array_equal(episode_return(traj), [6.0, 60.0])
    np.testing.assert_array_equal(survival(traj), [2, 3])
    assert survival(traj).dtype.kind == "i"  # a count of steps


def test_rollout_records_the_states_only_when_asked(mgu):
    """Catches recording by default (it survived mutation testing, the results
    being the same): training would then keep every step's State of every
    episode, horizon times the memory."""
    env, params, policy, states = mgu
    s0 = jax.tree_util.tree_map(lambda x: x[0], states)
    assert rollout(env, policy, params, s0, 3)[1].state is None
    rec = rollout(env, policy, params, s0, 3, record=True)[1].state
    assert np.asarray(rec.obs).shape == (3, env.obs_size)


def test_truncated_rollout_records_the_same_states_as_the_untruncated_one(mgu):
    """Truncation changes only the gradient: the recorded States of a windowed
    rollout, each field with its own shape, are those of the plain one (catches
    the windows' (n, W, ...) stack flattened to the wrong trailing shape)."""
    env, params, policy, states = mgu
    s0 = jax.tree_util.tree_map(lambda x: x[0], states)
    plain = rollout(env, policy, params, s0, H, record=True)[1]
    cut = rollout(env, policy, params, s0, H, record=True, truncate=W)[1]
    for a, b in zip(jax.tree_util.tree_leaves(cut), jax.tree_util.tree_leaves(plain)):
        assert a.shape == b.shape
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12)
    assert np.asarray(cut.state.obs).shape == (H, env.obs_size)


def _remat_count(jaxpr) -> int:
    """The rollout's rematerialised steps (jax.checkpoint regions under its policy, keep_factorisations) in
    a jaxpr, nested ones included; the actor's own region (policy.apply_actor recomputes its layers in every
    gradient) is not one of them."""
    return str(jaxpr).count("policy=<function keep_factorisations")


def test_remat_gives_the_same_gradient_and_recomputes_each_step(mgu):
    """`remat` changes only what the backward pass keeps: the gradient is the plain
    one, with and without truncation, and the traced gradient holds a
    jax.checkpoint region that the plain one lacks (catches `remat` ignored)."""
    env, params, policy, states = mgu
    s0 = jax.tree_util.tree_map(lambda x: x[0], states)
    flat = lambda t: np.asarray(jax.flatten_util.ravel_pytree(t)[0])  # noqa: E731

    def ret(p, truncate, remat):
        return rollout(env, policy, p, s0, H, truncate=truncate, remat=remat)[1].reward.sum()

    for truncate in (None, W):
        plain = flat(jax.grad(ret)(params, truncate, False))
        assert np.abs(plain).max() > 1e-3
        np.testing.assert_allclose(flat(jax.grad(ret)(params, truncate, True)), plain, rtol=1e-10, atol=1e-13)
    assert _remat_count(jax.make_jaxpr(jax.grad(ret), static_argnums=(1, 2))(params, None, False)) == 0
    remat_jaxpr = str(jax.make_jaxpr(jax.grad(ret), static_argnums=(1, 2))(params, None, True))
    assert _remat_count(remat_jaxpr) > 0
    # inside the scan the recomputation needs no CSE barriers (they cost the MJX bicycle's GPU gradient 8%)
    assert "prevent_cse=False" in remat_jaxpr and "prevent_cse=True" not in remat_jaxpr


class _Factorising:
    """A three-dimensional toy env whose step factorises a state-dependent matrix and solves
    with it, as an MJX step does with its mass matrix and constraint Hessian."""

    obs_size, action_size = 3, 3

    def reset(self, key):
        from mbptt_mjx.env import State

        x = jax.random.normal(key, (3,))
        return State(body=x, task=(), obs=x, reward=jnp.zeros(()), done=jnp.zeros((), bool), t=jnp.zeros((), jnp.int32))

    def step(self, s, action):
        x = s.body
        chol = jnp.linalg.cholesky(0.1 * jnp.outer(x, x) + 2.0 * jnp.eye(3))
        y = jax.scipy.linalg.solve_triangular(chol, jnp.sin(x) + action, lower=True)
        return replace(s, body=y, obs=y, reward=-jnp.sum(y * y), t=s.t + 1)


def test_remat_keeps_the_factorisations_and_gives_the_same_gradient(capsys):
    """The remat policy keeps what the factorisations and triangular solves return (their
    batched kernels are among an MJX step's costliest on a GPU, their outputs small), so the
    backward pass does not redo them: the policy saves exactly those of a step that has them,
    the traced rollout's checkpoint carries it (catches the policy dropped), and the
    gradient is the plain one in float64."""
    from jax.ad_checkpoint import print_saved_residuals

    from mbptt_mjx.learn.rollout import keep_factorisations

    env = _Factorising()
    s0 = env.reset(jax.random.key(3))
    print_saved_residuals(jax.checkpoint(env.step, policy=keep_factorisations), s0, jnp.ones(3))
    saved = [line for line in capsys.readouterr().out.splitlines() if "output of" in line]
    assert len(saved) == 2 and "cholesky" in saved[0] and "solve_triangular" in saved[1], saved
    policy = lambda p, o: jnp.tanh(p["w"] @ o)  # noqa: E731
    params = {"w": jnp.arange(9.0).reshape(3, 3) / 9.0}

    def ret(p, remat):
        return rollout(env, policy, p, s0, 5, remat=remat)[1].reward.sum()

    plain = jax.grad(ret)(params, False)["w"]
    assert np.abs(plain).max() > 1e-3
    np.testing.assert_allclose(jax.grad(ret)(params, True)["w"], plain, rtol=1e-12, atol=1e-14)
    assert "policy=<function keep_factorisations" in str(jax.make_jaxpr(jax.grad(ret), static_argnums=1)(params, True))


def test_the_train_configs_remat_reaches_the_training_rollout(mgu):
    """TrainConfig(remat=True) must put jax.checkpoint into the update (and only then)."""
    from mbptt_mjx.learn.config import TrainConfig
    from mbptt_mjx.learn.train import make_train

    env = mgu[0]
    counts = []
    for remat in (False, True):
        train = make_train(env, ActorConfig(hidden=(4,)), TrainConfig(batch_size=2, remat=remat), horizon=3,
                           devices=1)
        counts.append(_remat_count(jax.make_jaxpr(train.update)(train.init_one(jax.random.key(0)))))
    assert counts[0] == 0 and counts[1] > 0


def test_unroll_gives_the_same_update_and_reaches_the_loop(mgu):
    """TrainConfig(unroll=k) runs k control steps per iteration of the rollout's scan: the
    update (parameters, optimiser moments, mean return) is the plain one to float64 rounding,
    with and without truncation (k need not divide the window), the traced update's scan
    really carries unroll=k (catches the field ignored), and k = 0 is refused by name."""
    from mbptt_mjx.learn.config import TrainConfig
    from mbptt_mjx.learn.train import make_train

    env = mgu[0]
    flat = lambda t: np.asarray(jax.flatten_util.ravel_pytree(t)[0])  # noqa: E731
    for truncate in (None, 3):
        results = {}
        for k in (1, 2):
            train = make_train(env, ActorConfig(hidden=(4,)), TrainConfig(batch_size=2, lr=0.1, unroll=k,
                                                                          truncate=truncate),
                               horizon=6, devices=1)
            ts0 = train.init_one(jax.random.key(0))
            assert ("unroll=2" in str(jax.make_jaxpr(train.update)(ts0))) == (k == 2)
            ts, mean = jax.jit(train.update)(ts0)
            results[k] = (flat(ts.params), flat(ts.opt_state), float(mean))
        assert np.abs(results[1][0] - flat(ts0.params)).max() > 1e-3  # the update moved the parameters
        np.testing.assert_allclose(results[2][0], results[1][0], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(results[2][1], results[1][1], rtol=1e-10, atol=1e-12)
        assert results[2][2] == pytest.approx(results[1][2], rel=1e-12)
    with pytest.raises(ValueError, match="unroll must be a positive integer, got 0"):
        TrainConfig(unroll=0)


def test_microbatches_give_the_whole_batchs_update(mgu):
    """TrainConfig(microbatch=k) sums the gradient over batch/k microbatches in a scan: the update
    (parameters, optimiser moments, mean return, next key) of three microbatches is the whole batch's
    to float64 rounding (catches a microbatch dropped, counted twice or scaled by its own size), the
    traced update really holds the extra scan (none when k is the batch), and a k that does not divide
    the batch is refused."""
    from mbptt_mjx.learn.config import TrainConfig
    from mbptt_mjx.learn.train import make_train, sum_over_microbatches

    env = mgu[0]
    flat = lambda t: np.asarray(jax.flatten_util.ravel_pytree(t)[0])  # noqa: E731
    results, scans = {}, {}
    for k in (None, 2, 6):
        train = make_train(env, ActorConfig(hidden=(4,)), TrainConfig(batch_size=6, microbatch=k, lr=0.1),
                           horizon=5, devices=1)
        ts0 = train.init_one(jax.random.key(0))
        scans[k] = str(jax.make_jaxpr(train.update)(ts0)).count("scan[")
        if k != 6:  # (6: the whole batch, the unchunked program: its jaxpr says so)
            ts, mean = jax.jit(train.update)(ts0)
            results[k] = (flat(ts.params), flat(ts.opt_state), float(mean), np.asarray(ts.key))
    assert np.abs(results[None][0] - flat(ts0.params)).max() > 1e-3  # the update moved the parameters
    np.testing.assert_allclose(results[2][0], results[None][0], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(results[2][1], results[None][1], rtol=1e-10, atol=1e-12)
    assert results[2][2] == pytest.approx(results[None][2], rel=1e-12)
    np.testing.assert_array_equal(results[2][3], results[None][3])
    assert scans[2] > scans[None] == scans[6]
    with pytest.raises(ValueError, match="microbatch 4 must divide batch-size 6"):
        TrainConfig(batch_size=6, microbatch=4)
    with pytest.raises(ValueError, match="microbatch must be a positive number of trajectories.*got 0"):
        TrainConfig(batch_size=6, microbatch=0)
    for bad, match in ((0, "positive number of trajectories.*got 0"), (True, "positive number.*got True"),
                       (4, "microbatch 4 must divide the batch of 6 trajectories")):  # the shared mechanism too
        with pytest.raises(ValueError, match=match):
            sum_over_microbatches(lambda p, s: s.sum(), None, np.zeros((6, 2)), bad)
