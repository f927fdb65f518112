"""Traced training programs kept on disk between processes (`jax.export`), beside the compilation cache.

JAX's persistent compilation cache (:mod:`mbptt_mjx.compile_cache`) skips XLA's compile in a
second run of the same shapes, but not the Python tracing and lowering that come before it,
which JAX needs to compute the cache's key. Through `mjx.step` that tracing is a large part of a
warm start (most of it for the MJX bicycle): on the 2-core CPU 3.7-5.1 s for the MJX organism's
training chunk and its validation pass, against 0.4-0.7 s to load the same two programs from here
(docs/organism.md, "Traced programs on disk"). This store keeps each program as serialized StableHLO (`jax.export`) under
``<compilation cache>/programs``; a later run with the same key deserializes it and compiles it,
which the compilation cache then answers. `fit` keeps the programs of a run's start this way: the
seeds' initialisation, the draws of the fixed validation and monitor sets, the first training
chunk and the validation and monitor passes.

On the CPU the first stored program a process loads initialises jaxlib's LAPACK bindings
(`jax.export` does so for every CPU program it calls), which imports scipy once per process (about
0.3 s on the 2-core CPU), which a process that imports MJX has paid already.

A program is keyed by everything that decides what was traced: the caller's `key` (the
experiment's configuration: which body, task, memory, ...), the program's own settings (its name
and arguments' shapes and dtypes), a digest of this package's source and of its `models/`
folder, the versions of Python, jax, jaxlib, mujoco, mujoco-mjx, optax and numpy, the JAX
settings that change tracing, and the backend and its devices. A file that cannot be read or
deserialized is traced again and rewritten. Deleting the folder is always safe.

It is on wherever the compilation cache is (and a caller gives a key: :func:`mbptt_mjx.learn.fit.fit`'s
`program_key`); ``MBPTT_PROGRAM_CACHE=off`` turns it off alone.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import platform
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

import jax

from mbptt_mjx import checkpoint as ckpt

ENV = "MBPTT_PROGRAM_CACHE"
SUFFIX = ".jaxexport"
VERSIONED = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "optax", "numpy")
TRACING_CONFIG = ("jax_enable_x64", "jax_default_matmul_precision", "jax_default_prng_impl",
                  "jax_numpy_rank_promotion", "jax_threefry_partitionable")


def folder() -> Path | None:
    """``<jax_compilation_cache_dir>/programs``, or None when the compilation cache is off or
    ``MBPTT_PROGRAM_CACHE`` is ``off``."""
    if os.environ.get(ENV, "").strip().lower() == "off":
        return None
    base = jax.config.jax_compilation_cache_dir
    return None if not base else Path(base) / "programs"


@functools.lru_cache(maxsize=1)
def source_digest() -> str:
    """sha256 over this package's Python files and the `models/` folder it loads from (a source
    checkout's, else the one a wheel installs under <prefix>/share/mbptt_mjx)."""
    pkg = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    files = sorted(pkg.rglob("*.py"))
    models = next((m for m in (pkg.parent / "models", Path(sys.prefix) / "share" / "mbptt_mjx" / "models")
                   if m.is_dir()), None)
    if models is not None:
        files += sorted(p for p in models.iterdir() if p.is_file())
    for p in files:
        h.update(str(p.relative_to(p.parents[1])).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def package_versions(names: Sequence[str]) -> dict[str, str | None]:
    """Python's version and each installed distribution's in `names` (None: not installed)."""
    from importlib import metadata

    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def program_digest(name: str, key: Any, specs: list[jax.ShapeDtypeStruct], in_tree: Any) -> str:
    """The file name's hash for program `name` with caller `key` (JSON-able) at argument
    leaves `specs` (shape and dtype) of structure `in_tree`."""
    devices = jax.devices()
    whole = {
        "name": name, "key": key, "in_tree": str(in_tree),
        "args": [[list(s.shape), str(s.dtype)] for s in specs],
        "source": source_digest(), "versions": package_versions(VERSIONED),
        "config": {k: str(getattr(jax.config, k, None)) for k in TRACING_CONFIG},
        "backend": jax.default_backend(), "devices": [len(devices), devices[0].device_kind],
    }
    return hashlib.sha256(json.dumps(whole, sort_keys=True, default=str).encode()).hexdigest()


def _read(path: Path):
    from jax import export

    try:
        return export.deserialize(bytearray(path.read_bytes()))
    except Exception:  # noqa: BLE001 - unreadable, truncated or from another format: trace again
        return None


def compiled(fn: Callable, args: tuple, out_tree: Any, name: str, key: Any,
             where: Path | None = None) -> tuple[Callable, bool]:
    """`fn` (a function of the pytrees `args`, whose leaves may be ShapeDtypeStructs) compiled at
    the shapes of `args`, through the store in `where` (default :func:`folder`): loaded if it holds
    this program, else traced, exported and kept. `out_tree`: the structure of `fn`'s output (a
    PyTreeDef), which the loaded program returns again (it holds only the flat leaves).
    Returns (callable taking and returning the same pytrees as `fn`, whether it was loaded).
    ValueError when `fn`'s output does not have `out_tree`'s structure."""
    from jax import export

    leaves, in_tree = jax.tree_util.tree_flatten(args)
    specs = [jax.ShapeDtypeStruct(x.shape, x.dtype) for x in leaves]
    where = folder() if where is None else where
    path = None if where is None else where / f"{name}-{program_digest(name, key, specs, in_tree)[:40]}{SUFFIX}"
    exported = None if path is None or not path.is_file() else _read(path)
    loaded = exported is not None
    if exported is None:
        def flat(*xs):
            out = fn(*jax.tree_util.tree_unflatten(in_tree, list(xs)))
            got = jax.tree_util.tree_structure(out)
            if got != out_tree:
                raise ValueError(f"program {name!r} returns {got}, not the structure it was declared with ({out_tree})")
            return tuple(jax.tree_util.tree_leaves(out))

        exported = export.export(jax.jit(flat))(*specs)
        if path is not None:
            ckpt.atomic_write_bytes(path, bytes(exported.serialize()))  # a crash leaves no half file
    exe = jax.jit(exported.call).lower(*specs).compile()

    def call(*a):
        return jax.tree_util.tree_unflatten(out_tree, list(exe(*jax.tree_util.tree_leaves(a))))

    return call, loaded


def entries(where: Path | None = None) -> int:
    """How many programs the store holds (0 when off or not made yet)."""
    where = folder() if where is None else where
    return 0 if where is None or not where.is_dir() else sum(1 for p in where.glob(f"*{SUFFIX}"))
