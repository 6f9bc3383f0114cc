# PPO from scratch (no base controller) on ObstacleTracking (6 unicycles tracking beside a Pi-shaped obstacle), trained through the CBF safety filter
# in the variant's own 12 m arena: as ppo_scratch_safe_obstacle_tracking.yaml (one policy shared by the six unicycles,
# robot-centric deep-sets features, decisions every 0.1 s, 600 decisions = the variant's 60 s; formation x10, the
# leader's tracking x20, contacts x50), but instead of a 100 m training arena, a robot leaving the arena costs every
# robot of its world 2000 (exit_penalty; about the leader's tracking cost of 1 m over the 100 decisions gamma = 0.99
# looks ahead). Every reward term is a cost, so without it an episode that ends early is a gain: a policy learns to
# drive a robot out within about a second. In the 100 m arena the robots stayed in, but the leader wandered up to 16 m
# from its goal before learning to track it (two seeds in three learned it after about 12 M agent-steps, one never).
# Selected on the final distance error, on split episodes 0-9; the leaderboard scores it on 10-59.
# Design figure (30 min): 27 M agent-steps in 30 min on one core (15.3 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-25); total_timesteps is 30 M.

variant: ObstacleTracking
algo: ppo
extractor: formation
total_timesteps: 30000000
n_envs: 64
net_arch: [64, 64]
learning_rate: 0.0003
seed: 0
torch_threads: 1
gamma: 0.99
log_std_init: -1.0
safety: {}
exit_penalty: 2000.0
algo_kwargs: {n_steps: 128, batch_size: 8192, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 2000000
eval_episodes: 10
checkpoint_freq: 2000000
env_overrides: {substeps: 10, max_cycles: 600, rewards: {formation: 10.0, tracking: 20.0, collision: 50.0}}
eval_overrides: {substeps: 10, max_cycles: 600}
best_metric: final_distance_error
