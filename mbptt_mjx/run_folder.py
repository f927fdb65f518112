"""Run folders nothing can clobber: one writer at a time, and resume that
honours the run's own records. JAX-free. See docs/run_folders.md.

* `RunLock`: an OS-level lock (`fcntl.flock`) on DIR/.lock, held for the
  run's life. The kernel drops it when its process ends, however it ends
  (return, exception, SIGTERM, kill -9), so a lock left by a killed process is
  never in the way; the holder writes its pid, host, command and start time
  inside, and a second writer is refused with one line naming it.
* `resume_changes`: every recorded setting of a checkpoint compared with the
  settings of the command that wants to resume it. A difference that would
  change the experiment is refused, naming the setting and both values; the
  few settings that may safely change are returned, to be recorded in the
  checkpoint's `resumed` list (`resume_entry`).
* `json_text`: strict JSON for everything written for others to read (`--json`
  output, metrics.json): RFC 8259, a non-finite number (which Python's `json`
  would write as the non-JSON tokens `NaN` / `Infinity`) written as `null`,
  and `allow_nan=False` so that nothing else slips through.
"""

from __future__ import annotations

import datetime
import errno
import fcntl
import json
import math
import os
import socket
import sys
import time
from pathlib import Path
from typing import Any, Mapping

LOCK_NAME = ".lock"

# Settings a resumed run may change: name -> why that is safe. Anything else
# recorded in a checkpoint's metadata (outside RUN_STATE) must match.
SAFE_TO_CHANGE = {
    "train.iterations": "extends (or ends) the same run; a cosine schedule is recomputed over the new total",
}
# Metadata keys that record the run's progress, not its settings.
RUN_STATE = ("iteration", "history", "guard_best", "resumed")


class RunFolderError(Exception):
    """A run folder cannot be used as asked (locked by another process, or a
    resume that would change the experiment); the message is one line."""


def finite(obj: Any) -> Any:
    """`obj` with every non-finite float replaced by None, NumPy scalars and
    arrays turned into Python numbers and lists, tuples into lists."""
    if isinstance(obj, bool) or obj is None or isinstance(obj, (int, str)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    tolist = getattr(obj, "tolist", None)  # NumPy / JAX scalars and arrays
    if tolist is not None:
        return finite(tolist())
    return obj  # json.dumps names anything it cannot write


def json_text(obj: Any, *, indent: int | None = None) -> str:
    """Strict JSON text of `obj` (non-finite numbers as null)."""
    return json.dumps(finite(obj), indent=indent, allow_nan=False)


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")


def _holder_text(info: Mapping[str, Any] | None) -> str:
    if not info:
        return "another process (it has not recorded itself yet)"
    text = f"pid {info.get('pid', '?')} on host {info.get('host', '?')}"
    if info.get("started"):
        text += f" since {info['started']}"
    if info.get("command"):
        text += f" ({info['command']})"
    return text


class RunLock:
    """Exclusive ownership of a run folder, held from `acquire` to `release`
    (or the process's end). Use as a context manager.

    `previous`: what a holder that died without releasing the lock (killed)
    had written in it, or None."""

    def __init__(self, run_dir: str | os.PathLike, command: str | None = None):
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_NAME
        self.command = command if command is not None else " ".join(["mbptt", *sys.argv[1:]])
        self.previous: dict | None = None
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> "RunLock":
        """Take the lock or raise RunFolderError naming its holder (the run
        folder must exist)."""
        if self._fd is not None:
            return self
        for _ in range(10):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)  # umask applies
            except OSError as e:
                raise RunFolderError(
                    f"cannot lock run folder {str(self.run_dir)!r} ({e.strerror or e})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as e:
                holder = _read_info(fd)
                # the holder writes its record just after it takes the lock: a refusal that comes
                # in between waits a moment for it, so that it can name the holder
                deadline = time.monotonic() + 1.0
                while holder is None and time.monotonic() < deadline:
                    time.sleep(0.01)
                    holder = _read_info(fd)
                os.close(fd)
                if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise RunFolderError(
                        f"run folder {str(self.run_dir)!r} is in use by {_holder_text(holder)}; wait for it "
                        "to finish or choose another --out (nothing was changed)") from None
                raise RunFolderError(
                    f"cannot lock run folder {str(self.run_dir)!r} ({e.strerror or e}; a file system "
                    "without flock support?)") from None
            # The lock file may have been removed (with its folder) and made anew
            # between our open and our flock: then we hold a lock nobody else sees.
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            self.previous = _read_info(fd)  # non-empty: its holder was killed
            info = {"pid": os.getpid(), "host": socket.gethostname(), "command": self.command, "started": _now()}
            os.ftruncate(fd, 0)
            os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)
            self._fd = fd
            return self
        raise RunFolderError(f"cannot lock run folder {str(self.run_dir)!r} (its lock file keeps being replaced)")

    def release(self) -> None:
        """Clear the holder's record and drop the lock (idempotent)."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        try:
            os.ftruncate(fd, 0)  # an empty lock file: released cleanly
        except OSError:
            pass
        finally:
            os.close(fd)  # closing the last descriptor drops the flock

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _read_info(fd: int) -> dict | None:
    try:
        text = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip()
    except OSError:
        return None
    if not text:
        return None
    try:
        info = json.loads(text)
    except ValueError:
        return {"command": text[:200]}
    return info if isinstance(info, dict) else None


def holder(run_dir: str | os.PathLike) -> dict | None:
    """What the current holder of `run_dir`'s lock wrote in it, or None if the
    folder is not locked now."""
    path = Path(run_dir) / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return _read_info(fd) or {}
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


class RunFolder:
    """A run folder claimed for one command's life: created if missing, checked
    writable, locked (`RunLock`); on `close(failed=True)` a folder this claim
    created and that holds nothing but its lock (and empty folders) is removed
    again, so a command that fails on its settings leaves nothing behind.

        with RunFolder("runs/x") as d:   # d: the Path, locked
            ...
    """

    def __init__(self, path: str | os.PathLike, command: str | None = None):
        self.path = Path(path)
        self.lock = RunLock(self.path, command)
        self._created: list[Path] = []  # folders this claim made, outermost first

    def open(self) -> Path:
        missing = []
        p = self.path
        while not p.exists() and p != p.parent:
            missing.append(p)
            p = p.parent
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self._created = [m for m in reversed(missing) if m.is_dir()]
            probe = self.path / f".write_test.{os.getpid()}"
            probe.write_text("ok")
            probe.unlink()
        except OSError as e:
            self._remove_created()
            raise RunFolderError(f"output folder {str(self.path)!r} is not writable ({e.strerror or e})") from None
        try:
            self.lock.acquire()
        except BaseException:
            self._remove_created()
            raise
        return self.path

    def close(self, failed: bool = False) -> None:
        try:
            if failed and self._created and _only_scaffolding(self.path):
                (self.path / LOCK_NAME).unlink(missing_ok=True)  # still held: nobody can claim it meanwhile
                self._remove_created()
        finally:
            self.lock.release()

    def _remove_created(self) -> None:
        for d in sorted(self._created, key=lambda p: len(p.parts), reverse=True):
            for sub in sorted((q for q in d.rglob("*") if q.is_dir()), key=lambda p: len(p.parts), reverse=True):
                try:
                    sub.rmdir()
                except OSError:
                    pass
            try:
                d.rmdir()
            except OSError:
                pass  # not empty after all: keep it
        self._created = []

    def __enter__(self) -> Path:
        return self.open()

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(failed=exc_type is not None)


def _only_scaffolding(d: Path) -> bool:
    """True if `d` holds nothing but the lock file and empty folders."""
    for q in d.rglob("*"):
        if q.is_dir():
            continue
        if q.parent == d and q.name == LOCK_NAME:
            continue
        return False
    return True


# ---------------------------------------------------------------- resume


def flatten(tree: Any, prefix: str = "") -> dict[str, Any]:
    """{"a.b.c": leaf} of nested dicts (lists are leaves), JSON-normalised
    (tuples become lists) so that recorded and new settings compare equal."""
    tree = json.loads(json.dumps(tree))
    out: dict[str, Any] = {}

    def walk(node: Any, path: str) -> None:
        if isinstance(node, dict) and node:
            for k, v in node.items():
                walk(v, f"{path}.{k}" if path else str(k))
        else:
            out[path] = node

    walk(tree, prefix)
    return out


_MISSING = object()


def _show(v: Any) -> str:
    return "(not recorded)" if v is _MISSING else json.dumps(v)


def resume_changes(
    recorded: Mapping[str, Any],
    requested: Mapping[str, Any],
    *,
    source: str = "the checkpoint",
    safe: Mapping[str, str] = SAFE_TO_CHANGE,
    flags: Mapping[str, str] | None = None,
) -> list[dict]:
    """Compare every setting recorded in a checkpoint's metadata with the
    settings a resuming command asks for.

    `recorded`, `requested`: metadata dicts (nested); the keys of RUN_STATE are
    progress, not settings, and are ignored. A difference in a setting outside
    `safe` raises one RunFolderError naming each such setting (with its option
    from `flags` where known) and both values; the differences in `safe`
    settings are returned as [{"setting", "recorded", "now"}]."""
    old = flatten({k: v for k, v in recorded.items() if k not in RUN_STATE})
    new = flatten({k: v for k, v in requested.items() if k not in RUN_STATE})
    flags = flags or {}
    allowed, refused = [], []
    for name in sorted(set(old) | set(new)):
        a, b = old.get(name, _MISSING), new.get(name, _MISSING)
        if a == b and (a is _MISSING) == (b is _MISSING):
            continue
        if name in safe and a is not _MISSING and b is not _MISSING:
            allowed.append({"setting": name, "recorded": a, "now": b})
            continue
        label = f"{name} ({flags[name]})" if name in flags else name
        refused.append(f"{label} was {_show(a)}, now {_show(b)}")
    if refused:
        raise RunFolderError(
            f"cannot resume {source}: it would change the experiment: {'; '.join(refused)} "
            f"(only {', '.join(sorted(safe)) or 'nothing'} may change on --resume; pass the recorded "
            "values or start a new --out)")
    return allowed


def resume_entry(at_iteration: int, checkpoint: str, changes: list[dict],
                 skipped: list[str] | None = None) -> dict:
    """One record of a resume, for the metadata's `resumed` list."""
    entry = {"at_iteration": int(at_iteration), "checkpoint": checkpoint, "time": _now(), "changed": changes}
    if skipped:
        entry["skipped_corrupt"] = list(skipped)
    return entry
