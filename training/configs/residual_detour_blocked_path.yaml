# Residual PPO on BlockedPath over detour_policy: the separated controller with the short-range obstacle term,
# the goal's pull capped at 1 m of goal error and the obstacle term turned by +90 degrees where the rest presses
# a robot into an obstacle (baselines/potential_field.py, "Going round an obstacle"). The base alone stops short
# of the wall, slides along it, goes round its end and catches up with the goal without a contact (split
# episodes 10-19: success 10/10 at these settings, where the paper's and the separated controller have 0).
# Rewards as residual_sep_narrow_gap.yaml; 1 M env-steps. Selected on the fewest wall contacts, ties (every evaluation
# has none) broken by the lowest final distance error: without the tie-break every seed kept its first evaluation.
# Design figure (30 min): 19 M agent-steps in 30 min on one core (10.5 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 1 M.
variant: BlockedPath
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
best_tiebreak: final_distance_error
baseline: {k_sep: 30000.0, delta_sep: 0.4, k_sep_obstacles: 30000.0, goal_cap: 1.0, k_circulation: 1.0}
