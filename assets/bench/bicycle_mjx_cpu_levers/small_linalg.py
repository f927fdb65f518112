"""Cholesky factorisation and solves of small dense matrices written out entry by entry in jax.numpy,
so that XLA fuses them (no LAPACK / cuSOLVER custom call), and a shim that makes MJX use them."""
import types

import jax
import jax.numpy as jnp


def _lower_entries(a):
    """L[i][j] (i >= j) of the Cholesky factor of a (..., n, n), as a list of lists of (...) arrays."""
    n = a.shape[-1]
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        s = a[..., j, j]
        for k in range(j):
            s = s - L[j][k] * L[j][k]
        d = jnp.sqrt(s)
        L[j][j] = d
        inv = 1.0 / d
        for i in range(j + 1, n):
            t = a[..., i, j]
            for k in range(j):
                t = t - L[i][k] * L[j][k]
            L[i][j] = t * inv
    return L


def cho_factor(a, lower=False, overwrite_a=False, check_finite=True):
    """jax.scipy.linalg.cho_factor's contract: (c, lower), c's `lower` (or upper) triangle the factor."""
    a = jnp.asarray(a)
    n = a.shape[-1]
    L = _lower_entries((a + jnp.swapaxes(a, -1, -2)) * 0.5)  # as jax's cholesky (symmetrize_input)
    zero = jnp.zeros(a.shape[:-2], a.dtype)
    rows = [jnp.stack([L[i][j] if j <= i else zero for j in range(n)], axis=-1) for i in range(n)]
    low = jnp.stack(rows, axis=-2)
    return (low if lower else jnp.swapaxes(low, -1, -2)), lower


def cho_solve(c_and_lower, b, overwrite_b=False, check_finite=True):
    """jax.scipy.linalg.cho_solve's contract: x with A x = b, A = L L^T from cho_factor's output."""
    c, lower = c_and_lower
    c = jnp.asarray(c)
    b = jnp.asarray(b)
    n = c.shape[-1]
    Lij = (lambda i, j: c[..., i, j]) if lower else (lambda i, j: c[..., j, i])
    vec = b.ndim == c.ndim - 1
    col = (lambda v, i: v[..., i]) if vec else (lambda v, i: v[..., i, :])
    diag = [Lij(i, i) for i in range(n)]
    if not vec:
        diag = [d[..., None] for d in diag]
    y = []
    for i in range(n):  # L y = b
        t = col(b, i)
        for k in range(i):
            lk = Lij(i, k) if vec else Lij(i, k)[..., None]
            t = t - lk * y[k]
        y.append(t / diag[i])
    x = [None] * n
    for i in reversed(range(n)):  # L^T x = y
        t = y[i]
        for k in range(i + 1, n):
            lk = Lij(k, i) if vec else Lij(k, i)[..., None]
            t = t - lk * x[k]
        x[i] = t / diag[i]
    return jnp.stack(x, axis=-1 if vec else -2)


def _shim():
    linalg = types.ModuleType("linalg_shim")
    linalg.__dict__.update(jax.scipy.linalg.__dict__)
    linalg.cho_factor, linalg.cho_solve = cho_factor, cho_solve
    scipy = types.ModuleType("scipy_shim")
    scipy.__dict__.update(jax.scipy.__dict__)
    scipy.linalg = linalg
    j = types.ModuleType("jax_shim")
    j.__dict__.update(jax.__dict__)
    j.scipy = scipy
    return j


def patch_mjx():
    """MJX's dense factorisations (mass matrix, implicit integrator, Newton solver) through these."""
    from mujoco.mjx._src import forward, smooth, solver
    shim = _shim()
    for mod in (forward, smooth, solver):
        mod.jax = shim
