# PPO from scratch (no base controller) on ObstacleTracking (Fig. 7a: 6 unicycles tracking beside a Π-shaped obstacle),
# one policy shared by the robots, read through the robot-centric deep-sets extractor (no absolute
# position, no clock: the same features at any time and place). Decisions every 0.1 s (substeps 10),
# 600 decisions = the variant's 60 s horizon, in training and in evaluation; the paper's controller is
# scored at the same settings.
# Rewards weighted towards what the benchmark measures: the formation term (x10), the leader's
# tracking term (x20), contacts (x50) and the clearance hinges that start 0.2 m before a robot or an
# obstacle is touched (x5 each).
# Selected on the final distance error, on split episodes 0-9; the leaderboard scores it on 10-59.
# Design figure (30 min): measured by benchmarks/recipe_budgets.py.
variant: ObstacleTracking
algo: ppo
extractor: formation
total_timesteps: 20000000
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
env_overrides: {substeps: 10, max_cycles: 600, rewards: {formation: 10.0, tracking: 20.0, collision: 50.0, agent_clearance: 5.0, clearance: 5.0}}
eval_overrides: {substeps: 10, max_cycles: 600}
best_metric: final_distance_error
