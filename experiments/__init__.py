"""Experiments: one module per paper figure, ``reproduce`` and the mismatch studies."""
