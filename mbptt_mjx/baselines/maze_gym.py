"""The grid maze of ch. 3 (:class:`mbptt_mjx.maze.env.MazeEnv`) as a gymnasium env.

Observation (sec. 3.3): one-hot y (height values) then one-hot x (width
values); with ``memory=True`` eight more values, the one-hot encoding of the
four memory bits ``C[y, x, N..E]`` (eq. 3.5; each bit as ``[1 - c, c]``).
Actions ``N, S, W, E`` (Discrete(4)); reward -1 per step; an episode ends at
its exit (``terminated``) or after 500 steps (``truncated``); the exit rotates
through the maze's exits, one per episode, as in the thesis.

Seeding: the maze is deterministic, so ``reset(seed=s)`` (any s) restarts the
exit rotation at the first exit, and the same sequence of actions gives the
same episodes; ``reset(options={"exit": i})`` starts an episode that seeks
exit ``i`` (the next episode seeks exit ``i + 1``), which the frozen-policy
tour of :func:`tour_steps` uses. No JAX here (the maze is pure Python).
"""

from __future__ import annotations

import copy
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from mbptt_mjx.maze.env import ACTIONS, MAX_STEPS, MazeEnv
from mbptt_mjx.maze.mazes import MAZES


def _check_maze(maze: str) -> str:
    if not isinstance(maze, str) or maze not in MAZES:
        raise ValueError(f"unknown maze {maze!r}; choose one of {', '.join(MAZES)}")
    return maze


class MazeGymEnv(gym.Env):
    """``mbptt/Maze-v0``: kwargs ``maze`` (one of the five built-in names) and
    ``memory`` (True / False: the memory bits in the observation)."""

    metadata = {"render_modes": []}

    def __init__(self, maze: str = "cross", memory: bool = True):
        if not isinstance(memory, (bool, np.bool_)):
            raise ValueError(f"memory must be True or False, got {memory!r}")
        self.maze_name, self.memory = _check_maze(maze), bool(memory)
        self.maze = MAZES[maze]
        self._env = MazeEnv(self.maze)
        n = self.maze.height + self.maze.width + (8 if self.memory else 0)
        self.observation_space = gym.spaces.Box(0.0, 1.0, (n,), np.float32)
        self.action_space = gym.spaces.Discrete(len(ACTIONS))

    def _obs(self) -> np.ndarray:
        H, W = self.maze.height, self.maze.width
        y, x = self._env.pos
        obs = np.zeros(self.observation_space.shape, np.float32)
        obs[y] = 1.0
        obs[H + x] = 1.0
        if self.memory:
            c = self._env.C[y, x].astype(np.float32)  # (4,) bits N, S, W, E
            obs[H + W:] = np.stack([1.0 - c, c], axis=1).reshape(8)
        return obs

    def _info(self, bumped: bool = False) -> dict[str, Any]:
        return {"exit": self._env.exit, "episode_index": self._env.episode, "bumped": bumped}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env.episode = -1  # the rotation starts again at the first exit
        if options and "exit" in options:
            i, n = options["exit"], len(self.maze.exits)
            if not isinstance(i, (int, np.integer)) or not 0 <= i < n:
                raise ValueError(f"options['exit'] must be an exit index in 0..{n - 1}, got {i!r}")
            self._env.episode = int(i) - 1
        self._env.reset()
        return self._obs(), self._info()

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action must be one of 0..3 ({', '.join(ACTIONS)}), got {action!r}")
        pos, reward, done, bumped = self._env.step(int(action))
        terminated = pos == self._env.exit
        truncated = bool(done and not terminated)
        return self._obs(), float(reward), bool(terminated), truncated, self._info(bumped)


    def snapshot(self) -> dict[str, Any]:
        """Where this env is (the maze env's position, memory bits, exit rotation and step count,
        and gymnasium's generator), picklable: what a resumed training run continues from."""
        return {"env": copy.deepcopy(self._env), "np_random": self.np_random.bit_generator.state}

    def restore(self, snap: dict[str, Any]) -> None:
        """Continue from `snap` (a :meth:`snapshot` of an env of the same maze)."""
        if snap["env"].maze.name != self.maze.name:
            raise ValueError(f"the snapshot is of maze {snap['env'].maze.name!r}, this env's is {self.maze.name!r}")
        self._env = copy.deepcopy(snap["env"])
        self._env.maze = self.maze
        self.np_random.bit_generator.state = snap["np_random"]


def tour_steps(env: MazeGymEnv, act: Callable[[np.ndarray], int]) -> list[int]:
    """The frozen policy `act` (observation -> action) run once per exit, from the
    start with fresh memory (sec. 3.4): the steps taken for each exit, 500
    where it was not reached. Their sum is table 3.2's number (2,000 = never,
    for four exits)."""
    steps = []
    for i in range(len(env.maze.exits)):
        obs, _ = env.reset(options={"exit": i})
        for t in range(1, MAX_STEPS + 1):
            obs, _, terminated, truncated, _ = env.step(act(obs))
            if terminated or truncated:
                break
        steps.append(t)
    return steps
