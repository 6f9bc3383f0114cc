# Residual PPO over detour_policy on RandomObstacles at 0.1 s decisions over 60 s (the settings of the
# ppo_team_from_tracking entry there), trained for what detour_policy wastes at that decision interval: its turn rate
# flips sign about 2.2 times a second and 86 % of its omega^2 is in those flips (a 0.5 s moving average of its turn
# rate keeps 14 %; split episodes 10-29). The residual_smooth_tracking recipe's terms (the turn rate saved rewarded,
# effort_cost on omega x0.2; the residual's size charged, residual_cost 0.05; the leader's tracking x5, the formation
# x20 and the contact terms) with the clearance term of residual_smooth_random_obstacles_finetune.yaml (x10), and the
# change of the turn rate between decisions charged (command_change_cost [0, 1.0], 10x residual_calm_random_obstacles_coarse.yaml's, which saved 4-5 % of the base's effort by 3.5 M); the residual starts at 0.
# As residual_calmer_random_obstacles_coarse.yaml (command_change_cost [0, 1.0]: its final models saved a fifth of the
# base's effort on the held-out episodes but ended 1.14x its final distance error) with the formation term x30
# (x20 there). Selected on the lowest control effort among the evaluations that succeed at least 0.95x as often as
# the base (the standard error of a success rate over 50 episodes is about 0.06), touch nothing more often and stay
# within 1.1x its final distance error and mean tracking error (means), on split episodes 0-49; the leaderboard
# scores it on 50-99.
# Run 2026-12-25 (3 seeds, 6 M, then resumed to 10 M: formation-train --resume last --timesteps 10000000): at 6 M the
# kept models (5.0-6.0 M) saved 19 % of detour_policy's effort on the held-out 50-99 with its success; at 10 M the
# kept ones (6.5, 8.0 and 9.0 M) are zoo:RandomObstacles/residual_calm.
# Design figure (30 min): 22 M agent-steps in 30 min on one core (12.4 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-25, on residual_smooth_random_obstacles_finetune.yaml: the same network and base on RandomObstacles); total_timesteps is 10 M (about 13 min at that rate).
variant: RandomObstacles
algo: ppo
residual: true
residual_scale: 0.5
effort_cost: [0.0, 0.2]
command_change_cost: [0.0, 1.0]
residual_cost: 0.05
extractor: formation
total_timesteps: 10000000
n_envs: 64
net_arch: [64, 64]
learning_rate: 0.0003
seed: 0
torch_threads: 1
gamma: 0.99
log_std_init: -2.0
algo_kwargs: {n_steps: 128, batch_size: 8192, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 500000
eval_episodes: 50
checkpoint_freq: 500000
env_overrides: {substeps: 10, max_cycles: 600, rewards: {formation: 30.0, tracking: 5.0, collision: 50.0, clearance: 10.0, agent_clearance: 5.0}}
eval_overrides: {substeps: 10, max_cycles: 600}
best_metric: control_effort
best_constraints: {success: 0.95, final_distance_error: 1.1, mean_tracking_error: 1.1, agent_collisions: 1.0, obstacle_collisions: 1.0}
baseline: {k_sep: 30000.0, delta_sep: 0.4, k_sep_obstacles: 30000.0, goal_cap: 1.0, k_circulation: 1.0}
