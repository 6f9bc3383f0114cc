# residual_ds_oriented_obstacle_tracking.yaml plus what the robots need to see each other coming, on OrientedObstacleTracking:
# observe_velocities (each observed robot's velocity relative to the robot's own: the extractor
# also reads the closing speed) and the agent_proximity hinge (from 0.4 m before contact, x5), in
# training and in evaluation (so the benchmark scores it at those settings), 3 M env-steps.
# The baseline's robots touch in transients (success 0.28 on Tracking); the first trial of this
# recipe (Tracking, seed 0) reached success 0.8 on split episodes 0-9 at 2 M env-steps.
# Design figure (30 min): 18 M agent-steps in 30 min on one core (10.1 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 3 M.
variant: OrientedObstacleTracking
algo: ppo
residual: true
residual_scale: 0.5
effort_cost: [0.0, 0.02]
extractor: formation
total_timesteps: 3000000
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
env_overrides: {substeps: 5, max_cycles: 240, observe_velocities: true, rewards: {formation: 5.0, collision: 50.0, agent_clearance: 5.0, clearance: 5.0, agent_proximity: 5.0}}
eval_overrides: {substeps: 5, max_cycles: 1200, observe_velocities: true}
best_metric: agent_collisions
best_constraints: {final_distance_error: 2.0, final_tracking_error: 1.2}
