"""Command groups of the `mbptt` CLI (one module per group)."""
