# PPO from scratch on Tracking with a centralised critic (MAPPO style, training/mappo.py) reading the deep-sets
# features of the robot's observation plus the world's state and the robot's index; the actor, shared by the six
# unicycles, reads the features only, so the saved policy acts from observations alone. Otherwise as
# ppo_scratch_exit_tracking.yaml (through the CBF safety filter, decisions every 0.1 s, 600 decisions, formation x10,
# the leader's tracking x20, contacts x50, exit_penalty 2000), whose seed 1 in three never brought the leader to its
# goal: a critic that sees where the leader and its goal are may value that better.
# Selected on the final distance error, on split episodes 0-9; the leaderboard scores it on 10-59.
# Design figure (30 min): 28 M agent-steps in 30 min on one core (15.7 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-25); total_timesteps is 20 M.

variant: Tracking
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
critic: central
exit_penalty: 2000.0
algo_kwargs: {n_steps: 128, batch_size: 8192, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 2000000
eval_episodes: 10
checkpoint_freq: 2000000
env_overrides: {substeps: 10, max_cycles: 600, rewards: {formation: 10.0, tracking: 20.0, collision: 50.0}}
eval_overrides: {substeps: 10, max_cycles: 600}
best_metric: final_distance_error
