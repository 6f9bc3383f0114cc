# Residual PPO on Fig. 7b (OrientedObstacleTracking, theta_ref = -pi/2).
# Design figure (30 min): 68 M agent-steps in 30 min on one core (38.0 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 3 M.
variant: OrientedObstacleTracking
algo: ppo
residual: true
# The learned part may move the baseline's normalised action by at most +-0.5 (omega: +-10 rad/s).
residual_scale: 0.5
# Reward -(c_v v^2 + c_w omega^2) * dt per robot on the applied command in physical units: the
# benchmark's control effort is dominated by the baseline's period-2 omega chatter (+-6-10 rad/s at
# 0.05 s decisions); charging v too (c_v = c_w = 0.01) taught a constant slow-down that hurt the
# formation (dist err +6 %), so only omega is charged.
effort_cost: [0.0, 0.02]
total_timesteps: 3000000
n_envs: 16
# Formation reward x5: with the default weight the learned part traded distance error for effort.
env_overrides: {substeps: 5, max_cycles: 1200, rewards: {formation: 5.0}}
eval_overrides: {substeps: 5, max_cycles: 1200}
net_arch: [64, 64]
learning_rate: 0.0001
seed: 0
torch_threads: 1
gamma: 0.99
log_std_init: -2.0
algo_kwargs: {n_steps: 128, batch_size: 2048, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.1}
eval_freq: 250000
eval_episodes: 10
# Keep the lowest-effort evaluation whose distance error is no worse than the baseline's.
best_metric: control_effort
best_constraints: {final_distance_error: 1.0}
checkpoint_freq: 500000
