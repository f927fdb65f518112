"""The gymnasium adapters (mbptt/Maze-v0, mbptt/Organism-v0, mbptt/Bicycle-v0): checkers, step-for-step agreement
with the envs they wrap, seeding, bad kwargs, and a core that imports no gymnasium (issue 15).

Needs gymnasium only (the test extra has it); the SB3 checker test skips without stable-baselines3.
"""

import subprocess
import sys

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import mbptt_mjx  # noqa: E402,F401 - registers the ids
from gymnasium.utils.env_checker import check_env  # noqa: E402

from mbptt_mjx.maze.env import MazeEnv  # noqa: E402
from mbptt_mjx.maze.mazes import MAZES  # noqa: E402


def maze(**kw):
    return gym.make("mbptt/Maze-v0", **kw).unwrapped


def organism(**kw):
    return gym.make("mbptt/Organism-v0", **kw).unwrapped


def bicycle(**kw):
    return gym.make("mbptt/Bicycle-v0", **kw).unwrapped


# ---- maze ------------------------------------------------------------------------------
@pytest.mark.parametrize("memory", [True, False])
def test_maze_passes_gymnasiums_checker_and_has_the_thesis_observation(memory):
    for name, m in MAZES.items():
        env = maze(maze=name, memory=memory)
        assert env.observation_space.shape == (m.height + m.width + 8 * memory,)
        assert env.action_space.n == 4
    check_env(env, skip_render_check=True)


def decode(env, obs):
    H, W = env.maze.height, env.maze.width
    assert obs[:H].sum() == 1 and obs[H:H + W].sum() == 1
    y, x = int(np.argmax(obs[:H])), int(np.argmax(obs[H:H + W]))
    bits = obs[H + W:].reshape(-1, 2)
    assert np.all(bits.sum(axis=1) == 1)  # each bit one-hot
    return (y, x), bits[:, 1].astype(np.uint8)


def test_maze_steps_match_the_maze_env_for_the_same_actions_with_the_exit_rotating():
    """Random actions over several episodes (two truncated at 500 steps): the same cells,
    memory bits, rewards, ends and exits as mbptt_mjx.maze.env.MazeEnv."""
    env, ref = maze(maze="cross", memory=True), MazeEnv(MAZES["cross"])
    rng = np.random.default_rng(0)
    obs, info = env.reset(seed=0)
    ref.reset()
    exits, lengths = [], []
    for episode in range(6):
        exits.append(info["exit"])
        assert info["exit"] == ref.exit == MAZES["cross"].exits[episode % 4]
        for t in range(1, 501):
            a = int(rng.integers(4)) if episode != 2 else 0  # episode 2 bumps north forever: truncated
            obs, r, term, trunc, info = env.step(a)
            pos, r_ref, done, bumped = ref.step(a)
            cell, bits = decode(env, obs)
            assert cell == pos and np.array_equal(bits, ref.C[pos]) and r == r_ref == -1.0
            assert info["bumped"] == bumped and (term or trunc) == done and term == (pos == ref.exit)
            if done:
                break
        lengths.append(t)
        assert trunc == (t == 500 and not term)
        obs, info = env.reset()
        ref.reset()
    assert lengths[2] == 500 and len(set(exits[:4])) == 4


def test_maze_without_memory_sees_position_only_and_a_seed_restarts_the_rotation():
    env = maze(maze="t_shaped", memory=False)
    o1, i1 = env.reset(seed=5)
    env.reset()
    o3, i3 = env.reset(seed=5)
    assert np.array_equal(o1, o3) and i1["exit"] == i3["exit"] == MAZES["t_shaped"].exits[0]
    assert o1.shape == (14,) and o1.sum() == 2


@pytest.mark.parametrize("kwargs, match", [
    ({"maze": "spiral"}, r"unknown maze 'spiral'; choose one of small_corridor, .*complex_looped"),
    ({"memory": "yes"}, r"memory must be True or False, got 'yes'"),
])
def test_maze_bad_kwargs_name_the_value_and_the_allowed_ones(kwargs, match):
    with pytest.raises(ValueError, match=match):
        maze(**kwargs)


# ---- organism --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def poe_mgu():
    return organism(task="poe", memory="mgu")


def test_organism_sizes_follow_task_and_cell():
    from mbptt_mjx.memory import CELLS

    for cell, k in (("none", 0), ("identity", 1), ("mgu", 2), ("gru", 3), ("caru", 3), ("lstm", 4)):
        env = organism(task="poe", memory=cell, memory_nodes=5)
        m = 5 if k else 0
        assert env.observation_space.shape == (1 + m,) and env.action_space.shape == (2 + k * m,)
    assert set(CELLS) == {"none", "identity", "mgu", "gru", "caru", "lstm"}
    fixed = organism(task="fixed", memory="none")
    assert fixed.observation_space.shape == (2,) and fixed.action_space.shape == (2,)


def test_organism_passes_gymnasiums_checker(poe_mgu):
    check_env(poe_mgu, skip_render_check=True)
    check_env(organism(task="fixed", memory="none"), skip_render_check=True)


def test_organism_steps_match_the_jax_env_for_the_same_actions(poe_mgu):
    """The very JAX env BPTT trains on (task + body + MGU), stepped op by op from the
    same key with the scaled actions: same observations and rewards, 30 steps, then truncated."""
    import jax
    import jax.numpy as jnp

    from mbptt_mjx.experiments.organism import make_env

    env = poe_mgu
    ref = make_env(env.config)
    obs, _ = env.reset(seed=7)
    key = jax.random.split(jax.random.key(7))[1]  # the env splits its key at every reset
    state = ref.reset(key)
    np.testing.assert_allclose(obs, np.asarray(state.obs), rtol=1e-6, atol=1e-6)
    rng = np.random.default_rng(1)
    total = 0.0
    for t in range(30):
        a = rng.uniform(-1.5, 1.5, env.action_space.shape).astype(np.float32)  # beyond the box: clipped
        obs, r, term, trunc, info = env.step(a)
        state = ref.step(state, 5.0 * jnp.clip(jnp.asarray(a), -1, 1))
        np.testing.assert_allclose(obs, np.asarray(state.obs), rtol=1e-5, atol=1e-6)
        assert r == pytest.approx(float(state.reward), abs=1e-6) and not term and trunc == (t == 29)
        total += r
    assert info["t"] == 30 and np.isfinite(total)


def test_organism_seeding_fixes_the_episodes(poe_mgu):
    a = poe_mgu.action_space.sample()
    runs = []
    for seed in (3, 3, 4):
        obs0, _ = poe_mgu.reset(seed=seed)
        obs1, _ = poe_mgu.reset()  # the second episode of that seed
        runs.append((obs0, obs1, poe_mgu.step(a)[1]))
    assert all(np.array_equal(x, y) for x, y in zip(runs[0][:2], runs[1][:2])) and runs[0][2] == runs[1][2]
    assert not np.array_equal(runs[0][0], runs[2][0])


def test_organism_validation_is_the_trainers_fixed_set_and_rollout(poe_mgu):
    """validation_returns of a frozen actor equals the project's rollout core on
    make_train's fixed validation set (seed 20231), episode by episode."""
    import jax
    import jax.numpy as jnp

    from mbptt_mjx.learn.config import TrainConfig
    from mbptt_mjx.learn.rollout import episode_return, rollout
    from mbptt_mjx.learn.train import make_train
    from mbptt_mjx.policy import apply_actor

    env, cfg, n = poe_mgu, poe_mgu.config, 64
    train = make_train(env.jax_env, cfg.actor, TrainConfig(val_episodes=n, batch_size=8))
    params = jax.tree_util.tree_map(lambda x: x[0], train.init([0]).params)
    act = lambda o: np.asarray(apply_actor(cfg.actor, params, jnp.asarray(o))) / env.action_scale  # noqa: E731
    ours = env.validation_returns(act, TrainConfig().val_seed, n)

    def one(s):  # the same actor as the gymnasium env sees it: clipped to the box, scaled back
        policy = lambda p, o: env.to_jax_action(apply_actor(cfg.actor, p, o) / env.action_scale)  # noqa: E731
        return episode_return(rollout(env.jax_env, policy, params, s, env.horizon)[1])

    theirs = jax.vmap(one)(train.validation_states())
    np.testing.assert_allclose(ours, np.asarray(theirs), rtol=1e-5, atol=1e-5)
    assert 5 < ours.mean() < 30


@pytest.mark.parametrize("kwargs, match", [
    ({"body": "rigid"}, r"unknown body 'rigid'; choose one of analytic, mjx"),
    ({"task": "maze"}, r"unknown task 'maze'; choose one of fixed, poe"),
    ({"memory": "rnn"}, r"unknown memory 'rnn'; choose one of none, identity, mgu, gru, lstm, caru"),
    ({"memory_nodes": 0}, r"memory_nodes must be a positive integer, got 0"),
    ({"action_scale": -1.0}, r"action_scale must be a positive number, got -1.0"),
])
def test_organism_bad_kwargs_name_the_value_and_the_allowed_ones(kwargs, match):
    with pytest.raises(ValueError, match=match):
        organism(**kwargs)


# ---- bicycle ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def short_ride():
    return bicycle(horizon=100)


def test_bicycle_passes_gymnasiums_checker_with_the_tasks_sizes(short_ride):
    check_env(short_ride, skip_render_check=True)
    assert short_ride.observation_space.shape == (6,) and short_ride.action_space.shape == (2,)
    assert short_ride.config.task.horizon == 100 and short_ride.config.body == "analytic"


def _ride_both(env, actions, seed):
    """Step the gymnasium env and the JAX env it wraps with the same actions, from the same key."""
    import jax
    import jax.numpy as jnp

    from mbptt_mjx.experiments.bicycle import make_env

    ref = make_env(env.config)
    obs, info = env.reset(seed=seed)
    state = ref.reset(jax.random.split(jax.random.key(seed))[1])  # the env splits its key at every reset
    np.testing.assert_allclose(obs, np.asarray(state.obs), rtol=1e-6, atol=1e-6)
    assert info == {"t": 0, "balanced": True, "reached": False}
    steps = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        state = ref.step(state, jnp.clip(jnp.asarray(a), -1, 1))
        np.testing.assert_allclose(obs, np.asarray(state.obs), rtol=1e-5, atol=1e-6)
        assert r == pytest.approx(float(state.reward), rel=1e-5, abs=1e-7)
        assert info["t"] == int(state.t) and info["balanced"] == bool(state.task.balanced)
        steps.append((term, trunc))
        if term or trunc:
            break
    return steps, state


def test_bicycle_steps_match_the_jax_env_and_end_truncated_at_the_horizon(short_ride):
    rng = np.random.default_rng(2)
    actions = rng.uniform(-1.5, 1.5, (100, 2)).astype(np.float32) * np.float32(0.05)  # small pushes: it rides on
    steps, state = _ride_both(short_ride, actions, seed=5)
    assert len(steps) == 100 and steps[-1] == (False, True) and not any(t or u for t, u in steps[:-1])
    assert bool(state.task.balanced)


def test_bicycle_with_terminate_ends_terminated_at_a_fall_and_not_before():
    """Full steering torque one way (beyond the box: clipped) throws the bicycle over: with
    terminate=True the ride ends `terminated` at the step its lean passes pi/9; without it the
    same ride goes on to the horizon and ends `truncated`."""
    from mbptt_mjx.tasks.bicycle import TERMINATE_AT

    push = np.tile(np.float32([3.0, 1.0]), (300, 1))
    steps, state = _ride_both(bicycle(horizon=300, terminate=True), push, seed=1)
    assert steps[-1] == (True, False) and len(steps) < 300 and not any(t or u for t, u in steps[:-1])
    from mbptt_mjx.experiments.bicycle import make_body

    omega = float(make_body("analytic").bike(state.body).omega)
    assert abs(omega) >= TERMINATE_AT and not bool(state.task.balanced)
    on, _ = _ride_both(bicycle(horizon=len(steps) + 5, terminate=False), push[: len(steps) + 5], seed=1)
    assert on[-1] == (False, True) and len(on) == len(steps) + 5


def test_an_mjx_bicycle_is_a_gymnasium_env_too_and_its_fall_ends_the_ride():
    """mbptt/Bicycle-v0 on the MJCF bicycle (MJX): gymnasium's checker passes, and full torque
    throws the simulated bicycle over: the ride ends `terminated` once the body's own lean passes
    pi/9 (read through the body, not the analytic state), with the info saying it fell."""
    from mbptt_mjx.tasks.bicycle import TERMINATE_AT

    env = bicycle(body="mjx-randlov", horizon=400, terminate=True)
    check_env(env, skip_render_check=True)
    env.reset(seed=0)
    for t in range(1, 401):
        obs, r, term, trunc, info = env.step(np.float32([1.0, 1.0]))
        if term or trunc:
            break
    assert term and not trunc and t < 400 and info["t"] == t and not info["balanced"]
    omega = float(env.jax_env.body.bike(env._state.body).omega)
    assert abs(omega) >= TERMINATE_AT and np.isfinite(obs).all() and np.isfinite(r)


def test_bicycle_env_takes_the_mjx_bodies_speed_and_contacts():
    """Bicycle-v0's ``speed`` and ``contact_timeconst`` reach the MJX body (so a baseline rides the
    task BPTT trained on, e.g. mjx-benchmark at 10 km/h), and the analytic body refuses a speed."""
    env = bicycle(body="mjx-benchmark", speed=2.78, contact_timeconst=0.02)
    assert env.config.speed == 2.78 and env.config.contact_timeconst == 0.02
    assert env.jax_env.params.v == pytest.approx(2.78) and env.jax_env.body.contact_timeconst == 0.02
    with pytest.raises(ValueError, match="the analytic body rides at Randløv's 10 km/h"):
        bicycle(body="analytic", speed=3.0)


def test_bicycle_seeding_fixes_the_rides(short_ride):
    firsts = [short_ride.reset(seed=s)[0] for s in (11, 11, 12)]
    assert np.array_equal(firsts[0], firsts[1]) and not np.array_equal(firsts[0], firsts[2])


def test_bicycle_validation_is_mbptt_bicycle_evals_numbers(short_ride):
    """validation_outcomes of a frozen actor = experiments.bicycle.evaluate (what `mbptt bicycle
    eval` reports) of the same actor on the trainer's fixed rides, every summary number."""
    import jax
    import jax.numpy as jnp

    from mbptt_mjx.experiments.bicycle import THESIS_ACTOR, evaluate, summarise
    from mbptt_mjx.policy import apply_actor, init_actor

    env = short_ride
    actor = dataclasses_replace(THESIS_ACTOR, init_std=0.3)  # big enough that some rides fall
    params = init_actor(jax.random.key(3), actor, 6, 2)
    act = lambda o: np.asarray(apply_actor(actor, params, jnp.asarray(o)))  # noqa: E731
    ours = env.validation_outcomes(act, seed=20231, episodes=24)
    keys = jax.random.split(jax.random.key(20231), 24)
    theirs = summarise(evaluate(env.jax_env, lambda p, o: apply_actor(actor, p, o), params, keys))
    assert ours.keys() == theirs.keys() and ours["episodes"] == 24
    for k in ours:
        assert ours[k] == pytest.approx(theirs[k], rel=1e-5, abs=1e-6), k
    assert 0 < ours["balanced_fraction"] < 1  # the comparison covers rides that fell and rides that did not


def dataclasses_replace(obj, **kw):
    import dataclasses

    return dataclasses.replace(obj, **kw)


@pytest.mark.parametrize("kwargs, match", [
    ({"body": "mjx"}, r"unknown body 'mjx'; choose one of analytic, mjx-randlov, mjx-benchmark"),
    ({"velocity": 3.0}, r"unknown bicycle task option 'velocity'; choose from reward, penalties, .*horizon"),
    ({"goal_angle": 200.0}, r"goal-angle must be between 0 and 180 degrees, got 200.0"),
    ({"reward": "distance"}, r"unknown reward 'distance'; choose one of goal, forward"),
])
def test_bicycle_bad_kwargs_name_the_value_and_the_allowed_ones(kwargs, match):
    with pytest.raises(ValueError, match=match):
        bicycle(**kwargs)


def test_sb3_checker_accepts_every_env(poe_mgu, short_ride):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the organism's unbounded observation box is a warning, not an error
        sb3_checker.check_env(maze(maze="cross", memory=True))
        sb3_checker.check_env(poe_mgu)
        sb3_checker.check_env(short_ride)


def test_the_core_imports_no_gymnasium_when_it_is_absent():
    """With gymnasium blocked, `import mbptt_mjx` and the maze still work and register nothing."""
    code = ("import sys; sys.modules['gymnasium'] = None\n"
            "import mbptt_mjx, mbptt_mjx.maze, mbptt_mjx.baselines.config\n"
            "assert sys.modules['gymnasium'] is None and 'mbptt_mjx.baselines.registration' not in sys.modules\n"
            "assert not any(m in sys.modules for m in ('torch', 'stable_baselines3', 'jax'))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
