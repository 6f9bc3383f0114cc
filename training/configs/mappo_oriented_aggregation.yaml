# MAPPO (critic: central) twin of ppo_oriented_aggregation.yaml: the same recipe, the critic also reads the world's
# state and the robot's index; the exported actor acts from observations alone.
# Design figure (30 min): 53 M agent-steps in 30 min on one core (29.2 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 6 M.
variant: OrientedAggregation
algo: ppo
critic: central
total_timesteps: 6000000
n_envs: 32
env_overrides: {substeps: 10, max_cycles: 250}
eval_overrides: {substeps: 10, max_cycles: 250}
net_arch: [128, 128]
learning_rate: 0.0003
seed: 0
torch_threads: 1
gamma: 0.98
log_std_init: -0.5
algo_kwargs: {n_steps: 64, batch_size: 3072, n_epochs: 5, gae_lambda: 0.95, ent_coef: 0.0, clip_range: 0.2}
eval_freq: 500000
eval_episodes: 10
best_metric: final_distance_error
checkpoint_freq: 1000000
