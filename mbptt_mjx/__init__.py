"""mbptt_mjx: memory-augmented controllers trained by BPTT through differentiable physics.

This top-level module stays import-light on purpose: `mbptt_mjx.maze` must be
importable without loading JAX (the maze is pure Python). When gymnasium is
installed (the optional extra ``baselines``), importing the package registers
``mbptt/Maze-v0``, ``mbptt/Organism-v0`` and ``mbptt/Bicycle-v0`` with it (docs/baselines.md); the
registration loads gymnasium only, and nothing when it is absent.
"""

import importlib.util as _util

__version__ = "0.1.0"


def _gymnasium_installed() -> bool:
    try:
        return _util.find_spec("gymnasium") is not None
    except (ImportError, ValueError):  # ValueError: sys.modules["gymnasium"] is None (import blocked)
        return False


if _gymnasium_installed():
    from mbptt_mjx.baselines.registration import register_envs as _register_envs

    _register_envs()
