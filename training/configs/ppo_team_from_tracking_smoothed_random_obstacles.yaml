# PPO without any base controller on RandomObstacles: each seed of zoo:RandomObstacles/ppo_team_from_tracking (init_from
# ...seed{seed}: the Tracking scratch policy fine-tuned there, 6 M agent-steps) fine-tuned for 4 M more through a
# low-pass filter on its commands (smoothing 0.7: each applied action is 0.7 x the robot's applied command + (1 - 0.7) x the
# policy's, baselines.CommandSmoothing, before the CBF safety filter; the model's sidecar records it and the benchmark
# acts through it). That entry's turn rate flips sign about 3.6 times a second and three quarters of its control effort
# is in those flips; the same filter at deployment alone (not trained with it) cut seed 0's effort by a quarter and
# raised its success, but lowered seed 1's. The other settings as that recipe (decisions every 0.1 s over 60 s,
# formation x10, tracking x20, contacts x50, exit penalty 2000, team_reward 0.5, learning rate 1e-4).
# Selected on the lowest control effort among the evaluations that succeed at least as often as detour_policy and touch
# no robot or obstacle more often (means; baseline: detour_policy's options, the reference of these evaluations), on
# split episodes 0-49; the leaderboard scores it on 50-99.
# Stopped at 1.5 M of 4 M (2026-12-25): success 0.52-0.64 on episodes 0-49 against detour_policy's 0.76 at every evaluation after the first (seed 0: 0.72-0.76 up to 0.75 M), effort 2750-3490 against its 2286 (means).
# The chain's budget per model: the Tracking model's 16 M agent-steps, 6 M on RandomObstacles, these 4 M.
# Design figure (30 min): 23 M agent-steps in 30 min on one core (12.8 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-25, on ppo_scratch_team_random_obstacles.yaml: the same network, env and filter); total_timesteps is 4 M, after 16 M on Tracking (at 16.4 k agent-steps/s there) and 6 M here: about 29 min for the chain.
variant: RandomObstacles
algo: ppo
extractor: formation
init_from: zoo:RandomObstacles/ppo_team_from_tracking/seed{seed}
total_timesteps: 4000000
smoothing: 0.7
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
eval_freq: 250000
eval_episodes: 50
checkpoint_freq: 500000
env_overrides: {substeps: 10, max_cycles: 600, rewards: {formation: 10.0, tracking: 20.0, collision: 50.0}}
eval_overrides: {substeps: 10, max_cycles: 600}
best_metric: control_effort
best_constraints: {success: 1.0, agent_collisions: 1.0, obstacle_collisions: 1.0}
baseline: {k_sep: 30000.0, delta_sep: 0.4, k_sep_obstacles: 30000.0, goal_cap: 1.0, k_circulation: 1.0}
