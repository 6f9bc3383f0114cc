# residual_ds_narrow_gap.yaml over the separated controller with the short-range obstacle term too
# (baseline: k_sep 3e4 on the other robots, k_sep_obstacles 3e4 on the obstacle points, delta_sep 0.4 m),
# 1 M env-steps, selected on the fewest wall contacts. A first trial over the robots-only base (no
# k_sep_obstacles, seed 0, 2026-12-15): the base passed the gap without contact on split episodes 0-9
# (success 1.0 at these settings) but every evaluation of the residual, from 250 k env-steps on, touched
# the walls 2.0-2.4 times per episode (success 0).
# Design figure (30 min): 15 M agent-steps in 30 min on one core (8.5 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 1 M.
variant: NarrowGap
algo: ppo
residual: true
residual_scale: 0.5
effort_cost: [0.0, 0.02]
extractor: formation
total_timesteps: 1000000
n_envs: 16
net_arch: [64, 64]
learning_rate: 0.0003
seed: 0
torch_threads: 1
gamma: 0.99
log_std_init: -2.0
algo_kwargs: {n_steps: 128, batch_size: 2048, n_epochs: 10, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 250000
eval_episodes: 10
checkpoint_freq: 250000
env_overrides: {substeps: 5, max_cycles: 1200, rewards: {formation: 5.0, collision: 50.0, clearance: 10.0, agent_clearance: 5.0}}
eval_overrides: {substeps: 5, max_cycles: 1200}
best_metric: obstacle_collisions
baseline: {k_sep: 30000.0, delta_sep: 0.4, k_sep_obstacles: 30000.0}
