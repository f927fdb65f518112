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
# the suite writes nothing there. Instead one run of the suite shares one temporary cache: the
# first process to load this file (pytest itself, before it starts the xdist workers) makes the
# folder and names it in MBPTT_COMPILE_CACHE, which the workers and every CLI subprocess a test
# starts inherit, so a program compiled by one test loads in any later test that compiles it
# again; the folder goes when that first process ends. MBPTT_COMPILE_CACHE=off (or a folder of
# your own) set before pytest starts is kept. Tests of the cache name their own folder; the
# fixture below gives the suite's back after each test.
if "MBPTT_COMPILE_CACHE" not in os.environ:
    import atexit
    import shutil
    import tempfile

    os.environ["MBPTT_COMPILE_CACHE"] = tempfile.mkdtemp(prefix="mbptt_mjx_test_cache_")
    atexit.register(shutil.rmtree, os.environ["MBPTT_COMPILE_CACHE"], ignore_errors=True)

# The store of traced programs (mbptt_mjx.learn.programs) keys a program by the experiment's
# configuration, not by the code a test may have patched in (a poisoned env, a stand-in body): a
# program traced by one test could answer another's. It is off in the suite (tests of it turn it
# on for themselves); set MBPTT_PROGRAM_CACHE before pytest starts to choose otherwise.
os.environ.setdefault("MBPTT_PROGRAM_CACHE", "off")

if importlib.util.find_spec("jax") is not None:
    import pytest

    from mbptt_mjx import compile_cache

    _SUITE_DIR = compile_cache.enable(compile_cache.resolve(None))  # the resolved folder, or None (off)
    _SUITE_DIR_NAME = None if _SUITE_DIR is None else str(_SUITE_DIR)

    @pytest.fixture(autouse=True)
    def _suite_compile_cache():
        """After a test that pointed the cache elsewhere (or turned it off), the suite's again."""
        yield
        if jax.config.jax_compilation_cache_dir != _SUITE_DIR_NAME:
            compile_cache.enable(_SUITE_DIR)
