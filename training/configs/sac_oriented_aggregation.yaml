# SAC from scratch on Fig. 5a, with a behaviour-cloning warm start from the baseline.
# Design figure (30 min): 8 M agent-steps in 30 min on one core (4.7 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 1 M.
variant: OrientedAggregation
algo: sac
total_timesteps: 1000000
n_envs: 8
env_overrides: {substeps: 10, max_cycles: 250}
eval_overrides: {substeps: 10, max_cycles: 250}
bc_steps: 500
bc_epochs: 20
net_arch: [128, 128]
learning_rate: 0.0003
seed: 0
torch_threads: 1
gamma: 0.98
log_std_init: -1.0
algo_kwargs: {buffer_size: 300000, batch_size: 256, learning_starts: 5000, train_freq: 1, gradient_steps: 2}
eval_freq: 200000
eval_episodes: 10
best_metric: final_distance_error
checkpoint_freq: 500000
