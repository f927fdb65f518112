"""Tabular Q-learning on the maze: with memory, without, and the wall follower.

Three learners share one epsilon-greedy Q-learning loop (eqs. 3.9, 3.10):

``q-memory``
    state ``(y, x, C[y, x, :])``; Q has shape (H, W, 2, 2, 2, 2, 4), indexed
    ``Q[y, x, cN, cS, cW, cE, a]``.
``q``
    state ``(y, x)``; Q has shape (H, W, 4).
``wall-follower``
    observation ``(wall E, wall W, wall S, wall N, previous action)``; Q has
    shape (2, 2, 2, 2, 4, 4) as in appendix 1. The previous action starts as
    North each episode and is updated after every step, bump or not. It is
    trained on the cross maze only and evaluated on every maze.

The thesis's update after action ``a`` from ``s`` to ``s'`` with reward
``r = -1`` is ``Q[s, a] += lr * (r + gamma * max_a' Q[s', a'] - Q[s, a])``,
with the bootstrap term dropped when ``s'`` is the exit (terminal). Hitting
the 500-step cap is a time limit, not a terminal state, so it bootstraps.
``QConfig.lam`` and ``QConfig.rule`` select instead an episode-end
lambda-return with a Q-learning (max) or SARSA bootstrap; memory Q-learning's
default is SARSA(0.5) (docs/maze.md).

Greedy choices break ties uniformly at random while training. The frozen
evaluation policy (sec. 3.4) is greedy with no exploration; it breaks ties by
the lowest action index (N, S, W, E) for ``q``/``q-memory`` and at random for
the wall follower, as appendix 1 does.

The training loops are plain Python over flat lists (about 10x faster here
than indexing numpy arrays one element at a time); :func:`train_reference`
is the same algorithm written over :class:`MazeEnv` and numpy, consuming the
random stream identically, and the tests check the two give identical tables.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field

import numpy as np

from .env import MAX_STEPS, REWARD, MazeEnv, transitions, wall_codes
from .mazes import CROSS, Cell, Maze

ALGOS = ("q-memory", "q", "wall-follower")
RULES = ("q-learning", "sarsa")
# bit of action a in the 4-bit memory code: code = cN*8 + cS*4 + cW*2 + cE,
# which is the C-order index of Q[y, x, cN, cS, cW, cE, :].
_BIT = (8, 4, 2, 1)


def _linear(v0: float, v1: float | None, ep: int, episodes: int) -> float:
    """A linear schedule from ``v0`` (first episode) to ``v1`` (last) at episode
    ``ep``; ``v1`` None (or equal to ``v0``) keeps ``v0``."""
    return v0 if v1 is None or v1 == v0 else v0 + (v1 - v0) * ep / max(1, episodes - 1)


@dataclass(frozen=True)
class QConfig:
    """Hyper-parameters of the tabular learners (sec. 3.3 / appendix 1)."""

    lr: float = 0.1
    """Learning rate alpha of the first episode. The text (sec. 3.3) says 0.01,
    the appendix code 0.1 (see docs/maze.md for the comparison)."""
    lr_final: float | None = 0.001
    """The learning rate moves linearly from ``lr`` (first episode) to
    ``lr_final`` (last episode); ``None`` keeps it constant, as the thesis does."""
    gamma: float = 0.9
    """Discount factor."""
    epsilon: float = 0.1
    """Exploration probability of the epsilon-greedy behaviour policy (first episode)."""
    epsilon_final: float | None = None
    """Epsilon moves linearly from ``epsilon`` (first episode) to ``epsilon_final``
    (last episode); ``None`` keeps it constant, as the thesis does."""
    max_steps: int = MAX_STEPS
    """Step budget of one episode."""
    lam: float = 0.0
    """Lambda of the episode's lambda-return. 0 with ``rule="q-learning"`` is
    one-step Q-learning updated after every step (eq. 3.10, the thesis). Above 0,
    or with ``rule="sarsa"`` (``q``/``q-memory`` only), the episode is updated
    backwards at its end towards the lambda-return
    ``G_t = r + gamma ((1 - lam) B_{t+1} + lam G_{t+1})`` (1 = the Monte-Carlo
    return), which leans less on the values of aliased states; ``B`` is set by
    ``rule``."""
    rule: str = "q-learning"
    """The bootstrap value ``B_{t+1}`` of the next state in the target:
    ``"q-learning"`` uses ``max_a Q(s_{t+1}, a)`` (off-policy, the thesis);
    ``"sarsa"`` uses ``Q(s_{t+1}, a_{t+1})`` of the action actually taken next
    (on-policy SARSA(lambda), episode-end lambda-return; Loch & Singh 1998
    found Sarsa(lambda) good for memoryless policies in partially observable
    problems). At the 500-step time limit both bootstrap from
    ``max_a Q(s_T, a)`` (no next action is taken). The wall follower ignores it."""

    def __post_init__(self) -> None:
        if self.rule not in RULES:
            raise ValueError(f"unknown update rule {self.rule!r}; expected one of {', '.join(RULES)}")

    def schedule(self, ep: int, episodes: int) -> tuple[float, float]:
        """(learning rate, epsilon) of episode ``ep`` of ``episodes``: each moves
        linearly from its start value to its final one (constant when that is None)."""
        return (_linear(self.lr, self.lr_final, ep, episodes),
                _linear(self.epsilon, self.epsilon_final, ep, episodes))


# The wall follower keeps appendix 1's constant rate (it does best with it).
WALL_CONFIG = QConfig(lr=0.1, lr_final=None)
# Plain Q-learning cannot express a multi-exit tour whatever the rate; a
# constant 0.1 keeps its training episodes short (a decaying rate makes them
# run to the cap and the full table slower than its 20-minute budget).
PLAIN_CONFIG = QConfig(lr=0.1, lr_final=None)
# Defaults per algorithm (docs/maze.md, "Learning rate").
# Memory Q-learning decays both the rate (0.1 -> 0.001) and epsilon (0.1 -> 0)
# linearly over training (docs/maze.md, "Learning rate and exploration") and
# updates with SARSA(0.5)'s episode-end lambda-return (docs/maze.md, "The
# update rule: SARSA(lambda = 0.5)"). The thesis's exact setting is
# QConfig(lr=0.01, lr_final=None, epsilon_final=None, lam=0.0, rule="q-learning").
MEMORY_CONFIG = QConfig(lr=0.1, lr_final=0.001, epsilon=0.1, epsilon_final=0.0, lam=0.5, rule="sarsa")
DEFAULT_CONFIGS = {"q-memory": MEMORY_CONFIG, "q": PLAIN_CONFIG, "wall-follower": WALL_CONFIG}


@dataclass
class Evaluation:
    """A frozen greedy policy run once per exit (sec. 3.4)."""

    steps: list[int]  # steps to reach each exit (max_steps where it was not reached)
    reached: list[bool]
    paths: list[list[Cell]] = field(repr=False)  # visited cells per episode, start included

    @property
    def total(self) -> int:
        """Accumulated steps to reach every exit once (table 3.2's number)."""
        return int(sum(self.steps))


def _pick(q: list[float], rand) -> int:
    """Greedy action of ``q`` (4 values), ties broken uniformly at random.

    The training loops below inline this choice (with the max kept from the
    previous step) because a call per step costs them about 20% of their time;
    ``train_reference`` uses this function and the tests hold the two equal."""
    m = max(q)
    if q.count(m) == 1:
        return q.index(m)
    ties = [i for i in range(4) if q[i] == m]
    return ties[int(rand() * len(ties))]


def train_tabular(
    maze: Maze,
    memory: bool,
    episodes: int,
    seed: int,
    config: QConfig = QConfig(),
    q_init: np.ndarray | None = None,
) -> np.ndarray:
    """Train Q-learning with (``memory=True``) or without the memory table.

    Returns Q of shape (H, W, 2, 2, 2, 2, 4) with memory, (H, W, 4) without;
    training starts from zeros, or from ``q_init`` (same shape) if given.
    """
    rng = random.Random(seed)
    rand = rng.random
    gamma, max_steps = config.gamma, config.max_steps
    trans = transitions(maze)
    W = maze.width
    n_cells = maze.height * W
    moves = [trans[4 * c : 4 * c + 4] for c in range(n_cells)]  # moves[cell][a] -> next cell
    start = maze.start[0] * W + maze.start[1]
    exits = [y * W + x for y, x in maze.exits]
    n_exits = len(exits)
    per_cell = 16 if memory else 1
    shape = (maze.height, maze.width, 2, 2, 2, 2, 4) if memory else (maze.height, maze.width, 4)
    # one 4-list of action values per state: no slicing in the inner loop
    if q_init is None:
        Q = [[0.0] * 4 for _ in range(n_cells * per_cell)]
    else:
        Q = np.asarray(q_init, dtype=np.float64).reshape(n_cells * per_cell, 4).tolist()
    R = REWARD
    lam = config.lam
    sarsa = config.rule == "sarsa"
    C = [0] * n_cells
    for ep in range(episodes):
        goal = exits[ep % n_exits]
        lr, eps = config.schedule(ep, episodes)
        if memory:
            C = [0] * n_cells
        cell = start
        q = Q[cell * per_cell]  # Q[s, :] of the current state
        if lam > 0.0 or sarsa:
            # act with the values frozen for the episode, then update backwards
            # towards the lambda-return (the states and actions are recorded)
            qs, acts = [], []
            G = None  # None: cap reached, bootstrap from the last state
            for _ in range(max_steps):
                m = max(q)
                if rand() < eps:
                    a = int(rand() * 4)
                elif q.count(m) == 1:
                    a = q.index(m)
                else:
                    ties = [i for i in range(4) if q[i] == m]
                    a = ties[int(rand() * len(ties))]
                qs.append(q)
                acts.append(a)
                nxt = moves[cell][a]
                if memory:
                    C[cell] |= _BIT[a]
                    q = Q[nxt * 16 + C[nxt]]
                else:
                    q = Q[nxt]
                cell = nxt
                if nxt == goal:
                    G = R
                    break
            if G is None:
                G = R + gamma * max(q)
            for t in range(len(qs) - 1, -1, -1):
                qt = qs[t]
                a = acts[t]
                qt[a] += lr * (G - qt[a])
                # the target of step t - 1 bootstraps from s_t (just updated)
                G = R + gamma * ((1.0 - lam) * (qt[a] if sarsa else max(qt)) + lam * G)
            continue
        m = max(q)  # kept equal to max(q): the next state's max is reused
        for _ in range(max_steps):
            if rand() < eps:
                a = int(rand() * 4)
            elif q.count(m) == 1:
                a = q.index(m)
            else:
                ties = [i for i in range(4) if q[i] == m]
                a = ties[int(rand() * len(ties))]
            nxt = moves[cell][a]
            if memory:
                C[cell] |= _BIT[a]  # eq. 3.5
                q2 = Q[nxt * 16 + C[nxt]]
            else:
                q2 = Q[nxt]
            if nxt == goal:
                q[a] += lr * (R - q[a])
                break
            m = max(q2)
            q[a] += lr * (R + gamma * m - q[a])
            if q2 is q:  # same state again (a bump): its max just changed
                m = max(q)
            cell = nxt
            q = q2
    return np.array(Q, dtype=np.float64).reshape(shape)


def train_wall_follower(
    episodes: int, seed: int, config: QConfig = WALL_CONFIG, maze: Maze = CROSS
) -> np.ndarray:
    """Train the wall-following Q-learner; returns Q of shape (2, 2, 2, 2, 4, 4).

    One-step Q-learning only (``config.lam`` and ``config.rule`` are ignored).

    The thesis trains on the cross maze for 20,000 iterations of all four
    exits, i.e. ``episodes = 80_000``.
    """
    rng = random.Random(seed)
    rand = rng.random
    gamma, max_steps = config.gamma, config.max_steps
    trans = transitions(maze)
    wcode = wall_codes(maze)
    W = maze.width
    moves = [trans[4 * c : 4 * c + 4] for c in range(maze.height * W)]
    start = maze.start[0] * W + maze.start[1]
    exits = [y * W + x for y, x in maze.exits]
    n_exits = len(exits)
    Q = [[0.0] * 4 for _ in range(16 * 4)]  # Q[wall code * 4 + previous action][a]
    R = REWARD
    for ep in range(episodes):
        goal = exits[ep % n_exits]
        lr, eps = config.schedule(ep, episodes)
        cell = start
        q = Q[wcode[cell] * 4 + 0]  # previous action starts as North
        m = max(q)
        for _ in range(max_steps):
            if rand() < eps:
                a = int(rand() * 4)
            elif q.count(m) == 1:
                a = q.index(m)
            else:
                ties = [i for i in range(4) if q[i] == m]
                a = ties[int(rand() * len(ties))]
            nxt = moves[cell][a]
            q2 = Q[wcode[nxt] * 4 + a]  # previous action := a, even after a bump
            if nxt == goal:
                q[a] += lr * (R - q[a])
                break
            m = max(q2)
            q[a] += lr * (R + gamma * m - q[a])
            if q2 is q:
                m = max(q)
            cell = nxt
            q = q2
    return np.array(Q, dtype=np.float64).reshape(2, 2, 2, 2, 4, 4)


def train(algo: str, maze: Maze, episodes: int, seed: int, config: QConfig | None = None) -> np.ndarray:
    """Train ``algo`` (one of :data:`ALGOS`); the wall follower ignores ``maze``.

    ``config`` defaults to ``DEFAULT_CONFIGS[algo]``.
    """
    if algo == "q-memory":
        return train_tabular(maze, True, episodes, seed, config or DEFAULT_CONFIGS[algo])
    if algo == "q":
        return train_tabular(maze, False, episodes, seed, config or DEFAULT_CONFIGS[algo])
    if algo == "wall-follower":
        return train_wall_follower(episodes, seed, config or DEFAULT_CONFIGS[algo])
    raise ValueError(f"unknown algorithm {algo!r}; expected one of {', '.join(ALGOS)}")


def evaluate(
    algo: str, maze: Maze, Q: np.ndarray, seed: int = 0, max_steps: int = MAX_STEPS
) -> Evaluation:
    """Run the frozen greedy policy once per exit, from the start, fresh memory."""
    rng = random.Random(seed)
    env = MazeEnv(maze, max_steps)
    steps, reached, paths = [], [], []
    for _ in maze.exits:
        env.reset()
        prev = 0
        path = [env.pos]
        done = False
        while not done:
            y, x = env.pos
            if algo == "q-memory":
                q = Q[(y, x, *env.C[y, x])]
            elif algo == "q":
                q = Q[y, x]
            elif algo == "wall-follower":
                walls = [0 if maze.is_open(y + dy, x + dx) else 1 for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0))]
                q = Q[(*walls, prev)]
            else:
                raise ValueError(f"unknown algorithm {algo!r}; expected one of {', '.join(ALGOS)}")
            if algo == "wall-follower":
                a = _pick([float(v) for v in q], rng.random)
            else:
                a = int(np.argmax(q))
            pos, _, done, _ = env.step(a)
            prev = a
            path.append(pos)
        hit = env.pos == env.exit
        steps.append(env.t)
        reached.append(hit)
        paths.append(path)
    return Evaluation(steps=steps, reached=reached, paths=paths)


def train_reference(
    maze: Maze,
    memory: bool,
    episodes: int,
    seed: int,
    config: QConfig = QConfig(),
    q_init: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`train_tabular` written plainly over :class:`MazeEnv` (slow; for tests)."""
    rng = random.Random(seed)
    env = MazeEnv(maze, config.max_steps)
    shape = (maze.height, maze.width, 2, 2, 2, 2, 4) if memory else (maze.height, maze.width, 4)
    Q = np.zeros(shape) if q_init is None else np.array(q_init, dtype=np.float64).reshape(shape)

    def s_of() -> tuple[int, ...]:
        return env.state() if memory else env.pos

    offline = config.lam > 0.0 or config.rule == "sarsa"  # the episode-end lambda-return
    for ep in range(episodes):
        lr, eps = config.schedule(ep, episodes)
        env.reset()
        s = s_of()
        done = False
        episode = []  # (s, a, r) for the lambda-return
        while not done:
            if rng.random() < eps:
                a = int(rng.random() * 4)
            else:
                a = _pick([float(v) for v in Q[s]], rng.random)  # eq. 3.9
            pos, r, done, _ = env.step(a)  # C updated inside (eq. 3.5)
            s2 = s_of()
            if offline:
                episode.append((s, a, r))
            else:
                target = r if pos == env.exit else r + config.gamma * Q[s2].max()
                Q[s + (a,)] += lr * (target - Q[s + (a,)])  # eq. 3.10
            s = s2
        if offline:
            # backwards at the episode's end: G_t = r + gamma ((1 - lam) B_{t+1} + lam G_{t+1}),
            # B_{t+1} = max_a Q(s_{t+1}, a) (Q-learning) or Q(s_{t+1}, a_{t+1}) (SARSA)
            reached = env.pos == env.exit
            G = 0.0 if reached else float(Q[s].max())  # value after the last step
            for t in range(len(episode) - 1, -1, -1):
                st, a, r = episode[t]
                if t == len(episode) - 1:
                    G = r + config.gamma * G
                else:
                    s1, a1, _ = episode[t + 1]
                    B = float(Q[s1 + (a1,)]) if config.rule == "sarsa" else float(Q[s1].max())
                    G = r + config.gamma * ((1.0 - config.lam) * B + config.lam * G)
                Q[st + (a,)] += lr * (G - Q[st + (a,)])
    return Q
