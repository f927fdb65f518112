"""`jax.device_put_replicated` for JAX versions that removed it (Brax's trainers still call it).

Brax 0.14.2's APG, PPO and SAC trainers put their training state on the local
devices with ``jax.device_put_replicated(tree, devices)`` before they ``pmap``
the training epoch; newer JAX (0.10.2 here) no longer has that function, and
the trainers fail with an AttributeError. :func:`device_put_replicated` does
what the removed function did: every leaf gains a new leading axis, one entry
per device, each entry a copy of the leaf living on its device, the axis
sharded over the devices (a :class:`~jax.sharding.NamedSharding`).
:func:`install` puts it into the ``jax`` namespace, only when the attribute is
missing (a JAX that still has its own keeps it).

No Brax here: this module imports JAX only (:mod:`.brax_env` installs the shim
when it is imported, before anything imports ``brax.training``).
"""

from __future__ import annotations

from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np


def device_put_replicated(tree: Any, devices: Sequence[jax.Device]) -> Any:
    """`tree` with each leaf `x` replaced by an array of shape ``(len(devices), *x.shape)``
    (same dtype) whose entry i is a copy of `x` stored on ``devices[i]``."""
    devices = list(devices)
    if not devices:
        raise ValueError("device_put_replicated needs at least one device, got none")
    sharding = jax.sharding.NamedSharding(jax.sharding.Mesh(np.array(devices), ("devices",)),
                                          jax.sharding.PartitionSpec("devices"))

    def replicate(x: Any) -> jax.Array:
        x = jnp.asarray(x)
        shards = [jax.device_put(x[None], d) for d in devices]
        return jax.make_array_from_single_device_arrays((len(devices), *x.shape), sharding, shards)

    return jax.tree_util.tree_map(replicate, tree)


def install() -> bool:
    """Define ``jax.device_put_replicated`` as :func:`device_put_replicated` if JAX has none;
    True if it was installed now, False if JAX already had one (left alone)."""
    if hasattr(jax, "device_put_replicated"):
        return False
    jax.device_put_replicated = device_put_replicated
    return True
