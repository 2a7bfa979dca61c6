"""Where an FE indentation run records its force (pure numpy, no FE imports: the surrogate's
check asks for a run's own output depths through it, tests replace ``fe.scenes``)."""

from __future__ import annotations

import numpy as np

#: ``SceneSpec.tail_steps`` spreads its output depths over this last fraction of the depth
TAIL_FRACTION = 0.15


def output_fractions(steps: int, tail_steps: int = 0) -> np.ndarray:
    """A run's output depths as fractions of its depth: ``steps`` uniform ones, and
    ``tail_steps`` more spread uniformly over the last :data:`TAIL_FRACTION` (the union,
    rounded to 1e-12)."""
    n, m = int(steps), int(tail_steps)
    frac = np.arange(1, n + 1) / n
    if m > 0:
        tail = 1.0 - TAIL_FRACTION + TAIL_FRACTION * np.arange(1, m + 1) / m
        frac = np.unique(np.round(np.concatenate([frac, tail]), 12))
    return frac
