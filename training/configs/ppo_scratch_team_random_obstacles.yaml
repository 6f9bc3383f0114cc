# PPO from scratch (no base controller) on RandomObstacles (6 unicycles tracking a line while 4 circular obstacles
# appear near the path at random times), as ppo_scratch_team_obstacle_tracking.yaml (through the CBF safety filter in
# the variant's arena, one policy shared by the six unicycles, robot-centric deep-sets features, decisions every 0.1 s,
# 600 decisions = the variant's 60 s; formation x10, the leader's tracking x20, contacts x50, exit penalty 2000,
# team_reward 0.5). detour_policy fails there where its leader is held behind an obstacle; the scratch policies with
# the team share track their goal 4-7x closer than any hand-made controller on Tracking and ObstacleTracking.
# Selected on the final distance error, on split episodes 0-9; the leaderboard scores it on 10-59.
# Design figure (30 min): 23.1 M agent-steps in 30 min on one core (12.8 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-25); total_timesteps is 20 M.

variant: RandomObstacles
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
env_overrides: {substeps: 10, max_cycles: 600, rewards: {formation: 10.0, tracking: 20.0, collision: 50.0}}
eval_overrides: {substeps: 10, max_cycles: 600}
best_metric: final_distance_error
