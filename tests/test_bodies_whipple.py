"""The Whipple benchmark's linear model (bodies/whipple.py) against the paper (Meijaard et al. 2007)."""

import math

import numpy as np
import pytest

from mbptt_mjx.bodies import whipple

# The paper's matrices at the benchmark parameters (its table 2), as quoted in issue 13's brief: the
# paper itself was not at hand to re-read. bicycleparameters 1.5.2 (benchmark_par_to_canonical, an
# independent implementation of appendix A) gives matrices equal to ours to 0.0.
PUBLISHED = {
    "M": [[80.81722, 2.31941332208709], [2.31941332208709, 0.29784188199686]],
    "C1": [[0.0, 33.86641391492494], [-0.85035641456978, 1.68540397397560]],
    "K0": [[-80.95, -2.59951685249872], [-2.59951685249872, -0.80329488458618]],
    "K2": [[0.0, 76.59734589573222], [0.0, 2.65431523794604]],
}


@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_matrices_computed_from_the_parameters_match_the_published_ones(name):
    got = getattr(whipple.matrices(), name)
    np.testing.assert_allclose(got, PUBLISHED[name], rtol=1e-12, atol=1e-12)


def test_weave_and_capsize_speeds_match_the_published_ones():
    weave, capsize = whipple.critical_speeds()
    assert abs(weave - whipple.PUBLISHED_WEAVE_SPEED) < 1e-3 and abs(capsize - whipple.PUBLISHED_CAPSIZE_SPEED) < 1e-3
    # tighter than the target: the paper prints 6 decimals (4.2923825 rounds either way)
    assert abs(weave - 4.2923825) < 1e-6 and abs(capsize - 6.024262) < 1e-6
    # stable in between, unstable just outside
    assert whipple.max_real_part(5.0) < 0 < whipple.max_real_part(weave - 0.01)
    assert whipple.max_real_part(capsize + 0.01) > 0


@pytest.mark.parametrize("v", sorted(whipple.PUBLISHED_EIGENVALUES))
def test_eigenvalues_match_the_papers_table_at_every_speed(v):
    """The paper's table 2 at 0, 1, ..., 10 m/s (14 decimals): every eigenvalue to 1e-11, matched
    as sets (sorted by real, then imaginary part), and the critical speeds to its 14 decimals."""
    key = lambda z: (round(z.real, 9), z.imag)  # noqa: E731
    got = sorted(whipple.eigenvalues(v), key=key)
    want = sorted(whipple.PUBLISHED_EIGENVALUES[v], key=key)
    np.testing.assert_allclose(np.array(got), np.array(want), rtol=0, atol=1e-11)
    weave, capsize = whipple.critical_speeds()
    assert abs(weave - whipple.TABLE_WEAVE_SPEED) < 1e-11 and abs(capsize - whipple.TABLE_CAPSIZE_SPEED) < 1e-11


def _published_system(v):
    M, C1, K0, K2 = (np.array(PUBLISHED[k]) for k in ("M", "C1", "K0", "K2"))
    mats = whipple.WhippleMatrices(M=M, C1=C1, K0=K0, K2=K2, g=9.81)
    return whipple.eigenvalues(v, mats)


@pytest.mark.parametrize("v", [0.0, 1.0, 2.5, 5.0, 7.5, 10.0])
def test_eigenvalues_equal_those_of_the_published_matrices(v):
    np.testing.assert_allclose(whipple.eigenvalues(v), _published_system(v), rtol=1e-10, atol=1e-10)


def test_eigenvalues_at_5_and_0_m_s():
    """At 5 m/s: capsize, the weave pair, castering. These are the eigenvalues of the published matrices
    (the test above); -0.775557 +- 4.46562i, quoted for the weave in the brief of issue 13, is not
    what those matrices give and could not be traced to the paper."""
    ev = whipple.eigenvalues(5.0)
    np.testing.assert_allclose(ev, [-0.322866, -0.775342 + 4.464868j, -0.775342 - 4.464868j, -14.078390], atol=2e-6)
    # at rest: two real pairs +-sqrt of the gravity-only problem (an inverted double pendulum)
    ev0 = whipple.eigenvalues(0.0)
    np.testing.assert_allclose(ev0, [5.530944, 3.131643, -3.131643, -5.530944], atol=2e-6)
    lam2 = np.linalg.eigvals(-np.linalg.solve(whipple.matrices().M, 9.81 * whipple.matrices().K0))
    np.testing.assert_allclose(sorted(np.sqrt(lam2.real)), [3.131643, 5.530944], atol=2e-6)


def test_the_eigenvalue_table_keys_and_pairs():
    t = whipple.eigenvalue_table([0.5, 5.0, 10.0])
    assert list(t) == ["0.5", "5.0", "10.0"]
    assert all(len(v) == 4 and all(len(z) == 2 for z in v) for v in t.values())
    assert t["5.0"][1] == pytest.approx([-0.775342, 4.464868], abs=2e-6)


def test_stability_speeds_finds_the_first_stable_window():
    s = np.linspace(0, 10, 101)
    r = np.interp(s, [0, 4.2, 5, 6.1, 10], [1, 0, -1, 0, 1]) + 0.01  # roots at 4.208 and 6.089
    w, c = whipple.stability_speeds(s, r)
    assert w == pytest.approx(4.208) and c == pytest.approx(6.089)
    assert whipple.stability_speeds(s, np.ones_like(s)) == (None, None)
    assert whipple.stability_speeds(s, np.interp(s, [0, 3, 10], [1, 0, -1])) == (pytest.approx(3.0), None)


def test_no_trail_and_a_vertical_fork_is_never_self_stable():
    """Randløv's geometry (no trail, vertical steer axis) on the benchmark's masses: no stable window."""
    p = whipple.BENCHMARK.replace(c=0.0, lam=0.0)
    assert whipple.critical_speeds(p) == (None, None)
    assert min(whipple.max_real_part(v, whipple.matrices(p)) for v in np.linspace(0.5, 10, 20)) > 0


def test_the_parameters_change_the_matrices():
    p = whipple.BENCHMARK.replace(c=0.1)
    assert not np.allclose(whipple.matrices(p).C1, whipple.matrices().C1)
    assert math.isclose(whipple.BENCHMARK.lam, math.pi / 10)
