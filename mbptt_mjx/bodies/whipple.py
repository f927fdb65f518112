"""The Whipple benchmark bicycle's linear model (Meijaard, Papadopoulos, Ruina & Schwab 2007).

Linearised about upright straight rolling at speed v, roll phi and steer delta
(the paper's eq. 2.1; benchmark axes: x forward, y right, z down, origin at the
rear contact)::

    M q'' + v C1 q' + (g K0 + v^2 K2) q = f,   q = (phi, delta)

M, C1, K0 and K2 are computed here from a parameter set with the formulas of
the paper's appendix A (they are not typed in); :data:`BENCHMARK` holds the
paper's table 1. numpy and scipy only.

Eigenvalues against speed come from the first-order form
``x = (phi, delta, phi', delta')``; the weave speed is where the real part of the
oscillatory (weave) pair crosses zero going stable, the capsize speed where the
real capsize eigenvalue crosses zero going unstable. Both are root-found on the
largest real part of all four eigenvalues (a sign change of a continuous
function of v).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np


@dataclass(frozen=True)
class WhippleParams:
    """The benchmark's parameters (SI units, the paper's table 1 names and axes: z down)."""

    w: float = 1.02  # wheelbase
    c: float = 0.08  # trail
    lam: float = math.pi / 10  # steer axis tilt from vertical
    g: float = 9.81
    # rear wheel R
    rR: float = 0.3
    mR: float = 2.0
    IRxx: float = 0.0603
    IRyy: float = 0.12
    # rear body and frame with the rider B
    xB: float = 0.3
    zB: float = -0.9
    mB: float = 85.0
    IBxx: float = 9.2
    IByy: float = 11.0
    IBzz: float = 2.8
    IBxz: float = 2.4
    # front frame: fork and handlebar H
    xH: float = 0.9
    zH: float = -0.7
    mH: float = 4.0
    IHxx: float = 0.05892
    IHyy: float = 0.06
    IHzz: float = 0.00708
    IHxz: float = -0.00756
    # front wheel F
    rF: float = 0.35
    mF: float = 3.0
    IFxx: float = 0.1405
    IFyy: float = 0.28

    def replace(self, **changes) -> "WhippleParams":
        return replace(self, **changes)

    def to_dict(self) -> dict:
        return asdict(self)


BENCHMARK = WhippleParams()  # the paper's table 1

# The paper's published speeds (section 4; 2007, Proc. R. Soc. A 463, p. 1965).
PUBLISHED_WEAVE_SPEED = 4.292382
PUBLISHED_CAPSIZE_SPEED = 6.024262
# The same to the 14 decimals of the paper's table 2.
TABLE_WEAVE_SPEED = 4.29238253634111
TABLE_CAPSIZE_SPEED = 6.02426201538837

# The paper's table 2: the benchmark's eigenvalues at 0 to 10 m/s, to its 14 decimals (as reprinted, digit for
# digit alike, in the tests of three independent public implementations; docs/bicycle_mjx.md). At rest four real
# ones (the two falling modes, each +-); from 1 m/s the weave pair (its real part, its imaginary part:
# the conjugates are implied), capsize and castering.
_WEAVE = {1: (3.52696170990070, 0.80774027519930), 2: (2.68234517512745, 1.68066296590675),
          3: (1.70675605663975, 2.31582447384325), 4: (0.41325331521125, 3.07910818603206),
          5: (-0.77534188219585, 4.46486771378823), 6: (-1.52644486584142, 5.87673060598709),
          7: (-2.13875644258362, 7.19525913329805), 8: (-2.69348683581097, 8.46037971396931),
          9: (-3.21675402252485, 9.69377351531791), 10: (-3.72016840437287, 10.90681139476287)}
_CAPSIZE_CASTERING = {1: (-3.13423125066578, -7.11008014637442), 2: (-3.07158645641514, -8.67387984831735),
                      3: (-2.63366137253667, -10.35101467245920), 4: (-1.42944427361326, -12.15861426576447),
                      5: (-0.32286642900409, -14.07838969279822), 6: (-0.00406690076970, -16.08537123098026),
                      7: (0.10268170574766, -18.15788466125262), 8: (0.14327879765713, -20.27940894394569),
                      9: (0.15790184030917, -22.43788559040858), 10: (0.16105338653172, -24.62459635017404)}
PUBLISHED_EIGENVALUES: dict[float, tuple[complex, ...]] = {
    0.0: (5.53094371765393, 3.13164324790656, -3.13164324790656, -5.53094371765393),
    **{float(v): (complex(*_WEAVE[v]), complex(_WEAVE[v][0], -_WEAVE[v][1]), *_CAPSIZE_CASTERING[v]) for v in _WEAVE},
}


@dataclass(frozen=True)
class WhippleMatrices:
    M: np.ndarray
    C1: np.ndarray
    K0: np.ndarray
    K2: np.ndarray
    g: float


def matrices(p: WhippleParams = BENCHMARK) -> WhippleMatrices:
    """M, C1, K0, K2 from the parameters (the paper's appendix A, eqs A 1-A 24)."""
    sl, cl = math.sin(p.lam), math.cos(p.lam)
    # the whole bicycle T
    mT = p.mR + p.mB + p.mH + p.mF
    xT = (p.xB * p.mB + p.xH * p.mH + p.w * p.mF) / mT
    zT = (-p.rR * p.mR + p.zB * p.mB + p.zH * p.mH - p.rF * p.mF) / mT
    IRzz, IFzz = p.IRxx, p.IFxx  # the wheels are axisymmetric
    ITxx = (p.IRxx + p.IBxx + p.IHxx + p.IFxx + p.mR * p.rR ** 2 + p.mB * p.zB ** 2
            + p.mH * p.zH ** 2 + p.mF * p.rF ** 2)
    ITxz = p.IBxz + p.IHxz - p.mB * p.xB * p.zB - p.mH * p.xH * p.zH + p.mF * p.w * p.rF
    ITzz = IRzz + p.IBzz + p.IHzz + IFzz + p.mB * p.xB ** 2 + p.mH * p.xH ** 2 + p.mF * p.w ** 2
    # the front assembly A (fork, handlebar and front wheel)
    mA = p.mH + p.mF
    xA = (p.xH * p.mH + p.w * p.mF) / mA
    zA = (p.zH * p.mH - p.rF * p.mF) / mA
    IAxx = p.IHxx + p.IFxx + p.mH * (p.zH - zA) ** 2 + p.mF * (p.rF + zA) ** 2
    IAxz = p.IHxz - p.mH * (p.xH - xA) * (p.zH - zA) + p.mF * (p.w - xA) * (p.rF + zA)
    IAzz = p.IHzz + IFzz + p.mH * (p.xH - xA) ** 2 + p.mF * (p.w - xA) ** 2
    uA = (xA - p.w - p.c) * cl - zA * sl  # distance of A's centre ahead of the steer axis
    IAll = mA * uA ** 2 + IAxx * sl ** 2 + 2 * IAxz * sl * cl + IAzz * cl ** 2
    IAlx = -mA * uA * zA + IAxx * sl + IAxz * cl
    IAlz = mA * uA * xA + IAxz * sl + IAzz * cl
    mu = p.c / p.w * cl
    SR, SF = p.IRyy / p.rR, p.IFyy / p.rF  # gyrostatic coefficients
    ST = SR + SF
    SA = mA * uA + mu * mT * xT
    M = np.array([[ITxx, IAlx + mu * ITxz],
                  [IAlx + mu * ITxz, IAll + 2 * mu * IAlz + mu ** 2 * ITzz]])
    K0 = np.array([[mT * zT, -SA], [-SA, -SA * sl]])
    K2 = np.array([[0.0, (ST - mT * zT) / p.w * cl], [0.0, (SA + SF * sl) / p.w * cl]])
    C1 = np.array([[0.0, mu * ST + SF * cl + ITxz / p.w * cl - mu * mT * zT],
                   [-(mu * ST + SF * cl), IAlz / p.w * cl + mu * (SA + ITzz / p.w * cl)]])
    return WhippleMatrices(M=M, C1=C1, K0=K0, K2=K2, g=p.g)


def state_matrix(v: float, mats: WhippleMatrices | None = None) -> np.ndarray:
    """A of x' = A x, x = (phi, delta, phi', delta'), at forward speed v."""
    m = mats if mats is not None else matrices()
    Minv = np.linalg.inv(m.M)
    K = m.g * m.K0 + v ** 2 * m.K2
    return np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ K, -v * Minv @ m.C1]])


def eigenvalues(v: float, mats: WhippleMatrices | None = None) -> np.ndarray:
    """The four eigenvalues at speed v, sorted by real part (largest first), then imaginary part."""
    ev = np.linalg.eigvals(state_matrix(v, mats))
    return np.array(sorted(ev, key=lambda z: (-z.real, -z.imag)))


def max_real_part(v: float, mats: WhippleMatrices | None = None) -> float:
    return float(np.max(eigenvalues(v, mats).real))


def stability_speeds(speeds, max_real, *, refine=None) -> tuple[float | None, float | None]:
    """Weave and capsize speeds from the largest real part sampled at increasing `speeds`.

    The weave speed is the first crossing from unstable to stable (positive to
    negative), the capsize speed the first later crossing back to unstable;
    None where there is none. Linear interpolation between the samples, or
    `refine(lo, hi)` (a root finder on the bracket) when given.
    """
    s = np.asarray(speeds, float)
    r = np.asarray(max_real, float)
    weave = capsize = None
    for i in range(len(s) - 1):
        if weave is None and r[i] > 0 >= r[i + 1]:
            weave = refine(s[i], s[i + 1]) if refine else _interp(s[i], s[i + 1], r[i], r[i + 1])
        elif weave is not None and r[i] < 0 <= r[i + 1]:
            capsize = refine(s[i], s[i + 1]) if refine else _interp(s[i], s[i + 1], r[i], r[i + 1])
            break
    return weave, capsize


def _interp(s0, s1, r0, r1) -> float:
    return float(s0 + (s1 - s0) * r0 / (r0 - r1))


def critical_speeds(p: WhippleParams = BENCHMARK, vmax: float = 10.0) -> tuple[float | None, float | None]:
    """The weave and capsize speeds (m/s) of the linear model, root-found with brentq to 1e-12."""
    from scipy.optimize import brentq

    mats = matrices(p)
    f = lambda v: max_real_part(v, mats)  # noqa: E731
    speeds = np.linspace(0.01, vmax, 1000)
    return stability_speeds(speeds, [f(v) for v in speeds],
                            refine=lambda a, b: float(brentq(f, a, b, xtol=1e-12)))


def eigenvalue_table(speeds, p: WhippleParams = BENCHMARK) -> dict[str, list[list[float]]]:
    """{"5.0": [[re, im], ...]} for each speed (one decimal in the key)."""
    mats = matrices(p)
    return {f"{v:.1f}": [[float(z.real), float(z.imag)] for z in eigenvalues(v, mats)] for v in speeds}
