"""Env adapters over the batched core: PettingZoo ParallelEnv and centralised Gymnasium Env."""

from .gym import FormationGymEnv
from .parallel import FormationParallelEnv

__all__ = ["FormationGymEnv", "FormationParallelEnv"]
