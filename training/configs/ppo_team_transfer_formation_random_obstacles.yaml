# PPO without any base controller on RandomObstacles, started from the weights of a policy trained from scratch on
# ObstacleTracking (init_from: zoo:ObstacleTracking/ppo_scratch_team/seed1 for every training seed), as
# ppo_team_transfer_random_obstacles.yaml (the CBF safety filter, decisions every 0.1 s over 60 s, contacts x50, exit
# penalty 2000, team_reward 0.5, learning rate 1e-4) with the formation term x40 and the leader's tracking x10 (there:
# x10 and x20). Taken over as it is, that policy's leader tracks its goal 8x closer than detour_policy's (mean tracking
# error 0.29 m against 2.27 m) while its robots end 0.25 m off their distances: here the formation weighs four times
# the tracking.
# Selected on the final distance error, on split episodes 0-9; the leaderboard scores it on 10-59.
# Design figure (30 min): 23 M agent-steps in 30 min on one core (12.8 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-25, on ppo_scratch_team_random_obstacles.yaml: the same network, env and filter); total_timesteps is 10 M.

variant: RandomObstacles
algo: ppo
extractor: formation
init_from: zoo:ObstacleTracking/ppo_scratch_team/seed1
total_timesteps: 10000000
n_envs: 64
net_arch: [64, 64]
learning_rate: 0.0001
seed: 0
torch_threads: 1
gamma: 0.99
log_std_init: -1.0
safety: {}
exit_penalty: 2000.0
team_reward: 0.5
algo_kwargs: {n_steps: 128, batch_size: 8192, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 1000000
eval_episodes: 10
checkpoint_freq: 1000000
env_overrides: {substeps: 10, max_cycles: 600, rewards: {formation: 40.0, tracking: 10.0, collision: 50.0}}
eval_overrides: {substeps: 10, max_cycles: 600}
best_metric: final_distance_error
