"""The analytic Randløv bicycle: properties that catch a wrong update order or sign.

The suite runs in float64 (tests/conftest.py).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from c_bicycle import c_step
from mbptt_mjx.bodies import randlov as phys

P = phys.BicycleParams()


FIELDS = ("omega", "omega_dot", "theta", "theta_dot", "xf", "yf", "xb", "yb", "psi")


@pytest.fixture(scope="module")
def jit_step():
    return jax.jit(lambda s, T, d: phys.step(P, s, T, d, wheelbase="branch"))


def test_step_matches_a_literal_transcription_of_the_original_code(jit_step):
    rng = np.random.default_rng(0)
    s = phys.initial_state(P, omega=0.02)
    ref = {f: float(getattr(s, f)) for f in FIELDS}
    for n in range(400):
        T, d = float(rng.uniform(-2, 2)), float(rng.uniform(-0.02, 0.02))
        s = jit_step(s, T, d)
        ref = c_step(ref, T, d)
        if abs(ref["omega"]) > 1.0:  # fallen far beyond the task: stop comparing
            break
    assert n > 100
    got = np.array([float(getattr(s, f)) for f in FIELDS])
    want = np.array([ref[f] for f in FIELDS])
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_zero_torque_conserves_theta_dot_next_plus_k_omega():
    traj = phys.simulate(P, phys.initial_state(P, omega=0.01), 0.0, 0.01, 300)
    q = np.asarray(traj.theta_dot[1:] + P.k_conserved * traj.omega[:-1])
    assert float(np.max(np.abs(traj.omega))) > 0.5  # the bike really moved (and the handlebar clipped)
    np.testing.assert_allclose(q, q[0], atol=1e-10)
    # the same quantity with the *same-step* omega (a wrong pairing) is not conserved
    q_wrong = np.asarray(traj.theta_dot + P.k_conserved * traj.omega)
    assert np.ptp(q_wrong) > 1e-3


def test_upright_is_unstable_with_a_positive_real_eigenvalue():
    ev = np.linalg.eigvals(np.asarray(phys.continuous_jacobian(P)))
    real = ev[np.abs(ev.imag) < 1e-9].real
    assert real.max() == pytest.approx(4.7115, abs=1e-3)

    # the discrete map of one step has a real eigenvalue > 1 too
    def f(x):
        s = phys.initial_state(P)._replace(omega=x[0], omega_dot=x[1], theta=x[2], theta_dot=x[3])
        n = phys.step(P, s, 0.0, 0.0)
        return jnp.stack([n.omega, n.omega_dot, n.theta, n.theta_dot])

    evd = np.linalg.eigvals(np.asarray(jax.jacfwd(f)(jnp.zeros(4))))
    assert np.max(evd[np.abs(evd.imag) < 1e-9].real) > 1.04


def test_lean_tips_the_bike_toward_the_lean():
    traj = phys.simulate(P, phys.initial_state(P), 0.0, 0.02, 40)
    assert float(traj.omega[-1]) > 0.005 and float(traj.omega_dot[-1]) > 0
    traj = phys.simulate(P, phys.initial_state(P), 0.0, -0.02, 40)
    assert float(traj.omega[-1]) < -0.005


def test_torque_steers_left_turns_left_and_tips_the_bike_outward():
    traj = phys.simulate(P, phys.initial_state(P), 1.0, 0.0, 30)
    assert float(traj.theta[-1]) > 0.1  # positive torque: handlebar to the left
    assert float(traj.omega[-1]) < -0.005  # centrifugal term tips it the other way
    assert float(traj.psi[-1]) > 0 and float(traj.xf[-1]) < 0  # heading turned counter-clockwise


def test_handlebar_clip_keeps_theta_dot():
    s = phys.initial_state(P, theta=1.39)._replace(theta_dot=jnp.asarray(5.0))
    n = phys.step(P, s, 0.0, 0.0)
    assert float(n.theta) == pytest.approx(phys.HANDLEBAR_LIMIT)
    assert float(n.theta_dot) > 4.0


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_handlebar_and_roll_clips_hold_at_both_ends(sign):
    """The handlebar stops at +-80 degrees and, with clip_omega, the roll at +-pi/2,
    on either side, keeping their rates (catches a clip with one bound dropped)."""
    s = phys.initial_state(P, theta=sign * 1.39, omega=sign * 1.56)
    s = s._replace(theta_dot=jnp.asarray(sign * 5.0), omega_dot=jnp.asarray(sign * 3.0))
    n = phys.step(P, s, 0.0, 0.0, clip_omega=True)
    assert float(n.theta) == pytest.approx(sign * phys.HANDLEBAR_LIMIT, abs=1e-12)
    assert float(n.omega) == pytest.approx(sign * math.pi / 2, abs=1e-12)
    assert sign * float(n.theta_dot) > 4.0 and sign * float(n.omega_dot) > 3.0
    free = phys.step(P, s, 0.0, 0.0)  # without clip_omega the roll goes on past pi/2
    assert sign * float(free.omega) > math.pi / 2 + 0.01


@pytest.mark.parametrize("chord", phys.CHORD_MODES)
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_step_longer_than_the_turning_circle_saturates_the_chord(chord, sign):
    """v dt beyond the turning circle's diameter (here 3 m in one step) makes the
    chord's arcsin argument exceed 1; like the code's `temp > 1` branch the chord
    stops at a quarter turn, so every tyre coordinate stays finite (catches the
    clamp's bounds loosened or dropped, which give NaN)."""
    fast = P._replace(v=300.0)
    s = phys.initial_state(fast, theta=sign * 1.0)
    n = phys.step(fast, s, 0.0, 0.0, chord=chord)
    assert all(np.isfinite(float(x)) for x in n)
    vdt = 3.0  # front tyre: heading psi + new theta + a quarter turn in the turn's direction
    turn = sign * math.pi / 2 if chord == "smooth" else math.copysign(math.pi / 2, float(s.psi + n.theta))
    a_f = float(s.psi + n.theta) + turn
    assert float(n.xf) == pytest.approx(float(s.xf) - vdt * math.sin(a_f), abs=1e-9)
    assert float(n.yf) == pytest.approx(float(s.yf) + vdt * math.cos(a_f), abs=1e-9)


def test_branch_wheelbase_corrects_only_a_drift_of_more_than_a_centimetre():
    """wheelbase="branch" is the code's `if |dist - l| > 0.01`: a drift of exactly
    0.01 m is left alone, a larger one pulled back (catches `>` made `>=`). A
    standing bike (v = 0) with a 1 cm wheelbase makes the drift exact in floats."""
    tiny = P._replace(l=0.01, v=0.0)
    for drift, corrected in ((0.01, False), (0.02, True)):
        s = phys.initial_state(tiny, front=(0.0, 0.01 + drift))
        n = phys.step(tiny, s, 0.0, 0.0, wheelbase="branch")
        dist = math.hypot(float(n.xf - n.xb), float(n.yf - n.yb))
        assert dist == pytest.approx(0.01 if corrected else 0.01 + drift, abs=1e-15)


def test_where_free_forms_equal_the_sign_and_radius_forms_and_are_smooth_at_zero():
    p = P
    for th in (-1.2, -0.3, -1e-4, 1e-4, 0.2, 1.3):
        rf, rb = p.l / abs(math.sin(th)), p.l / abs(math.tan(th))
        rcm = math.sqrt((p.l - p.c) ** 2 + p.l**2 / math.tan(th) ** 2)
        s = phys.initial_state(p, theta=th)
        got, _ = phys.accelerations(p, s, 0.0, 0.0)
        want = -(p.v**2 * math.copysign(1, th) * (p.m_d * p.r * (1 / rf + 1 / rb) + p.mass * p.h / rcm)) / p.i_bc
        assert float(got) == pytest.approx(want, rel=1e-12)
    g = jax.grad(lambda th: phys.accelerations(p, phys.initial_state(p)._replace(theta=th), 0.0, 0.0)[0])(0.0)
    lin = -p.v**2 * (2 * p.m_d * p.r / p.l + p.mass * p.h / p.l) / p.i_bc
    assert float(g) == pytest.approx(lin, rel=1e-12)


def test_wheelbase_always_stays_exact_and_heading_matches_tyres():
    traj = phys.simulate(P, phys.initial_state(P), 0.3, 0.0, 200)
    dist = np.hypot(traj.xf - traj.xb, traj.yf - traj.yb)
    np.testing.assert_allclose(dist, P.l, atol=1e-12)
    np.testing.assert_allclose(np.asarray(traj.psi), np.arctan2(traj.xb - traj.xf, traj.yf - traj.yb))


def test_goal_angle_sign_convention():
    s = phys.initial_state(P)  # front (0, l), heading +y
    assert float(phys.goal_angle(s, jnp.array([0.0, 30.0]))) == pytest.approx(0.0)
    assert float(phys.goal_angle(s, jnp.array([-30.0, P.l]))) == pytest.approx(-math.pi / 2)  # left
    assert float(phys.goal_angle(s, jnp.array([30.0, P.l]))) == pytest.approx(math.pi / 2)  # right
    assert abs(float(phys.goal_angle(s, jnp.array([0.0, -30.0])))) == pytest.approx(math.pi)


def test_simulate_rejects_bad_input():
    with pytest.raises(ValueError, match="steps must be a positive integer"):
        phys.simulate(P, phys.initial_state(P), 0.0, 0.0, 0)
    with pytest.raises(ValueError, match="not finite in omega"):
        phys.simulate(P, phys.initial_state(P, omega=float("nan")), 0.0, 0.0, 10)
    with pytest.raises(ValueError, match="unknown wheelbase mode 'sometimes'; choose one of always, branch"):
        phys.step(P, phys.initial_state(P), 0.0, 0.0, wheelbase="sometimes")
    # catches a chord-mode check that raises without naming the bad value and the allowed ones
    with pytest.raises(ValueError, match="unknown chord mode 'exact'; choose one of original, smooth"):
        phys.step(P, phys.initial_state(P), 0.0, 0.0, chord="exact")


def test_fallen_at_counts_steps_from_one():
    assert phys.fallen_at([0.0, 0.1, 0.3, 0.5]) == 2
    assert phys.fallen_at([0.0, 0.1]) is None
