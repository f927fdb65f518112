"""One checkpoint format: a .npz of a pytree's leaves plus JSON metadata.

Writes are atomic (temporary file in the same folder, fsync, os.replace), so a
crash or Ctrl-C mid-write leaves the previous checkpoint intact. Loading
needs a *template* pytree of the same structure (rebuilt from the config in
the metadata) and checks every leaf's shape.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from pathlib import Path
from typing import Any

import jax
import numpy as np

CKPT_DIR = "checkpoints"
_CKPT_RE = re.compile(r"ckpt_(\d+)\.npz$")


class CheckpointError(Exception):
    """A checkpoint is missing, unreadable or does not match the expected structure."""


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_json(path: str | os.PathLike, obj: Any) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=2, allow_nan=True) + "\n").encode())


def save(path: str | os.PathLike, tree: Any, meta: dict, extra: Any = None) -> None:
    """Save `tree`'s leaves and `meta` (JSON-able) atomically to `path` (.npz).

    `extra`: an optional second tree of the same structure (e.g. the divergence
    guard's best state), stored beside it; `load` ignores it, `load_extra` reads it."""
    import io

    leaves = jax.tree_util.tree_leaves(tree)
    arrays = {f"leaf_{i:05d}": np.asarray(x) for i, x in enumerate(leaves)}
    if extra is not None:
        arrays.update({f"extra_{i:05d}": np.asarray(x) for i, x in enumerate(jax.tree_util.tree_leaves(extra))})
    arrays["__meta__"] = np.array(json.dumps(meta))
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def load_meta(path: str | os.PathLike) -> dict:
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            return json.loads(str(z["__meta__"]))
    except FileNotFoundError:
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist") from None
    except Exception as e:  # zipfile/np errors on a truncated or foreign file
        raise CheckpointError(f"checkpoint {str(path)!r} is corrupt or not a checkpoint ({e})") from None


def load(path: str | os.PathLike, template: Any, *, prefix: str = "leaf_") -> Any:
    """Leaves of `path` poured into the structure of `template`."""
    path = Path(path)
    load_meta(path)  # clear errors for missing / corrupt files
    leaves, treedef = jax.tree_util.tree_flatten(template)
    with np.load(path, allow_pickle=False) as z:
        names = sorted(k for k in z.files if k.startswith(prefix))
        if len(names) != len(leaves):
            raise CheckpointError(
                f"checkpoint {str(path)!r} has {len(names)} arrays, the model expects {len(leaves)}"
            )
        out = []
        for name, ref in zip(names, leaves):
            arr = z[name]
            if arr.shape != np.shape(ref):
                raise CheckpointError(
                    f"checkpoint {str(path)!r}: array {name} has shape {arr.shape}, expected {np.shape(ref)}"
                )
            out.append(arr)
    return jax.tree_util.tree_unflatten(treedef, out)


def load_extra(path: str | os.PathLike, template: Any) -> Any:
    """The `extra` tree saved with `path` (structure of `template`), or None if it has none."""
    with np.load(Path(path), allow_pickle=False) as z:
        if not any(k.startswith("extra_") for k in z.files):
            return None
    return load(path, template, prefix="extra_")


def checkpoint_path(run_dir: str | os.PathLike, iteration: int) -> Path:
    return Path(run_dir) / CKPT_DIR / f"ckpt_{iteration:08d}.npz"


def list_checkpoints(run_dir: str | os.PathLike) -> list[Path]:
    d = Path(run_dir) / CKPT_DIR
    if not d.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in d.iterdir() if (m := _CKPT_RE.search(p.name))]
    return [p for _, p in sorted(found)]


def resolve(path: str | os.PathLike) -> Path:
    """A checkpoint file, or a run folder's latest checkpoint."""
    p = Path(path)
    if p.is_dir():
        found = list_checkpoints(p)
        if not found:
            raise CheckpointError(f"run folder {str(p)!r} holds no checkpoint (looked in {CKPT_DIR}/)")
        return found[-1]
    if not p.exists():
        raise CheckpointError(f"checkpoint {str(p)!r} does not exist")
    return p


def prune(run_dir: str | os.PathLike, keep: int = 3) -> None:
    for p in list_checkpoints(run_dir)[:-keep]:
        p.unlink(missing_ok=True)
