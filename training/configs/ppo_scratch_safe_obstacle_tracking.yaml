# PPO from scratch (no base controller) on ObstacleTracking (6 unicycles tracking beside a Pi-shaped obstacle), trained through the CBF safety filter: every action
# the training env applies passes the filter (formation_env.core.safety, its defaults), the sidecar records
# it, and the evaluations and the benchmark act through the same filter. Otherwise as ppo_scratch_tracking.yaml:
# one policy shared by the six unicycles, robot-centric deep-sets features, decisions every 0.1 s
# (substeps 10), 600 decisions = the variant's 60 s, in training and in evaluation.
# With the filter keeping the robots apart, the clearance hinge that pushed them apart before contact is
# dropped (in ppo_scratch_tracking.yaml it competes with the formation term); contacts still weigh x50.
# Rewards: formation x10, the leader's tracking x20, contacts x50.
# Training only: the arena's half-size is 100 m (the variant's is 12 m).
# Every reward term is a cost, so an episode that ends early is a gain: with the variant's arena a
# policy can learn to drive a robot out of it within about a second, which ends the episode.
# Evaluations and the benchmark use the variant's arena.
# Selected on the final distance error, on split episodes 0-9; the leaderboard scores it on 10-59.
# Design figure (30 min): measured by benchmarks/recipe_budgets.py; total_timesteps is 20 M.
variant: ObstacleTracking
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
algo_kwargs: {n_steps: 128, batch_size: 8192, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 2000000
eval_episodes: 10
checkpoint_freq: 2000000
env_overrides: {substeps: 10, max_cycles: 600, arena_half_size: 100.0, rewards: {formation: 10.0, tracking: 20.0, collision: 50.0}}
eval_overrides: {substeps: 10, max_cycles: 600}
best_metric: final_distance_error
