# residual_smooth_obstacle_tracking's model fine-tuned on RandomObstacles (init_from: the ObstacleTracking entry's
# seed 0, for every training seed). Taken to RandomObstacles as it is, that residual saves about a tenth of
# detour_policy's control effort (0.90x on split episodes 10-59) and ends 11 % farther from the formation's distances.
# Here it keeps learning on RandomObstacles' full 60 s (four obstacles placed at random per episode) with the
# formation term x80 and the clearance terms of residual_smooth_narrow_gap_finetune.yaml, and the turn-rate cost of
# residual_smooth_obstacle_tracking.yaml (x0.4) and residual size cost (0.05).
# Selected on the lowest control effort among evaluations whose final distance error and mean tracking
# error stay within 1.1x the base's and whose contacts stay at the base's, on split episodes 0-9;
# the leaderboard scores it on 10-59.
# Design figure (30 min): 22 M agent-steps in 30 min on one core (12.4 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-25); total_timesteps is 4 M.

variant: RandomObstacles
algo: ppo
residual: true
residual_scale: 0.5
effort_cost: [0.0, 0.4]
residual_cost: 0.05
init_from: zoo:ObstacleTracking/residual_smooth/seed0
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
checkpoint_freq: 500000
env_overrides: {substeps: 5, max_cycles: 1200, rewards: {formation: 80.0, tracking: 5.0, collision: 50.0, clearance: 10.0, agent_clearance: 5.0}}
eval_overrides: {substeps: 5, max_cycles: 1200}
best_metric: control_effort
best_constraints: {final_distance_error: 1.1, mean_tracking_error: 1.1, agent_collisions: 1.0, obstacle_collisions: 1.0}
baseline: {k_sep: 30000.0, delta_sep: 0.4, k_sep_obstacles: 30000.0, goal_cap: 1.0, k_circulation: 1.0}
