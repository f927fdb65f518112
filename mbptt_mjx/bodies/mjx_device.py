"""What the MJX bodies share: `mujoco.mjx` imported quietly, and the model and template
data put on the device.

`mujoco.mjx` prints "Failed to import warp" on stdout when Warp is absent (the bodies use
MJX's JAX implementation); the import sends that to stderr so that stdout stays free for
`--json` output. The template `mjx.Data` is built by one compiled call: op by op,
`mjx.make_data`'s 89 fields would each compile (or load from the cache) a program of their
own, which on a GPU was a visible part of a run's start-up.
"""

from __future__ import annotations

import contextlib
import sys

import jax
import mujoco

with contextlib.redirect_stdout(sys.stderr):
    from mujoco import mjx


def put(mj_model: mujoco.MjModel) -> tuple[mjx.Model, mjx.Data]:
    """(the MJX model of `mj_model`, on JAX's implementation; its template data from one
    compiled call). A body recomputes the template's derived fields at every step."""
    model = mjx.put_model(mj_model, impl="jax")
    return model, jax.jit(lambda: mjx.make_data(model))()
