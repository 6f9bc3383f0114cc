variant: OrientedAggregation
algo: ppo
total_timesteps: 1000000
n_envs: 16
env_overrides:
  substeps: 10
  max_cycles: 250
  rewards:
    formation: 5.0
    collision: 20.0
eval_overrides:
  substeps: 10
  max_cycles: 250
residual: true
residual_scale: 0.3
effort_cost: 0.0
bc_steps: 0
bc_epochs: 10
bc_lr: 0.001
bc_batch_size: 1024
critic: shared
net_arch:
- 64
- 64
extractor: formation
extractor_hidden: 32
learning_rate: 0.0003
seed: 1
torch_threads: 1
normalize_reward: true
gamma: 0.98
log_std_init: -2.0
algo_kwargs:
  n_steps: 64
  batch_size: 2048
  n_epochs: 5
  gae_lambda: 0.95
  clip_range: 0.2
eval_freq: 250000
eval_episodes: 10
best_metric: final_distance_error
best_constraints: {}
checkpoint_freq: 250000
