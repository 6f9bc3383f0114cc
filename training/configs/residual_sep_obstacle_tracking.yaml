# residual_dsv_obstacle_tracking.yaml with the separated controller as the residual's base (baseline: k_sep 3e4, delta_sep 0.4 m:
# baselines.potential_field.separated_policy, the robots as each other's obstacles), 1 M env-steps.
# The base alone already avoids most contacts; the residual is trained with the same rewards on top.
# Design figure (30 min): 16 M agent-steps in 30 min on one core (8.8 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 1 M.
variant: ObstacleTracking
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
env_overrides: {substeps: 5, max_cycles: 240, observe_velocities: true, rewards: {formation: 5.0, collision: 50.0, agent_clearance: 5.0, clearance: 5.0, agent_proximity: 5.0}}
eval_overrides: {substeps: 5, max_cycles: 1200, observe_velocities: true}
best_metric: agent_collisions
best_constraints: {final_distance_error: 2.0, final_tracking_error: 1.2}
baseline: {k_sep: 30000.0, delta_sep: 0.4}
