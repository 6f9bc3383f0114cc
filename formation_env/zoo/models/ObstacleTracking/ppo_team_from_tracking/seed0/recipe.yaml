variant: ObstacleTracking
algo: ppo
total_timesteps: 5000000
n_envs: 64
env_overrides:
  substeps: 10
  max_cycles: 600
  rewards:
    formation: 10.0
    tracking: 20.0
    collision: 50.0
eval_overrides:
  substeps: 10
  max_cycles: 600
residual: false
baseline: {}
residual_scale: 1.0
effort_cost: 0.0
residual_cost: 0.0
exit_penalty: 2000.0
team_reward: 0.5
safety:
  gamma: 2.0
  margin: 0.05
  lookahead: 0.1
  activation: 0.6
  slide: 1.0
init_from: zoo:Tracking/ppo_scratch_team/seed2
near_starts: null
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
learning_rate: 0.0001
seed: 0
torch_threads: 1
normalize_reward: true
gamma: 0.99
log_std_init: -1.0
algo_kwargs:
  n_steps: 128
  batch_size: 8192
  n_epochs: 5
  gae_lambda: 0.95
  clip_range: 0.2
eval_freq: 1000000
eval_episodes: 10
best_metric: final_distance_error
best_tiebreak: null
best_constraints: {}
checkpoint_freq: 1000000
