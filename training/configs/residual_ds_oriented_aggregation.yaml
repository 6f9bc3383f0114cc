# Residual PPO with the deep-sets extractor on Fig. 5 (OrientedAggregation) at 0.1 s decisions, 250
# decisions (the paper's 25 s). The learned correction starts at zero (the paper's controller) and is
# selected on the lowest final distance error; the target is a learned policy within 2x of the
# baseline's final distance error at the same settings.
# Design figure (30 min): 31 M agent-steps in 30 min on one core (17.0 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 1 M.
variant: OrientedAggregation
algo: ppo
residual: true
residual_scale: 0.3
extractor: formation
total_timesteps: 1000000
n_envs: 16
net_arch: [64, 64]
learning_rate: 0.0003
seed: 0
torch_threads: 1
gamma: 0.98
log_std_init: -2.0
algo_kwargs: {n_steps: 64, batch_size: 2048, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 250000
eval_episodes: 10
checkpoint_freq: 250000
env_overrides: {substeps: 10, max_cycles: 250, rewards: {formation: 5.0, collision: 20.0}}
eval_overrides: {substeps: 10, max_cycles: 250}
best_metric: final_distance_error
