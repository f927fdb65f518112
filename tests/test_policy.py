"""mbptt_mjx.policy: the actor's layers are recomputed in the backward pass, not stored, and the
gradient stays bit for bit autodiff's of the plain formula (`policy._actor_layers`, the same
operations without the checkpoint)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.ad_checkpoint import print_saved_residuals

from mbptt_mjx.experiments.organism import OrganismConfig, make_env
from mbptt_mjx.learn.rollout import episode_return, rollout
from mbptt_mjx.policy import ActorConfig, _actor_layers as plain_actor, apply_actor, init_actor


@pytest.fixture(scope="module")
def env():
    return make_env(dataclasses.replace(OrganismConfig(), task=dataclasses.replace(OrganismConfig().task, horizon=8)))


@pytest.mark.parametrize("actor", [OrganismConfig().actor,  # the organism's default: 1 x 20, shortcuts
                                   ActorConfig(hidden=(16, 8), output_activation="tanh", shortcuts=True),
                                   ActorConfig(hidden=(12,), shortcuts=False)])
def test_the_gradient_through_the_rollout_is_autodiffs_of_the_plain_formula_bit_for_bit(env, actor):
    k_params, k_states = jax.random.split(jax.random.key(3))
    params = init_actor(k_params, actor, env.obs_size, env.action_size)
    states = jax.vmap(env.reset)(jax.random.split(k_states, 64))

    def mean_return(apply, p):
        _, traj = jax.vmap(lambda s0: rollout(env, lambda q, o: apply(actor, q, o), p, s0, 8))(states)
        return jnp.mean(episode_return(traj))

    ours = jax.jit(jax.value_and_grad(lambda p: mean_return(apply_actor, p)))(params)
    ref = jax.jit(jax.value_and_grad(lambda p: mean_return(plain_actor, p)))(params)
    for a, b in zip(jax.tree_util.tree_leaves(ours), jax.tree_util.tree_leaves(ref)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert float(jnp.abs(jax.tree_util.tree_leaves(ours[1])[0]).max()) > 0  # a gradient that says something


def test_the_backward_pass_stores_none_of_the_actors_layer_outputs(capsys):
    actor = OrganismConfig().actor
    params = init_actor(jax.random.key(0), actor, 21, 42)
    obs = jnp.linspace(-1.0, 1.0, 21)
    loss = lambda apply: lambda p: jnp.sum(apply(actor, p, obs) ** 2)  # noqa: E731
    print_saved_residuals(loss(plain_actor), params)
    plain = capsys.readouterr().out
    print_saved_residuals(loss(apply_actor), params)
    ours = capsys.readouterr().out
    # the plain formula keeps the tanh outputs, their derivative factor and the concatenated input
    assert "output of tanh" in plain and "output of concatenate" in plain
    assert "output of tanh" not in ours and "output of concatenate" not in ours
