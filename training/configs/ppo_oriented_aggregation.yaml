# PPO from scratch on Fig. 5a (OrientedAggregation, theta_ref = 0): 6 material points.
# Decisions every 0.1 s (substeps 10), 250 decisions = the paper's 25 s horizon.
# Evaluated at the same 0.1 s settings (eval_overrides) on the benchmark's split episodes;
# the baseline is scored at the same settings.
# Design figure (30 min): 55 M agent-steps in 30 min on one core (30.7 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 6 M.
variant: OrientedAggregation
algo: ppo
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
