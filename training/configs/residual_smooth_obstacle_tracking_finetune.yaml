# residual_smooth_tracking's model fine-tuned on ObstacleTracking (init_from: the Tracking entry's seed 0, for every
# training seed). Taken to ObstacleTracking as it is, that residual already saves about a third of
# detour_policy's control effort there, but the final distance error grows by 15-26 % (the fleet re-forms
# more slowly after the obstacle). Here it keeps learning on ObstacleTracking's full 60 s with the formation term
# weighed four times as much as in the Tracking recipe (x80), the obstacle clearance term x10 of
# residual_detour_blocked_path.yaml, and the same turn-rate cost and residual size cost as
# residual_smooth_tracking.yaml.
# Selected on the lowest control effort among evaluations whose final distance error and mean tracking
# error stay within 1.1x the base's and whose contacts stay at the base's (0), on split episodes 0-9;
# the leaderboard scores it on 10-59.
# Design figure (30 min): 24 M agent-steps in 30 min on one core (13.5 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24); total_timesteps is 4 M.
variant: ObstacleTracking
algo: ppo
residual: true
residual_scale: 0.5
effort_cost: [0.0, 0.2]
residual_cost: 0.05
init_from: zoo:Tracking/residual_smooth/seed0
extractor: formation
total_timesteps: 4000000
n_envs: 64
net_arch: [64, 64]
learning_rate: 0.0001
seed: 0
torch_threads: 1
gamma: 0.99
log_std_init: -2.0
algo_kwargs: {n_steps: 128, batch_size: 8192, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 500000
eval_episodes: 10
checkpoint_freq: 1000000
env_overrides: {substeps: 5, max_cycles: 1200, rewards: {formation: 80.0, tracking: 5.0, collision: 50.0, clearance: 10.0, agent_clearance: 5.0}}
eval_overrides: {substeps: 5, max_cycles: 1200}
best_metric: control_effort
best_constraints: {final_distance_error: 1.1, mean_tracking_error: 1.1, agent_collisions: 1.0, obstacle_collisions: 1.0}
baseline: {k_sep: 30000.0, delta_sep: 0.4, k_sep_obstacles: 30000.0, goal_cap: 1.0, k_circulation: 1.0}
