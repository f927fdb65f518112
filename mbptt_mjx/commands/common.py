"""Pieces every command group shares: training options, run folders, JSON output.

Conventions (all commands): `--json` prints exactly one strict JSON object on
stdout (progress and logs go to stderr; non-finite numbers are null); `--out`
names files or folders to write; a CHECKPOINT argument is a checkpoint file or
a run folder (its newest intact checkpoint). A train command owns its run
folder for its whole life (docs/run_folders.md).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import sys
from pathlib import Path
from typing import Any, Callable, Iterator

from mbptt_mjx.cli import CLIError
from mbptt_mjx.commands.options import (  # noqa: F401 - the number types every group uses
    SEED_LIMIT, add_field_options, episodes_type, field_values, finite_float, nonneg_float, nonneg_int,
    positive_float, positive_int, seed)


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows a default only where there is one worth showing (not None/False)."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False or action.default is argparse.SUPPRESS:
            return action.help
        return super()._get_help_string(action)


def add_train_options(p: argparse.ArgumentParser, *, default_out: str) -> None:
    """Options of every `train` command (defaults None = the experiment's default)."""
    from mbptt_mjx.learn.config import TrainConfig

    g = p.add_argument_group("training (BPTT)")
    add_field_options(g, TrainConfig, TRAIN_OPTIONS, config_defaults=False,
                      extra_help={"rollback": " (organism: 0.5, bicycle: off)"})
    g.add_argument("--devices", type=positive_int,
                   help="shard the trajectory batch over this many devices (default: all JAX sees)")
    g.add_argument("--distributed", action="store_true",
                   help="call jax.distributed.initialize() first (multi-host; see README)")
    g.add_argument("--seeds", type=positive_int, default=1, help="number of seeds trained at once (vmap)")
    g.add_argument("--seed", type=seed, default=0, help="first seed; seeds are S .. S+K-1 (S+K-1 < 2**63)")
    g.add_argument("--out", default=default_out, help="run folder for metrics, checkpoints, figures")
    g.add_argument("--resume", action="store_true", help="continue from the run folder's latest checkpoint")
    g.add_argument("--init-from", metavar="CHECKPOINT",
                   help="start every seed from this checkpoint's first seed's actor (a file or run folder of the "
                        "same command and actor, any body or horizon) with a fresh optimizer, instead of the "
                        "actor's initialisation: a curriculum, or a controller trained on another body fine-tuned")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g.add_argument("--precompile", action="store_true",
                   help="compile the start's programs (the seeds' initialisation, the fixed sets' draws, the first chunk, "
                        "the validation passes) ahead of time on background threads "
                        "(can shorten a GPU run's start-up; on a 2-core CPU it does not pay)")
    g.add_argument("--compile-cache", metavar="DIR",
                   help="keep compiled programs in DIR between runs (JAX's persistent compilation cache), and "
                        "the traced set-up, training and validation programs in DIR/programs, so that a second run of "
                        "the same settings neither compiles nor traces them again ('off': neither; "
                        "MBPTT_PROGRAM_CACHE=off: no traced programs; default: $MBPTT_COMPILE_CACHE, else "
                        "~/.cache/mbptt_mjx/jax)")
    g.add_argument("--json", action="store_true", help="print the final metrics as one JSON object on stdout")


def start_compile_cache(args: argparse.Namespace) -> Path | None:
    """Turn on the persistent compilation cache that --compile-cache names (see
    mbptt_mjx.compile_cache); call before anything compiles. Returns the folder (None: off)."""
    from mbptt_mjx import compile_cache

    folder = compile_cache.resolve(getattr(args, "compile_cache", None))
    try:
        return compile_cache.enable(folder)
    except OSError as e:
        raise CLIError(f"--compile-cache: cannot use {str(folder)!r} ({e.strerror or e}); "
                       "name another folder or pass --compile-cache off") from None


# the TrainConfig fields every `train` command offers (name, type, choices and help: the field's)
TRAIN_OPTIONS = ("iterations", "batch_size", "lr", "optimizer", "schedule", "warmup", "grad_clip",
                 "sampling", "rollback", "monitor_episodes", "eval_every", "val_episodes", "microbatch", "remat",
                 "unroll")


def train_config(args: argparse.Namespace, defaults: Any) -> Any:
    """`defaults` (a TrainConfig) overridden by the options the user gave
    (--grad-clip 0: no clipping; --rollback 0: no guard)."""
    try:
        return dataclasses.replace(defaults, **field_values(args, type(defaults), TRAIN_OPTIONS))
    except ValueError as e:
        raise CLIError(str(e)) from None


def train_seeds(args: argparse.Namespace) -> list[int]:
    """The seeds S .. S+K-1 of --seed S --seeds K."""
    last = args.seed + args.seeds - 1
    if last >= SEED_LIMIT:
        raise CLIError(f"--seed {args.seed} --seeds {args.seeds}: the last seed {last} is beyond 2**63 - 1")
    return list(range(args.seed, last + 1))


@contextlib.contextmanager
def run_folder(path: str | os.PathLike, *, resume: bool) -> Iterator[Path]:
    """The run folder, created if missing, writable, and locked for the `with`
    block (one writer at a time; a second is refused naming the holder). A run
    folder that holds checkpoints is refused without --resume (checked under
    the lock). If the block fails, a folder this created that holds nothing
    but its lock is removed again."""
    from mbptt_mjx import checkpoint as ckpt
    from mbptt_mjx.run_folder import RunFolder, RunFolderError

    claim = RunFolder(path)
    try:
        d = claim.open()
    except RunFolderError as e:
        raise CLIError(str(e)) from None
    failed = True
    try:
        prev = claim.lock.previous
        if prev:
            log(f"note: {str(d)!r} was last locked by pid {prev.get('pid', '?')} on host {prev.get('host', '?')} "
                "which ended without releasing it (killed?); taking it over")
        if not resume and ckpt.list_checkpoints(d):
            raise CLIError(
                f"output folder {str(d)!r} already holds a run; pass --resume to continue it "
                "or choose another --out (nothing was overwritten)"
            )
        yield d
        failed = False
    finally:
        claim.close(failed=failed)


def prepare_out_dir(path: str | os.PathLike) -> Path:
    """An output folder for figures (not a run): created if missing, checked writable."""
    d = Path(path)
    try:
        d.mkdir(parents=True, exist_ok=True)
        probe = d / f".write_test.{os.getpid()}"
        probe.write_text("ok")
        probe.unlink()
    except OSError as e:
        raise CLIError(f"output folder {str(d)!r} is not writable ({e.strerror or e})") from None
    return d


# recorded setting (last part of its dotted name) -> the option that sets it, where the names differ
_OPTION_OF = {"horizon": "steps", "sensor": "no_sensor"}


def _flags(names: list[str], args: argparse.Namespace) -> dict[str, str]:
    options = vars(args)
    out = {}
    for name in names:
        if name == "seeds":
            out[name] = "--seed/--seeds"
            continue
        last = name.rsplit(".", 1)[-1]
        dest = _OPTION_OF.get(last, last)
        if dest in options:
            out[name] = "--" + dest.replace("_", "-")
    return out


def resume_meta(out_dir: Path, args: argparse.Namespace, meta: dict, train: Any, seeds: list[int],
                normalise: Callable[[dict], dict]) -> dict:
    """`meta` for a run that --resume continues: every setting recorded in the
    run folder's newest intact checkpoint must equal the command line's
    (run_folder.resume_changes; only --iterations may change), and the resume is
    appended to the metadata's `resumed` list. A fresh run's `meta` is returned
    as it is. `normalise(config)`: the recorded experiment config as the
    current code writes it (defaults of newer fields filled in)."""
    from mbptt_mjx import checkpoint as ckpt
    from mbptt_mjx.learn.train import TrainConfig
    from mbptt_mjx.run_folder import RunFolderError, flatten, resume_changes, resume_entry

    if not args.resume or not ckpt.list_checkpoints(out_dir):
        return meta
    try:
        path, skipped = ckpt.latest_intact(out_dir)
        recorded = ckpt.load_meta(path)
    except ckpt.CheckpointError as e:
        raise CLIError(str(e)) from None
    if skipped:
        log(f"--resume: {ckpt.skipped_message(path, skipped)} (set aside as *.corrupt)")
    try:
        from mbptt_mjx.learn.fit import History

        old = {k: v for k, v in recorded.items()}
        old["config"] = normalise(recorded["config"])
        old["train"] = dataclasses.asdict(TrainConfig(**recorded["train"]))
        History(**recorded["history"]), int(recorded["iteration"]), [int(s) for s in recorded["seeds"]]
    except CLIError:
        raise
    except Exception as e:  # noqa: BLE001 - a hand-edited or foreign checkpoint
        raise CLIError(f"checkpoint {str(path)!r} does not describe a run of this command "
                       f"({type(e).__name__}: {ckpt.one_line(e)})") from None
    new = dict(meta, seeds=[int(s) for s in seeds], train=dataclasses.asdict(train.cfg),
               actor=dataclasses.asdict(train.actor))
    flags = _flags(sorted(set(flatten(old)) | set(flatten(new))), args)
    try:
        changes = resume_changes(old, new, source=repr(str(out_dir)), flags=flags)
    except RunFolderError as e:
        raise CLIError(str(e)) from None
    for c in changes:
        log(f"--resume: {c['setting']} {c['recorded']} -> {c['now']} (recorded in the checkpoint's 'resumed' list)")
    entry = resume_entry(int(recorded.get("iteration", 0)), path.name, changes, [p.name for p, _ in skipped])
    return dict(meta, resumed=list(recorded.get("resumed", [])) + [entry])


def emit_json(obj: Any) -> None:
    """One strict JSON object on stdout (non-finite numbers as null)."""
    from mbptt_mjx.run_folder import json_text

    sys.stdout.write(json_text(obj) + "\n")
    sys.stdout.flush()


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def machine_info() -> dict:
    """What the run ran on, for metrics.json: JAX's first device, its count, the host's CPUs and their
    vector extension."""
    import platform

    import jax

    from mbptt_mjx.host import cpu_vector_isa

    dev = jax.devices()[0]
    return {"device": dev.device_kind, "platform": dev.platform, "device_count": jax.device_count(),
            "cpu_count": os.cpu_count(), "processor": platform.machine(), "vector_isa": cpu_vector_isa(),
            "jax": jax.__version__}


def metrics_from_history(hist: Any) -> dict:
    """The metrics.json shape every train command writes."""
    import numpy as np

    final = hist.validation_reward[-1] if hist.validation_reward else []
    return {
        "final_validation_reward": float(np.mean(final)) if final else None,
        "per_seed_final_validation_reward": [float(x) for x in final],
        "train_time_s": hist.wall_time[-1] if hist.wall_time else 0.0,  # compile included, resumed runs add up
        "rollback_count": len(hist.rollbacks),
        "machine": machine_info(),
        "curve": {
            "iteration": list(hist.iteration),
            "validation_reward": hist.validation_reward,
            "validation_survival": hist.validation_survival,
            "train_return": hist.train_return,
            "wall_time_s": hist.wall_time,
            "monitor_reward": hist.monitor_reward,  # the divergence guard's fixed set (empty when off)
        },
        "rollbacks": hist.rollbacks,  # [iteration, seed index, monitor return that triggered it]
    }


def config_changes(old: Any, new: Any, prefix: str = "") -> list[str]:
    """'key old -> new' for each setting that differs between two experiment configs (JSON dicts; nested
    dicts by dotted key); [] if either is not a dict."""
    if not isinstance(old, dict) or not isinstance(new, dict):
        return []
    out = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k), new.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            out += config_changes(a, b, f"{prefix}{k}.")
        elif a != b:
            out.append(f"{prefix}{k} {a!r} -> {b!r}")
    return out


def start_params(args: argparse.Namespace, rebuild: Callable[[dict], Any], actor: Any,
                 meta: dict) -> tuple[Any, dict]:
    """(one seed's actor parameters of --init-from, `meta` with them recorded as "init_from"), or
    (None, `meta`) without the option. `rebuild` is the command's; the checkpoint must be of the same
    command and `actor`."""
    if not getattr(args, "init_from", None):
        return None, meta
    import jax

    from mbptt_mjx import checkpoint as ckpt

    try:  # a run folder's newest intact checkpoint, found (and verified) once
        where = ckpt.resolve(args.init_from, warn=log)
    except ckpt.CheckpointError as e:
        raise CLIError(str(e)) from None
    train, ts, source = load_checkpoint(str(where), rebuild)
    if train.actor != actor:
        raise CLIError(f"--init-from {args.init_from}: its actor {dataclasses.asdict(train.actor)} is not this "
                       f"run's {dataclasses.asdict(actor)}")
    changes = config_changes(source.get("config"), meta.get("config"))
    if changes:  # allowed (a start for another horizon, speed, ...), but said: a forgotten option shows here
        log(f"--init-from {args.init_from}: this run's experiment differs from the checkpoint's in "
            f"{'; '.join(changes)}")
    params = jax.tree_util.tree_map(lambda x: x[0], ts.params)
    return params, dict(meta, init_from={"checkpoint": str(where), "iteration": source["iteration"],
                                         "seed": int(source["seeds"][0]), "config": source.get("config")})


def fit_run(train: Any, seeds: list[int], out_dir: Path, meta: dict, *, resume: bool,
            progress: bool, precompile: bool = False, extra_metrics: Callable[[], dict] | None = None,
            start: Any = None) -> tuple[Any, Any, dict]:
    """Train with checkpoints and a metrics.json rewritten atomically after each
    chunk; every failure (NaN, a checkpoint that cannot be read or written, a
    full disk) becomes one CLIError line."""
    from mbptt_mjx import checkpoint as ckpt
    from mbptt_mjx.learn.fit import NonFiniteError, fit

    def write(_it, _ts, hist):
        ckpt.atomic_write_json(out_dir / "metrics.json", dict(metrics_from_history(hist), **meta))

    try:
        ts, hist = fit(train, seeds, out_dir=out_dir, meta=meta, resume=resume, progress=progress, hooks=[write],
                       precompile=precompile, start_params=start,
                       # what the env is (the experiment and its configuration): the traced programs' key
                       program_key={k: meta.get(k) for k in ("experiment", "config")})
        metrics = dict(metrics_from_history(hist), **meta)
        if extra_metrics is not None:
            metrics.update(extra_metrics())
        ckpt.atomic_write_json(out_dir / "metrics.json", metrics)
    except NonFiniteError as e:
        raise CLIError(str(e)) from None
    except (ckpt.CheckpointError, OSError) as e:
        if isinstance(e, ckpt.CheckpointError):
            msg = str(e)
        else:
            msg = f"could not write {str(e.filename)!r} ({e.strerror or e})" if e.filename else f"{e.strerror or e}"
        kept = ckpt.list_checkpoints(out_dir)
        if kept:
            msg += f"; the last checkpoint {kept[-1].name} is intact (--resume continues from it)"
        raise CLIError(msg) from None
    return ts, hist, metrics


def load_checkpoint(path: str, rebuild: Callable[[dict], Any]) -> tuple[Any, Any, dict]:
    """(train, train state, meta) of a checkpoint file or run folder (its
    newest intact checkpoint; newer corrupt ones are skipped, saying so).

    `rebuild(meta)` returns the :class:`~mbptt_mjx.learn.train.Train` the run was trained with.
    """
    from mbptt_mjx import checkpoint as ckpt

    try:
        p = ckpt.resolve(path, warn=log)
        arrays, meta = ckpt.read(p)
        train = rebuild(meta)
        ts = ckpt.pour(p, arrays, train.init(meta["seeds"]))
        meta["iteration"] = int(meta["iteration"])
    except (ckpt.CheckpointError, CLIError) as e:
        raise CLIError(str(e)) from None
    except Exception as e:  # noqa: BLE001 - hand-edited or foreign metadata: say so in one line
        raise CLIError(f"checkpoint {path!r} does not describe a run of this command "
                       f"({type(e).__name__}: {ckpt.one_line(e)})") from None
    return train, ts, meta


def train_config_from_meta(meta: dict) -> Any:
    from mbptt_mjx.learn.train import TrainConfig

    return TrainConfig(**meta["train"])


def init_distributed(args: argparse.Namespace) -> None:
    """Multi-host start-up: every host runs the same command with --distributed."""
    if getattr(args, "distributed", False):
        import jax

        try:
            jax.distributed.initialize()
        except (ValueError, RuntimeError) as e:
            raise CLIError(f"--distributed: jax.distributed.initialize() failed ({' '.join(str(e).split())}); "
                           "it needs a cluster it can detect (SLURM, ...) or a coordinator address in "
                           "JAX's environment variables; on one host leave --distributed out") from None


def make_train(env: Any, actor: Any, cfg: Any, devices: int | None = None) -> Any:
    """`learn.train.make_train`, with its configuration errors (e.g. a batch that
    does not divide over the devices) turned into clear CLI errors."""
    from mbptt_mjx.learn.train import make_train as make

    try:
        return make(env, actor, cfg, devices=devices)
    except ValueError as e:
        raise CLIError(str(e)) from None
