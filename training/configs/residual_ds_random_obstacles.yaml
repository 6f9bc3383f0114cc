# Residual PPO with the deep-sets extractor on RandomObstacles: four obstacles appear near the goal path; the baseline hits them and each other (0.04 success).
# Full 60 s training episodes (1200 decisions of 0.05 s): the contacts come late. Safety-aware reward:
# collision x50, clearance x10 (obstacles, a hinge from 0.2 m before contact), agent_clearance x5.
# Selected on the fewest obstacle_collisions on split episodes 0-9 (no ratio constraint: the baseline's errors are
# those of a fleet in contact, not a bar to meet).
# Design figure (30 min): 18 M agent-steps in 30 min on one core (9.8 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 2 M.
variant: RandomObstacles
algo: ppo
residual: true
residual_scale: 0.5
effort_cost: [0.0, 0.02]
extractor: formation
total_timesteps: 2000000
n_envs: 16
net_arch: [64, 64]
learning_rate: 0.0003
seed: 0
torch_threads: 1
gamma: 0.99
log_std_init: -2.0
algo_kwargs: {n_steps: 128, batch_size: 2048, n_epochs: 10, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 500000
eval_episodes: 10
checkpoint_freq: 500000
env_overrides: {substeps: 5, max_cycles: 1200, rewards: {formation: 5.0, collision: 50.0, clearance: 10.0, agent_clearance: 5.0}}
eval_overrides: {substeps: 5, max_cycles: 1200}
best_metric: obstacle_collisions
