# PPO from scratch (no base controller) on ObstacleTracking, as ppo_scratch_team_obstacle_tracking.yaml (through the
# CBF safety filter in the variant's own 12 m arena, one policy shared by the six unicycles, robot-centric deep-sets
# features, decisions every 0.1 s, 600 decisions = the variant's 60 s; the leader's tracking x20, contacts x50, exit
# penalty 2000, team_reward 0.5) with the formation term x20 instead of x10. With the team share every seed of that
# recipe tracked its goal (mean tracking error 0.07-0.22 m, well inside the 0.5 m of arrival) and one in three settled
# off its distances (final distance error 0.15-0.19 m from 12 M on): here the formation weighs as much as the tracking.
# Selected on the final distance error, on split episodes 0-9; the leaderboard scores it on 10-59.
# Design figure (30 min): 27 M agent-steps in 30 min on one core (15.3 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-25, on ppo_scratch_exit_obstacle_tracking.yaml: the same network, env and filter); total_timesteps is 20 M.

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
safety: {}
exit_penalty: 2000.0
team_reward: 0.5
algo_kwargs: {n_steps: 128, batch_size: 8192, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 2000000
eval_episodes: 10
checkpoint_freq: 2000000
env_overrides: {substeps: 10, max_cycles: 600, rewards: {formation: 20.0, tracking: 20.0, collision: 50.0}}
eval_overrides: {substeps: 10, max_cycles: 600}
best_metric: final_distance_error
