# PPO from scratch (no base controller) on Tracking, as ppo_scratch_exit_tracking.yaml (through the CBF safety filter,
# one policy shared by the six unicycles, robot-centric deep-sets features, decisions every 0.1 s, 600 decisions =
# the variant's 60 s; formation x10, the leader's tracking x20, contacts x50, a robot leaving the arena costs every
# robot of its world 2000), plus team_reward: 0.5: each robot's reward is half its own, half its world's mean.
# Only the leader's reward holds the tracking term, so with rewards of their own the followers are paid nothing for
# the leader reaching its goal: the seed of ppo_scratch_exit_tracking that failed formed with its leader held
# 2.8 m off the goal. With the team share every robot pays for that gap.
# Selected on the final distance error, on split episodes 0-9; the leaderboard scores it on 10-59.
# Design figure (30 min): 17-29 M agent-steps in 30 min on one core (9.2 and 16.4 k agent-steps/s end to end without evaluations in two runs of benchmarks/recipe_budgets.py, 2026-12-25, on ppo_scratch_exit_tracking.yaml: the same network, env and filter; the team share is one reshape per step); total_timesteps is 24 M (the three seeds were still improving at 20 M: selection final distance error 0.069, 0.093 and 0.083 m there; resumed from their 20 M checkpoints).

variant: Tracking
algo: ppo
extractor: formation
total_timesteps: 24000000
n_envs: 64
net_arch: [64, 64]
learning_rate: 0.0003
seed: 0
torch_threads: 1
gamma: 0.99
log_std_init: -1.0
safety: {}
exit_penalty: 2000.0
team_reward: 0.5
algo_kwargs: {n_steps: 128, batch_size: 8192, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 2000000
eval_episodes: 10
checkpoint_freq: 2000000
env_overrides: {substeps: 10, max_cycles: 600, rewards: {formation: 10.0, tracking: 20.0, collision: 50.0}}
eval_overrides: {substeps: 10, max_cycles: 600}
best_metric: final_distance_error
