# PPO without any base controller on RandomObstacles, started from a policy trained from scratch on Tracking
# (init_from: zoo:Tracking/ppo_scratch_team/seed2 for every training seed: of that entry's three seeds the one with the
# highest success as it is on RandomObstacles's selection episodes 0-9, 0.1 / 0 / 0.4 for seeds 0 / 1 / 2), with that
# recipe's settings (the CBF safety filter, decisions every 0.1 s over 60 s, formation x10, tracking x20, contacts x50,
# exit penalty 2000, team_reward 0.5) at learning rate 1e-4 for 6 M agent-steps: a curriculum over variants, no
# controller written by hand in it. Each seed started from its own Tracking seed instead (seed{seed}), seeds 0 and 1
# did not form by 3 M (final distance error 0.6 and 5.1 m on ObstacleTracking, 1.9 and 2.9 m on RandomObstacles).
# The chain's budget per model: the Tracking model's 16 M agent-steps (at its selection) and these 6 M.
# Selected on the final distance error, on split episodes 0-9; the leaderboard scores it on 10-59.
# Design figure (30 min): 23 M agent-steps in 30 min on one core (12.8 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-25, on ppo_scratch_team_random_obstacles.yaml: the same network, env and filter); total_timesteps is 6 M, after the Tracking model's 16 M (at 16.4 k agent-steps/s there): about 24 min for the chain.

variant: RandomObstacles
algo: ppo
extractor: formation
init_from: zoo:Tracking/ppo_scratch_team/seed2
total_timesteps: 6000000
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
env_overrides: {substeps: 10, max_cycles: 600, rewards: {formation: 10.0, tracking: 20.0, collision: 50.0}}
eval_overrides: {substeps: 10, max_cycles: 600}
best_metric: final_distance_error
