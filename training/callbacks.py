"""The evaluation callback: benchmark metrics on the evaluation split, beside the baseline's."""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback

from formation_env.benchmark.policies import load_sb3_policy

from .evaluate import baseline_scores, evaluate, recipe_policy
from .persist import read_best, save_best, save_model
from .recipe import FLOORS, Recipe


def admissible(scores: dict, baseline: dict, constraints: dict) -> bool:
    """True if ``scores[m] <= ratio · baseline[m]`` for every ``m: ratio`` of ``constraints``, and for
    the metrics where higher is better (:data:`~training.recipe.FLOORS`: the success rate)
    ``scores[m] >= ratio · baseline[m]``; NaN fails."""
    for m, ratio in constraints.items():
        s, b = scores.get(m, math.nan), baseline.get(m, math.nan)
        if not (s >= float(ratio) * b if m in FLOORS else s <= float(ratio) * b):
            return False
    return True


class NearStartsOff(BaseCallback):
    """The end of a ``near_starts`` curriculum: once ``stop`` agent-steps are done, the training
    env's resets start as the variant's again (``train`` turns the near starts on before the
    first reset when the run is short of ``stop``)."""

    def __init__(self, stop: float):
        super().__init__()
        self.stop = stop

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.stop and self.training_env.get_attr("near_starts")[0] is not None:
            self.training_env.set_attr("near_starts", None)
        return True


class FormationEvalCallback(BaseCallback):
    """Every ``eval_freq`` env-steps: score the model, log ``eval/<metric>`` and ``baseline/<metric>``.

    The baseline (the recipe's ``baseline`` controller) is scored once, on the
    same episodes and settings (``recipe.eval_config()``). The model with the lowest
    ``recipe.best_metric`` among the evaluations meeting ``recipe.best_constraints``
    (see :func:`admissible`), ties broken by the lowest ``recipe.best_tiebreak`` if set
    (else the first stays), is saved as ``best_model.zip`` (with its sidecar)
    and its metric as ``best.json``; each evaluation is appended to
    ``evaluations.jsonl``.

    With ``resume`` the best so far is taken from ``best.json`` (or, if that is
    missing or belongs to another zip, by scoring ``best_model.zip`` again on the
    same episodes), so a resumed run never replaces the best model by a worse one.
    """

    def __init__(self, recipe: Recipe, out_dir: str | Path, eval_freq: int, verbose: int = 0,
                 resume: bool = False, wall_offset: float = 0.0):
        super().__init__(verbose)
        self.wall_offset = float(wall_offset)  # [s] the run's wall time before a resume
        self.recipe = recipe
        self.out = Path(out_dir)
        self.eval_freq = int(eval_freq)
        self.config = recipe.eval_config()
        self.baseline: dict | None = None
        self.best = (math.inf, math.inf)  # (best_metric, best_tiebreak or 0)
        self.resume = bool(resume)
        self._last = 0
        self.history: list[dict] = []

    def _on_training_start(self) -> None:
        self._t0 = time.time() - self.wall_offset  # a resumed run's wall time goes on from its checkpoint's
        self._last = self.num_timesteps
        if self.baseline is None:
            self.baseline = baseline_scores(self.config, self.recipe.eval_episodes, 0, self.recipe.baseline)
        if self.resume:
            self.best = self.restore_best()

    def selection_key(self, scores: dict) -> tuple[float, float]:
        """``(best_metric, best_tiebreak)`` of an evaluation's ``scores`` (0 for the tie-break when
        none is set), compared in that order; NaN where a metric is missing."""
        tie = self.recipe.best_tiebreak
        return (scores.get(self.recipe.best_metric, math.nan),
                scores.get(tie, math.nan) if tie is not None else 0.0)

    def _save_best_record(self, key: tuple[float, float], timesteps: int) -> None:
        tie = self.recipe.best_tiebreak
        save_best(self.out, self.recipe.best_metric, key[0], timesteps,
                  None if tie is None else (tie, key[1]))

    def restore_best(self) -> tuple[float, float]:
        """:meth:`selection_key` of the run's ``best_model.zip`` (inf if there is none or it was
        never admissible)."""
        path = self.out / "best_model.zip"
        if not path.is_file():
            return (math.inf, math.inf)
        tie = self.recipe.best_tiebreak
        value = read_best(self.out, self.recipe.best_metric, tie)
        if value is not None:
            return (value, 0.0) if tie is None else value
        scores = evaluate(load_sb3_policy(path, self.config), self.config, self.recipe.eval_episodes)
        key = self.selection_key(scores)
        ok = admissible(scores, self.baseline, self.recipe.best_constraints) and not any(map(math.isnan, key))
        print(f"formation-train: best.json missing or stale; best_model.zip scored again: "
              f"{self.recipe.best_metric} = {key[0]:.6g}", file=sys.stderr)
        if not ok:
            return (math.inf, math.inf)
        self._save_best_record(key, -1)
        return key

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last >= self.eval_freq:
            self._last = self.num_timesteps
            self.run_evaluation()
        return True

    def _on_training_end(self) -> None:
        if self.num_timesteps > self._last:
            self.run_evaluation()

    def run_evaluation(self) -> dict:
        t_eval = time.time()
        scores = evaluate(recipe_policy(self.model, self.config, self.recipe), self.config,
                          self.recipe.eval_episodes)
        t_eval = time.time() - t_eval
        for k, v in scores.items():
            self.logger.record(f"eval/{k}", v)
            self.logger.record(f"baseline/{k}", self.baseline[k])
        self.logger.dump(self.num_timesteps)
        key = self.selection_key(scores)
        allowed = admissible(scores, self.baseline, self.recipe.best_constraints)
        if allowed and not any(map(math.isnan, key)) and key < self.best:
            self.best = key
            save_model(self.model, self.out / "best_model.zip", self.recipe, time.time() - self._t0)
            self._save_best_record(key, self.num_timesteps)
        row = {"timesteps": int(self.num_timesteps), "wall_time_s": round(time.time() - self._t0, 1),
               "eval_s": round(t_eval, 2), "eval": scores, "baseline": self.baseline, "admissible": allowed}
        self.history.append(row)
        with open(self.out / "evaluations.jsonl", "a") as f:
            f.write(json.dumps(row) + "\n")
        return scores
