"""The analytic organism, its task, the rollout core and the BPTT trainer."""

import dataclasses
import types

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest

from mbptt_mjx.learn.rollout import rollout
from mbptt_mjx.learn.fit import fit
from mbptt_mjx.learn.train import TrainConfig, make_train
from mbptt_mjx.bodies.point_mass import PointMassBody
from mbptt_mjx.tasks.organism import Food, OrganismEnv, OrganismTaskConfig, stand_still_return
from mbptt_mjx.experiments.organism import OrganismConfig, make_env
from mbptt_mjx.policy import ActorConfig, apply_actor, init_actor


def test_kinematics_speed_bounded_and_direction_kept():
    body = PointMassBody()
    a = jax.random.normal(jax.random.key(0), (2000, 2)) * jnp.logspace(-4, 2, 2000)[:, None]
    v = jax.vmap(body.velocity)(a)
    speed = jnp.linalg.norm(v, axis=1)
    assert float(speed.max()) <= 0.2 + 1e-12
    cos = jnp.sum(v * a, axis=1) / (speed * jnp.linalg.norm(a, axis=1))
    assert float(cos.min()) > 1 - 1e-9  # same direction as the action
    # speed = 0.2 tanh(|a|) for |a| >> 1e-6
    big = jnp.linalg.norm(a, axis=1) > 1e-2
    np.testing.assert_allclose(speed[big], 0.2 * jnp.tanh(jnp.linalg.norm(a[big], axis=1)), rtol=1e-4)
    # the gradient of the speed is finite at a = 0
    g = jax.grad(lambda x: jnp.sum(body.velocity(x)))(jnp.zeros(2))
    assert np.all(np.isfinite(g))


def test_poe_standing_still_averages_the_exact_value():
    cfg = OrganismTaskConfig(task="poe")
    env = OrganismEnv(PointMassBody(), cfg)
    n = 20_000
    states = jax.vmap(env.reset)(jax.random.split(jax.random.key(7), n))
    still = lambda params, obs: jnp.zeros(2)
    _, traj = jax.vmap(lambda s: rollout(env, still, None, s, cfg.horizon))(states)
    ret = np.asarray(traj.reward.sum(axis=1))
    exact = stand_still_return(cfg)
    assert exact == pytest.approx(10.733, abs=5e-4)
    se = ret.std(ddof=1) / np.sqrt(n)
    assert abs(ret.mean() - exact) < 4 * se, (ret.mean(), exact, se)
    # and the fixed-food task has food at the origin with z = 0
    fixed = OrganismEnv(PointMassBody(), OrganismTaskConfig(task="fixed"))
    s = fixed.reset(jax.random.key(0))
    np.testing.assert_array_equal(np.asarray(s.task.xy), [0.0, 0.0])
    assert fixed.obs_size == 2 and env.obs_size == 1


def test_sensor_reads_the_density_at_the_body_and_reward_is_the_next_density():
    env = OrganismEnv(PointMassBody(), OrganismTaskConfig(task="poe"))
    s = env.reset_to(jnp.array([0.0, 0.0]), Food(jnp.array([1.0, 2.0]), jnp.array(0.25)))
    gain = env.cfg.sensor_gain  # the actor observes gain * d(p)
    np.testing.assert_allclose(float(s.obs[0]), gain * (0.25 + np.exp(-5 / 8)), rtol=1e-12)
    s2 = env.step(s, jnp.array([100.0, 0.0]))  # ~0.2 to the right
    np.testing.assert_allclose(float(s2.reward), 0.25 + np.exp(-((1 - 0.2) ** 2 + 4) / 8), rtol=1e-9)
    assert int(s2.t) == 1


@pytest.fixture(scope="module")
def mgu_setup():
    cfg = OrganismConfig(memory="mgu", memory_nodes=4, actor=ActorConfig(hidden=(6,)))
    env = make_env(cfg)
    params = init_actor(jax.random.key(1), cfg.actor, env.obs_size, env.action_size)
    policy = lambda p, o: apply_actor(cfg.actor, p, o)
    return env, params, policy


def test_scan_rollout_equals_python_loop_and_is_deterministic(mgu_setup):
    env, params, policy = mgu_setup
    s0 = env.reset(jax.random.key(3))
    final, traj = rollout(env, policy, params, s0, 12, record=True)
    s, rewards = s0, []
    for _ in range(12):
        s = env.step(s, policy(params, s.obs))
        rewards.append(float(s.reward))
    np.testing.assert_allclose(np.asarray(traj.reward), rewards, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(final.obs), np.asarray(s.obs), rtol=1e-12)
    again = rollout(env, policy, params, env.reset(jax.random.key(3)), 12)[1]
    np.testing.assert_array_equal(np.asarray(again.reward), np.asarray(traj.reward))
    other = rollout(env, policy, params, env.reset(jax.random.key(4)), 12)[1]
    assert not np.allclose(np.asarray(other.reward), np.asarray(traj.reward))


def test_truncated_rollout_has_the_same_forward_pass(mgu_setup):
    env, params, policy = mgu_setup
    s0 = env.reset(jax.random.key(5))
    full = rollout(env, policy, params, s0, 12)[1]
    cut = rollout(env, policy, params, s0, 12, truncate=4)[1]
    np.testing.assert_allclose(np.asarray(cut.reward), np.asarray(full.reward), rtol=1e-12)
    with pytest.raises(ValueError, match="multiple of the truncation window"):
        rollout(env, policy, params, s0, 12, truncate=5)


def test_bptt_gradient_matches_central_finite_differences(mgu_setup):
    env, params, policy = mgu_setup
    states = jax.vmap(env.reset)(jax.random.split(jax.random.key(9), 8))

    def mean_return(p):
        return jnp.mean(jax.vmap(lambda s: rollout(env, policy, p, s, 15)[1].reward.sum())(states))

    assert mean_return(params).dtype == jnp.float64
    g = jax.grad(mean_return)(params)
    flat, unravel = jax.flatten_util.ravel_pytree(params)
    gflat = jax.flatten_util.ravel_pytree(g)[0]
    rng = np.random.default_rng(0)
    f = jax.jit(lambda x: mean_return(unravel(x)))
    for i in rng.choice(flat.size, 12, replace=False):
        e = jnp.zeros_like(flat).at[i].set(1e-6)
        fd = (f(flat + e) - f(flat - e)) / 2e-6
        np.testing.assert_allclose(float(gflat[i]), float(fd), rtol=1e-5, atol=1e-8)
    # and along a random direction (all parameters at once)
    d = jnp.asarray(rng.normal(size=flat.size))
    fd = (f(flat + 1e-6 * d) - f(flat - 1e-6 * d)) / 2e-6
    np.testing.assert_allclose(float(gflat @ d), float(fd), rtol=1e-6)


def test_short_training_raises_validation_reward():
    cfg = OrganismConfig(task=OrganismTaskConfig(task="fixed"), memory="none", memory_nodes=0)
    tc = TrainConfig(iterations=300, batch_size=32, lr=1e-2, eval_every=150, val_episodes=500)
    trainer = make_train(make_env(cfg), cfg.actor, tc)
    before = trainer.validate(trainer.init([0, 1]).params)[0]
    ts, hist = fit(trainer, [0, 1], progress=False)
    after = np.asarray(hist.validation_reward[-1])
    assert np.all(after > before + 5.0), (before, after)
    assert np.all(after > 20.0)
    # same seed, same result
    ts2, hist2 = fit(trainer, [0, 1], progress=False)
    np.testing.assert_array_equal(np.asarray(hist2.validation_reward), np.asarray(hist.validation_reward))


def test_bad_configs_are_refused():
    with pytest.raises(ValueError, match="batch-size must be a positive integer, got 0"):
        TrainConfig(batch_size=0)
    with pytest.raises(ValueError, match="unknown task 'maze'"):
        OrganismTaskConfig(task="maze")
    with pytest.raises(ValueError, match="unknown body 'robot'"):
        OrganismConfig(body="robot")
    with pytest.raises(ValueError, match="unknown memory type 'rnn'"):
        OrganismConfig(memory="rnn")
    with pytest.raises(ValueError, match="lr must be a positive number"):
        TrainConfig(lr=-1.0)
    with pytest.raises(ValueError, match="unknown sampling 'sobol'; choose one of iid, qmc"):
        TrainConfig(sampling="sobol")
    # the message names the env's type and the way out
    with pytest.raises(ValueError, match=r"sampling 'qmc' needs an env with a unit-cube start space "
                                         r"\(start_dims, reset_uniform\); SimpleNamespace has none: use sampling 'iid'"):
        make_train(types.SimpleNamespace(horizon=5), ActorConfig(), TrainConfig(sampling="qmc"))


def test_reset_uniform_maps_the_unit_cube_onto_the_task():
    poe = make_env(OrganismConfig())  # memory-wrapped, as the trainer sees it
    s = poe.reset_uniform(jnp.array([0.5, 0.5, 0.5]))
    np.testing.assert_allclose(np.asarray(s.task.xy), [0.0, 0.0], atol=1e-12)
    s = poe.reset_uniform(jnp.array([0.0, 1.0, 1.0]))
    np.testing.assert_allclose(np.asarray(s.task.xy), [-4.0, 4.0])
    assert float(s.task.z) == pytest.approx(0.5)
    ref = poe.reset_to(jnp.zeros(2), Food(jnp.array([-4.0, 4.0]), jnp.array(0.5)))
    np.testing.assert_allclose(np.asarray(s.obs), np.asarray(ref.obs))  # the wrapper's reset_to: a fresh memory too
    assert poe.start_dims == 3
    fixed = OrganismEnv(PointMassBody(), OrganismTaskConfig(task="fixed"))
    s = fixed.reset_uniform(jnp.array([0.25, 0.75]))
    np.testing.assert_allclose(np.asarray(s.body), [-2.0, 2.0])
    assert fixed.start_dims == 2


def test_qmc_training_batches_cover_the_task_evenly():
    """Every shifted Sobol batch lies in the task's range and its mean food
    position is far less spread over batches than an i.i.d. batch's (whose
    standard deviation is 8 / sqrt(12 n) = 0.144 per coordinate at n = 256)."""
    env = make_env(OrganismConfig())
    means = {}
    for sampling in ("iid", "qmc"):
        tr = make_train(env, ActorConfig(), TrainConfig(batch_size=256, sampling=sampling))
        batches = [tr.train_states(jax.random.key(k)) for k in range(40)]
        xy = np.stack([np.asarray(b.task.xy) for b in batches])  # (40, 256, 2)
        z = np.stack([np.asarray(b.task.z) for b in batches])
        assert np.abs(xy).max() <= 4.0 and np.abs(z).max() <= 0.5
        means[sampling] = xy.mean(axis=1)
    assert 0.09 < means["iid"].std() < 0.2
    assert means["qmc"].std() < 0.2 * means["iid"].std(), (means["qmc"].std(), means["iid"].std())
    # unbiased: the average over shifts is the task's mean (0) within its own noise
    assert np.abs(means["qmc"].mean(axis=0)).max() < 0.05


def test_qmc_training_runs_and_learns():
    exp = OrganismConfig(task=OrganismTaskConfig(task="fixed"), memory="none")
    cfg = TrainConfig(iterations=60, batch_size=32, lr=1e-2, eval_every=30, val_episodes=500, sampling="qmc")
    tr = make_train(make_env(exp), exp.actor, cfg)
    ts = tr.init([0])
    before = float(tr.validate(ts.params)[0][0])
    _, hist = fit(tr, [0], progress=False)
    assert hist.validation_reward[-1][0] > before + 2.0, (before, hist.validation_reward)


def test_omniscient_bound_is_25_21_and_no_policy_beats_it_per_episode(mgu_setup):
    from mbptt_mjx.tasks.organism import omniscient_return

    env, params, policy = mgu_setup
    cfg = env.cfg
    states = jax.vmap(env.reset)(jax.random.split(jax.random.key(11), 20_000))
    pos0 = jax.vmap(env.position)(states)
    bound = np.asarray(jax.vmap(lambda p, f: omniscient_return(cfg, p, f))(pos0, states.task))
    se = bound.std(ddof=1) / np.sqrt(bound.size)
    # 25.2119 +- 0.0024 over 2,000,000 samples (DESIGN.md: 25.21); z averages to 0
    assert abs(bound.mean() - 25.212) < 4 * se + 0.003, (bound.mean(), se)
    # per episode, neither standing still nor a random actor scores above it
    ret = np.asarray(jax.vmap(lambda s: rollout(env, policy, params, s, cfg.horizon)[1].reward.sum())(states))
    still = np.asarray(jax.vmap(lambda s: rollout(env, lambda p, o: jnp.zeros(env.action_size), None, s,
                                                  cfg.horizon)[1].reward.sum())(states))
    assert np.all(ret <= bound + 1e-9) and np.all(still <= bound + 1e-9)


def test_ctrl_c_keeps_the_last_checkpoint_and_resume_reproduces_the_run(tmp_path):
    from mbptt_mjx import checkpoint as ckpt

    cfg = OrganismConfig(task=OrganismTaskConfig(task="fixed"), memory="mgu", memory_nodes=3,
                         actor=ActorConfig(hidden=(8,), shortcuts=True))
    tc = TrainConfig(iterations=40, batch_size=8, lr=1e-2, schedule="cosine", grad_clip=1.0,
                     eval_every=20, val_episodes=64)
    trainer = make_train(make_env(cfg), cfg.actor, tc)
    full, full_hist = fit(trainer, [0, 1], progress=False)

    def interrupt(it, _ts, hist):
        if it == 20:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        fit(trainer, [0, 1], out_dir=tmp_path, progress=False, hooks=[interrupt])
    assert [p.name for p in ckpt.list_checkpoints(tmp_path)] == ["ckpt_00000020.npz"]
    resumed, hist = fit(trainer, [0, 1], out_dir=tmp_path, resume=True, progress=False)
    for a, b in zip(jax.tree_util.tree_leaves(full.params), jax.tree_util.tree_leaves(resumed.params)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12)
    np.testing.assert_allclose(hist.validation_reward, full_hist.validation_reward, rtol=1e-12)
    # resuming other seeds than the checkpoint's is refused
    with pytest.raises(ckpt.CheckpointError, match="trained seeds \\[0, 1\\], not \\[2\\]"):
        fit(trainer, [2], out_dir=tmp_path, resume=True, progress=False)


def _update_sizes(cfg: TrainConfig, n: int, grad=(3.0, 0.0, 4.0)) -> list[float]:
    """The norms of the first `n` updates of make_optimizer(cfg) for a constant gradient."""
    from mbptt_mjx.learn.train import make_optimizer

    opt = make_optimizer(cfg)
    params, g = {"w": jnp.zeros(len(grad))}, {"w": jnp.array(grad)}
    state = opt.init(params)
    sizes = []
    for _ in range(n):
        upd, state = opt.update(g, state, params)
        sizes.append(float(jnp.linalg.norm(upd["w"])))
    return sizes


@pytest.mark.parametrize("schedule,clip", [("constant", None), ("cosine", None), ("cosine", 0.5)])
def test_optimizer_schedule_and_clipping(schedule, clip):
    cfg = TrainConfig(iterations=100, lr=0.1, optimizer="sgd", schedule=schedule, grad_clip=clip,
                      lr_final_ratio=0.01)
    steps = _update_sizes(cfg, 101)  # gradient norm 5
    g = 5.0 if clip is None else clip
    assert steps[0] == pytest.approx(0.1 * g, rel=1e-6)
    if schedule == "constant":
        assert steps[-1] == pytest.approx(0.1 * g, rel=1e-6)
    else:  # cosine decays to lr * lr_final_ratio after `iterations` updates
        assert steps[50] == pytest.approx(0.1 * g * (0.01 + 0.99 * 0.5), rel=2e-2)
        assert steps[100] == pytest.approx(0.1 * g * 0.01, rel=1e-3)


@pytest.mark.parametrize("schedule", ["constant", "cosine"])
def test_warmup_rises_linearly_from_zero_to_the_peak(schedule):
    """With warmup=W the learning rate starts at 0 and reaches lr after W updates, under
    either schedule (catches a warm-up that starts at lr or 1, or never reaches the peak)."""
    steps = _update_sizes(TrainConfig(iterations=100, lr=0.1, optimizer="sgd", schedule=schedule, warmup=4), 5)
    np.testing.assert_allclose(steps, [0.0, 0.125, 0.25, 0.375, 0.5], rtol=1e-6, atol=1e-12)


def test_muon_orthogonalises_a_weight_matrix_step_at_the_schedules_rate_and_steps_biases_like_adam():
    """optimizer "muon": a weight matrix's update is its momentum made nearly orthogonal (every singular
    value of update / lr near 1, where Adam's first step, lr x sign(G), keeps G's spread), scaled by the
    cosine schedule like any other optimizer's; a bias (not a matrix) moves by the same amount in every
    coordinate, against its gradient's sign, as Adam's first step does (catches muon applied to nothing,
    to the biases too, or outside the schedule)."""
    from mbptt_mjx.learn.train import make_optimizer

    rng = np.random.default_rng(0)
    u, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    v, _ = np.linalg.qr(rng.normal(size=(5, 5)))
    g_w = (u[:, :5] * np.linspace(1.0, 10.0, 5)) @ v.T  # singular values 1 .. 10
    grads = {"w": jnp.asarray(g_w, jnp.float32), "b": jnp.asarray([2.0, -0.5, 0.1], jnp.float32)}
    params = jax.tree_util.tree_map(jnp.zeros_like, grads)

    def steps(optimizer, schedule, n):
        opt = make_optimizer(TrainConfig(iterations=100, lr=0.1, optimizer=optimizer, schedule=schedule,
                                         lr_final_ratio=0.01))
        state, out = opt.init(params), []
        for _ in range(n):
            upd, state = opt.update(grads, state, params)
            out.append(jax.tree_util.tree_map(np.asarray, upd))
        return out

    first = steps("muon", "constant", 1)[0]
    sv = np.linalg.svd(first["w"], compute_uv=False) / 0.1
    assert sv.min() > 0.6 and sv.max() < 1.25, sv
    adam_sv = np.linalg.svd(steps("adam", "constant", 1)[0]["w"], compute_uv=False)
    assert adam_sv.max() / adam_sv.min() > 2.0  # Adam does not orthogonalise: the test can tell them apart
    b = first["b"]
    np.testing.assert_allclose(np.abs(b), np.abs(b[0]), rtol=1e-5)
    np.testing.assert_array_equal(np.sign(b), -np.sign(np.asarray(grads["b"])))
    cos = steps("muon", "cosine", 101)  # the same gradient every step: the last update is at lr x 0.01
    ratio = np.linalg.norm(cos[100]["w"]) / np.linalg.norm(cos[1]["w"])
    assert ratio == pytest.approx(0.01, rel=0.02)
    # a matrix with no entries (an actor with no inputs) is no matrix to orthogonalise: optax's muon
    # divides by its fan-in of 0 at trace time; it must take a (vacuous) Adam step instead
    empty = {"w": jnp.zeros((0, 4)), "b": jnp.zeros(4)}
    opt = make_optimizer(TrainConfig(iterations=10, lr=0.1, optimizer="muon"))
    upd, _ = opt.update({"w": jnp.zeros((0, 4)), "b": jnp.ones(4)}, opt.init(empty), empty)
    assert upd["w"].shape == (0, 4) and np.all(np.isfinite(np.asarray(upd["b"])))


def test_adamw_decays_the_weights_in_the_training_step():
    """One training step with AdamW is Adam's step plus lr * weight_decay * params (optax's default
    decay, 1e-4): the step hands the parameters to the optimizer (AdamW cannot decay without them)."""
    import inspect

    import optax

    env = OrganismEnv(PointMassBody(), OrganismTaskConfig(task="fixed"))
    after = {}
    for name in ("adam", "adamw"):
        tc = TrainConfig(iterations=10, batch_size=8, val_episodes=8, lr=0.01, optimizer=name, schedule="constant",
                         grad_clip=None)
        tr = make_train(env, ActorConfig(hidden=(4,)), tc)
        ts = tr.init_one(jax.random.key(0))
        before = ts.params
        after[name] = tr.update(ts)[0].params
    decay = inspect.signature(optax.adamw).parameters["weight_decay"].default  # 1e-4 in optax 0.2
    for a, w, p in zip(jax.tree_util.tree_leaves(after["adam"]), jax.tree_util.tree_leaves(after["adamw"]),
                       jax.tree_util.tree_leaves(before)):
        np.testing.assert_allclose(np.asarray(a) - np.asarray(w), 0.01 * decay * np.asarray(p), atol=1e-12)
    assert any(np.any(np.asarray(p) != 0) for p in jax.tree_util.tree_leaves(before))


def test_the_shortest_cosine_run_still_ends_at_the_final_rate():
    """iterations=2 (the least the cosine schedule can decay over): the second update is
    at the peak, and the rate after the run is lr x lr_final_ratio (catches the decay
    stretched past the run)."""
    cfg = TrainConfig(iterations=2, lr=0.1, optimizer="sgd", schedule="cosine", lr_final_ratio=0.01)
    steps = _update_sizes(cfg, 3, grad=(1.0,))
    np.testing.assert_allclose(steps, [0.1, 0.1, 0.001], rtol=1e-6)


def test_nan_guard_stops_clearly_and_keeps_the_last_good_checkpoint(tmp_path):
    from mbptt_mjx import checkpoint as ckpt
    from mbptt_mjx.learn.fit import NonFiniteError
    from mbptt_mjx.env import replace

    class PoisonedEnv(OrganismEnv):  # the same sizes, but every reward is NaN
        def step(self, state, action):
            s = super().step(state, action)
            return replace(s, reward=s.reward * jnp.nan)

    task = OrganismTaskConfig(task="fixed")
    actor = ActorConfig(hidden=(4,))
    tc = TrainConfig(iterations=40, batch_size=8, eval_every=20, val_episodes=32)
    good = make_train(OrganismEnv(PointMassBody(), task), actor, dataclasses.replace(tc, iterations=20))
    fit(good, [0], out_dir=tmp_path, progress=False)
    before = ckpt.list_checkpoints(tmp_path)
    bad = make_train(PoisonedEnv(PointMassBody(), task), actor, tc)
    with pytest.raises(NonFiniteError, match="between iterations 20 and 40.*last good checkpoint is kept"):
        fit(bad, [0], out_dir=tmp_path, resume=True, progress=False)
    assert ckpt.list_checkpoints(tmp_path) == before
    restored = ckpt.load(before[-1], good.init([0]))
    assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree_util.tree_leaves(restored))


def test_divergence_guard_restores_the_fallen_seed_and_keeps_counters_and_key():
    from mbptt_mjx.learn.train import TrainState, guard_init, guard_update

    def state(w, count, key):
        return TrainState({"w": jnp.asarray(w, jnp.float32)},
                          (jnp.asarray(count, jnp.int32), {"mu": jnp.asarray(w, jnp.float32) * 10}),
                          jnp.asarray(key, jnp.uint32))

    first = state([[1.0, 1.0], [2.0, 2.0]], [5, 5], [[1, 1], [2, 2]])
    guard = guard_init(first)
    guard, ts, score, fell = guard_update(guard, first, np.array([10.0, 10.0]), 0.5)
    for a, b in zip(jax.tree_util.tree_leaves(ts), jax.tree_util.tree_leaves(first)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))  # the first score restores nothing
    assert not fell.any()
    later = state([[3.0, 3.0], [4.0, 4.0]], [9, 9], [[7, 7], [8, 8]])
    # seed 0 fell by 1.0 > 0.5: back to its best floats; seed 1 improved: new best
    guard, ts, score, fell = guard_update(guard, later, np.array([9.0, 10.2]), 0.5)
    np.testing.assert_array_equal(ts.params["w"], [[1.0, 1.0], [4.0, 4.0]])
    np.testing.assert_array_equal(ts.opt_state[1]["mu"], [[10.0, 10.0], [40.0, 40.0]])
    np.testing.assert_array_equal(ts.opt_state[0], [9, 9])  # step counts go on (the schedule too)
    np.testing.assert_array_equal(ts.key, [[7, 7], [8, 8]])  # fresh batches after a rollback
    np.testing.assert_array_equal(score, [10.0, 10.2])
    assert fell.tolist() == [True, False]
    np.testing.assert_array_equal(guard.best.params["w"], [[1.0, 1.0], [4.0, 4.0]])
    np.testing.assert_array_equal(guard.best_value, [10.0, 10.2])
    # a drop within the tolerance is kept
    guard, ts2, score2, fell = guard_update(guard, later, np.array([9.6, 10.2]), 0.5)
    np.testing.assert_array_equal(ts2.params["w"], later.params["w"])
    assert not fell.any()
    with pytest.raises(ValueError, match="rollback must be a positive drop"):
        TrainConfig(rollback=-1.0)


def test_guarded_run_resumes_like_an_uninterrupted_one_and_never_touches_validation(tmp_path):
    cfg = OrganismConfig(task=OrganismTaskConfig(task="poe"), memory="mgu", memory_nodes=3,
                         actor=ActorConfig(hidden=(8,), shortcuts=True))
    # a tiny tolerance: every chunk whose monitor score does not rise rolls back
    tc = TrainConfig(iterations=80, batch_size=8, lr=3e-2, eval_every=10, val_episodes=64,
                     monitor_episodes=64, rollback=1e-6)
    trainer = make_train(make_env(cfg), cfg.actor, tc)
    full, full_hist = fit(trainer, [0, 1], progress=False)
    assert full_hist.rollbacks, "the test needs at least one rollback"
    assert len(full_hist.monitor_reward) == len(full_hist.validation_reward) == 8
    best = np.maximum.accumulate(np.asarray(full_hist.monitor_reward), axis=0)
    np.testing.assert_array_equal(np.asarray(full_hist.monitor_reward), best)  # never below its best

    def interrupt(it, _ts, hist):
        if it == 40:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        fit(trainer, [0, 1], out_dir=tmp_path, progress=False, hooks=[interrupt])
    resumed, hist = fit(trainer, [0, 1], out_dir=tmp_path, resume=True, progress=False)
    for a, b in zip(jax.tree_util.tree_leaves(full), jax.tree_util.tree_leaves(resumed)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert hist.rollbacks == full_hist.rollbacks
    # the monitor set is not the validation set
    mon, val = trainer.monitor_states(), trainer.validation_states()
    assert not np.allclose(np.asarray(mon.task.xy)[:64], np.asarray(val.task.xy)[:64])


def test_compiled_init_equals_the_eager_one_for_every_seed():
    exp = OrganismConfig(memory="mgu", memory_nodes=3, actor=ActorConfig(hidden=(4,), shortcuts=True))
    tr = make_train(make_env(exp), exp.actor, TrainConfig(iterations=1))
    seeds = [0, 7, 2**31 + 5]  # the last one takes the eager path
    eager = jax.vmap(tr.init_one)(jnp.stack([jax.random.key(s) for s in seeds]))
    for a, b in zip(jax.tree_util.tree_leaves(tr.init(seeds[:2])), jax.tree_util.tree_leaves(eager)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b)[:2])
    for a, b in zip(jax.tree_util.tree_leaves(tr.init(seeds)), jax.tree_util.tree_leaves(eager)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # either side of the int32 edge (the compiled path takes int32 seeds up to 2**31 - 1)
    edge = [2**31 - 1, 2**31]
    eager = jax.vmap(tr.init_one)(jnp.stack([jax.random.key(s) for s in edge]))
    for i, s in enumerate(edge):
        for a, b in zip(jax.tree_util.tree_leaves(tr.init([s])), jax.tree_util.tree_leaves(eager)):
            np.testing.assert_array_equal(np.asarray(a)[0], np.asarray(b)[i])
