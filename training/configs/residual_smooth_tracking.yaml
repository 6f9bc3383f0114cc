# Residual PPO over detour_policy on Tracking, trained for what detour_policy wastes: at 0.05 s decisions
# its Kanayama law falls into a limit cycle once the formation has formed (after about 10 s the followers'
# omega flips sign at every decision, mean omega^2 about 26 (rad/s)^2 while the fleet cruises at 0.25 m/s),
# so its control effort is mostly turning back and forth. The residual is rewarded for the turn rate it saves
# (effort_cost on omega x0.2, 10x the other recipes') and pays for its own size (residual_cost 0.05),
# while the leader's tracking term (x5), the formation term (x20) and the safety terms of residual_sep_tracking.yaml
# keep what the base does well; 40 s training episodes (800 decisions) hold the limit cycle.
# Selected on the lowest control effort among evaluations whose final distance error and mean tracking
# error stay within 1.1x the base's and whose contacts stay at the base's (0), on split episodes 0-9;
# the leaderboard scores it on 10-59.
# Design figure (30 min): 32 M agent-steps in 30 min on one core (17.7 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 8 M.
variant: Tracking
algo: ppo
residual: true
residual_scale: 0.5
effort_cost: [0.0, 0.2]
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
env_overrides: {substeps: 5, max_cycles: 800, rewards: {formation: 20.0, tracking: 5.0, collision: 50.0, agent_clearance: 5.0}}
eval_overrides: {substeps: 5, max_cycles: 1200}
best_metric: control_effort
best_constraints: {final_distance_error: 1.1, mean_tracking_error: 1.1, agent_collisions: 1.0}
baseline: {k_sep: 30000.0, delta_sep: 0.4, k_sep_obstacles: 30000.0, goal_cap: 1.0, k_circulation: 1.0}
