"""Memory cells that live inside the environment step (the thesis's MBPTT).

Every cell has one signature, in the style of optax's transformations::

    carry = cell.init(m)          # zero state for m memory nodes
    carry = cell.update(carry, u) # u: (k*m,) actor outputs driving the cell
    h     = cell.read(carry)      # (m,) what the actor observes

``u`` is split into ``k`` consecutive blocks of ``m`` values; their meaning
per cell is given in each docstring (the thesis's appendix code semantics,
see docs/organism.md). ``with_memory`` wraps any :class:`~mbptt_mjx.env.Env`
so that its observation gains ``h`` and its action gains ``k*m`` outputs.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

from mbptt_mjx.env import Env, State, freeze, replace

sigmoid = jax.nn.sigmoid


class MemoryCell(NamedTuple):
    name: str
    k: int  # actor outputs per memory node
    init: Callable[[int], Any]
    update: Callable[[Any, jax.Array], Any]
    read: Callable[[Any], jax.Array]


def _blocks(u: jax.Array, k: int) -> list[jax.Array]:
    m = u.shape[-1] // k
    return [u[..., i * m : (i + 1) * m] for i in range(k)]


def _zeros(m: int) -> jax.Array:
    return jnp.zeros((m,))


def _ident(h: Any) -> jax.Array:
    return h


def none_cell() -> MemoryCell:
    """No memory: k = 0, nothing observed."""
    return MemoryCell("none", 0, lambda m: jnp.zeros((0,)), lambda h, u: h, _ident)


def identity_cell() -> MemoryCell:
    """h' = tanh(u). The actor rewrites its memory every step (k = 1)."""
    return MemoryCell("identity", 1, _zeros, lambda h, u: jnp.tanh(u), _ident)


@jax.custom_vjp
def mgu_update(h: jax.Array, u: jax.Array) -> jax.Array:
    """h' = tanh(u_in) g + h (1 - g), g = sig(u_g), u = [u_in, u_g] (the MGU's update).

    Its backward is written out (:func:`_mgu_bwd`): BPTT runs it at every step, and
    JAX's own derivative of these four lines keeps more intermediates per step
    (the default POE gradient stores 25 arrays per step with it, 20 with this)
    and is 5-11% slower at batches up to 1,000 on one CPU core, 27% at 10,000
    (docs/organism.md, "Speed"). Forward and backward are the very operations
    autodiff runs, so results are bit for bit the same (tests/test_memory.py).
    Forward-mode differentiation (`jax.jvp`, `jacfwd`) of it is not defined."""
    return _mgu_fwd(h, u)[0]


def _mgu_fwd(h, u):
    u_in, u_g = _blocks(u, 2)
    g = sigmoid(u_g)
    t = jnp.tanh(u_in)
    return t * g + h * (1.0 - g), (h, t, g)


def _mgu_bwd(res, ct):
    # JAX's own derivative, operation for operation and in its order (so the gradient is
    # bit for bit autodiff's): logistic' = sig (1 - sig), tanh' applied as w + w tanh
    # with w = ct (1 - tanh) (jax.lax's jvp rules, transposed); only fewer residuals.
    h, t, g = res
    w = (ct * g) * (1.0 - t)
    du_in = w + w * t
    du_g = (t * ct - h * ct) * (g * (1.0 - g))
    return ct * (1.0 - g), jnp.concatenate([du_in, du_g], axis=-1)


mgu_update.defvjp(_mgu_fwd, _mgu_bwd)


def mgu_cell() -> MemoryCell:
    """Minimal gated unit, u = [u_in, u_g]: g = sig(u_g), h' = tanh(u_in) g + h (1 - g)
    (:func:`mgu_update`, with its written-out backward)."""
    return MemoryCell("mgu", 2, _zeros, mgu_update, _ident)


def gru_cell() -> MemoryCell:
    """GRU with actor-computed gates, u = [x_z, x_r, x_h]:
    z = sig(x_z), r = sig(x_r), h' = (1 - z) h + z tanh(x_h r)."""

    def update(h, u):
        x_z, x_r, x_h = _blocks(u, 3)
        z, r = sigmoid(x_z), sigmoid(x_r)
        return (1.0 - z) * h + z * jnp.tanh(x_h * r)

    return MemoryCell("gru", 3, _zeros, update, _ident)


def caru_cell() -> MemoryCell:
    """Content-adaptive recurrent unit, u = [x, b, a]:
    l = sig(x) sig(b), h' = (1 - l) h + l tanh(a)."""

    def update(h, u):
        x, b, a = _blocks(u, 3)
        lam = sigmoid(x) * sigmoid(b)
        return (1.0 - lam) * h + lam * jnp.tanh(a)

    return MemoryCell("caru", 3, _zeros, update, _ident)


class LSTMCarry(NamedTuple):
    h: jax.Array  # (m,) observed output
    c: jax.Array  # (m,) cell state


def lstm_cell() -> MemoryCell:
    """Full LSTM with actor-computed gates, u = [u_i, u_f, u_o, u_c]:
    c' = sig(u_f) c + sig(u_i) tanh(u_c), h' = sig(u_o) tanh(c'). The carry holds
    h and c; the actor sees h."""

    def init(m):
        return LSTMCarry(jnp.zeros((m,)), jnp.zeros((m,)))

    def update(carry, u):
        u_i, u_f, u_o, u_c = _blocks(u, 4)
        c = sigmoid(u_f) * carry.c + sigmoid(u_i) * jnp.tanh(u_c)
        return LSTMCarry(sigmoid(u_o) * jnp.tanh(c), c)

    return MemoryCell("lstm", 4, init, update, lambda carry: carry.h)


# Which block of u, per cell, decides how much of h is kept, and the sign that keeps it:
# the write gates of MGU (g), GRU (z) and CARU (x) keep h when low, the LSTM forget gate when high.
_RETAIN_BLOCK = {"mgu": (1, -1.0), "gru": (0, -1.0), "caru": (0, -1.0), "lstm": (1, 1.0)}


def retain_bias(cell: MemoryCell, m: int, b: float) -> jax.Array:
    """(k*m,) initial bias of the actor's memory outputs that makes a fresh cell
    keep its state: +b on the retaining side of the gate that decides what is
    kept (LSTM forget gate +b, MGU/GRU/CARU write gate -b; the LSTM forget-bias
    trick of Jozefowicz et al. 2015), zero elsewhere and for cells without one."""
    bias = [jnp.zeros((m,)) for _ in range(cell.k)]
    if cell.name in _RETAIN_BLOCK and cell.k:
        i, sign = _RETAIN_BLOCK[cell.name]
        bias[i] = jnp.full((m,), sign * b)
    return jnp.concatenate(bias) if bias else jnp.zeros((0,))


CELLS: dict[str, Callable[[], MemoryCell]] = {
    "none": none_cell,
    "identity": identity_cell,
    "mgu": mgu_cell,
    "gru": gru_cell,
    "lstm": lstm_cell,
    "caru": caru_cell,
}


def _check_cell(name: str) -> None:
    if name not in CELLS:
        raise ValueError(f"unknown memory type {name!r}; choose one of {', '.join(CELLS)}")


def check_memory(name: str, m: int) -> None:
    """ValueError naming the bad value unless `name` is one of CELLS and `m` (memory nodes) is >= 0:
    an experiment config's check, before any env is built."""
    _check_cell(name)
    if m < 0:
        raise ValueError(f"memory-nodes must be >= 0, got {m}")


def make_cell(name: str) -> MemoryCell:
    """The memory cell called `name` (one of CELLS)."""
    _check_cell(name)
    return CELLS[name]()


class MemoryEnv:
    """An env whose observation is [inner obs, h] and whose action is
    [inner action, u (k*m)]. The cell update runs inside `step`, so any
    learner (BPTT or model-free) sees a plain feed-forward problem."""

    def __init__(self, env: Env, cell: MemoryCell, m: int, gate_bias: float = 0.0):
        if m < 0:
            raise ValueError(f"memory nodes must be >= 0, got {m}")
        self.env, self.cell, self.gate_bias = env, cell, float(gate_bias)
        self.m = m if cell.k > 0 else 0
        self.obs_size = env.obs_size + self.m
        self.action_size = env.action_size + cell.k * self.m

    def __getattr__(self, name: str) -> Any:  # expose the inner env's extras
        return getattr(self.env, name)

    def _with_h(self, state: State, carry: Any) -> State:
        h = self.cell.read(carry)
        return replace(state, memory=carry, obs=jnp.concatenate([state.obs, h]))

    def reset(self, key: jax.Array) -> State:
        state = self.env.reset(key)
        return self._with_h(state, self.cell.init(self.m))

    def reset_uniform(self, u: jax.Array) -> State:
        return self._with_h(self.env.reset_uniform(u), self.cell.init(self.m))

    def reset_to(self, *start: Any, **options: Any) -> State:
        """The inner env's `reset_to` (a given start: the bicycle's (bike, goal)) with a fresh memory."""
        return self._with_h(self.env.reset_to(*start, **options), self.cell.init(self.m))

    def initial_action_bias(self) -> jax.Array:
        """Initial output bias the actor should add: zero for the inner action,
        the cell's retain bias (see `retain_bias`) for the memory outputs."""
        return jnp.concatenate([jnp.zeros((self.env.action_size,)), retain_bias(self.cell, self.m, self.gate_bias)])

    def step(self, state: State, action: jax.Array) -> State:
        a_env, u = action[: self.env.action_size], action[self.env.action_size :]
        carry = self.cell.update(state.memory, u) if self.m else state.memory
        # Freeze the memory once the episode is over, like the body.
        carry = freeze(state.done, state.memory, carry)
        # The inner env sees its own observation only (it may freeze fields).
        inner = replace(state, obs=state.obs[: self.env.obs_size])
        return self._with_h(self.env.step(inner, a_env), carry)


def with_memory(env: Env, cell: MemoryCell | str, m: int, gate_bias: float = 0.0) -> MemoryEnv:
    """Wrap `env` with `m` nodes of `cell` (a MemoryCell or its name); see
    `retain_bias` for `gate_bias`."""
    return MemoryEnv(env, make_cell(cell) if isinstance(cell, str) else cell, m, gate_bias)
