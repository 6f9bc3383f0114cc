# Residual PPO on Fig. 7a (ObstacleTracking): the learned action is added to the paper's
# controller's (learned part initialised at zero). Decisions every 0.05 s, 60 s horizon.
variant: ObstacleTracking
algo: ppo
residual: true
# The learned part may move the baseline's normalised action by at most +-0.5 (omega: +-10 rad/s).
residual_scale: 0.5
# Reward -effort_cost * (v^2 + omega^2) * dt per robot: the benchmark's control effort in physical
# units (the world's own effort term weighs the normalised action, where omega counts 100x less).
effort_cost: 0.01
total_timesteps: 2000000
n_envs: 16
env_overrides: {substeps: 5, max_cycles: 1200}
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
