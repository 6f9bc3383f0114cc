# PPO (no controller in the action) on BlockedPath: a wall across the leader's path; the baseline drives into it (0/50 successes,
# 6 obstacle contact onsets per episode).
# Behaviour-cloning warm start from the paper's controller, then PPO with the safety-aware reward.
# Decisions every 0.05 s (substeps 5), 1200 decisions = the variant's 60 s horizon; evaluated at the
# same settings on the evaluation split, the baseline scored at the same settings.
# Safety-aware reward: the collision term (robots overlapped + obstacles touched, counted every
# decision) weighs 50 instead of the default 10, i.e. -50 per contact per decision, against
# -w_formation x the mean abs distance error [m] per decision; success needs an episode without a
# single contact onset. (A clearance term, a penalty before contact, is not in the reward table yet.)
# Not trained yet: no measured result, wall time or env-steps for this recipe.
# Design figure (30 min): 56 M agent-steps in 30 min on one core (30.9 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 3 M.
variant: BlockedPath
algo: ppo
env_overrides: {substeps: 5, max_cycles: 1200, rewards: {formation: 2.0, collision: 50.0}}
eval_overrides: {substeps: 5, max_cycles: 1200}
total_timesteps: 3000000
n_envs: 16
bc_steps: 1000
bc_epochs: 20
net_arch: [128, 128]
learning_rate: 0.0001
seed: 0
torch_threads: 1
gamma: 0.99
log_std_init: -1.5
algo_kwargs: {n_steps: 128, batch_size: 2048, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.1}
eval_freq: 250000
eval_episodes: 10
checkpoint_freq: 500000
# Fewest wall contacts; no ratio constraint: the baseline's tracking error is that of a fleet pinned
# to the wall, not a bar to meet.
best_metric: obstacle_collisions
