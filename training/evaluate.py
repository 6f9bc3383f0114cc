"""Scoring a model during training with the benchmark's metrics on the variant's evaluation split.

:func:`evaluate` runs a policy (anything with ``reset`` and ``act_batch``)
on the first ``n_episodes`` episodes of the variant's split with
:func:`formation_env.benchmark.episode.run_episode` and returns the mean of
each metric (``final_distance_error`` [m], ``agent_collisions`` [count],
``control_effort`` [(m/s)²·s + (rad/s)²·s], ...; see that module).
:func:`model_policy` turns an SB3 model into such a policy exactly as the
benchmark's ``load_policy`` does for a saved zip (residual models add the
baseline's action).
"""

from __future__ import annotations

import numpy as np

from formation_env.core import FormationConfig

REPORTED = ("final_distance_error", "mean_distance_error", "final_orientation_error",
            "final_tracking_error", "agent_collisions", "obstacle_collisions", "control_effort",
            "success", "return")


def model_policy(model, config: FormationConfig, residual: bool):
    """The benchmark's view of an SB3 ``model`` (deterministic actions, residual if asked)."""
    from formation_env.benchmark.policies import ResidualPolicy, SB3Policy

    policy = SB3Policy(model, config, "learned")
    if residual:
        from baselines import PotentialFieldPolicy

        policy = ResidualPolicy(policy, PotentialFieldPolicy(config), 1.0, "learned")
    return policy


def evaluate(policy, config: FormationConfig, n_episodes: int) -> dict[str, float]:
    """Mean metrics of ``policy`` over the first ``n_episodes`` of the variant's split."""
    from formation_env.benchmark.episode import run_episode
    from formation_env.benchmark.splits import make_split

    split = make_split(config.name, n_episodes)
    results = [
        run_episode(config, policy, int(seed), int(pseed), policy_name="eval", index=k)
        for k, (seed, pseed) in enumerate(zip(split.seeds, split.policy_seeds))
    ]
    out = {}
    for name in REPORTED:
        vals = np.array([r.metrics[name] for r in results], float)
        out[name] = float(np.nanmean(vals)) if np.any(~np.isnan(vals)) else float("nan")
    return out


def baseline_scores(config: FormationConfig, n_episodes: int) -> dict[str, float]:
    """The paper's controller scored like :func:`evaluate` (the reference beside a learned policy)."""
    from baselines import PotentialFieldPolicy

    return evaluate(PotentialFieldPolicy(config), config, n_episodes)
