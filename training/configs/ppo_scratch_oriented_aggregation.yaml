# PPO from scratch (no base controller) on OrientedAggregation (6 material points, a formation with a
# prescribed orientation), with ppo_scratch_tracking.yaml's ingredients: one policy shared by the robots,
# the robot-centric deep-sets features (extractor: formation), decisions every 0.1 s (substeps 10),
# 250 decisions = the variant's 25 s, in training and in evaluation; the paper's controller is scored at
# the same settings.
# Rewards weighted towards what the benchmark measures: the formation term (x10), the orientation term
# (x5), contacts (x50) and the clearance hinge that starts 0.2 m before contact (x5).
# Selected on the final distance error, on split episodes 0-9; the leaderboard scores it on 10-59.
# Design figure (30 min): 26 M agent-steps in 30 min on one core (14.5 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24); total_timesteps is 24 M.
variant: OrientedAggregation
algo: ppo
extractor: formation
total_timesteps: 24000000
n_envs: 64
net_arch: [64, 64]
learning_rate: 0.0003
seed: 0
torch_threads: 1
gamma: 0.99
log_std_init: -1.0
algo_kwargs: {n_steps: 128, batch_size: 8192, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 2000000
eval_episodes: 10
checkpoint_freq: 2000000
env_overrides: {substeps: 10, max_cycles: 250, rewards: {formation: 10.0, orientation: 5.0, collision: 50.0, agent_clearance: 5.0}}
eval_overrides: {substeps: 10, max_cycles: 250}
best_metric: final_distance_error
