"""Memory cells against plain numpy references of their formulas."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mbptt_mjx.bodies.point_mass import PointMassBody
from mbptt_mjx.env import State, replace
from mbptt_mjx.tasks.organism import OrganismEnv, OrganismTaskConfig
from mbptt_mjx.memory import CELLS, LSTMCarry, make_cell, retain_bias, with_memory

M = 5


def sig(x):
    return 1.0 / (1.0 + np.exp(-x))


def np_update(name, h, c, u):
    """Reference formulas (thesis appendix code semantics), u split into k blocks of M."""
    b = [u[i * M : (i + 1) * M] for i in range(len(u) // M)]
    if name == "identity":
        return np.tanh(b[0]), None
    if name == "mgu":
        g = sig(b[1])
        return np.tanh(b[0]) * g + h * (1 - g), None
    if name == "gru":
        z, r = sig(b[0]), sig(b[1])
        return (1 - z) * h + z * np.tanh(b[2] * r), None
    if name == "caru":
        lam = sig(b[0]) * sig(b[1])
        return (1 - lam) * h + lam * np.tanh(b[2]), None
    if name == "lstm":
        i, f, o = sig(b[0]), sig(b[1]), sig(b[2])
        c2 = f * c + i * np.tanh(b[3])
        return o * np.tanh(c2), c2
    raise AssertionError(name)


@pytest.mark.parametrize("name,k", [("identity", 1), ("mgu", 2), ("gru", 3), ("caru", 3), ("lstm", 4)])
def test_cell_matches_numpy_reference(name, k):
    cell = make_cell(name)
    assert cell.k == k
    rng = np.random.default_rng(0)
    carry = cell.init(M)
    h, c = np.zeros(M), np.zeros(M)
    for _ in range(4):  # several steps, so the carried state matters
        u = rng.normal(size=k * M) * 2
        carry = cell.update(carry, jnp.asarray(u))
        h, c = np_update(name, h, c, u)
        np.testing.assert_allclose(np.asarray(cell.read(carry)), h, rtol=1e-12, atol=1e-12)
        if name == "lstm":
            assert isinstance(carry, LSTMCarry)
            np.testing.assert_allclose(np.asarray(carry.c), c, rtol=1e-12, atol=1e-12)
            assert not np.allclose(c, h)  # the cell state is carried, not just h


def test_none_cell_has_no_outputs_and_unknown_name_is_refused():
    assert make_cell("none").k == 0
    with pytest.raises(ValueError, match="unknown memory type 'gruu'.*mgu"):
        make_cell("gruu")
    assert set(CELLS) == {"none", "identity", "mgu", "gru", "lstm", "caru"}


@pytest.fixture(scope="module")
def base_env():
    return OrganismEnv(PointMassBody(), OrganismTaskConfig(task="poe"))


@pytest.mark.parametrize("name", ["mgu", "lstm"])
def test_with_memory_sizes_reset_and_update_inside_step(base_env, name):
    env = with_memory(base_env, name, M)
    k = make_cell(name).k
    assert env.obs_size == base_env.obs_size + M
    assert env.action_size == base_env.action_size + k * M
    s = env.reset(jax.random.key(0))
    np.testing.assert_array_equal(np.asarray(s.obs[base_env.obs_size :]), np.zeros(M))  # reset: h = 0
    u = jnp.linspace(-1, 1, k * M)
    s2 = env.step(s, jnp.concatenate([jnp.array([0.3, -0.2]), u]))
    h_ref, _ = np_update(name, np.zeros(M), np.zeros(M), np.asarray(u))
    np.testing.assert_allclose(np.asarray(s2.obs[base_env.obs_size :]), h_ref, rtol=1e-12)
    # the body moved as the inner env would have moved it, ignoring u
    inner = base_env.step(base_env.reset(jax.random.key(0)), jnp.array([0.3, -0.2]))
    np.testing.assert_allclose(np.asarray(s2.body), np.asarray(inner.body))
    # a new episode starts with a zero memory again
    s3 = env.reset(jax.random.key(1))
    np.testing.assert_array_equal(np.asarray(env.cell.read(s3.memory)), np.zeros(M))


class _CounterEnv:
    """An inner env whose step reads the observation it steps from: obs' = obs + action."""

    obs_size, action_size = 1, 1

    def reset(self, key):
        z = jnp.zeros(())
        return State(body=z, task=z, obs=jnp.zeros((1,)), reward=z, done=jnp.asarray(False), t=jnp.asarray(0))

    def step(self, state, action):
        return replace(state, obs=state.obs + action, t=state.t + 1)


@pytest.mark.parametrize("name", ["identity", "mgu"])
def test_the_inner_env_steps_from_its_own_observation_not_the_memory(name):
    env = with_memory(_CounterEnv(), name, M)
    k = make_cell(name).k
    s = env.reset(jax.random.key(0))
    for a in (0.5, -2.0, 0.25):
        s = env.step(s, jnp.concatenate([jnp.array([a]), jnp.full((k * M,), 0.7)]))
    assert s.obs.shape == (1 + M,)
    assert float(s.obs[0]) == 0.5 - 2.0 + 0.25  # the memory never leaked into the inner observation
    h = np.zeros(M)
    for _ in range(3):
        h, _ = np_update(name, h, None, np.full(k * M, 0.7))
    np.testing.assert_allclose(np.asarray(s.obs[1:]), h, rtol=1e-6)


def test_memory_none_wraps_to_the_plain_env(base_env):
    env = with_memory(base_env, "none", 20)
    assert env.obs_size == base_env.obs_size and env.action_size == base_env.action_size


def test_retain_bias_targets_the_gate_that_keeps_the_state():
    m, b = 3, 2.0
    z = np.zeros(m)
    expected = {
        "none": np.zeros(0),
        "identity": z,
        "mgu": np.concatenate([z, -b * np.ones(m)]),  # u = [u_in, u_g]: low write gate keeps h
        "gru": np.concatenate([-b * np.ones(m), z, z]),  # [x_z, x_r, x_h]
        "caru": np.concatenate([-b * np.ones(m), z, z]),  # [x, b, a]
        "lstm": np.concatenate([z, b * np.ones(m), z, z]),  # [u_i, u_f, u_o, u_c]: high forget gate keeps c
    }
    for name, want in expected.items():
        cell = make_cell(name)
        np.testing.assert_array_equal(np.asarray(retain_bias(cell, m, b)), want, err_msg=name)


def test_gate_bias_makes_a_fresh_actor_keep_its_memory():
    """With gate bias 3 the untrained MGU organism's write gate starts near
    sig(-3) = 0.047 (so h changes slowly); with 0 it starts near 0.5."""
    from mbptt_mjx.learn.train import TrainConfig, make_train
    from mbptt_mjx.experiments.organism import OrganismConfig, make_env

    gates = {}
    for gb in (0.0, 3.0):
        exp = OrganismConfig(gate_bias=gb)
        env = make_env(exp)
        tr = make_train(env, exp.actor, TrainConfig(batch_size=8, val_episodes=8))
        params = tr.init_one(jax.random.key(0)).params
        m = exp.memory_nodes
        np.testing.assert_array_equal(np.asarray(params[-1]["b"][2 + m:]), -gb * np.ones(m))
        np.testing.assert_array_equal(np.asarray(params[-1]["b"][:2 + m]), np.zeros(2 + m))
        s = env.reset(jax.random.key(1))
        u = tr.policy(params, s.obs)[2:]
        gates[gb] = float(jnp.mean(jax.nn.sigmoid(u[m:])))
    assert 0.3 < gates[0.0] < 0.7 and gates[3.0] < 0.1, gates


def test_the_gate_bias_lands_on_the_output_layer_of_a_deeper_actor():
    """With two hidden layers the retain bias is still added to the output layer only (not to
    params[1], which is the output layer only when there is one hidden layer)."""
    import dataclasses

    from mbptt_mjx.learn.train import TrainConfig, make_train
    from mbptt_mjx.experiments.organism import OrganismConfig, make_env

    exp = OrganismConfig(gate_bias=2.0, memory_nodes=3)
    actor = dataclasses.replace(exp.actor, hidden=(4, 5))
    params = make_train(make_env(exp), actor, TrainConfig(batch_size=8, val_episodes=8)).init_one(jax.random.key(0)).params
    assert len(params) == 3
    np.testing.assert_array_equal(np.asarray(params[-1]["b"]), np.r_[np.zeros(2 + 3), -2.0 * np.ones(3)])
    for layer in params[:-1]:
        np.testing.assert_array_equal(np.asarray(layer["b"]), np.zeros(layer["b"].shape))


def _plain_mgu(h, u):  # the formula as JAX would differentiate it on its own
    u_in, u_g = u[..., :M], u[..., M:]
    g = jax.nn.sigmoid(u_g)
    return jnp.tanh(u_in) * g + h * (1.0 - g)


@pytest.mark.parametrize("scale", [0.1, 1.0, 6.0])
def test_mgu_written_out_backward_is_autodiffs_bit_for_bit(scale):
    from mbptt_mjx.memory import mgu_update

    k = jax.random.split(jax.random.key(3), 3)
    h = jnp.tanh(jax.random.normal(k[0], (7, M)))
    u = scale * jax.random.normal(k[1], (7, 2 * M))
    ct = jax.random.normal(k[2], (7, M))
    got, vjp = jax.vjp(jax.vmap(mgu_update), h, u)
    want, vjp_ref = jax.vjp(jax.vmap(_plain_mgu), h, u)
    np.testing.assert_array_equal(np.asarray(got), np.asarray(want))  # the same forward operations
    for a, b in zip(vjp(ct), vjp_ref(ct)):  # autodiff's own operations: bit for bit
        assert a.shape == b.shape and a.dtype == b.dtype
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # called on a whole batch (no vmap) the blocks are the last axis, forward and backward
    got_b, vjp_b = jax.vjp(mgu_update, h, u)
    np.testing.assert_array_equal(np.asarray(got_b), np.asarray(want))
    for a, b in zip(vjp_b(ct), vjp_ref(ct)):
        assert a.shape == b.shape
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # the gate's and the input's blocks land where the actor's outputs are (u = [u_in, u_g])
    du = np.asarray(vjp(ct)[1])
    g = sig(np.asarray(u[:, M:]))
    np.testing.assert_allclose(du[:, M:], np.asarray(ct) * (np.tanh(np.asarray(u[:, :M])) - np.asarray(h)) * g * (1 - g),
                               rtol=1e-12)


def test_mgu_backward_keeps_float32_inputs_in_float32():
    from mbptt_mjx.memory import mgu_update

    k = jax.random.split(jax.random.key(5), 2)
    h = jnp.tanh(jax.random.normal(k[0], (M,), jnp.float32))
    u = 2.0 * jax.random.normal(k[1], (2 * M,), jnp.float32)
    loss = lambda f: lambda h, u: jnp.sum(jnp.sin(3.0 * f(h, u)))  # noqa: E731 - a non-uniform cotangent
    dh, du = jax.jit(jax.grad(loss(mgu_update), argnums=(0, 1)))(h, u)
    assert dh.dtype == du.dtype == jnp.float32 and du.shape == (2 * M,)
    ref = jax.jit(jax.grad(loss(_plain_mgu), argnums=(0, 1)))(h, u)
    np.testing.assert_array_equal(np.asarray(dh), np.asarray(ref[0]))  # float32 too: bit for bit
    np.testing.assert_array_equal(np.asarray(du), np.asarray(ref[1]))
