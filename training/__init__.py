"""Training stable-baselines3 agents on the formation variants.

| module | contents |
|---|---|
| ``recipe`` | :class:`Recipe`: every setting of a run, read from ``training/configs/*.yaml`` |
| ``train`` | :func:`train`: env, model, residual init, behaviour cloning, checkpoints, saving |
| ``callbacks`` | :class:`FormationEvalCallback`: benchmark metrics beside the baseline's |
| ``evaluate`` | scoring on the variant's evaluation split with the benchmark's episode runner |
| ``cli`` | the ``formation-train`` command |
"""

from .recipe import Recipe, load_recipe

__all__ = ["Recipe", "load_recipe"]
