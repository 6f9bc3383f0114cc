# Residual PPO (a learned correction added to the paper's controller, initialised at zero) on
# Fig. 7a (ObstacleTracking): baseline success 0.28, robots touch in transients.
# Decisions every 0.05 s (substeps 5), 1200 decisions = the variant's 60 s horizon; evaluated at the
# same settings on the evaluation split, the baseline scored at the same settings.
# Safety-aware reward: the collision term (robots overlapped + obstacles touched, counted every
# decision) weighs 50 instead of the default 10, i.e. -50 per contact per decision, against
# -w_formation x the mean abs distance error [m] per decision; success needs an episode without a
# single contact onset. (A clearance term, a penalty before contact, is not in the reward table yet.)
# Not trained yet: no measured result, wall time or env-steps for this recipe.
# Design figure (30 min): 74 M agent-steps in 30 min on one core (41.4 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 3 M.
variant: ObstacleTracking
algo: ppo
residual: true
# The learned part may move the baseline's normalised action by at most +-0.5 (omega: +-10 rad/s).
residual_scale: 0.5
# Charge only omega (as the residual obstacle recipes do): charging v taught a constant slow-down.
effort_cost: [0.0, 0.02]
total_timesteps: 3000000
n_envs: 16
net_arch: [64, 64]
learning_rate: 0.0001
seed: 0
torch_threads: 1
gamma: 0.99
log_std_init: -2.0
algo_kwargs: {n_steps: 128, batch_size: 2048, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.1}
eval_freq: 250000
eval_episodes: 10
checkpoint_freq: 500000
env_overrides: {substeps: 5, max_cycles: 1200, rewards: {formation: 5.0, collision: 50.0}}
eval_overrides: {substeps: 5, max_cycles: 1200}
best_metric: agent_collisions
# Targets: final distance error <= 2x and leader tracking error <= 1.2x the baseline's.
best_constraints: {final_distance_error: 2.0, final_tracking_error: 1.2}
