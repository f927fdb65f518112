"""The MJCF bicycle on MJX as a body of the bicycle task (mbptt_mjx.bodies.bicycle_mjx).

Compiling `mjx.step` with contacts is slow on a CPU (a gradient through it:
one to two minutes), so each compiled function here is built once per module
and shared.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mbptt_mjx.bodies import randlov as R
from mbptt_mjx.bodies.bicycle_mjx import FALLEN_LIMIT, MJXBicycleBody
from mbptt_mjx.experiments import bicycle as B


@pytest.fixture(scope="module")
def body64():  # the suite runs in float64 (conftest.py)
    assert jax.config.jax_enable_x64
    return MJXBicycleBody("benchmark")


def _start(**kw):
    return R.initial_state(R.BicycleParams())._replace(**{k: jnp.asarray(v) for k, v in kw.items()})


@pytest.mark.parametrize("params", ["randlov", "benchmark"])
def test_view_matches_mujoco_kinematics_and_the_start(params):
    """The BikeState view (tyre contacts, roll, steer, heading) of a placed start equals what CPU
    MuJoCo computes for that pose: would catch a wrong sign of omega, a wrong fork geometry, or a start
    placed at the wrong heading."""
    body = MJXBicycleBody(params)
    start = _start(omega=0.03, theta=0.05, psi=0.4, xb=5.0, yb=-2.0, omega_dot=0.1, theta_dot=-0.2)
    s = body.init(start)
    v = body.bike(s)
    np.testing.assert_allclose([v.omega, v.omega_dot, v.theta, v.theta_dot, v.xb, v.yb],
                               [0.03, 0.1, 0.05, -0.2, 5.0, -2.0], atol=1e-5)
    m = body.mj_model
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = np.asarray(s.qpos), np.asarray(s.qvel)
    mujoco.mj_forward(m, d)
    assert d.ncon == 2  # both tyres on the ground
    rear, front = sorted((d.contact[i].pos[:2].copy() for i in range(2)),
                         key=lambda p: np.linalg.norm(p - [5.0, -2.0]))
    np.testing.assert_allclose([v.xb, v.yb], rear, atol=1e-3)
    np.testing.assert_allclose([v.xf, v.yf], front, atol=1e-3)
    # roll: the rear frame's z axis tilts to the left of the heading when omega > 0
    R_ = d.xmat[m.body("rear_frame").id].reshape(3, 3)
    heading = np.array([-np.sin(float(v.psi)), np.cos(float(v.psi))])
    left = np.array([-heading[1], heading[0]])
    assert np.dot(R_[:2, 2], left) == pytest.approx(np.sin(0.03), abs=2e-3)
    assert float(np.hypot(v.xf - v.xb, v.yf - v.yb)) == pytest.approx(body.wheelbase, abs=0.01)


@pytest.mark.parametrize("kw", [dict(theta=0.05), dict(omega=0.03, theta=-0.04, omega_dot=0.1, theta_dot=-0.2)])
def test_a_steered_rolling_start_slides_neither_tyre(body64, kw):
    """The start's velocities roll both tyres without sideways slip (CPU MuJoCo's point Jacobians of
    the tyres' contact points as points of the rear frame and of the fork): a start that moves straight
    while steered drags the front tyre sideways at v sin(theta), and a roll about the wheel centre slides
    the rear one; both kicked the self-stable bicycle over within a second."""
    body = body64
    s = body.init(_start(psi=0.4, **kw))
    v = body.bike(s)
    np.testing.assert_allclose([v.omega, v.omega_dot, v.theta, v.theta_dot],
                               [kw.get(k, 0.0) for k in ("omega", "omega_dot", "theta", "theta_dot")], atol=1e-9)
    m = body.mj_model
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = np.asarray(s.qpos), np.asarray(s.qvel)
    mujoco.mj_forward(m, d)
    speed = np.linalg.norm(d.qvel[:3])
    rear, front = (np.asarray(c) for c in body._contacts(s.qpos))  # the tyres' lowest points
    for point, frame, wheel in ((rear, "rear_frame", "rear_wheel"), (front, "fork", "front_wheel")):
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jacp, None, point, m.body(frame).id)
        vel = jacp @ d.qvel
        axle = d.xmat[m.body(wheel).id].reshape(3, 3)[:, 1]
        side = np.array([axle[0], axle[1], 0.0]) / np.hypot(axle[0], axle[1])
        assert abs(vel @ side) < 1e-9 * speed, (frame, vel @ side)  # no sideways slip
        assert vel @ np.cross(side, [0.0, 0.0, 1.0]) == pytest.approx(speed, rel=0.02)  # rolling forward
    # steered, the bicycle turns: yaw rate about v theta cos(head angle) / wheelbase to first order
    if "omega" not in kw:
        yaw = (d.xmat[m.body("rear_frame").id].reshape(3, 3) @ d.qvel[3:6])[2]
        assert yaw == pytest.approx(speed * 0.05 * np.cos(np.radians(18.0)) / body.wheelbase, rel=0.1)


@pytest.fixture(scope="module")
def forward_ride(body64):
    """(end state, roll at each step) of 300 control steps (3 s) under a constant torque and lean."""
    body = body64

    def ride(s, torque, lean):
        def one(s, _):
            n = body.step(s, torque, lean)
            return n, body.bike(n).omega

        return jax.lax.scan(one, s, None, length=300)

    return jax.jit(ride)


def test_the_self_stable_bicycle_recovers_from_a_steered_start(body64, forward_ride):
    """At 5 m/s (inside the benchmark's self-stable window) the uncontrolled bicycle started with a
    steer of 0.02 rad rides on upright: the start's velocities do not kick it over (they did when the
    front tyre started sliding sideways, and it fell within a second)."""
    for theta in (0.02, -0.02):
        end, omega = forward_ride(body64.init(_start(theta=theta)), 0.0, 0.0)
        om = np.asarray(omega)
        assert np.all(np.abs(om) < 0.05), np.abs(om).max()
        assert abs(om[-1]) < 0.5 * np.abs(om).max()  # the wobble decays (self-stable)
        assert abs(float(body64.bike(end).theta)) < 0.01


def test_one_newton_iteration_is_the_converged_solve(body64, forward_ride):
    """One solver iteration (what makes MJX reverse-differentiable) from settled rolling gives the ride of
    CPU MuJoCo at 100 iterations to 1e-9 over 300 control steps under a steering torque and a lean."""
    from mbptt_mjx.bodies import bicycle_mjcf

    body = body64
    m = bicycle_mjcf.model(body.spec)  # the same model at the spec's 100 iterations
    assert m.opt.iterations == 100 and body.mj_model.opt.iterations == 1
    s = body.init(_start())
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = np.asarray(s.qpos), np.asarray(s.qvel), np.asarray(s.warmstart)
    ids = body.ids
    d.ctrl[ids["drive"]] = body.drive_ctrl
    n = 300
    torque, lean = 0.02, 0.005
    end, _ = forward_ride(s, torque, lean)
    for k in range(n):
        for j in range(body.substeps):
            d.ctrl[ids["steer"]] = torque
            d.ctrl[ids["lean"]] = lean * (j + 1) / body.substeps if k == 0 else lean
            mujoco.mj_step(m, d)
    assert abs(float(body.bike(end).omega)) < 0.3  # still riding (a fallen MJX bicycle stops: not compared)
    np.testing.assert_allclose(np.asarray(end.qpos), d.qpos, atol=1e-9)
    np.testing.assert_allclose(np.asarray(end.qvel), d.qvel, atol=1e-8)


def test_one_line_search_step_rides_as_four(body64):
    """The default line search (one step, which makes the gradient cheaper: docs/bicycle_mjx.md) leaves the
    ride of the converged-solve test as four steps ride it, to 1e-12 in float64, every state of it."""
    assert body64.mj_model.opt.ls_iterations == 1
    four = MJXBicycleBody("benchmark", ls_iterations=4)
    assert four.mj_model.opt.ls_iterations == 4

    def ride(body):
        def one(s, _):
            n = body.step(s, 0.02, 0.005)
            return n, (n.qpos, n.qvel)

        return jax.lax.scan(one, body.init(_start(omega=0.01)), None, length=100)[1]

    q1, v1 = jax.jit(lambda: ride(body64))()
    q4, v4 = jax.jit(lambda: ride(four))()
    assert float(jnp.max(jnp.abs(q4[-1] - q4[0]))) > 0.1  # it rides somewhere
    np.testing.assert_allclose(np.asarray(q1), np.asarray(q4), atol=1e-12)
    np.testing.assert_allclose(np.asarray(v1), np.asarray(v4), atol=1e-12)


@pytest.fixture(scope="module")
def ride_loss(body64):
    """Sum of omega^2 over 300 control steps (3 s) of a linear roll controller with gains k."""
    body = body64
    s0 = body.init(_start(omega=0.01))

    def loss(k):
        def one(s, _):
            v = body.bike(s)
            n = body.step(s, k[0] * v.omega + k[1] * v.omega_dot, 0.02 * jnp.tanh(k[2] * v.omega))
            return n, body.bike(n).omega ** 2

        _, om2 = jax.lax.scan(one, s0, None, length=300)
        return jnp.sum(om2)

    return jax.jit(loss), jax.jit(jax.grad(loss))


def test_gradient_through_300_control_steps_matches_finite_differences(ride_loss):
    """jax.grad through 300 control steps (600 `mjx.step` calls with tyre contacts) agrees with central
    finite differences in float64 to 1e-6 relative: would catch a gradient cut at the contacts, a wrong
    warm start, or the solver's while loop."""
    f, g = ride_loss
    k = jnp.array([0.5, 0.1, 0.5])
    grad = np.asarray(g(k))
    eps = 1e-6
    fd = np.array([(f(k.at[i].add(eps)) - f(k.at[i].add(-eps))) / (2 * eps) for i in range(3)])
    np.testing.assert_allclose(grad, fd, rtol=1e-6)
    assert np.all(np.abs(fd) > 1e-5)  # not a vacuous comparison of zeros


def test_a_fallen_bicycle_lies_still_and_its_gradient_is_finite(ride_loss, body64):
    """A controller that throws the bicycle over: past FALLEN_LIMIT it stops moving, and the gradient of
    the ride stays finite (a bicycle on its side gives NaN derivatives through the contacts)."""
    f, g = ride_loss
    k = jnp.array([-20.0, -5.0, -3.0])  # positive feedback: falls within the 3 s
    assert float(f(k)) > 300 * 0.1  # it fell (omega^2 summed over the ride)
    assert np.all(np.isfinite(np.asarray(g(k))))
    body = body64
    s = body.init(_start(omega=FALLEN_LIMIT + 0.05))
    n = jax.jit(lambda s: body.step(s, 1.0, 0.02))(s)
    np.testing.assert_array_equal(np.asarray(n.qpos), np.asarray(s.qpos))


def test_finite_cotangent_cuts_a_non_finite_backward_pass_and_passes_a_finite_one():
    """The guard on a control step's inputs: identity forward; backward it passes a finite cotangent
    unchanged and zeroes the whole of one that is not (here d sqrt(x)/dx at 0 = inf)."""
    from mbptt_mjx.bodies.bicycle_mjx import finite_cotangent

    def f(x, y):
        a, b = finite_cotangent((x, y))
        return jnp.sqrt(a) + 3.0 * b

    assert float(f(4.0, 1.0)) == 5.0
    gx, gy = jax.grad(f, argnums=(0, 1))(4.0, 1.0)
    assert (float(gx), float(gy)) == (0.25, 3.0)
    gx, gy = jax.grad(f, argnums=(0, 1))(0.0, 1.0)  # inf for x: the whole cotangent is cut, y's too
    assert (float(gx), float(gy)) == (0.0, 0.0)
    assert not np.isfinite(float(jax.grad(lambda x: jnp.sqrt(x))(0.0)))  # what it guards against


def test_task_runs_on_the_mjx_body_with_and_without_memory():
    """The bicycle task and with_memory take the MJX body unchanged: the same observation, reward and
    body state after a step, whether a memory cell wraps the env or not."""
    from mbptt_mjx.memory import with_memory

    exp = B.BicycleConfig(body="mjx-randlov")
    env = B.make_env(exp)
    assert env.params.v == pytest.approx(10 / 3.6) and env.params.l == pytest.approx(1.11, abs=1e-6)
    menv = with_memory(env, "mgu", 2)
    key = jax.random.key(3)

    def both(key):
        s = env.reset(key)
        a = jnp.array([0.3, -0.2])
        s1 = env.step(s, a)
        ms = menv.reset(key)
        ms1 = menv.step(ms, jnp.concatenate([a, jnp.zeros(menv.action_size - 2)]))
        return s1, ms1

    s1, ms1 = jax.jit(both)(key)
    inner = ms1.body if hasattr(ms1.body, "qpos") else ms1.body[0]
    np.testing.assert_allclose(np.asarray(inner.qpos), np.asarray(s1.body.qpos), atol=1e-6)
    assert float(ms1.reward) == pytest.approx(float(s1.reward), abs=1e-6)
    np.testing.assert_allclose(np.asarray(ms1.obs)[:6], np.asarray(s1.obs), atol=1e-6)
    assert np.isfinite(float(s1.reward)) and float(s1.reward) > 0  # moving toward the goal


def test_bad_parameter_sets_and_options_are_refused():
    with pytest.raises(ValueError, match="unknown bicycle parameter set 'whipple'.*benchmark, randlov"):
        MJXBicycleBody("whipple")
    with pytest.raises(ValueError, match="substeps must be a positive integer, got 0"):
        MJXBicycleBody("randlov", substeps=0)
    with pytest.raises(ValueError, match="ls_iterations must be a positive integer, got 0"):
        MJXBicycleBody("randlov", ls_iterations=0)
    with pytest.raises(ValueError, match="unknown body 'mjx'; choose one of analytic, mjx-randlov, mjx-benchmark"):
        B.BicycleConfig(body="mjx")
    with pytest.raises(ValueError, match=r"between 0.01 s \(2 timesteps of 0.005 s.*got 0.005"):
        MJXBicycleBody("randlov", contact_timeconst=0.005)
    with pytest.raises(ValueError, match="the analytic body has no tyre contacts.*0.02"):
        B.BicycleConfig(body="analytic", contact_timeconst=0.02)
    with pytest.raises(ValueError, match="the analytic body rides at Randløv's 10 km/h.*3.0 m/s"):
        B.BicycleConfig(body="analytic", speed=3.0)
    with pytest.raises(ValueError, match=r"speed must be in \(0, 20\] m/s, got 25.0"):  # the body's own check
        B.make_env(B.BicycleConfig(body="mjx-benchmark", speed=25.0))


def test_the_contact_time_constant_reaches_the_tyres_and_a_checkpoint():
    """BicycleConfig.contact_timeconst builds a body whose tyre and ground contacts have it (and only
    such a body: the default stays the stiffest, 2 timesteps); the config survives a checkpoint's JSON."""
    cfg = B.BicycleConfig(body="mjx-randlov", contact_timeconst=0.02)
    soft, stiff = B.make_env(cfg).body, B.make_env(B.BicycleConfig(body="mjx-randlov")).body
    for body, want in ((soft, 0.02), (stiff, 0.01)):
        m = body.mj_model
        for geom in ("ground", "rear_wheel_tyre", "front_wheel_tyre"):
            assert m.geom_solref[m.geom(geom).id][0] == pytest.approx(want)
    assert soft.contact_timeconst == 0.02 and stiff.contact_timeconst == pytest.approx(0.01)
    assert B.BicycleConfig.from_json(cfg.to_json()) == cfg
    old = B.BicycleConfig(body="mjx-randlov").to_json()
    del old["contact_timeconst"]  # a checkpoint written before the option existed
    assert B.BicycleConfig.from_json(old).contact_timeconst is None


def test_the_speed_option_sets_the_drive_and_the_tasks_speed():
    """BicycleConfig.speed rides an MJX body at that speed: the drive holds it (the settled start and a
    second of riding move forward at it, not at the parameter set's 5 m/s), the task's progress ratio
    counts it, and the config survives a checkpoint's JSON (older ones, without it, keep the set's)."""
    cfg = B.BicycleConfig(body="mjx-benchmark", speed=2.78)
    env = B.make_env(cfg)
    assert env.body.speed == pytest.approx(2.78) and env.params.v == pytest.approx(2.78)
    assert B.make_env(B.BicycleConfig(body="mjx-benchmark")).params.v == pytest.approx(5.0)
    body = env.body
    s = body.init(R.initial_state(env.params))
    m, d = body.mj_model, mujoco.MjData(body.mj_model)
    d.qpos[:], d.qvel[:] = np.asarray(s.qpos), np.asarray(s.qvel)
    d.ctrl[body.ids["drive"]] = body.drive_ctrl
    for _ in range(100 * body.substeps):  # one second, on CPU MuJoCo with the body's own model
        mujoco.mj_step(m, d)
    ridden = np.hypot(*(d.qpos[:2] - np.asarray(s.qpos)[:2]))  # the rear frame's free joint, x and y
    assert ridden == pytest.approx(2.78, rel=0.01)
    assert B.BicycleConfig.from_json(cfg.to_json()) == cfg
    old = B.BicycleConfig(body="mjx-benchmark").to_json()
    del old["speed"]
    assert B.BicycleConfig.from_json(old).speed is None


# ---- the CLI ---------------------------------------------------------------------
def _cli(capsys, *argv):
    from mbptt_mjx.cli import main

    rc = main(["bicycle", *argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_simulate_prints_the_analytic_keys_for_an_mjx_body(capsys):
    """`simulate --body mjx-randlov` answers with the analytic model's JSON keys, from the same start,
    and the MJX bicycle under a steering torque steers left and falls to the right (as the analytic one);
    `--speed` rides it at that speed (here 3 m/s against the set's 10 km/h)."""
    import json

    rc, out, err = _cli(capsys, "simulate", "--body", "mjx-randlov", "--speed", "3", "--torque", "0.5", "--steps",
                        "60", "--json")
    assert rc == 0, err
    mj = json.loads(out)
    rc, out, _ = _cli(capsys, "simulate", "--body", "analytic", "--torque", "0.5", "--steps", "60", "--json")
    an = json.loads(out)
    assert set(mj) == set(an) and mj["body"] == "mjx-randlov"
    for k in ("omega", "theta", "x_f", "y_f", "x_b", "y_b", "psi"):
        assert len(mj[k]) == 61 and mj[k][0] == pytest.approx(an[k][0], abs=1e-5), k
    assert mj["theta"][30] > 0.05 and an["theta"][30] > 0.05  # steered left
    assert mj["omega"][-1] < -0.01 and an["omega"][-1] < -0.01  # leaning right
    rear_path = np.sum(np.hypot(np.diff(mj["x_b"]), np.diff(mj["y_b"])))
    assert rear_path == pytest.approx(0.6 * 3.0, rel=0.03)  # the drive held 3 m/s
    rc, _, err = _cli(capsys, "simulate", "--body", "mjx-randlov", "--wheelbase", "branch", "--steps", "5")
    assert rc == 2 and "--wheelbase branch is an option of the analytic body" in err
    assert mj["speed"] == 3.0 and an["speed"] == pytest.approx(10 / 3.6, rel=1e-3)
    rc, _, err = _cli(capsys, "simulate", "--body", "analytic", "--speed", "3", "--steps", "5")
    assert rc == 2 and "--speed 3: the analytic body rides at Randløv's 10 km/h" in err


def test_compare_json_and_plots(capsys, tmp_path):
    """`compare` rides both bodies through the three open-loop cases: every number is there, the two
    bodies start equal (zero path deviation at the start) and differ afterwards, and the plot is written."""
    import json

    run = tmp_path / "run"
    rc, _, err = _cli(capsys, "train", "--body", "analytic", "--iterations", "1", "--batch-size", "4", "--steps", "20",
                      "--val-episodes", "4", "--eval-every", "1", "--out", str(run), "--no-progress")
    assert rc == 0, err
    rc, out, err = _cli(capsys, "compare", "--steps", "60", "--checkpoint", str(run), "--controlled-steps", "40",
                        "--json", "--out", str(tmp_path))
    assert rc == 0, err
    res = json.loads(out)
    assert set(res["time_to_fall_s"]) == {"torque", "lean", "roll", "controller"}
    assert res["cases"]["controller"]["trained_on"] == "analytic" and res["cases"]["controller"]["steps"] == 40
    for case in ("torque", "lean", "roll", "controller"):
        assert set(res["time_to_fall_s"][case]) == {"analytic", "mujoco"}
        assert 0 < res["rms_roll_difference_rad"][case] < 0.5
        assert 0 <= res["max_path_deviation_m"][case] < 0.5
    assert res["cases"]["torque"]["torque"] == 0.1 and res["cases"]["roll"]["omega0"] == 0.02
    assert json.loads((tmp_path / "compare.json").read_text())["cases"] == res["cases"]
    assert (tmp_path / "compare.png").stat().st_size > 10_000


def test_compare_rides_a_controller_on_both_bodies_at_10_kmh():
    """compare's controlled ride: the checkpoint's task and actor on the analytic body without the MJX
    run's tyre contacts (it has none: that config used to raise after the open-loop rides) and on
    mjx-randlov with them; a run trained at another speed is refused, naming it (the analytic body
    rides at 10 km/h only)."""
    import dataclasses

    soft = B.BicycleConfig(body="mjx-randlov", contact_timeconst=0.02)
    cfgs = B.compare_configs(soft)
    assert cfgs["mujoco"] == soft
    assert cfgs["analytic"] == dataclasses.replace(soft, body="analytic", contact_timeconst=None)
    assert B.make_env(cfgs["analytic"]).body.name == "analytic"
    with pytest.raises(ValueError, match=r"trained at 3 m/s \(--speed\)"):
        B.compare_configs(dataclasses.replace(soft, speed=3.0))


def test_checkpoints_of_another_body_are_refused():
    """eval --body and compare name the body a checkpoint was trained on."""
    from mbptt_mjx.cli import CLIError
    from mbptt_mjx.commands.bicycle import rebuild

    meta = {"experiment": "bicycle", "config": B.BicycleConfig(body="mjx-benchmark").to_json()}
    with pytest.raises(CLIError, match="trained on the mjx-benchmark body, not on analytic or mjx-randlov"):
        rebuild(meta, expect_body=B.COMPARE_BODIES)
    meta = {"experiment": "bicycle", "config": B.BicycleConfig(body="analytic").to_json()}
    with pytest.raises(CLIError, match="trained on the analytic body, not on mjx-randlov"):
        rebuild(meta, expect_body="mjx-randlov")
