"""Model-free RL baselines on the project's own environments.

- :mod:`.registration`: the gymnasium ids ``mbptt/Maze-v0``,
  ``mbptt/Organism-v0`` and ``mbptt/Bicycle-v0`` (registered by ``import mbptt_mjx`` when gymnasium is
  installed; importing it loads gymnasium, never JAX or torch).
- :mod:`.maze_gym`: the grid maze of ch. 3 as a gymnasium env (pure Python, no JAX).
- :mod:`.jax_gym`: what the adapters of JAX envs share (one jitted reset and
  step, seeding, a frozen batched policy on the trainer's validation set).
- :mod:`.organism_gym`: the JAX organism env (task + body + memory cell inside
  the step) behind one jitted step, as a gymnasium env.
- :mod:`.bicycle_gym`: the bicycle task on any of its bodies (the Randløv
  equations, the MJCF bicycles on MJX) as a gymnasium env.
- :mod:`.config`: the settings of one baseline run (no gymnasium, SB3 or torch).
- :mod:`.sb3`: Stable-Baselines3 agents trained on them and scored with the
  project's own evaluations (the organism's fixed validation set, the maze's
  frozen-policy tour).

The core package never imports gymnasium, stable-baselines3 or torch
(tests/test_layers.py); they come with the optional extra ``baselines``.
"""
