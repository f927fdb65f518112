"""The gymnasium ids of the project's environments (docs/baselines.md).

``import mbptt_mjx`` calls :func:`register_envs` when gymnasium is installed
(and does nothing when it is not), so that::

    import gymnasium as gym
    import mbptt_mjx
    env = gym.make("mbptt/Maze-v0", maze="cross", memory=True)

The entry points are strings: registering loads neither the env modules nor
JAX; ``gym.make`` imports them.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

ENVS = {
    "mbptt/Maze-v0": "mbptt_mjx.baselines.maze_gym:MazeGymEnv",
    "mbptt/Organism-v0": "mbptt_mjx.baselines.organism_gym:OrganismGymEnv",
    "mbptt/Bicycle-v0": "mbptt_mjx.baselines.bicycle_gym:BicycleGymEnv",
}


def register_envs() -> None:
    """Register every id of ENVS once (a second call changes nothing)."""
    for env_id, entry_point in ENVS.items():
        if env_id not in registry:
            # The episode length is the env's own (500 maze steps, the organism's
            # and the bicycle's horizons): no TimeLimit wrapper on top.
            register(id=env_id, entry_point=entry_point)
