# Residual PPO on Fig. 7a (ObstacleTracking): the learned action is added to the paper's
# controller's (learned part initialised at zero). Decisions every 0.05 s, 60 s horizon.
variant: ObstacleTracking
algo: ppo
residual: true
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
eval_episodes: 5
best_metric: obstacle_collisions
checkpoint_freq: 500000
