# Residual PPO with the robot-centric deep-sets extractor (extractor: formation) on Fig. 6a (Tracking).
# The baseline succeeds in 0.28 of the split episodes because robots touch in transients (in the first
# ~11 s). Training episodes are 12 s (240 decisions of 0.05 s), so most samples hold the transients; the
# model is evaluated and selected at the variant's 60 s horizon (1200 decisions of 0.05 s) on split
# episodes 0-9, and the leaderboard scores it on 10-59.
# Safety-aware reward: collision x50 (per contact per decision) and agent_clearance x5 (a hinge from
# 0.2 m before contact), formation x5.
# Design figure (30 min): 19 M agent-steps in 30 min on one core (10.6 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 2 M.
variant: Tracking
algo: ppo
residual: true
residual_scale: 0.5
effort_cost: [0.0, 0.02]
extractor: formation
total_timesteps: 2000000
n_envs: 16
net_arch: [64, 64]
learning_rate: 0.0003
seed: 0
torch_threads: 1
gamma: 0.99
log_std_init: -2.0
algo_kwargs: {n_steps: 128, batch_size: 2048, n_epochs: 10, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 500000
eval_episodes: 10
checkpoint_freq: 500000
env_overrides: {substeps: 5, max_cycles: 240, rewards: {formation: 5.0, collision: 50.0, agent_clearance: 5.0}}
eval_overrides: {substeps: 5, max_cycles: 1200}
best_metric: agent_collisions
# Targets: final distance error <= 2x and leader tracking error <= 1.2x the baseline's.
best_constraints: {final_distance_error: 2.0, final_tracking_error: 1.2}
