"""Small numeric helpers shared by the core modules."""

from __future__ import annotations

import numpy as np


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Map angles [rad] to (-π, π]."""
    a = np.asarray(a)
    w = np.mod(a + np.pi, 2.0 * np.pi) - np.pi
    # np.mod maps +π to -π; the paper's convention (and ours) keeps +π.
    return np.where(w == -np.pi, np.pi, w)


def as_batch(x: np.ndarray, ndim: int) -> np.ndarray:
    """Prepend a batch axis to ``x`` if it has ``ndim - 1`` dimensions."""
    x = np.asarray(x)
    return x[None] if x.ndim == ndim - 1 else x
