"""JAX's persistent compilation cache: compiled programs kept on disk between processes.

A fresh `mbptt organism train` spends seconds compiling before its first
iteration (on the 2-core CPU about 10 s of a default POE run's start-up:
the training chunk, the validation and monitor passes, the set-up programs).
With the cache a second run of the same shapes loads them instead
(docs/organism.md, "Time to target": cold and warm).

Where: ``--compile-cache DIR`` of every ``train`` command, else the
environment variable ``MBPTT_COMPILE_CACHE``, else
``$XDG_CACHE_HOME/mbptt_mjx/jax`` (``~/.cache/mbptt_mjx/jax``). ``off`` (flag
or variable) turns it off. JAX keys every entry by the program, the JAX and
XLA versions and the device, so a stale entry is never loaded; deleting the
folder is always safe. The library itself never turns the cache on: the CLI
and the benchmarks do, through :func:`enable`.

Beside it, in ``<folder>/programs``, the training loop keeps its traced programs
(:mod:`mbptt_mjx.learn.programs`): the compilation cache skips XLA's compile, that
store the tracing before it (seconds through `mjx.step`).
"""

from __future__ import annotations

import os
from pathlib import Path

ENV = "MBPTT_COMPILE_CACHE"
OFF = "off"


def default_dir() -> Path:
    """``$XDG_CACHE_HOME/mbptt_mjx/jax`` (``~/.cache/mbptt_mjx/jax`` without XDG_CACHE_HOME)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mbptt_mjx" / "jax"


def resolve(flag: str | os.PathLike | None) -> Path | None:
    """The cache folder the CLI uses: `flag` (``--compile-cache``), else $MBPTT_COMPILE_CACHE,
    else :func:`default_dir`; None when the chosen value is ``off``."""
    value = os.fspath(flag) if flag is not None else os.environ.get(ENV) or None
    if value is None:
        return default_dir()
    return None if value.strip().lower() == OFF else Path(value).expanduser()


def enable(path: str | os.PathLike | None) -> Path | None:
    """Keep every compiled program of this process in `path` from now on (None: turn the
    cache off). Every program is kept, however small or quick to compile (JAX's own
    defaults skip programs that compiled in under a second: here those add up to
    seconds of start-up). Returns the folder used."""
    import jax
    from jax.experimental.compilation_cache import compilation_cache as cc

    folder = None if path is None else Path(path).expanduser().resolve()
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
    cc.reset_cache()  # JAX fixes the folder at its first compile: let the new one take effect
    jax.config.update("jax_compilation_cache_dir", None if folder is None else str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder


def entries(folder: str | os.PathLike | None) -> int:
    """How many programs `folder` holds (0 for None or a folder not made yet): a run records it
    at its start, so that its file says whether it started cold or warm."""
    if folder is None or not Path(folder).is_dir():
        return 0
    return sum(1 for p in Path(folder).iterdir() if p.is_file())
