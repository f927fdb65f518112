"""The store of traced programs (mbptt_mjx.learn.programs): a program exported by one run is
loaded by the next instead of traced, computes what the jitted function computes, and is
traced again whenever anything in its key differs or its file is damaged."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mbptt_mjx import compile_cache
from mbptt_mjx.learn import programs


class Pair(NamedTuple):
    a: jax.Array
    b: dict


def step(p: Pair, x: jax.Array):
    return Pair(p.a * x.sum(), {"c": jnp.sin(p.b["c"]) + x}), jnp.tanh(p.a).sum()


ARGS = (Pair(jnp.arange(3.0), {"c": jnp.ones(2)}), jnp.array([0.5, -2.0]))
OUT = jax.tree_util.tree_structure((Pair(0.0, {"c": 0.0}), 0.0))


def _same(a, b):
    return jax.tree_util.tree_structure(a) == jax.tree_util.tree_structure(b) and all(
        np.array_equal(x, y) for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)))


def test_a_kept_program_is_loaded_not_traced_and_computes_what_jit_does(tmp_path, monkeypatch):
    traced = []

    def counted(*a):
        traced.append(1)
        return step(*a)

    first, loaded = programs.compiled(counted, ARGS, OUT, "step", {"k": 1}, tmp_path)
    assert not loaded and len(traced) == 1 and programs.entries(tmp_path) == 1
    assert _same(first(*ARGS), jax.jit(step)(*ARGS))
    # abstract arguments give the same program (the trainer builds from shapes only)
    specs = jax.tree_util.tree_map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), ARGS)
    again, loaded = programs.compiled(counted, specs, OUT, "step", {"k": 1}, tmp_path)
    assert loaded and len(traced) == 1  # not traced again
    assert _same(again(*ARGS), jax.jit(step)(*ARGS))
    other = (ARGS[0], ARGS[1] * 3)
    assert _same(again(*other), jax.jit(step)(*other))


@pytest.mark.parametrize("change", ["key", "name", "shape", "dtype", "source"])
def test_anything_in_the_key_that_differs_traces_again(tmp_path, monkeypatch, change):
    programs.compiled(step, ARGS, OUT, "step", {"k": 1}, tmp_path)
    args, name, key = ARGS, "step", {"k": 1}
    if change == "key":
        key = {"k": 2}
    elif change == "name":
        name = "step2"
    elif change == "shape":
        args = (Pair(jnp.arange(4.0), ARGS[0].b), ARGS[1])
    elif change == "dtype":
        args = (ARGS[0], ARGS[1].astype(jnp.float32 if ARGS[1].dtype == jnp.float64 else jnp.float16))
    else:  # an edit of the package's code or models
        monkeypatch.setattr(programs, "source_digest", lambda: "edited")
    fn, loaded = programs.compiled(step, args, OUT, name, key, tmp_path)
    assert not loaded and programs.entries(tmp_path) == 2
    assert _same(fn(*args), jax.jit(step)(*args))


def test_a_damaged_file_is_traced_again_and_rewritten(tmp_path):
    programs.compiled(step, ARGS, OUT, "step", None, tmp_path)
    (path,) = tmp_path.glob(f"*{programs.SUFFIX}")
    path.write_bytes(path.read_bytes()[:50])  # cut short, as a full disk would leave a copy
    fn, loaded = programs.compiled(step, ARGS, OUT, "step", None, tmp_path)
    assert not loaded and _same(fn(*ARGS), jax.jit(step)(*ARGS))
    assert programs.compiled(step, ARGS, OUT, "step", None, tmp_path)[1]  # the rewritten file loads
    assert not list(tmp_path.glob("*.tmp"))  # written through a temporary file, none left behind


def test_a_program_that_does_not_return_its_declared_structure_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"program 'step' returns .* not the structure it was declared with"):
        programs.compiled(step, ARGS, jax.tree_util.tree_structure((0.0, 0.0)), "step", None, tmp_path)
    assert programs.entries(tmp_path) == 0


def test_the_store_follows_the_compilation_cache_and_its_own_switch(tmp_path, monkeypatch):
    monkeypatch.delenv(programs.ENV, raising=False)
    compile_cache.enable(tmp_path / "cc")  # conftest's fixture gives the suite's cache back after the test
    assert programs.folder() == (tmp_path / "cc").resolve() / "programs"
    monkeypatch.setenv(programs.ENV, "off")
    assert programs.folder() is None
    monkeypatch.setenv(programs.ENV, "on")
    compile_cache.enable(None)
    assert programs.folder() is None
