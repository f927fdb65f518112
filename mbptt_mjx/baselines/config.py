"""The settings of one baseline run (no gymnasium, SB3, torch or JAX: the CLI builds its options from them).

Each field's trailing comment is its ``--help`` text (commands/options.py).
"""

from __future__ import annotations

import dataclasses
import math
import numbers

from mbptt_mjx.maze.mazes import MAZES

ENVS = ("maze", "organism")
# Which Stable-Baselines3 agents fit which env: the maze's actions are discrete, the organism's continuous.
ALGOS = {"maze": ("ppo", "a2c", "dqn"), "organism": ("a2c", "sac", "ddpg", "td3", "ppo")}
MAZE_MEMORY = ("table", "none")  # the memory bits C[y, x, :] in the observation, or not
ORGANISM_TASKS = ("fixed", "poe")
ORGANISM_BODIES = ("analytic", "mjx")
OFF_POLICY = ("sac", "ddpg", "td3")
CELL_NAMES = ("none", "identity", "mgu", "gru", "lstm", "caru")  # memory.CELLS (a test checks), without importing JAX


def check_choice(name: str, value, allowed) -> None:
    """ValueError naming `value` and the `allowed` ones unless `value` is one of them."""
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"unknown {name} {value!r}; choose one of {', '.join(allowed)}")


def check_organism_kwargs(body, task, memory, memory_nodes, action_scale) -> None:
    """The organism envs' kwargs (gymnasium ``mbptt/Organism-v0`` and the Brax adapter):
    a ValueError that names the bad value and what is allowed."""
    check_choice("body", body, ORGANISM_BODIES)
    check_choice("task", task, ORGANISM_TASKS)
    check_choice("memory", memory, CELL_NAMES)
    if isinstance(memory_nodes, bool) or not isinstance(memory_nodes, numbers.Integral) or memory_nodes < 1:
        raise ValueError(f"memory_nodes must be a positive integer, got {memory_nodes!r}")
    if (isinstance(action_scale, bool) or not isinstance(action_scale, numbers.Real)
            or not math.isfinite(action_scale) or action_scale <= 0):
        raise ValueError(f"action_scale must be a positive number, got {action_scale!r}")


@dataclasses.dataclass(frozen=True)
class BaselineConfig:
    """One baseline run: an SB3 agent on one of our envs, scored by our evaluation."""

    env: str = dataclasses.field(default="maze", metadata={"choices": ENVS})  # which of our environments
    algo: str = "ppo"  # Stable-Baselines3 agent (maze: ppo, a2c, dqn; organism: a2c, sac, ddpg, td3, ppo)
    maze: str = dataclasses.field(default="cross", metadata={"choices": tuple(MAZES)})  # maze only: which built-in maze
    memory: str | None = None  # maze: table (the memory bits C[y,x,:] observed) or none; organism: the memory cell (none, identity, mgu, gru, lstm, caru); default table / mgu
    task: str = dataclasses.field(default="poe", metadata={"choices": ORGANISM_TASKS})  # organism only: fixed food (ch. 4) or the partially observable random food pile (ch. 5/6)
    body: str = dataclasses.field(default="analytic", metadata={"choices": ORGANISM_BODIES})  # organism only: thesis kinematics or the MJX point mass
    memory_nodes: int = 20  # organism only: m, memory nodes
    action_scale: float = 5.0  # organism only: the env multiplies the agent's actions in [-1, 1] by this
    timesteps: int = 100_000  # environment steps of training per seed (the same budget for every agent)
    seeds: int = 1  # seeds 0..K-1, trained one after the other
    eval_every: int | None = None  # environment steps between evaluations of the learning curve (default: timesteps / 10)
    lr: float | None = None  # learning rate (default: the library default for the maze, 1e-3 for the organism as in the thesis)
    update_every: int = 3000  # organism, off-policy agents (sac, ddpg, td3): environment steps between updates, one gradient step per collected step (the thesis: 3,000 = BPTT's 100 x 30 steps per update)
    val_episodes: int = 10_000  # organism only: size of the fixed validation set (the trainer's, seed 20231)

    def __post_init__(self):
        if self.env not in ENVS:
            raise ValueError(f"unknown env {self.env!r}; choose one of {', '.join(ENVS)}")
        if self.algo not in ALGOS[self.env]:
            raise ValueError(f"algorithm {self.algo!r} does not run on the {self.env} (its actions are "
                             f"{'discrete' if self.env == 'maze' else 'continuous'}); choose one of "
                             f"{', '.join(ALGOS[self.env])}")
        if self.env == "maze" and self.maze not in MAZES:
            raise ValueError(f"unknown maze {self.maze!r}; choose one of {', '.join(MAZES)}")
        allowed = MAZE_MEMORY if self.env == "maze" else CELL_NAMES
        if self.memory is not None and self.memory not in allowed:
            raise ValueError(f"unknown memory {self.memory!r} for the {self.env}; choose one of {', '.join(allowed)}")
        if self.task not in ORGANISM_TASKS:
            raise ValueError(f"unknown task {self.task!r}; choose one of {', '.join(ORGANISM_TASKS)}")
        if self.body not in ORGANISM_BODIES:
            raise ValueError(f"unknown body {self.body!r}; choose one of {', '.join(ORGANISM_BODIES)}")
        for name in ("timesteps", "seeds", "memory_nodes", "update_every", "val_episodes"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name.replace('_', '-')} must be a positive integer, got {v!r}")
        if self.eval_every is not None and (not isinstance(self.eval_every, int) or self.eval_every < 1):
            raise ValueError(f"eval-every must be a positive integer, got {self.eval_every!r}")
        if self.lr is not None and not self.lr > 0:
            raise ValueError(f"lr must be a positive number, got {self.lr!r}")
        if not self.action_scale > 0:
            raise ValueError(f"action-scale must be a positive number, got {self.action_scale!r}")

    @property
    def memory_name(self) -> str:
        return self.memory or ("table" if self.env == "maze" else "mgu")

    @property
    def eval_interval(self) -> int:
        return self.eval_every or max(1, self.timesteps // 10)

    def label(self) -> str:
        where = self.maze if self.env == "maze" else f"{self.task}-{self.body}"
        return f"{self.env}-{where}-{self.memory_name}-{self.algo}"
