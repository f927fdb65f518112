"""mbptt_mjx: memory-augmented controllers trained by BPTT through differentiable physics.

This top-level module stays import-light on purpose: `mbptt_mjx.maze` must be
importable without loading JAX (the maze is pure Python).
"""

__version__ = "0.1.0"
