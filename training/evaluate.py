"""Scoring a model during training with the benchmark's metrics on the variant's evaluation split.

:func:`evaluate` runs a policy (anything with ``reset`` and ``act_batch``)
on the first ``n_episodes`` episodes of the variant's split, as the rows of one batched
world (:func:`formation_env.benchmark.batch.run_episodes`), and returns the mean of
each metric (``final_distance_error`` [m], ``agent_collisions`` [count],
``control_effort`` [(m/s)²·s + (rad/s)²·s], ...; see that module).
:func:`model_policy` turns an SB3 model into such a policy exactly as the
benchmark's ``load_policy`` does for a saved zip (residual models add the
baseline's action).
"""

from __future__ import annotations

import numpy as np

from formation_env.core import FormationConfig

from .recipe import REPORTED, load_recipe


def model_policy(model, config: FormationConfig, residual: bool, residual_scale: float = 1.0,
                 baseline: dict | None = None, safety: dict | None = None, smoothing: float = 0.0):
    """The benchmark's view of an SB3 ``model`` (deterministic actions, residual if asked).

    ``baseline``: keyword arguments of the residual's base
    :class:`~baselines.PotentialFieldPolicy` (a recipe's ``baseline``; None: the paper's).
    ``smoothing`` (α > 0) and ``safety``: the filters the model was trained through, in that order.
    """
    from formation_env.benchmark.policies import SB3Policy, acting_policy

    return acting_policy(SB3Policy(model, config, "learned"), config,
                         base_policy(config, baseline) if residual else None, residual_scale, smoothing, safety,
                         "learned")


def recipe_policy(model, config: FormationConfig, recipe):
    """:func:`model_policy` of a model trained by ``recipe`` (its residual, base, smoothing and
    safety filter), as the evaluation callback and the benchmark act with it."""
    return model_policy(model, config, recipe.residual, recipe.residual_scale, recipe.baseline, recipe.safety,
                        recipe.smoothing)


def base_policy(config: FormationConfig, baseline: dict | None = None):
    """:class:`~baselines.PotentialFieldPolicy` for ``config`` with the kwargs ``baseline`` (None: the paper's)."""
    from baselines import PotentialFieldPolicy

    return PotentialFieldPolicy(config, **dict(baseline or {}))


def evaluate(policy, config: FormationConfig, n_episodes: int, start: int = 0) -> dict[str, float]:
    """Mean metrics of ``policy`` over episodes ``start … start + n_episodes − 1`` of the variant's split.

    The evaluation callback uses the first ones (``start=0``); a final
    comparison can skip them (``start=eval_episodes``) so that the episodes
    that chose ``best_model.zip`` do not also score it.
    """
    from formation_env.benchmark.batch import run_episodes
    from formation_env.benchmark.splits import make_split

    if isinstance(start, bool) or not isinstance(start, int) or start < 0:
        raise ValueError(f"start must be an integer >= 0 (the first split episode), got {start!r}.")
    split = make_split(config.name, start + n_episodes)
    results = run_episodes(config, policy, split.seeds[start:], split.policy_seeds[start:], policy_name="eval",
                           indices=range(start, start + n_episodes), trajectories=False)
    out = {}
    for name in REPORTED:
        vals = np.array([r.metrics[name] for r in results], float)
        out[name] = float(np.nanmean(vals)) if np.any(~np.isnan(vals)) else float("nan")
    return out


def baseline_scores(config: FormationConfig, n_episodes: int, start: int = 0,
                    baseline: dict | None = None) -> dict[str, float]:
    """The paper's controller (with the kwargs ``baseline``, a recipe's) scored like :func:`evaluate`
    (the reference beside a learned policy)."""
    return evaluate(base_policy(config, baseline), config, n_episodes, start)


# ---------------------------------------------------------------- command line
TABLE = ("final_distance_error", "mean_distance_error", "final_tracking_error", "final_orientation_error",
         "control_effort", "agent_collisions", "obstacle_collisions", "success")


def compare(models: list[str], n_episodes: int, standard: bool = False, start: int = 0,
            trust_pickle: bool = False) -> str:
    """Markdown table: mean metrics of each saved model and of the baseline on the same episodes.

    Settings: the run's ``eval_overrides`` (read from the run's ``config.yaml``,
    next to the first model or one folder up for ``checkpoints/``), or the
    variant's standard split settings if ``standard``. Each model acts as in
    training (the recipe's ``residual``, ``residual_scale`` and ``baseline``), as the
    evaluation callback scores it; the baseline row is the recipe's ``baseline``. Models are loaded safely (weights only)
    unless ``trust_pickle``.
    """
    from pathlib import Path

    from formation_env import make_config

    first = Path(models[0])
    cfg_path = next((d / "config.yaml" for d in (first.parent, first.parent.parent)
                     if (d / "config.yaml").is_file()), None)
    if cfg_path is None:
        raise ValueError(f"No config.yaml next to {str(first)!r} or one folder up; pass models of a run "
                         "directory written by formation-train.")
    recipe = load_recipe(cfg_path)
    config = make_config(recipe.variant) if standard else recipe.eval_config()
    rows = [("baseline", baseline_scores(config, n_episodes, start, recipe.baseline))]
    for m in models:
        model = _load(m, config, trust_pickle)
        policy = recipe_policy(model, config, recipe)
        rows.append((Path(m).stem, evaluate(policy, config, n_episodes, start)))
    base = rows[0][1]
    out = [f"{recipe.variant}, split episodes {start}-{start + n_episodes - 1}, decisions every {config.decision_dt:g} s, "
           f"{config.max_cycles} decisions" + (" (standard split settings)" if standard else ""), "",
           "| policy | " + " | ".join(TABLE) + " |", "|---|" + "---|" * len(TABLE)]
    for name, sc in rows:
        cells = []
        for k in TABLE:
            v = sc[k]
            if np.isnan(v):
                cells.append("–")
                continue
            rel = "" if name == "baseline" or not base[k] else f" ({100 * (v / base[k] - 1):+.0f} %)"
            cells.append(f"{v:.4g}{rel}")
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def _load(path: str, config, trust_pickle: bool = False):
    """The network of a saved model (weights only, unless ``trust_pickle``; see formation_env.benchmark.sb3)."""
    from formation_env.benchmark.sb3 import load_sb3_model

    return load_sb3_model(path, config, trust_pickle=trust_pickle)[0]


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m training.evaluate",
                                description="Compare saved models of one run with the baseline.")
    p.add_argument("models", nargs="+", help="model zips of one run (its config.yaml beside them)")
    p.add_argument("--episodes", type=int, default=20, help="first episodes of the split (default 20)")
    p.add_argument("--start", type=int, default=0,
                   help="first split episode (e.g. the run's eval_episodes, to skip those that chose best_model)")
    p.add_argument("--standard", action="store_true", help="the variant's standard split settings")
    p.add_argument("--trust-pickle", action="store_true",
                   help="SB3's full load, which runs the pickled code in the files (only for files you trust)")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")
    args = p.parse_args(argv)
    import torch

    from formation_env.cli import run_reporting_errors

    torch.set_num_threads(1)

    def run() -> int:
        print(compare(args.models, args.episodes, args.standard, args.start, args.trust_pickle))
        return 0

    return run_reporting_errors("training.evaluate", args.debug, run)


if __name__ == "__main__":
    raise SystemExit(main())
