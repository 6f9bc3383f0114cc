"""What the shared-critic (IPPO) and the centralised-critic (MAPPO) trainers both build on.

| function | builds |
|---|---|
| :func:`make_vec_env` | a recipe's training VecEnv: the native ``FormationVecEnv`` (residual: the recipe's ``baseline`` controller as its base policy), residual scale / effort cost / exit penalty / team reward, ``VecMonitor``, reward-only ``VecNormalize`` |
| :func:`zero_mean_action` | a residual policy's start: the layer producing the mean action zeroed |
"""

from __future__ import annotations

import numpy as np


def make_vec_env(recipe, seed: int | None = None):
    """The training VecEnv of a recipe (its shaping, monitored, reward-normalised if asked)."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from formation_env.vector import FormationVecEnv

    env = FormationVecEnv(recipe.train_config(), recipe.n_envs,
                          base_policy=recipe.baseline_policy if recipe.residual else None,
                          seed=recipe.seed if seed is None else seed,
                          action_filter=recipe.action_filter(recipe.train_config()))
    if (recipe.residual_scale != 1.0 or any(np.atleast_1d(recipe.effort_cost)) or recipe.residual_cost
            or recipe.exit_penalty or recipe.team_reward or any(np.atleast_1d(recipe.command_change_cost))):
        from .shaping import ResidualShaping

        env = ResidualShaping(env, recipe.residual_scale, recipe.effort_cost, recipe.residual_cost,
                              recipe.exit_penalty, recipe.team_reward, recipe.command_change_cost)
    env = VecMonitor(env)
    if recipe.normalize_reward:
        env = VecNormalize(env, norm_obs=False, norm_reward=True, gamma=recipe.gamma)
    return env


def zero_mean_action(model) -> None:
    """Zero the layer producing the mean action: a residual policy starts as the baseline."""
    pol = model.policy
    if hasattr(pol, "action_net"):  # PPO / A2C
        layer = pol.action_net
    else:  # SAC: the actor's mean head
        layer = pol.actor.mu
    layer.weight.zero_()
    layer.bias.zero_()
