# Residual PPO over detour_policy on NarrowGap, trained for what detour_policy gives up: its goal pull is
# capped (goal_cap 1 m) so that the leader goes round obstacles instead of into them, and after each
# detour the leader lags its goal (detour_policy's mean tracking error is about 2.5x the paper
# controller's on NarrowGap and RandomObstacles). The leader's tracking term is weighed x10 with the
# formation term x5, the safety terms of residual_detour_blocked_path.yaml (collision x50, obstacle
# clearance x10, robot clearance x5) and a charge on the residual's own size (residual_cost 0.05);
# full 60 s training episodes (1200 decisions of 0.05 s) hold every detour. Selected on the lowest mean
# tracking error among evaluations whose final distance error and control effort stay within 1.1x the
# base's and whose contacts stay at the base's (0), on split episodes 0-9; the leaderboard scores it
# on 10-59.
# Design figure (30 min): 33 M agent-steps in 30 min on one core (18.1 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 8 M.
variant: NarrowGap
algo: ppo
residual: true
residual_scale: 0.5
effort_cost: [0.0, 0.02]
residual_cost: 0.05
extractor: formation
total_timesteps: 8000000
n_envs: 64
net_arch: [64, 64]
learning_rate: 0.0003
seed: 0
torch_threads: 1
gamma: 0.99
log_std_init: -2.0
algo_kwargs: {n_steps: 128, batch_size: 8192, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 1000000
eval_episodes: 10
checkpoint_freq: 1000000
env_overrides: {substeps: 5, max_cycles: 1200, rewards: {formation: 5.0, tracking: 10.0, collision: 50.0, clearance: 10.0, agent_clearance: 5.0}}
eval_overrides: {substeps: 5, max_cycles: 1200}
best_metric: mean_tracking_error
best_constraints: {final_distance_error: 1.1, control_effort: 1.1, agent_collisions: 1.0, obstacle_collisions: 1.0}
baseline: {k_sep: 30000.0, delta_sep: 0.4, k_sep_obstacles: 30000.0, goal_cap: 1.0, k_circulation: 1.0}
