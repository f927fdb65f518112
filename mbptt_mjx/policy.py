"""Actor networks: small MLPs as pure (init, apply) pairs over a params pytree.

* tanh hidden layers; linear (organism) or tanh (bicycle) outputs;
* optional dense shortcut connections: each layer sees the concatenation of
  the input and every earlier hidden output (the thesis's bicycle actor);
* weights Glorot-uniform (Keras's default, as in the thesis's code) or
  N(0, init_std) when `init_std` is given; biases zero.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

Params = list[dict[str, jax.Array]]


@dataclasses.dataclass(frozen=True)
class ActorConfig:
    hidden: tuple[int, ...] = (20,)  # hidden layer widths
    output_activation: str = "linear"  # "linear" or "tanh"
    shortcuts: bool = False  # dense shortcut connections
    init_std: float | None = None  # None: Glorot uniform; else N(0, init_std)

    def __post_init__(self):
        if any(int(h) <= 0 for h in self.hidden):
            raise ValueError(f"hidden widths must be positive, got {self.hidden}")
        if self.output_activation not in ("linear", "tanh"):
            raise ValueError(
                f"output_activation must be 'linear' or 'tanh', got {self.output_activation!r}"
            )


def _layer_inputs(cfg: ActorConfig, in_size: int) -> list[int]:
    """Input width of each layer (hidden layers, then the output layer)."""
    sizes, seen, prev = [], in_size, in_size
    for h in cfg.hidden:
        sizes.append(seen if cfg.shortcuts else prev)
        seen, prev = seen + h, h
    sizes.append(seen if cfg.shortcuts else prev)
    return sizes


def init_actor(key: jax.Array, cfg: ActorConfig, in_size: int, out_size: int) -> Params:
    """Parameters of an actor mapping (in_size,) observations to (out_size,) actions."""
    ins = _layer_inputs(cfg, in_size)
    outs = list(cfg.hidden) + [out_size]
    params = []
    for key_l, n_in, n_out in zip(jax.random.split(key, len(outs)), ins, outs):
        if cfg.init_std is None:
            lim = jnp.sqrt(6.0 / max(n_in + n_out, 1))
            w = jax.random.uniform(key_l, (n_in, n_out), minval=-lim, maxval=lim)
        else:
            w = cfg.init_std * jax.random.normal(key_l, (n_in, n_out))
        params.append({"w": w, "b": jnp.zeros((n_out,))})
    return params


def apply_actor(cfg: ActorConfig, params: Params, obs: jax.Array) -> jax.Array:
    """Action for one observation (vmap for batches).

    Under a gradient the backward pass recomputes the actor's layers from `obs` and `params`
    instead of storing their outputs (`jax.checkpoint`): BPTT stores them at every control step,
    and the organism's shortcut actor stored 81 floats a step this way (its tanh outputs,
    their derivative factor and the output layer's concatenated input) that one small matmul
    gives back. The gradient is the same bit for bit (the same operations on the same values;
    tests/test_policy.py) and 5-10% faster for 1,000 organism trajectories on the 2-core CPU,
    14-21% for 10,000 (docs/organism.md, "The gradient's page faults")."""
    return _apply_actor(cfg, params, obs)


def _actor_layers(cfg: ActorConfig, params: Params, obs: jax.Array) -> jax.Array:
    """The actor's formula, as autodiff alone would store it (the tests' and benchmarks' reference)."""
    x = obs
    for layer in params[:-1]:
        y = jnp.tanh(x @ layer["w"] + layer["b"])
        x = jnp.concatenate([x, y], axis=-1) if cfg.shortcuts else y
    out = x @ params[-1]["w"] + params[-1]["b"]
    return jnp.tanh(out) if cfg.output_activation == "tanh" else out


# prevent_cse=False: inside the rollout's scan JAX's CSE barriers are not needed (jax.checkpoint's
# docs); outside one, CSE may at worst keep the stored outputs, as without the checkpoint
_apply_actor = jax.checkpoint(_actor_layers, static_argnums=(0,), prevent_cse=False)
