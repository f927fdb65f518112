"""Test-suite settings shared by every test module.

The whole suite runs in float64 (`jax_enable_x64`): finite-difference gradient
checks need it, and the library code is dtype-agnostic. JAX is imported only
if installed, so the maze tests run without it.
"""

import importlib.util
import os

if importlib.util.find_spec("jax") is not None:
    import jax

    jax.config.update("jax_enable_x64", True)

# The CLI keeps compiled programs in ~/.cache/mbptt_mjx/jax by default (mbptt_mjx.compile_cache):
# the suite writes nothing there; tests of the cache name their own folder.
os.environ.setdefault("MBPTT_COMPILE_CACHE", "off")
