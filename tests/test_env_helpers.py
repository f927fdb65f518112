"""The environment layer's small helpers (`mbptt_mjx.env`) and the thesis's velocity law
under vmap: oracle values that a wrong reduction axis or a swapped branch fails."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mbptt_mjx.bodies.point_mass import thesis_velocity
from mbptt_mjx.env import freeze, safe_norm


def test_safe_norm_is_a_norm_over_the_last_axis_only_with_a_finite_gradient_at_zero():
    """Catches a reduction over every axis (a batch of vectors would get one norm)."""
    x = jnp.array([[3.0, 4.0], [0.0, 0.0], [-1.0, 2.0]])
    n = safe_norm(x)
    assert n.shape == (3,)
    np.testing.assert_allclose(np.asarray(n), [5.0, 1e-6, np.sqrt(5.0)], rtol=1e-9)
    g = jax.grad(lambda v: safe_norm(v))(jnp.zeros(2))
    assert np.all(np.isfinite(np.asarray(g))) and np.allclose(np.asarray(g), 0.0)


def test_thesis_velocity_of_a_batch_is_each_actions_own_velocity():
    """eq. 4.3a row by row under vmap, as the tasks batch it: v = v_max tanh(|a|) a / |a|."""
    a = np.array([[3.0, 4.0], [0.3, -0.4], [0.0, 0.0]])
    v = np.asarray(jax.vmap(lambda x: thesis_velocity(x, 0.2))(jnp.asarray(a)))
    norm = np.linalg.norm(a, axis=-1, keepdims=True)
    want = np.where(norm > 0, 0.2 * np.tanh(norm) * a / np.maximum(norm, 1e-300), 0.0)
    np.testing.assert_allclose(v, want, rtol=1e-5, atol=1e-12)
    assert np.all(np.linalg.norm(v, axis=-1) <= 0.2)


@pytest.mark.parametrize("done", [True, False])
def test_freeze_keeps_the_old_state_leaf_by_leaf_once_done(done):
    old = {"p": jnp.array([1.0, 2.0]), "t": jnp.asarray(3, jnp.int32), "m": (jnp.zeros(2),)}
    new = {"p": jnp.array([5.0, 6.0]), "t": jnp.asarray(4, jnp.int32), "m": (jnp.ones(2),)}
    out = freeze(jnp.asarray(done), old, new)
    want = old if done else new
    for a, b in zip(jax.tree_util.tree_leaves(out), jax.tree_util.tree_leaves(want)):
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
