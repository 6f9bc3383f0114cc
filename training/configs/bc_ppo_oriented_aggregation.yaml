# PPO on Fig. 5a after a behaviour-cloning warm start from the baseline's actions.
# Design figure (30 min): 79 M agent-steps in 30 min on one core (43.6 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 2 M.
variant: OrientedAggregation
algo: ppo
total_timesteps: 2000000
n_envs: 32
env_overrides: {substeps: 10, max_cycles: 250}
eval_overrides: {substeps: 10, max_cycles: 250}
bc_steps: 1000
bc_epochs: 20
net_arch: [128, 128]
learning_rate: 0.0001
seed: 0
torch_threads: 1
gamma: 0.98
log_std_init: -1.5
algo_kwargs: {n_steps: 64, batch_size: 3072, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.1}
eval_freq: 500000
eval_episodes: 10
best_metric: final_distance_error
checkpoint_freq: 1000000
