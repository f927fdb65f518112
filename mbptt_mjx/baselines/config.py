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
    seeds: int = 1  # seeds first_seed..first_seed+K-1, trained one after the other
    first_seed: int = 0  # the first of them (a later range adds seeds to an earlier result: sb3.merge_results)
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
        if not isinstance(self.first_seed, int) or isinstance(self.first_seed, bool) or self.first_seed < 0:
            raise ValueError(f"first-seed must be a non-negative integer, got {self.first_seed!r}")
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


COMPARE_LEARNERS = ("bptt", "apg", "ppo")  # scripts/compare_brax.py: our BPTT, Brax APG, Brax PPO


@dataclasses.dataclass(frozen=True)
class BraxCompareConfig:
    """scripts/compare_brax.py: Brax APG and PPO beside our BPTT on the POE task (MGU memory), each
    scored on the BPTT trainer's fixed validation set. Times run from each trainer's start
    (env construction and compiles included; validations excluded, and reported apart)."""

    body: str = dataclasses.field(default="mjx", metadata={"choices": ORGANISM_BODIES})  # organism body: the MJX point mass (mjx.step) or the thesis's kinematics
    seed: int = 0  # seed of every learner (parameters, batches)
    budget_s: float = 600.0  # per learner: stop at the first validation after this many seconds of training (compile included, validations excluded)
    stop_at_last_target: bool = True  # stop a learner at the first validation that reaches the highest target
    val_episodes: int = 10_000  # episodes of the fixed validation set (seed 20231, the BPTT trainer's)
    action_scale: float = 5.0  # Brax: the env multiplies the policy's actions in [-1, 1] by this
    bptt_eval_every: int = 10  # BPTT: iterations between validations (its default chunk is 250)
    apg_envs: int = 300  # APG: parallel envs (trajectories per update)
    apg_horizon: int = 30  # APG: steps per gradient window (30: one episode; 60, two with an auto-reset between, reached 23 later in the tuning: docs/baselines.md)
    apg_lr: float = 3e-3  # APG: initial learning rate
    apg_decay: float = 0.9998  # APG: learning-rate decay per update (Brax's exponential schedule; Brax's default 0.997)
    apg_updates: int = 20_000  # APG: policy updates at most
    apg_eval_every: int = 100  # APG: updates between validations
    apg_hidden: int = 20  # APG: tanh units of the actor's one hidden layer (lecun-uniform init, no LayerNorm)
    ppo_envs: int = 256  # PPO: parallel envs
    ppo_steps: int = 30_000_000  # PPO: environment steps at most
    ppo_eval_every: int = 1_000_000  # PPO: environment steps between validations
    ppo_lr: float = 3e-4  # PPO: learning rate (Adam)
    ppo_hidden: int = 64  # PPO: units of each of the two hidden layers of the policy and the value networks
    ppo_unroll: int = 10  # PPO: steps per unroll
    ppo_minibatches: int = 8  # PPO: minibatches per batch
    ppo_batch: int = 256  # PPO: unrolls per minibatch
    ppo_epochs: int = 4  # PPO: passes over each batch
    ppo_entropy: float = 1e-2  # PPO: entropy bonus
    ppo_discount: float = 0.97  # PPO: discount (an episode is 30 steps)

    def __post_init__(self):
        check_choice("body", self.body, ORGANISM_BODIES)
        for f in dataclasses.fields(self):
            v, name = getattr(self, f.name), f.name.replace("_", "-")
            low = 0 if f.name == "seed" else 1
            if f.type == "int" and (isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < low):
                raise ValueError(f"{name} must be {'an integer >= 0' if low == 0 else 'a positive integer'}, got {v!r}")
            if f.type == "float" and (isinstance(v, bool) or not isinstance(v, numbers.Real)
                                      or not math.isfinite(v) or v <= 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        if not self.apg_decay <= 1:
            raise ValueError(f"apg-decay must be in (0, 1], got {self.apg_decay!r}")
        if not self.ppo_discount <= 1:
            raise ValueError(f"ppo-discount must be in (0, 1], got {self.ppo_discount!r}")
        if (self.ppo_batch * self.ppo_minibatches) % self.ppo_envs:
            raise ValueError(f"ppo-batch x ppo-minibatches ({self.ppo_batch} x {self.ppo_minibatches}) must be a "
                             f"multiple of ppo-envs ({self.ppo_envs}): Brax's PPO collects whole unrolls of every env")
