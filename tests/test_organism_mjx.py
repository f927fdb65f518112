"""The MJX organism body: model invariants, agreement with the thesis's kinematics,
finite-difference gradients through `mjx.step`, and a short training run.

Runs in float64 (tests/conftest.py). Compilation dominates the run time, so
the default body is module-scoped, every check is jitted, horizons are short.
"""

import re

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree
from mujoco import mjx

from mbptt_mjx.learn.rollout import episode_return, rollout
from mbptt_mjx.learn.fit import fit
from mbptt_mjx.learn.train import TrainConfig, make_train
from mbptt_mjx.bodies.point_mass import PointMassBody
from mbptt_mjx.tasks.organism import OrganismEnv, OrganismTaskConfig
from mbptt_mjx.bodies.point_mass_mjx import MODEL_PATH, MJXPointMassBody, scene_model
from mbptt_mjx.experiments.organism import OrganismConfig, make_body, make_env
from mbptt_mjx.policy import ActorConfig, apply_actor, init_actor

# Stiff drive: the velocity lags the command by the time constant m/kv = 0.01 s,
# so positions trail the analytic ones by at most (m/kv) * |dv| <= 0.01 * 0.4 m.
STIFF_TOL = 5e-3
HORIZON = 30


@pytest.fixture(scope="module")
def stiff():
    return MJXPointMassBody()


@pytest.fixture(scope="module")
def actions():
    # Large, sign-changing actions: full speed, frequent reversals (worst case for the lag).
    return 3.0 * jax.random.normal(jax.random.key(1), (4, HORIZON, 2))


def _positions(body, p0, actions):
    """(B, T, 2) positions after each control step under open-loop actions."""

    def one(p, acts):
        def f(s, a):
            s = body.step(s, a)
            return s, body.position(s)

        return jax.lax.scan(f, body.init(p), acts)[1]

    return jax.jit(jax.vmap(one))(p0, actions)


def test_model_is_named_contact_free_and_uses_jax_impl(stiff):
    m = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    assert [m.joint(i).name for i in range(m.njnt)] == ["x", "y"]
    assert [m.actuator(i).name for i in range(m.nu)] == ["vx", "vy"]
    assert all(m.geom(i).name for i in range(m.ngeom))
    assert {"food", "trail0", "floor"} <= {m.geom(i).name for i in range(m.ngeom)}
    assert not m.geom_contype.any() and not m.geom_conaffinity.any()
    assert m.actuator_ctrllimited.all()
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER  # joint damping taken implicitly
    assert (m.dof_damping == m.actuator_gainprm[:, 0]).all()  # drag kv = gain kv: ctrl is the terminal speed
    assert m.opt.timestep * m.numeric("substeps").data[0] == pytest.approx(m.numeric("control_period").data[0])
    assert stiff.model.impl == mjx.Impl.JAX
    d = jax.jit(mjx.step)(stiff.model, mjx.make_data(stiff.model))
    assert d._impl.efc_J.shape[0] == 0  # no constraint rows: the solver is skipped
    assert int(d._impl.ncon) == 0


def test_the_step_and_its_gradient_call_no_linear_algebra_library(stiff):
    # jacobian="sparse": MJX factorises the mass matrix (and the implicit damping's M + h D) with its own
    # elementwise LDL instead of Cholesky custom calls (LAPACK here, cuSOLVER/cuBLAS on a GPU), which XLA
    # cannot fuse with the rest of the step (docs/mjx_organism.md, "The mass matrix through MJX's sparse path")
    m = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    assert m.opt.jacobian == mujoco.mjtJacobian.mjJAC_SPARSE
    state = stiff.init(jnp.array([0.3, -0.2]))

    def loss(action):
        s = stiff.step(state, action)
        return jnp.sum(s.qpos ** 2) + jnp.sum(s.qvel ** 2)

    hlo = jax.jit(jax.value_and_grad(loss)).lower(jnp.array([0.5, -1.0])).compile().as_text()
    targets = re.findall(r'custom_call_target="([^"]+)"', hlo)
    # the dense path's calls: LAPACK's spotrf/strsm here (cuSOLVER's potrf and cuBLAS's trsm on a GPU)
    assert not [t for t in targets if re.search(r"lapack|potrf|trsm|solver|cublas", t, re.I)], targets


def test_scene_model_places_food_and_trail_without_touching_the_physics(stiff):
    m = scene_model(stiff.mj_model, (1.5, -2.0), np.arange(20.0).reshape(10, 2))
    np.testing.assert_allclose(m.geom_pos[m.geom("food").id, :2], (1.5, -2.0))
    np.testing.assert_allclose(m.geom_pos[m.geom("trail7").id, :2], (18.0, 19.0))  # the latest position
    np.testing.assert_allclose(m.geom_pos[m.geom("trail0").id, :2], (4.0, 5.0))
    assert stiff.mj_model.geom_pos[stiff.mj_model.geom("food").id, 0] == 0.0


def test_make_body_builds_the_default_stiff_body():
    b = make_body("mjx")
    assert isinstance(b, MJXPointMassBody) and b.name == "mjx" and b.action_size == 2
    assert b.time_constant == pytest.approx(0.01)
    env = make_env(OrganismConfig(body="mjx"))
    s = env.reset(jax.random.key(0))
    assert np.all(np.isfinite(np.asarray(s.obs)))


def test_stiff_rollout_follows_analytic_kinematics(stiff, actions):
    p0 = jax.random.uniform(jax.random.key(2), (4, 2), minval=-4, maxval=4)
    p_mjx = _positions(stiff, p0, actions)
    p_ana = _positions(PointMassBody(), p0, actions)
    err = float(jnp.max(jnp.abs(p_mjx - p_ana)))
    assert err < STIFF_TOL
    assert float(jnp.max(jnp.abs(p_ana[:, -1] - p0))) > 1.0  # it did move (not a vacuous match)
    # A soft drive (time constant 0.5 s) lags and overshoots: clearly different.
    p_soft = _positions(MJXPointMassBody.soft(), p0, actions)
    assert float(jnp.max(jnp.abs(p_soft - p_ana))) > 10 * STIFF_TOL


def test_one_substep_matches_the_resolved_dynamics(stiff, actions):
    # The default takes one 1 s physics step per control step, far longer than the
    # 0.01 s time constant. Against the same body resolved by 200 substeps (the
    # continuous dynamics to ~1e-12) it stays within 1e-4 m (measured 3.9e-5), 50x
    # below the physical lag that separates both from the analytic kinematics.
    assert stiff.substeps == 1
    p0 = jax.random.uniform(jax.random.key(2), (4, 2), minval=-4, maxval=4)
    p_one = _positions(stiff, p0, actions)
    p_fine = _positions(MJXPointMassBody(substeps=200), p0, actions)
    assert float(jnp.max(jnp.abs(p_one - p_fine))) < 1e-4
    assert float(jnp.max(jnp.abs(p_fine - _positions(PointMassBody(), p0, actions)))) > 1e-3
    # implicitfast also takes the damping implicitly: the same step.
    np.testing.assert_allclose(_positions(MJXPointMassBody(integrator="implicitfast"), p0, actions), p_one, atol=1e-12)


def test_bad_body_settings_are_refused(tmp_path):
    with pytest.raises(ValueError, match="kv must be positive, got -1"):
        MJXPointMassBody(kv=-1.0)
    with pytest.raises(ValueError, match="substeps must be a positive integer, got 0"):
        MJXPointMassBody(substeps=0)
    with pytest.raises(ValueError, match="unknown integrator 'verlet'; choose one of euler, implicitfast, rk4"):
        MJXPointMassBody(integrator="verlet")
    with pytest.raises(ValueError, match="rk4 integrates the drag explicitly .* = 100 "):
        MJXPointMassBody(integrator="rk4")
    assert MJXPointMassBody(integrator="rk4", substeps=50).integrator == "rk4"  # kv h / m = 2: stable
    path = tmp_path / "drag.xml"
    path.write_text(MODEL_PATH.read_text().replace('<joint name="y" class="drive" axis="0 1 0"/>',
                                                   '<joint name="y" class="drive" axis="0 1 0" damping="50"/>'))
    with pytest.raises(ValueError, match=r"joint damping \[100.0, 50.0\] must all be equal"):
        MJXPointMassBody(model_path=path)


def test_soft_drive_reaches_commanded_speed_only_asymptotically():
    soft = MJXPointMassBody.soft()
    a = jnp.tile(jnp.array([[10.0, 0.0]]), (8, 1))  # full speed along x
    p = _positions(soft, jnp.zeros((1, 2)), a[None])[0, :, 0]
    step = np.diff(np.concatenate([[0.0], np.asarray(p)]))
    v = float(soft.command(a[0])[0])
    tau = soft.time_constant
    # first control period: v (T - tau (1 - e^{-T/tau})), then ~v per step
    assert step[0] == pytest.approx(v * (1 - tau * (1 - np.exp(-1 / tau))), rel=0.05)
    assert step[-1] == pytest.approx(v, rel=1e-3)
    # Only the time constant m / kv matters: twice the mass on twice the gain moves alike.
    heavy = MJXPointMassBody.soft(kv=4.0, mass=2.0)
    assert heavy.time_constant == tau
    np.testing.assert_allclose(_positions(heavy, jnp.zeros((1, 2)), a[None])[0, :, 0], p, atol=1e-9)


def test_translation_invariant_step_equals_the_full_step(stiff, actions):
    full = MJXPointMassBody(translation_invariant=False)
    p0, acts = jnp.array([[1.0, -2.0]]), actions[:1, :10]

    def ret(body):  # return along the food-density field, as a function of (start, action scale)
        def f(p, w):
            return jnp.sum(jnp.exp(-jnp.sum(_positions(body, p, w * acts) ** 2, -1) / 8))

        return jax.jit(jax.value_and_grad(f, argnums=(0, 1)))(p0, 0.3)

    (r_ti, g_ti), (r_full, g_full) = ret(stiff), ret(full)
    assert float(r_ti) == pytest.approx(float(r_full), rel=1e-12)
    for a, b in zip(g_ti, g_full):
        np.testing.assert_allclose(a, b, rtol=1e-10)


def test_translation_invariance_is_refused_for_position_dependent_dynamics(tmp_path):
    xml = MODEL_PATH.read_text().replace('<joint name="x" class="drive" axis="1 0 0"/>',
                                         '<joint name="x" class="drive" axis="1 0 0" stiffness="1"/>')
    path = tmp_path / "spring.xml"
    path.write_text(xml)
    with pytest.raises(ValueError, match="stiffness"):
        MJXPointMassBody(model_path=path, translation_invariant=True)
    assert not MJXPointMassBody(model_path=path).translation_invariant  # the default falls back to the full step
    assert MJXPointMassBody().translation_invariant


def test_gradient_through_mjx_rollout_matches_finite_differences(stiff):
    assert jnp.zeros(()).dtype == jnp.float64, "run under tests/conftest.py (jax_enable_x64)"
    env = OrganismEnv(stiff, OrganismTaskConfig(task="poe", horizon=12, sees_xy=True))
    actor = ActorConfig(hidden=(8,))
    params = init_actor(jax.random.key(3), actor, env.obs_size, env.action_size)
    states = jax.vmap(env.reset)(jax.random.split(jax.random.key(4), 3))
    policy = lambda p, o: apply_actor(actor, p, o)

    flat, unravel = ravel_pytree(params)

    @jax.jit
    def mean_return(x):
        _, traj = jax.vmap(lambda s: rollout(env, policy, unravel(x), s, env.horizon))(states)
        return jnp.mean(episode_return(traj))

    g = jax.jit(jax.grad(mean_return))(flat)
    assert bool(jnp.all(jnp.isfinite(g))) and float(jnp.linalg.norm(g)) > 1e-3
    for i, key in enumerate(jax.random.split(jax.random.key(5), 3)):
        u = jax.random.normal(key, flat.shape)
        u = u / jnp.linalg.norm(u)
        eps = 1e-5
        fd = (mean_return(flat + eps * u) - mean_return(flat - eps * u)) / (2 * eps)
        assert float(g @ u) == pytest.approx(float(fd), rel=1e-5, abs=1e-8)


def test_gradient_at_zero_action_is_finite(stiff):
    # |a| = 0 is where a plain norm has no derivative; the body must stay finite there.
    def dist(a):
        s = stiff.step(stiff.init(jnp.array([0.5, 0.5])), a)
        return jnp.sum(stiff.position(s) ** 2)

    g = jax.jit(jax.grad(dist))(jnp.zeros(2))
    assert bool(jnp.all(jnp.isfinite(g)))


def test_short_mjx_training_raises_validation_reward():
    cfg = OrganismConfig(body="mjx", task=OrganismTaskConfig(task="fixed"), memory="none")
    trainer = make_train(make_env(cfg), cfg.actor,
                      TrainConfig(iterations=200, batch_size=20, lr=0.01, eval_every=200, val_episodes=200))
    before, _ = trainer.validate(trainer.init([0]).params)
    _, hist = fit(trainer, [0], progress=False)
    after = hist.validation_reward[-1][0]
    # Random actor: about 7; walking straight to the food: about 25 (bound 25.2).
    assert after > before[0] + 10.0
    assert after > 23.0
