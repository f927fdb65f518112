"""The organism experiment: one typed config -> env (task + body + memory) and actor.

Bodies are looked up by name: "analytic" (the thesis kinematics,
:class:`~mbptt_mjx.bodies.point_mass.PointMassBody`) and "mjx" (the MJCF point
mass in `models/organism.xml`, differentiated through `mjx.step`,
:class:`~mbptt_mjx.bodies.point_mass_mjx.MJXPointMassBody`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from mbptt_mjx.bodies.point_mass import PointMassBody
from mbptt_mjx.env import Env
from mbptt_mjx.memory import CELLS, check_memory, with_memory
from mbptt_mjx.policy import ActorConfig
from mbptt_mjx.tasks.organism import OrganismEnv, OrganismTaskConfig

BODIES = ("analytic", "mjx")


@dataclasses.dataclass(frozen=True)
class OrganismConfig:
    body: str = dataclasses.field(default="analytic", metadata={"choices": BODIES})  # thesis kinematics, or the MJCF point mass differentiated through mjx.step
    task: OrganismTaskConfig = OrganismTaskConfig()
    memory: str = dataclasses.field(default="mgu", metadata={"choices": tuple(CELLS)})  # memory cell inside the env step
    memory_nodes: int = 20  # m, memory nodes
    gate_bias: float = 0.0  # initial bias that makes the memory gates keep their state (MGU/GRU/CARU write gate -B, LSTM forget gate +B; memory.retain_bias); 0 = the thesis's zero biases
    # 1 x 20 tanh as in the thesis, plus dense shortcuts (input -> output), see docs/organism.md
    actor: ActorConfig = ActorConfig(hidden=(20,), shortcuts=True)

    def __post_init__(self):
        if self.body not in BODIES:
            raise ValueError(f"unknown body {self.body!r}; choose one of {', '.join(BODIES)}")
        check_memory(self.memory, self.memory_nodes)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> "OrganismConfig":
        d = dict(d)
        d["task"] = OrganismTaskConfig(**d["task"])
        a = dict(d["actor"])
        a["hidden"] = tuple(a["hidden"])
        d["actor"] = ActorConfig(**a)
        return cls(**d)


def make_body(name: str, **kwargs: Any) -> Any:
    if name == "analytic":
        return PointMassBody(**kwargs)
    if name == "mjx":
        import threading

        import jax

        # Start the JAX backend (on a GPU, CUDA initialisation: seconds) while
        # mujoco.mjx imports (seconds too); jax serialises backend start-up itself.
        threading.Thread(target=jax.devices, daemon=True, name="jax-backend-start").start()
        from mbptt_mjx.bodies.point_mass_mjx import MJXPointMassBody

        return MJXPointMassBody(**kwargs)
    raise ValueError(f"unknown body {name!r}; choose one of {', '.join(BODIES)}")


def make_env(cfg: OrganismConfig) -> Env:
    """The memory-wrapped organism env of `cfg`."""
    return with_memory(OrganismEnv(make_body(cfg.body), cfg.task), cfg.memory, cfg.memory_nodes, cfg.gate_bias)


def default_train_config(cfg: OrganismConfig):
    """The tuned training defaults for `cfg` (docs/organism.md says how they were chosen).

    A peak lr of 1e-2 with cosine decay and global-norm clipping at 1 learns
    about 3x faster than the thesis's constant 1e-3; at that rate a seed
    sometimes falls into a worse basin, which the divergence guard
    (rollback 0.5) repairs. POE trains with muon (orthogonalised momentum for
    the weight matrices, Adam for the biases), 24,000 iterations at batch
    200: over 10 seeds muon ends about 0.2 higher than Adam at the same
    settings and reaches 23.88 in about half the iterations, and this
    longer schedule at the smaller batch ends a further 0.07 higher than
    10,000 iterations at batch 300, for 1.4x the time. Fixed food is easy
    (Adam reaches the bound within a few hundred iterations)."""
    from mbptt_mjx.learn.train import TrainConfig

    common = dict(lr=1e-2, schedule="cosine", grad_clip=1.0, eval_every=250, val_episodes=10_000, rollback=0.5)
    if cfg.task.task == "fixed":
        return TrainConfig(iterations=1000, batch_size=100, **common)
    return TrainConfig(iterations=24_000, batch_size=200, optimizer="muon", **common)
