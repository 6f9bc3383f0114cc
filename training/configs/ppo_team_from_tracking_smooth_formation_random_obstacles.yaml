# PPO without any base controller on RandomObstacles: as ppo_team_from_tracking_smooth_random_obstacles.yaml (each
# seed of zoo:RandomObstacles/ppo_team_from_tracking fine-tuned 3 M agent-steps more with the turn rate charged) with
# half that charge (effort_cost [0, 0.5]) and the formation term x20 instead of x10: there, with [0, 1.0], the final
# models spent detour_policy's effort (1.01x) but ended 1.28x its final distance error, success 0.68.
# The chain's budget per model: the Tracking model's 16 M agent-steps, 6 M on RandomObstacles, these 3 M.
# Selected on the final distance error, on split episodes 0-9; the leaderboard scores it on 10-59.
# Design figure (30 min): 23 M agent-steps in 30 min on one core (12.8 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-25, on ppo_scratch_team_random_obstacles.yaml: the same network, env and filter); total_timesteps is 3 M, after 16 M on Tracking (at 16.4 k agent-steps/s there) and 6 M here: about 28 min for the chain.
variant: RandomObstacles
algo: ppo
extractor: formation
init_from: zoo:RandomObstacles/ppo_team_from_tracking/seed{seed}
total_timesteps: 3000000
effort_cost: [0.0, 0.5]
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
eval_freq: 500000
eval_episodes: 10
checkpoint_freq: 500000
env_overrides: {substeps: 10, max_cycles: 600, rewards: {formation: 20.0, tracking: 20.0, collision: 50.0}}
eval_overrides: {substeps: 10, max_cycles: 600}
best_metric: final_distance_error
