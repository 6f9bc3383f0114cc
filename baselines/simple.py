"""Trivial reference policies: zero action and uniform random action."""

from __future__ import annotations

import numpy as np

from ._base import BatchPolicy


class ZeroPolicy(BatchPolicy):
    """Always the zero action (robots stand still)."""

    batch_rows = True  # each row's action depends on nothing (formation_env.benchmark.batch)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return np.zeros(obs.shape[:-1] + (2,), np.float32)


class RandomPolicy(BatchPolicy):
    """Uniform random actions in [-1, 1]², from its own seeded generator."""

    def __init__(self, config=None, seed: int | None = None):
        super().__init__(config)
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, obs.shape[:-1] + (2,)).astype(np.float32)
