# Residual PPO over detour_policy on RandomObstacles, trained for what detour_policy gives up there: its leader
# lags its goal (mean tracking error about 1 m on the held-out episodes, 2.3-2.6x the paper controller's) and,
# in a quarter of the episodes, is held behind an obstacle. The leader's tracking term x20 with team_reward 0.5
# (the followers are paid half for the leader's tracking: with rewards of their own they were paid nothing for
# it, residual_track_narrow_gap.yaml), the formation term x80 that keeps the base's final distances
# (residual_smooth_random_obstacles_finetune.yaml), the safety terms of residual_detour_blocked_path.yaml and a
# charge on the residual's own size (residual_cost 0.05). Full 60 s training episodes (1200 decisions of 0.05 s).
# Selected on the lowest mean tracking error among evaluations whose final distance error and control effort
# stay within 1.1x the base's and whose contacts stay at the base's, on split episodes 0-9; the leaderboard
# scores it on 10-59.
# Design figure (30 min): 25 M agent-steps in 30 min on one core (14.2 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-25); total_timesteps is 4 M.

variant: RandomObstacles
algo: ppo
residual: true
residual_scale: 0.5
residual_cost: 0.05
team_reward: 0.5
extractor: formation
total_timesteps: 4000000
n_envs: 64
net_arch: [64, 64]
learning_rate: 0.0003
seed: 0
torch_threads: 1
gamma: 0.99
log_std_init: -2.0
algo_kwargs: {n_steps: 128, batch_size: 8192, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 500000
eval_episodes: 10
checkpoint_freq: 500000
env_overrides: {substeps: 5, max_cycles: 1200, rewards: {formation: 80.0, tracking: 20.0, collision: 50.0, clearance: 10.0, agent_clearance: 5.0}}
eval_overrides: {substeps: 5, max_cycles: 1200}
best_metric: mean_tracking_error
best_constraints: {final_distance_error: 1.1, control_effort: 1.1, agent_collisions: 1.0, obstacle_collisions: 1.0}
baseline: {k_sep: 30000.0, delta_sep: 0.4, k_sep_obstacles: 30000.0, goal_cap: 1.0, k_circulation: 1.0}
