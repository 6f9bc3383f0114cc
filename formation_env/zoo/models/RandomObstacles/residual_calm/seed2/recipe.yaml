variant: RandomObstacles
algo: ppo
total_timesteps: 10000000
n_envs: 64
env_overrides:
  substeps: 10
  max_cycles: 600
  rewards:
    formation: 30.0
    tracking: 5.0
    collision: 50.0
    clearance: 10.0
    agent_clearance: 5.0
eval_overrides:
  substeps: 10
  max_cycles: 600
residual: true
baseline:
  k_sep: 30000.0
  delta_sep: 0.4
  k_sep_obstacles: 30000.0
  goal_cap: 1.0
  k_circulation: 1.0
residual_scale: 0.5
effort_cost:
- 0.0
- 0.2
command_change_cost:
- 0.0
- 1.0
residual_cost: 0.05
exit_penalty: 0.0
team_reward: 0.0
safety: null
smoothing: 0.0
init_from: null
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
learning_rate: 0.0003
seed: 2
torch_threads: 1
normalize_reward: true
gamma: 0.99
log_std_init: -2.0
algo_kwargs:
  n_steps: 128
  batch_size: 8192
  n_epochs: 5
  gae_lambda: 0.95
  clip_range: 0.2
eval_freq: 500000
eval_episodes: 50
best_metric: control_effort
best_tiebreak: null
best_constraints:
  success: 0.95
  final_distance_error: 1.1
  mean_tracking_error: 1.1
  agent_collisions: 1.0
  obstacle_collisions: 1.0
checkpoint_freq: 500000
