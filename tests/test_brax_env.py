"""The Brax adapter of the organism (baselines/brax_env.py) and its JAX shim (baselines/jax_compat.py).

The shim's tests need JAX only and always run. The adapter's need Brax, which is
not in the test extra (docs/baselines.md: its install pulls 40 packages); they
skip without it. With Brax: the adapter steps as the JAX env it wraps, resets
draw fresh food piles (also after Brax's auto-reset, unlike Brax's own wrapper),
episodes end at 30 steps as a time limit, Brax's evaluator on the validation set
scores as our rollout core, bad kwargs name the value and what is allowed, and
Brax's APG trainer runs on the adapter through the shim.
"""

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mbptt_mjx.baselines import jax_compat


# ---- the shim (JAX only) -----------------------------------------------------------------
def test_the_shim_gives_every_device_a_copy_of_every_leaf():
    tree = {"w": jnp.arange(6.0, dtype=jnp.float32).reshape(2, 3), "n": jnp.int32(7),
            "nested": (np.array([1.5, -2.0]),)}
    devices = jax.local_devices()
    out = jax_compat.device_put_replicated(tree, devices)
    for leaf, rep in zip(jax.tree_util.tree_leaves(tree), jax.tree_util.tree_leaves(out)):
        leaf = np.asarray(leaf)
        assert rep.shape == (len(devices), *leaf.shape) and rep.dtype == jnp.asarray(leaf).dtype
        assert rep.sharding.device_set == set(devices)
        for shard in rep.addressable_shards:
            np.testing.assert_array_equal(np.asarray(shard.data)[0], leaf)
    with pytest.raises(ValueError, match="at least one device"):
        jax_compat.device_put_replicated(tree, [])


def test_the_shim_replicates_over_two_devices_for_pmap():
    """Two host devices (a fresh process): each holds its copy, and pmap takes the result
    as Brax's trainers do (one entry per device)."""
    code = textwrap.dedent("""
        import jax, jax.numpy as jnp, numpy as np
        from mbptt_mjx.baselines.jax_compat import device_put_replicated
        devs = jax.local_devices()
        assert len(devs) == 2, devs
        rep = device_put_replicated({"a": jnp.arange(3.0), "b": jnp.ones((2, 2), jnp.int32)}, devs)
        assert rep["a"].shape == (2, 3) and rep["b"].shape == (2, 2, 2) and rep["b"].dtype == jnp.int32
        assert sorted(s.device.id for s in rep["a"].addressable_shards) == [d.id for d in devs]
        for s in rep["a"].addressable_shards:
            np.testing.assert_array_equal(np.asarray(s.data), [[0.0, 1.0, 2.0]])
        same = jax.pmap(lambda t: jax.lax.pmin(t["a"].sum(), "i") == jax.lax.pmax(t["a"].sum(), "i"), "i")(rep)
        sums = jax.pmap(lambda t: t["a"].sum() + t["b"].sum())(rep)
        assert bool(same[0]) and np.asarray(sums).tolist() == [7.0, 7.0], sums
    """)
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr


def test_the_shim_is_installed_only_where_jax_has_none(monkeypatch):
    def theirs(x, devices):
        return "jax's own"

    monkeypatch.setattr(jax, "device_put_replicated", theirs, raising=False)
    assert jax_compat.install() is False and jax.device_put_replicated is theirs
    monkeypatch.delattr(jax, "device_put_replicated")
    assert jax_compat.install() is True and jax.device_put_replicated is jax_compat.device_put_replicated


# ---- the adapter (Brax) ------------------------------------------------------------------
@pytest.fixture(scope="module")
def be():
    pytest.importorskip("brax")
    from mbptt_mjx.baselines import brax_env

    return brax_env


@pytest.fixture(scope="module")
def mjx_env(be):
    env = be.OrganismBraxEnv()  # the defaults: MJX body, POE, MGU x 20, action scale 5
    return env, jax.jit(env.reset), jax.jit(env.step), jax.jit(env.jax_env.reset), jax.jit(env.jax_env.step)


@pytest.fixture(scope="module")
def analytic(be):
    """The analytic body (fast to compile), its training stack of 3 envs, jitted once."""
    env = be.OrganismBraxEnv(body="analytic")
    wrapped = be.wrap_for_training(env, episode_length=30)
    return env, wrapped, jax.jit(wrapped.reset), jax.jit(wrapped.step)


def test_the_adapter_steps_as_the_jax_env_it_wraps(mjx_env):
    """The MJX body, 30 steps of the same actions (some beyond [-1, 1]: clipped, then x5):
    the same observations, rewards and body state as the JAX env; the adapter never says done."""
    env, reset, step, ref_reset, ref_step = mjx_env
    assert env.backend == "mjx" and (env.observation_size, env.action_size) == (21, 42)
    key = jax.random.PRNGKey(3)
    state, ref = reset(key), ref_reset(key)
    np.testing.assert_allclose(state.obs, ref.obs, rtol=1e-6, atol=1e-6)
    rng = np.random.default_rng(0)
    for _ in range(30):
        a = jnp.asarray(rng.uniform(-1.5, 1.5, env.action_size), jnp.float32)
        state, ref = step(state, a), ref_step(ref, 5.0 * jnp.clip(a, -1.0, 1.0))
        np.testing.assert_allclose(state.obs, ref.obs, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(state.reward, ref.reward, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(state.pipeline_state.body.qpos, ref.body.qpos, rtol=1e-6, atol=1e-9)
        assert float(state.done) == 0.0 and state.obs.dtype == jnp.float32
    assert int(state.pipeline_state.t) == 30 and float(jnp.abs(ref.body.qpos).max()) > 0.05  # it moved


def test_resets_with_different_keys_draw_different_food_piles(mjx_env):
    env, reset = mjx_env[0], mjx_env[1]
    states = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 64))
    xy, z = np.asarray(states.pipeline_state.task.xy), np.asarray(states.pipeline_state.task.z)
    assert len({tuple(p) for p in xy.round(6)}) == 64 and len(set(z.round(6))) == 64
    assert np.all(np.abs(xy) <= 4.0) and np.all(np.abs(z) <= 0.5)
    assert xy[:, 0].std() > 1.5  # spread over the square, not clustered
    same = reset(jax.random.PRNGKey(5)), reset(jax.random.PRNGKey(5))
    np.testing.assert_array_equal(same[0].pipeline_state.task.xy, same[1].pipeline_state.task.xy)


def _food(state):
    return np.asarray(state.pipeline_state.task.xy)


def test_training_stack_ends_episodes_at_30_steps_and_restarts_each_with_a_fresh_food_pile(be, analytic):
    """wrap_for_training: done = truncation = 1 exactly at steps 30, 60, 90 (a time limit, as
    Brax's EpisodeWrapper reports it); after each the env starts a new episode (t = 0, memory
    0, its first observation) on a food pile no earlier episode of any env had."""
    env, _, reset, step = analytic
    state = reset(jax.random.split(jax.random.PRNGKey(1), 3))
    piles = [_food(state)]
    rng = np.random.default_rng(2)
    for t in range(1, 91):
        state = step(state, jnp.asarray(rng.uniform(-1, 1, (3, env.action_size)), jnp.float32))
        end = t % 30 == 0
        np.testing.assert_array_equal(state.done, np.full(3, float(end)))
        np.testing.assert_array_equal(state.info["truncation"], np.full(3, float(end)))
        ps = state.pipeline_state
        if end:
            assert np.all(np.asarray(ps.t) == 0) and np.all(np.asarray(ps.memory) == 0)
            fresh = jax.vmap(env.jax_env.env.reset_to)(jnp.zeros((3, 2)), ps.task)  # that pile's first obs
            np.testing.assert_allclose(state.obs[:, :1], fresh.obs, rtol=1e-6)
            piles.append(_food(state))
        else:
            assert np.all(np.asarray(ps.t) == t % 30)
    piles = np.concatenate(piles).round(6)
    assert len({tuple(p) for p in piles}) == 12  # 3 envs x 4 episodes, all different


def test_brax_own_auto_reset_would_replay_the_first_food_pile(be, analytic):
    """Why wrap_for_training exists: with Brax's default wrapper every episode of an env has
    its first episode's food pile."""
    from brax.envs.wrappers.training import wrap

    env = analytic[0]
    wrapped = wrap(env, episode_length=30)
    step = jax.jit(wrapped.step)
    state = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(1), 3))
    first = _food(state)
    for _ in range(30):
        state = step(state, jnp.zeros((3, env.action_size)))
    assert np.all(np.asarray(state.done) == 1)
    np.testing.assert_array_equal(_food(state), first)


@pytest.mark.parametrize("kwargs, match", [
    ({"body": "rigid"}, r"unknown body 'rigid'; choose one of analytic, mjx"),
    ({"task": "maze"}, r"unknown task 'maze'; choose one of fixed, poe"),
    ({"memory": "rnn"}, r"unknown memory 'rnn'; choose one of none, identity, mgu, gru, lstm, caru"),
    ({"memory_nodes": 0}, r"memory_nodes must be a positive integer, got 0"),
    ({"memory_nodes": 2.0}, r"memory_nodes must be a positive integer, got 2.0"),
    ({"action_scale": -1.0}, r"action_scale must be a positive number, got -1.0"),
    ({"action_scale": float("nan")}, r"action_scale must be a positive number, got nan"),
])
def test_bad_kwargs_name_the_value_and_the_allowed_ones(be, kwargs, match):
    with pytest.raises(ValueError, match=match):
        be.OrganismBraxEnv(**kwargs)


@pytest.mark.parametrize("kwargs, error, match", [
    ({"episode_length": 1000}, ValueError, r"episode_length must be the task's horizon, 30 steps, got 1000"),
    ({"action_repeat": 2}, ValueError, r"action_repeat must be 1 .*got 2"),
    ({"randomization_fn": lambda sys: sys}, ValueError, r"randomization_fn must be None"),
])
def test_wrap_for_training_names_what_it_cannot_do(be, analytic, kwargs, error, match):
    with pytest.raises(error, match=match):
        be.wrap_for_training(analytic[0], **{"episode_length": 30, **kwargs})


def test_wrap_for_training_takes_only_the_organism(be):
    from brax.envs.fast import Fast

    with pytest.raises(TypeError, match=r"wraps an OrganismBraxEnv or its validation_set\(\), got Fast"):
        be.wrap_for_training(Fast(), episode_length=30)
    with pytest.raises(ValueError, match=r"episodes must be a positive integer, got 0"):
        be.OrganismBraxEnv(body="analytic").validation_set(episodes=0)


def test_brax_apg_trains_on_the_adapter_and_scores_on_our_validation_set(be, analytic):
    """Brax's APG trainer end to end (through the shim: jax 0.10 has no device_put_replicated),
    a few updates on 8 envs, evaluated by Brax's evaluator on the validation set: that set
    holds the BPTT trainer's fixed episodes, and the last evaluation is the mean (and spread)
    of the returns that the project's rollout core gives the returned parameters on them;
    the updates moved the policy."""
    from brax.training.agents.apg import train as apg

    from mbptt_mjx.baselines.brax_compare import apg_network_factory
    from mbptt_mjx.learn.config import TrainConfig
    from mbptt_mjx.learn.rollout import episode_return, rollout
    from mbptt_mjx.learn.train import make_train

    env, n = analytic[0], 32
    val = env.validation_set(episodes=n)
    fixed = make_train(env.jax_env, env.config.actor, TrainConfig(val_episodes=n, batch_size=8)).validation_states()
    episodes = val.reset(jnp.zeros((n, 2), jnp.uint32)).pipeline_state
    np.testing.assert_array_equal(episodes.task.xy, fixed.task.xy)
    np.testing.assert_array_equal(episodes.obs, fixed.obs)
    seen = []
    make_policy, params, metrics = apg.train(
        env, episode_length=30, policy_updates=4, horizon_length=30, num_envs=8, num_evals=2, num_eval_envs=n,
        learning_rate=3e-3, deterministic_eval=True, seed=0, max_devices_per_host=1,
        wrap_env_fn=be.wrap_for_training, eval_env=val,
        network_factory=apg_network_factory(20), progress_fn=lambda it, m: seen.append((it, m)))
    assert [it for it, _ in seen] == [0, 1]
    policy = make_policy(params, deterministic=True)

    def one(s):
        act = lambda _p, obs: env.to_jax_action(policy(obs[None].astype(jnp.float32), None)[0][0])  # noqa: E731
        return episode_return(rollout(env.jax_env, act, None, s, 30)[1])

    returns = np.asarray(jax.vmap(one)(episodes))
    assert metrics["eval/episode_reward"] == pytest.approx(returns.mean(), rel=1e-5)
    assert metrics["eval/episode_reward_std"] == pytest.approx(returns.std(), rel=1e-4) and returns.std() > 1.0
    assert metrics["eval/avg_episode_length"] == 30
    assert seen[0][1]["eval/episode_reward"] != pytest.approx(returns.mean(), rel=1e-6)  # the updates changed it
    assert np.isfinite(metrics["training/grad_norm"]) and metrics["training/grad_norm"] > 0


def test_the_validation_set_serves_only_its_own_size(be, analytic):
    val = analytic[0].validation_set(episodes=16)
    with pytest.raises(ValueError, match=r"the validation set has 16 episodes, the evaluator asked for 10: "
                                         r"give Brax's trainer num_eval_envs=16"):
        val.reset(jnp.zeros((10, 2), jnp.uint32))
