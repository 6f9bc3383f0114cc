"""Reference policies: the paper's controller and trivial baselines.

Every policy here has the same interface as a learned one:

| method | in | out |
|---|---|---|
| ``reset(seed=None)`` | | forget internal state |
| ``act(observations)`` | dict agent → (D,) float32 | dict agent → (2,) float32 in [-1, 1] |
| ``act_batch(obs)`` | (B, N, D) | (B, N, 2) |
"""

from .potential_field import PotentialFieldPolicy
from .safety import SafetyFilter
from .simple import RandomPolicy, ZeroPolicy
from .smoothing import CommandSmoothing

__all__ = ["CommandSmoothing", "PotentialFieldPolicy", "RandomPolicy", "SafetyFilter", "ZeroPolicy"]
