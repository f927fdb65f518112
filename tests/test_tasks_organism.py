"""The organism task's start law: i.i.d. resets, the unit-cube map that QMC
batches drive, the quasi-random training batches themselves, and the
omniscient bound paired with each episode."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from mbptt_mjx.bodies.point_mass import PointMassBody
from mbptt_mjx.experiments.organism import OrganismConfig, make_env
from mbptt_mjx.learn.train import TrainConfig, make_train
from mbptt_mjx.tasks.organism import Food, OrganismEnv, OrganismTaskConfig, omniscient_return, omniscient_returns
from mbptt_mjx.policy import ActorConfig

R, Z = 4.0, 0.5  # food xy ~ U[-R, R]^2, z ~ U[-Z, Z]


def _food(states):
    return np.asarray(states.task.xy), np.asarray(states.task.z)


@pytest.fixture(scope="module")
def qmc_batches():
    env = make_env(OrganismConfig())  # memory-wrapped, as the trainer sees it
    tr = make_train(env, ActorConfig(), TrainConfig(batch_size=256, sampling="qmc"))
    draw = jax.jit(tr.train_states)
    batches = [draw(jax.random.key(k)) for k in range(200)]
    xy = np.stack([np.asarray(b.task.xy) for b in batches])  # (200, 256, 2)
    z = np.stack([np.asarray(b.task.z) for b in batches])  # (200, 256)
    return xy, z


def test_qmc_batches_are_unbiased_within_their_own_noise(qmc_batches):
    """Catches a biased shift (e.g. drawn from [0, 0.9) instead of [0, 1), or
    not wrapped modulo 1) and a biased map of the unit cube: over 200 shifts,
    the mean of the batch means of x, y and z is 0 within 4 of its own
    standard errors (about 0.003 here, against 0.05 before), each point of
    the set is uniform over the shifts, and every point lies in the task's range."""
    xy, z = qmc_batches
    assert np.abs(xy).max() <= R and np.abs(z).max() <= Z
    means = np.concatenate([xy.mean(axis=1), z.mean(axis=1)[:, None]], axis=1)  # (200, 3)
    se = means.std(axis=0, ddof=1) / np.sqrt(len(means))
    assert np.all(se < 0.004), se  # the QMC batches are far tighter than i.i.d. ones (0.144 / sqrt(200))
    assert np.all(np.abs(means.mean(axis=0)) < 4 * se + 1e-4), (means.mean(axis=0), se)
    # each point of the set, on its own, is uniform over the shifts: its mean over the
    # 200 batches is 1/2 (unit-cube coordinates) within its noise 1/sqrt(12 * 200).
    # S averages the squared standardised errors: about 1 (0.6-1.3 over other keys);
    # a shift drawn from [0, 0.9) gives 2-3.2, although its pooled batches look uniform.
    u = np.concatenate([(xy / R + 1) / 2, ((z / Z + 1) / 2)[..., None]], axis=2)  # (200, 256, 3)
    S = float(((u.mean(axis=0) - 0.5) ** 2).mean() * 12 * len(u))
    assert S < 1.8, S


def test_qmc_food_height_and_position_follow_the_task_law(qmc_batches):
    """Catches a wrong food height in `reset_uniform` (range, offset, or the
    wrong coordinate of u) and coordinates that are not independent: the
    pooled x, y, z of the batches are uniform on their ranges (Kolmogorov
    distance < 0.01; a range off by 10% gives about 0.05) and uncorrelated."""
    xy, z = qmc_batches
    x, y, z = xy[..., 0].ravel(), xy[..., 1].ravel(), z.ravel()
    for v, r in ((x, R), (y, R), (z, Z)):
        assert stats.kstest(v, stats.uniform(-r, 2 * r).cdf).statistic < 0.01
    corr = np.corrcoef(np.stack([x, y, z]))
    assert np.abs(corr - np.eye(3)).max() < 0.02, corr


def test_reset_uniform_has_the_law_of_reset():
    """Catches `reset` and `reset_uniform` drifting apart (a range, offset or
    start changed in one of them): from uniform points, reset_uniform gives the
    same distribution of food (POE) or start (fixed) as i.i.d. resets
    (two-sample Kolmogorov-Smirnov, 4000 each, p > 1e-3), and the same start
    position, observation and memory."""
    n = 4000
    for task in ("poe", "fixed"):
        env = make_env(OrganismConfig(task=OrganismTaskConfig(task=task)))
        iid = jax.vmap(env.reset)(jax.random.split(jax.random.key(1), n))
        u = jax.random.uniform(jax.random.key(2), (n, env.start_dims))
        cube = jax.vmap(env.reset_uniform)(u)
        if task == "poe":
            a = np.column_stack([*_food(iid)[0].T, _food(iid)[1]])
            b = np.column_stack([*_food(cube)[0].T, _food(cube)[1]])
            np.testing.assert_array_equal(np.asarray(cube.body), 0.0)
        else:
            a, b = np.asarray(iid.body), np.asarray(cube.body)
            np.testing.assert_array_equal(np.asarray(cube.task.xy), 0.0)
            np.testing.assert_array_equal(np.asarray(cube.task.z), 0.0)
        for i in range(a.shape[1]):
            assert stats.ks_2samp(a[:, i], b[:, i]).pvalue > 1e-3, (task, i)
        for field in ("obs", "t", "done", "reward"):
            assert np.asarray(getattr(cube, field)).shape == np.asarray(getattr(iid, field)).shape
        for x, y in zip(jax.tree_util.tree_leaves(cube.memory), jax.tree_util.tree_leaves(iid.memory)):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
        # the observation is the task's own function of the drawn start
        again = jax.vmap(lambda s: env.reset_to(env.position(s), s.task))(cube)
        np.testing.assert_allclose(np.asarray(cube.obs), np.asarray(again.obs), rtol=1e-12)  # memory's part: both fresh


def _closed_form_bound(r: np.ndarray, horizon: int = 30, speed: float = 0.2, scale: float = 8.0) -> np.ndarray:
    """sum over t of exp(-max(r - speed t, 0)^2 / scale): straight to the food at full speed, then stay."""
    t = np.arange(1, horizon + 1)
    return np.exp(-np.maximum(r[..., None] - speed * t, 0.0) ** 2 / scale).sum(axis=-1)


def test_omniscient_bound_per_episode_and_its_mean_without_the_z_term():
    """Catches a wrong omniscient policy (speed, overshoot, a missed step) and a
    wrong food law: each episode's bound equals 30 z + its closed form in the
    food distance, and the mean of (bound - 30 z) over 20,000 episodes matches
    the exact expectation over the square (quadrature; 25.2119, DESIGN.md: 25.21)
    within 4 standard errors (about 0.1; with the z term in, 0.25). The
    per-episode check is exact (1e-9), where "no policy beats it" allowed
    any bound that is high enough. The batched helper `omniscient_returns` (what the
    eval commands and the baselines' plots use) gives these bounds exactly."""
    cfg = OrganismTaskConfig(task="poe")
    env = OrganismEnv(PointMassBody(), cfg)
    states = jax.vmap(env.reset)(jax.random.split(jax.random.key(11), 20_000))
    pos0 = jax.vmap(env.position)(states)
    bound = np.asarray(omniscient_returns(env, states))  # the batched helper the eval commands use
    np.testing.assert_array_equal(bound, np.asarray(jax.vmap(lambda p, f: omniscient_return(cfg, p, f))(pos0, states.task)))
    xy, z = _food(states)
    np.testing.assert_array_equal(np.asarray(pos0), 0.0)
    r = np.hypot(xy[:, 0], xy[:, 1])
    np.testing.assert_allclose(bound, cfg.horizon * z + _closed_form_bound(r), rtol=0, atol=1e-9)
    # the exact mean over food xy ~ U[-4, 4]^2 (midpoint rule on one quadrant, by symmetry)
    g = (np.arange(1000) + 0.5) * (R / 1000)
    exact = _closed_form_bound(np.hypot(*np.meshgrid(g, g))).mean()
    assert exact == pytest.approx(25.212, abs=3e-3)
    xy_part = bound - cfg.horizon * z
    se = xy_part.std(ddof=1) / np.sqrt(xy_part.size)
    assert se < 0.03
    assert abs(xy_part.mean() - exact) < 4 * se, (xy_part.mean(), exact, se)
    se_z = z.std(ddof=1) / np.sqrt(z.size)
    assert abs(z.mean()) < 4 * se_z and z.std() == pytest.approx(Z / np.sqrt(3), rel=0.02)


def test_food_density_of_a_batch_of_positions_is_each_ones_own():
    """food_density takes (..., 2) positions: a batch gives each position's own density, the exact
    z + exp(-|p - food|^2 / length_scale) (catches a sum over every axis, which mixes the positions)."""
    from mbptt_mjx.tasks.organism import food_density

    cfg = OrganismTaskConfig()
    food = Food(jnp.array([0.5, -1.0]), jnp.array(0.25))
    pos = jnp.array([[0.0, 0.0], [0.5, -1.0], [2.0, 1.0]])
    want = [0.25 + np.exp(-np.sum((np.asarray(p) - [0.5, -1.0]) ** 2) / cfg.length_scale) for p in pos]
    got = food_density(cfg, food, pos)
    assert got.shape == (3,)
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-12)
    assert float(got[1]) == pytest.approx(1.25)  # on the pile: z + 1


def test_a_blind_organism_observes_an_empty_vector():
    """sensor=False, sees_xy=False (a memory-only ablation): the observation is a
    (0,) vector of the body's dtype, the size the env declares, after reset and
    after a step (catches the empty branch taken away or given the wrong shape)."""
    env = OrganismEnv(PointMassBody(), OrganismTaskConfig(task="poe", sensor=False, sees_xy=False))
    assert env.obs_size == 0
    s = env.reset(jax.random.key(0))
    for obs in (s.obs, env.step(s, jnp.array([0.5, -0.5])).obs):
        assert obs.shape == (0,) and obs.dtype == s.body.dtype
    single = env.reset_to(jnp.zeros(2, jnp.float32), Food(jnp.zeros(2, jnp.float32), jnp.zeros((), jnp.float32)))
    assert single.obs.shape == (0,) and single.obs.dtype == jnp.float32  # the position's dtype, not the default


def test_the_piles_height_adds_horizon_times_z_to_every_return_whatever_the_organism_does():
    """Catches a height offset that is not what `food_height_returns` says (the eval's
    `_height_adjusted` keys subtract it): the same open-loop actions on the same piles,
    raised to their drawn heights and lowered to z = 0, return exactly horizon x z more
    (per episode, to float32 rounding of a 30-term sum), on the trainer's memory-wrapped
    env too; the fixed task's piles add nothing."""
    from mbptt_mjx.env import replace
    from mbptt_mjx.tasks.organism import food_height_returns

    env = make_env(OrganismConfig())  # memory-wrapped, as the trainer and the eval see it
    n = 256
    states = jax.vmap(env.reset)(jax.random.split(jax.random.key(3), n))
    flat = replace(states, task=Food(states.task.xy, jnp.zeros_like(states.task.z)))
    actions = jax.random.normal(jax.random.key(4), (env.horizon, n, env.action_size))

    def ride(s0):
        def step(s, a):
            s = jax.vmap(env.step)(s, a)
            return s, s.reward

        return jax.lax.scan(step, s0, actions)[1].sum(axis=0)

    ride = jax.jit(ride)
    raised, lowered = np.asarray(ride(states)), np.asarray(ride(flat))
    height = np.asarray(food_height_returns(env, states))
    np.testing.assert_allclose(height, 30 * np.asarray(states.task.z), rtol=1e-6)
    assert np.abs(height).max() > 10  # the heights do move the returns: up to 15
    np.testing.assert_allclose(raised - lowered, height, rtol=0, atol=2e-5)
    fixed = make_env(OrganismConfig(task=OrganismTaskConfig(task="fixed")))
    fixed_states = jax.vmap(fixed.reset)(jax.random.split(jax.random.key(5), 8))
    np.testing.assert_array_equal(np.asarray(food_height_returns(fixed, fixed_states)), 0.0)
