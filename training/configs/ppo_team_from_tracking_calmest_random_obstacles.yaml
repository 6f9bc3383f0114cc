# PPO without any base controller on RandomObstacles: each seed of zoo:RandomObstacles/ppo_team_from_tracking (init_from
# ...seed{seed}: the Tracking scratch policy fine-tuned there, 6 M agent-steps) fine-tuned for 4 M more with the change
# of the turn rate between decisions charged (command_change_cost [0, 1.0]: -1.0 (omega_t - omega_{t-1})^2 dt per robot per
# decision). That entry's turn rate flips sign about 3.6 times a second and three quarters of its control effort is in
# those flips (a 0.5 s moving average of its turn rate keeps a quarter of it); a steady turn is not charged, so the
# shape and the detours keep the turning they need. The other settings as that recipe (the CBF safety filter, decisions
# every 0.1 s over 60 s, formation x10, tracking x20, contacts x50, exit penalty 2000, team_reward 0.5, learning rate 1e-4).
# Selected on the lowest control effort among the evaluations that succeed at least as often as detour_policy and touch
# no robot or obstacle more often (baseline: detour_policy's options, the reference of these evaluations), on split
# episodes 0-49; the leaderboard scores it on 50-99. (No bound on the final distance error: an evaluation reports its
# mean, which the few broken formations dominate, 0.3-0.6 m against detour_policy's 0.11 m at every evaluation of
# the x0.5 recipe.)
# The chain's budget per model: the Tracking model's 16 M agent-steps, 6 M on RandomObstacles, these 4 M.
# Run 2026-12-25 (3 seeds x 4 M): effort down to 1650-2210 against detour_policy's 2286, but success 0.46-0.88 on episodes 0-49 against its 0.76 (means); seed 0's evaluations at 0.25-1 M were admissible (the kept one at 1 M: success 0.84, effort 2606), none of seeds 1 and 2.
# Design figure (30 min): 23 M agent-steps in 30 min on one core (12.8 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-25, on ppo_scratch_team_random_obstacles.yaml: the same network, env and filter); total_timesteps is 4 M, after 16 M on Tracking (at 16.4 k agent-steps/s there) and 6 M here: about 29 min for the chain.
variant: RandomObstacles
algo: ppo
extractor: formation
init_from: zoo:RandomObstacles/ppo_team_from_tracking/seed{seed}
total_timesteps: 4000000
command_change_cost: [0.0, 1.0]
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
