"""The bicycle task: rewards, penalties, observations, termination, and
finite-difference gradients through a 100-step ride (float64, tests/conftest.py)."""

import dataclasses
import math

import jax
from jax.flatten_util import ravel_pytree
import jax.numpy as jnp
import numpy as np
import pytest

from mbptt_mjx.experiments import bicycle as B
from mbptt_mjx.tasks import bicycle as BT
from mbptt_mjx.learn.rollout import rollout
from mbptt_mjx.bodies import randlov as phys
from mbptt_mjx.policy import ActorConfig, apply_actor, init_actor

P = phys.BicycleParams()


def make(**task):
    cfg = B.BicycleConfig(task=BT.BicycleTaskConfig(**task))
    return cfg, B.make_env(cfg)


def test_fbbf_against_hand_values():
    w = math.pi / 15
    assert float(BT.fbbf(0.9 * w / 2, w)) == 0.0  # inside the flat bottom
    assert float(BT.fbbf(w, w)) == pytest.approx(1.0)  # (w / (w/2) - 1)^8 = 1
    assert float(BT.fbbf(0.3, w)) == pytest.approx((0.3 / (math.pi / 30) - 1) ** 8)
    assert float(BT.fbbf(0.3, w)) == pytest.approx(146.2304, rel=1e-5)
    wt = 0.9 * 1.3963
    assert float(BT.fbbf(1.3963, wt)) == pytest.approx((1 / 0.45 - 1) ** 8)  # 4.9658
    assert float(BT.fbbf(math.pi, math.pi / 2)) == pytest.approx(3.0**8)


def test_penalty_switches():
    cfg = BT.BicycleTaskConfig(penalties=("theta", "omega", "psi"))
    th, om, ps = 1.3963, 0.3, math.pi
    each = [float(BT.fbbf(th, cfg.theta_width)), float(BT.fbbf(om, cfg.omega_width)), float(BT.fbbf(ps, math.pi / 2))]
    assert float(BT.penalty_terms(cfg, th, om, ps)) == pytest.approx(sum(each))
    for i, name in enumerate(BT.PENALTIES):
        rest = tuple(p for p in BT.PENALTIES if p != name)
        got = float(BT.penalty_terms(dataclasses.replace(cfg, penalties=rest), th, om, ps))
        assert got == pytest.approx(sum(each) - each[i])
    assert float(BT.penalty_terms(dataclasses.replace(cfg, penalties=()), th, om, ps)) == 0.0


def test_penalty_terms_keep_the_inputs_shape_and_precision():
    """The summed penalties have the shape and float precision of the angles they are given, also with
    every penalty switched off (catches a float64 or scalar starting total: float32 rides would turn float64,
    a batch of rides would get one scalar)."""
    cfg = BT.BicycleTaskConfig(penalties=("theta", "omega", "psi"))
    th, om, ps = (jnp.array(v, jnp.float32) for v in ([0.1, 1.3963, 0.2], [0.3, 0.0, 0.1], [3.0, 0.5, 0.0]))
    on = BT.penalty_terms(cfg, th, om, ps)
    off = BT.penalty_terms(dataclasses.replace(cfg, penalties=()), th, om, ps)
    assert on.dtype == jnp.float32 and on.shape == (3,) and float(on[0]) > 0
    assert off.dtype == jnp.float32 and off.shape == (3,) and not np.asarray(off).any()


def test_penalty_terms_use_the_configured_power():
    """Each barrier is raised to the task's `power`, not to the barrier's default 8 (catches a dropped power)."""
    cfg = BT.BicycleTaskConfig(penalties=("theta", "omega", "psi"), power=2)
    th, om, ps = 1.3963, 0.3, math.pi
    terms = {"theta": (th / (0.5 * cfg.theta_width) - 1) ** 2, "omega": (om / (0.5 * cfg.omega_width) - 1) ** 2,
             "psi": (ps / (0.5 * cfg.psi_width) - 1) ** 2}
    assert all(v > 0 for v in terms.values())
    assert float(BT.penalty_terms(cfg, th, om, ps)) == pytest.approx(sum(terms.values()), rel=1e-12)
    for only, want in terms.items():
        assert float(BT.penalty_terms(dataclasses.replace(cfg, penalties=(only,)), th, om, ps)) == pytest.approx(
            want, rel=1e-12), only


def test_progress_reward_hand_value():
    r = BT.progress_reward(jnp.array([0.0, 0.0]), jnp.array([0.0, 1.0]), jnp.array([3.0, 4.0]))
    assert float(r) == pytest.approx(1 / math.sqrt(2))


def test_progress_reward_on_the_goal_and_for_a_batch_of_points():
    """A front tyre that lands exactly on the goal earns a finite 0 (the guard under the square root; catches
    `- 1e-12`, a NaN there), and the reward of a batch of (..., 2) points is each point's own (catches a sum
    over every axis, the points' dot products added together)."""
    goal = jnp.array([3.0, 4.0])
    at_goal = BT.progress_reward(jnp.array([3.0, 3.0]), goal, goal)
    assert np.isfinite(float(at_goal)) and float(at_goal) == 0.0
    fronts = jnp.array([[0.0, 0.0], [1.0, 0.0], [2.0, 5.0]])
    nexts = jnp.array([[0.0, 1.0], [1.5, 0.5], [2.2, 4.9]])
    batch = BT.progress_reward(fronts, nexts, goal)
    each = [float(BT.progress_reward(f, n, goal)) for f, n in zip(fronts, nexts)]
    assert batch.shape == (3,)
    np.testing.assert_allclose(np.asarray(batch), each, rtol=1e-12)
    assert each[0] == pytest.approx(1 / math.sqrt(2))


@pytest.mark.parametrize("tanh", [True, False])
def test_step_reward_is_progress_minus_wrapped_penalties(tanh):
    cfg, env = make(tanh=tanh, penalties=("theta", "omega", "psi"))
    bike = phys.initial_state(P, omega=0.25, theta=0.9)
    goal = jnp.array([20.0, 20.0])
    s0 = env.reset_to(bike, goal)
    s1 = env.step(s0, jnp.array([0.5, -0.5]))
    nb = phys.step(P, bike, 1.0, -0.01, clip_omega=True)
    pen = (BT.fbbf(abs(float(nb.theta)), cfg.task.theta_width) + BT.fbbf(abs(float(nb.omega)), math.pi / 15)
           + BT.fbbf(abs(float(phys.goal_angle(nb, goal))), math.pi / 2))
    prog = float(BT.progress_reward(bike.front, nb.front, goal))
    want = (-math.tanh(float(pen)) if tanh else -float(pen)) + prog
    assert float(pen) > 1.0  # the penalties are really on
    assert float(s1.reward) == pytest.approx(want, rel=1e-12)
    assert float(s1.task.tanh_return) == pytest.approx(-math.tanh(float(pen)) + prog, rel=1e-12)


def test_forward_reward_and_observations():
    _, env = make(reward="forward")
    bike = phys.initial_state(P, omega=0.05, theta=0.2)._replace(omega_dot=jnp.asarray(0.3))
    s0 = env.reset_to(bike, jnp.array([30.0, 0.0]))
    np.testing.assert_allclose(np.asarray(s0.obs), [math.tanh(0.5), math.tanh(0.3), math.tanh(0.2 / (math.pi / 4)),
                                                     0.0, 0.0, 1.0])  # forward: sin psi, cos psi with psi = 0
    s1 = env.step(s0, jnp.zeros(2))
    assert float(s1.reward) == pytest.approx(float(env.body.bike(s1.body).yf - bike.yf))
    _, genv = make(reward="goal")
    g0 = genv.reset_to(bike, jnp.array([30.0, float(P.l)]))  # goal to the right: psi_g = pi/2
    np.testing.assert_allclose(np.asarray(g0.obs[4:]), [1.0, 0.0], atol=1e-12)


def test_actions_are_scaled_and_clipped():
    """T = 2 a_0 and d = 0.02 a_1 inside the range, each clipped at both ends (catches a missing bound)."""
    _, env = make()
    T, d = env.actions(jnp.array([0.5, -2.0]))
    assert float(T) == pytest.approx(1.0) and float(d) == pytest.approx(-0.02)
    for a, want in (((3.0, 3.0), (2.0, 0.02)), ((-3.0, -3.0), (-2.0, -0.02)), ((-0.25, 0.5), (-0.5, 0.01))):
        T, d = env.actions(jnp.array(a))
        assert (float(T), float(d)) == pytest.approx(want, rel=1e-12), a


def test_reset_places_goals_at_distance_and_angle():
    _, env = make(goal_distance=30.0, goal_angle=45.0, randomise_start=True)
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.key(0), 500))
    bikes = env.body.bike(states.body)
    np.testing.assert_allclose(np.asarray(states.task.start_distance), 30.0)
    ang = np.asarray(jax.vmap(phys.goal_angle)(bikes, states.task.goal))
    assert np.all(np.abs(ang) <= math.radians(45) + 1e-9) and np.max(np.abs(ang)) > math.radians(40)
    xb = np.asarray(bikes.xb)
    assert xb.min() < -50 and xb.max() > 50 and np.std(np.asarray(bikes.omega)) == pytest.approx(math.radians(1), rel=0.15)
    np.testing.assert_allclose(np.hypot(bikes.xf - bikes.xb, bikes.yf - bikes.yb), P.l)


def test_early_termination_freezes_the_episode():
    _, env = make(terminate=True)
    s = env.reset_to(phys.initial_state(P, omega=0.4), jnp.array([0.0, 30.0]))
    s1 = env.step(s, jnp.zeros(2))
    assert bool(s1.done) and int(s1.t) == 1  # |omega| >= pi/9 after one step
    s2 = env.step(s1, jnp.ones(2))
    assert float(s2.reward) == 0.0 and int(s2.t) == 1
    assert float(s2.body.xf) == float(s1.body.xf) and float(s2.task.tanh_return) == float(s1.task.tanh_return)
    assert not bool(s2.task.balanced)


def test_a_fallen_bike_does_not_count_as_reaching_the_goal():
    _, env = make()  # omega clipped at pi/2: a fallen bike slides on
    bike = phys.initial_state(P, omega=0.5)
    s = env.reset_to(bike, bike.front + jnp.array([0.0, 0.5]))
    for _ in range(30):
        s = env.step(s, jnp.zeros(2))
    assert not bool(s.task.reached) and int(s.task.upright_steps) == 0
    s = env.reset_to(phys.initial_state(P), phys.initial_state(P).front + jnp.array([0.0, 0.5]))
    for _ in range(30):
        s = env.step(s, jnp.zeros(2))
    assert bool(s.task.reached) and int(s.task.upright_steps) == 30


def test_lean_noise_changes_the_ride_but_is_reproducible():
    _, env = make(lean_noise=0.02)
    _, quiet = make()
    key = jax.random.key(3)
    a = env.step(env.reset(key), jnp.zeros(2))
    b = env.step(env.reset(key), jnp.zeros(2))
    c = quiet.step(quiet.reset(key), jnp.zeros(2))
    assert float(a.body.omega_ddot) == float(b.body.omega_ddot) != float(c.body.omega_ddot)


def test_config_round_trips_and_rejects_bad_values():
    cfg = B.BicycleConfig(task=BT.BicycleTaskConfig(penalties=("psi",), tanh=False, goal_angle=30.0))
    assert B.BicycleConfig.from_json(cfg.to_json()) == cfg
    with pytest.raises(ValueError, match="unknown body 'bogus'"):
        B.BicycleConfig(body="bogus")
    old = dict(cfg.to_json(), model=cfg.to_json()["body"])  # a checkpoint from before --body
    del old["body"]
    assert B.BicycleConfig.from_json(old) == cfg
    with pytest.raises(ValueError, match="unknown penalty 'speed'"):
        BT.BicycleTaskConfig(penalties=("speed",))
    with pytest.raises(ValueError, match="steps must be a positive integer"):
        BT.BicycleTaskConfig(horizon=0)
    with pytest.raises(ValueError, match="unknown body 'bogus'; choose one of analytic"):
        B.make_body("bogus")


# ---- gradients -------------------------------------------------------------
ACTOR = ActorConfig(hidden=(8, 8), output_activation="tanh", shortcuts=True, init_std=0.3)


def ride_return(env, horizon=100):
    start = env.reset_to(phys.initial_state(P, omega=0.003), jnp.array([12.0, 25.0]))

    def ret(params):
        _, traj = rollout(env, lambda p, o: apply_actor(ACTOR, p, o), params, start, horizon)
        return jnp.sum(traj.reward)

    return ret


def _fd_check(f, params, n_checks=6, eps=1e-6, seed=0):
    flat, unravel = ravel_pytree(params)
    g = jax.grad(lambda x: f(unravel(x)))(flat)
    assert bool(jnp.all(jnp.isfinite(g)))
    rng = np.random.default_rng(seed)
    idx = rng.choice(flat.size, n_checks, replace=False)
    for i in idx:
        e = jnp.zeros_like(flat).at[i].set(eps)
        fd = (f(unravel(flat + e)) - f(unravel(flat - e))) / (2 * eps)
        assert float(g[i]) == pytest.approx(float(fd), rel=1e-4, abs=1e-6), f"parameter {i}"
    # and one random direction
    d = jnp.asarray(rng.normal(size=flat.size))
    fd = (f(unravel(flat + eps * d)) - f(unravel(flat - eps * d))) / (2 * eps)
    assert float(g @ d) == pytest.approx(float(fd), rel=1e-4)


@pytest.fixture(scope="module")
def actor_params():
    return init_actor(jax.random.key(1), ACTOR, 6, 2)


def test_fd_gradient_of_a_100_step_return(actor_params):
    assert jnp.result_type(float) == jnp.float64
    _, env = make(chord="smooth", penalties=("theta", "omega", "psi"))
    f = jax.jit(ride_return(env))
    assert float(f(actor_params)) != 0.0
    _fd_check(f, actor_params)


def test_fd_gradient_of_a_balance_loss_with_the_original_chords(actor_params):
    _, env = make()  # the code's chord signs; positions may jump, balance does not depend on them
    start = env.reset_to(phys.initial_state(P, omega=0.003), jnp.array([12.0, 25.0]))

    def loss(params):
        _, traj = rollout(env, lambda p, o: apply_actor(ACTOR, p, o), params, start, 100, record=True)
        b = traj.state.body
        return jnp.sum(b.omega**2 + 0.1 * b.theta**2)

    f = jax.jit(loss)
    _fd_check(f, actor_params, seed=1)


def test_gradient_is_finite_from_the_exact_upright_start():
    _, env = make()
    start = env.reset(jax.random.key(0))  # theta = omega = 0 exactly
    params = init_actor(jax.random.key(0), B.THESIS_ACTOR, 6, 2)

    def ret(p):
        _, traj = rollout(env, lambda q, o: apply_actor(B.THESIS_ACTOR, q, o), p, start, 50)
        return jnp.sum(traj.reward)

    g = jax.grad(ret)(params)
    leaves = jax.tree_util.tree_leaves(g)
    assert all(bool(jnp.all(jnp.isfinite(x))) for x in leaves)
    assert any(float(jnp.max(jnp.abs(x))) > 0 for x in leaves)


def test_evaluate_metrics_of_a_do_nothing_rider():
    _, env = make(goal_angle=0.0, goal_distance=5.0)
    zero = lambda p, o: jnp.zeros(2)  # noqa: E731
    out = jax.jit(lambda k: B.evaluate(env, zero, None, k, steps=200))(jax.random.split(jax.random.key(0), 3))
    # the upright bike with no control and no noise rides straight at the goal 5 m ahead: reached, balanced
    assert bool(np.all(out["balanced"])) and bool(np.all(out["reached"]))
    ridden = P.v * 200 * P.dt
    np.testing.assert_allclose(np.asarray(out["progress_ratio"]), min(1.0, (5.0 - abs(5.0 - ridden)) / ridden), rtol=1e-6)


class _ScriptedBody:
    """A body whose bicycle rolls to omega = `roll` at a step with a positive torque, and stands upright
    (omega = 0) otherwise, and moves 1 m along +y each step: the task's own logic, at exactly the states
    it decides on."""

    def __init__(self, roll):
        self.roll = roll

    def init(self, bike):
        return bike

    def bike(self, s):
        return s

    def step(self, s, torque, lean):
        return s._replace(omega=jnp.where(torque > 0, self.roll, 0.0), yf=s.yf + 1.0, yb=s.yb + 1.0)


def test_termination_and_the_horizon_at_their_boundaries():
    """`terminate` ends a ride at |omega| >= pi/9, pi/9 itself included (catches `>`), and not just inside
    it; every ride is done exactly at step `horizon`, not one step earlier or later (catches `t > horizon`)."""
    cfg = BT.BicycleTaskConfig(terminate=True, horizon=3)
    start, goal = phys.initial_state(P), jnp.array([0.0, 30.0])
    push = jnp.array([0.5, 0.0])
    at = BT.BicycleEnv(_ScriptedBody(BT.TERMINATE_AT), cfg, P)
    s1 = at.step(at.reset_to(start, goal), push)
    assert float(s1.body.omega) == BT.TERMINATE_AT and bool(s1.done) and int(s1.t) == 1
    inside = BT.BicycleEnv(_ScriptedBody(float(np.nextafter(BT.TERMINATE_AT, 0.0))), cfg, P)
    assert not bool(inside.step(inside.reset_to(start, goal), push).done)
    env = BT.BicycleEnv(_ScriptedBody(0.0), dataclasses.replace(cfg, terminate=False), P)
    s, dones = env.reset_to(start, goal), []
    for _ in range(4):
        s = env.step(s, push)
        dones.append(bool(s.done))
    assert dones == [False, False, True, True] and int(s.t) == 3  # done at step 3, then frozen


def test_a_bicycle_that_fell_stays_fallen_in_the_outcomes():
    """Once |omega| > pi/15 a ride is no longer balanced, even if the bicycle stands up again afterwards: its
    upright steps stop counting (catches `balanced | ...`); exactly pi/15 is still balanced (catches `<`). A
    start within the goal radius counts as reached."""
    env = BT.BicycleEnv(_ScriptedBody(1.01 * phys.FALLEN), BT.BicycleTaskConfig(horizon=5, goal_radius=100.0), P)
    s = env.reset_to(phys.initial_state(P), jnp.array([0.0, 30.0]))
    assert bool(s.task.balanced) and bool(s.task.reached)  # within the (huge) goal radius at the start
    s = env.reset_to(phys.initial_state(P), jnp.array([0.0, 300.0]))
    s = env.step(s, jnp.zeros(2))  # upright
    s = env.step(s, jnp.array([0.5, 0.0]))  # fallen
    for _ in range(3):
        s = env.step(s, jnp.zeros(2))  # upright again
    assert not bool(s.task.balanced) and int(s.task.upright_steps) == 1 and int(s.t) == 5
    edge = BT.BicycleEnv(_ScriptedBody(phys.FALLEN), env.cfg, P)  # exactly pi/15: still balanced
    s = edge.step(edge.reset_to(phys.initial_state(P), jnp.array([0.0, 300.0])), jnp.array([0.5, 0.0]))
    assert float(s.body.omega) == phys.FALLEN and bool(s.task.balanced) and int(s.task.upright_steps) == 1


def test_the_goal_is_reached_on_its_radius():
    """A front tyre that comes exactly `goal_radius` from the goal has reached it (catches `<`), one that
    stops just outside has not."""
    start = phys.initial_state(P)
    front = np.array([float(start.xf), float(start.yf) + 1.0])  # after one step of the scripted body
    goal = front + np.array([0.0, 2.5])
    radius = float(goal[1] - front[1])  # the distance the task will compute, exactly
    for r, want in ((radius, True), (float(np.nextafter(radius, 0.0)), False)):
        env = BT.BicycleEnv(_ScriptedBody(0.0), BT.BicycleTaskConfig(horizon=5, goal_radius=r), P)
        s = env.reset_to(start, jnp.asarray(goal))
        assert not bool(s.task.reached)
        s = env.step(s, jnp.zeros(2))
        assert bool(s.task.reached) == want


def test_no_gradient_crosses_a_terminating_fall():
    """With `terminate` the return's gradient with respect to every action after the step that ends the
    ride is exactly zero, and not before it: a fall cuts the gradient (what BPTT from scratch through the
    MJX bicycle needs, docs/bicycle_mjx.md). Without it the fallen bicycle's later steps still send a
    gradient back (catches a freeze that lets the discarded step's gradient through, or none at all)."""
    start, goal = phys.initial_state(P, omega=0.3), jnp.array([0.0, 30.0])

    def grads(terminate):
        _, env = make(terminate=terminate, horizon=40)

        def ret(actions):
            def body(s, a):
                s = env.step(s, a)
                return s, (s.reward, s.done)
            _, (r, done) = jax.lax.scan(body, env.reset_to(start, goal), actions)
            return jnp.sum(r), done
        actions = jnp.full((40, 2), 0.1)
        g, done = jax.grad(ret, has_aux=True)(actions)
        return np.asarray(g), np.asarray(done)

    g, done = grads(True)
    end = int(np.argmax(done))  # the step whose action ended the ride
    assert done.any() and 0 < end < 30 and done[end:].all() and not done[:end].any()
    assert not g[end + 1:].any()  # after the fall: nothing
    assert np.abs(g[: end + 1]).sum() > 0  # up to it: the ride's gradient
    g_on, _ = grads(False)
    assert np.abs(g_on[end + 1:]).sum() > 0
