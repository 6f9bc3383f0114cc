# PPO from scratch (no base controller) on ObstacleTracking (6 unicycles tracking beside a Pi-shaped obstacle), as
# ppo_scratch_exit_obstacle_tracking.yaml (through the CBF safety filter in the variant's own 12 m arena, one policy
# shared by the six unicycles, robot-centric deep-sets features, decisions every 0.1 s, 600 decisions = the variant's
# 60 s; formation x10, the leader's tracking x20, contacts x50, a robot leaving the arena costs every robot of its
# world 2000), plus team_reward: 0.5: each robot's reward is half its own, half its world's mean. Only the leader's
# reward holds the tracking term; the seeds of the earlier ObstacleTracking recipes that failed kept the leader
# behind the Pi (mean tracking error 4-15 m), where a follower with rewards of its own pays nothing for it.
# Selected on the final distance error, on split episodes 0-9; the leaderboard scores it on 10-59.
# Design figure (30 min): 27 M agent-steps in 30 min on one core (15.3 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-25, on ppo_scratch_exit_obstacle_tracking.yaml: the same network, env and filter); total_timesteps is 20 M.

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
exit_penalty: 2000.0
team_reward: 0.5
algo_kwargs: {n_steps: 128, batch_size: 8192, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 2000000
eval_episodes: 10
checkpoint_freq: 2000000
env_overrides: {substeps: 10, max_cycles: 600, rewards: {formation: 10.0, tracking: 20.0, collision: 50.0}}
eval_overrides: {substeps: 10, max_cycles: 600}
best_metric: final_distance_error
