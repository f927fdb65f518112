"""The BPTT training settings, importable without JAX (the CLI builds its options from them)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

SAMPLINGS = ("iid", "qmc")
OPTIMIZER_NAMES = ("adam", "adamw", "sgd", "muon")  # optax.adam, optax.adamw, optax.sgd, optax.contrib.muon (learn.train)
SCHEDULES = ("constant", "cosine")


def check_microbatch(microbatch, batch: int, what: str | None = None) -> int | None:
    """`microbatch` (trajectories per part of a summed gradient) if it is None or a positive divisor
    of `batch`, else a ValueError naming it and `what` it must divide (default: "the batch of
    `batch` trajectories"). The one rule of TrainConfig, the benchmarks and
    `learn.train.sum_over_microbatches`."""
    if microbatch is None:
        return None
    if isinstance(microbatch, bool) or not isinstance(microbatch, (int, np.integer)) or microbatch <= 0:
        raise ValueError(f"microbatch must be a positive number of trajectories (or None: off), got {microbatch!r}")
    if batch % microbatch:
        raise ValueError(f"microbatch {microbatch} must divide {what or f'the batch of {batch} trajectories'}")
    return int(microbatch)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """BPTT settings (each field's comment is its `--help` text)."""

    iterations: int = 3000  # parameter updates
    batch_size: int = 100  # trajectories per update
    lr: float = 1e-3  # peak learning rate of the optimizer
    optimizer: str = dataclasses.field(default="adam", metadata={"choices": OPTIMIZER_NAMES})  # optax optimizer ("muon": orthogonalised momentum for the weight matrices, Adam for the biases, both at lr)
    schedule: str = dataclasses.field(default="constant", metadata={"choices": SCHEDULES})  # learning-rate schedule ("cosine" decays to lr_final_ratio x lr)
    lr_final_ratio: float = 0.01  # cosine schedule: final lr / peak lr
    warmup: int = 0  # linear learning-rate warm-up iterations
    grad_clip: float | None = None  # clip the gradient's global norm to this value
    eval_every: int = 250  # iterations between validations/checkpoints (one compiled chunk)
    val_episodes: int = 10_000  # size of the fixed validation set (drawn from val_seed)
    val_seed: int = 20231  # the same validation set for every run
    truncate: int | None = None  # truncated-BPTT window in steps (None: full BPTT)
    microbatch: int | None = None  # accumulate the gradient over microbatches of this many trajectories (one scan over them), so that a large batch's intermediates stay in cache (CPU) or fit memory (GPU); the same gradient up to float rounding (None: the whole batch at once)
    remat: bool = False  # recompute each control step in the backward pass (jax.checkpoint; its factorisations kept, rollout.keep_factorisations): gradient memory of the States (and an MJX step's factorisations) alone, not of every step's intermediates, for about one more forward pass
    unroll: int = 1  # control steps per iteration of the rollout's loop (jax.lax.scan's unroll): fewer loop iterations, which can run faster on a GPU, for a longer compile; the same numbers up to float rounding
    sampling: str = dataclasses.field(default="iid", metadata={"choices": SAMPLINGS})  # training starts: i.i.d. draws, or "qmc": a randomly shifted scrambled Sobol point set
    # Divergence guard: after each chunk every seed is scored on a fixed *monitor* set
    # (not the validation set); a seed whose score fell more than `rollback` below its
    # best so far gets its best parameters and optimiser moments back (guard_update).
    rollback: float | None = None  # divergence guard: a seed whose return on the fixed monitor set (not the validation set) falls more than this below its best (a run from --init-from: its start counts as the first) gets its best state back
    monitor_episodes: int = 2000  # size of the divergence guard's fixed monitor set
    monitor_seed: int = 20232  # seed of the monitor set (never the validation set's)
    keep_checkpoints: int = 3  # checkpoints kept in a run folder (the newest)

    def __post_init__(self):
        for name in ("iterations", "batch_size", "eval_every", "val_episodes", "monitor_episodes", "unroll"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v <= 0:
                raise ValueError(f"{name.replace('_', '-')} must be a positive integer, got {v!r}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"lr must be a positive number, got {self.lr!r}")
        if self.optimizer not in OPTIMIZER_NAMES:
            raise ValueError(f"unknown optimizer {self.optimizer!r}; choose one of {', '.join(OPTIMIZER_NAMES)}")
        if self.schedule not in SCHEDULES:
            raise ValueError(f"unknown schedule {self.schedule!r}; choose 'constant' or 'cosine'")
        if self.grad_clip is not None and not self.grad_clip > 0:
            raise ValueError(f"grad-clip must be positive, got {self.grad_clip!r}")
        if self.sampling not in SAMPLINGS:
            raise ValueError(f"unknown sampling {self.sampling!r}; choose one of {', '.join(SAMPLINGS)}")
        if self.rollback is not None and not (self.rollback > 0 and math.isfinite(self.rollback)):
            raise ValueError(f"rollback must be a positive drop of the monitor return (or None: off), got {self.rollback!r}")
        check_microbatch(self.microbatch, self.batch_size, f"batch-size {self.batch_size}")
        if self.truncate is not None and self.truncate <= 0:
            raise ValueError(f"truncate must be a positive window, got {self.truncate!r}")
