# Transfer across N: a residual PPO policy with the deep-sets extractor (extractor: formation, the same
# weights for any N) trained on LargeSwarm's scene at N = 24 (env_overrides n_agents: 24: the disc on
# its Delaunay graph, neighbours 8, scattered start, slow line, all scaled to 24 robots) and evaluated
# at N = 200 without retraining (benchmarks/transfer.py). The base controller is swarm_policy
# (baseline: displacement shape term, eq. 21 per neighbourhood), which solves LargeSwarm's shape
# but collides on the way. Decisions of 0.05 s (substeps 5); training episodes are 20 s (400
# decisions: the gathering transient, where the contacts are), evaluation and selection at the
# variant's 60 s (1200 decisions) on split episodes 0-9.
# Safety-aware reward as residual_ds_tracking.yaml: collision x50 (per contact per decision),
# agent_clearance x5 (a hinge from 0.2 m before contact); formation x20, residual_scale 0.25, lr 1e-4
# (with formation x5, residual_scale 0.5 and lr 3e-4 the final distance error grew to 4-7.5x the base's
# in 1-5 M env-steps, seed 0, and no evaluation was admissible).
# Design figure (30 min): 33 M agent-steps in 30 min on one core (18.6 k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, 2026-12-24, AMD EPYC); total_timesteps is 5 M.
variant: LargeSwarm
algo: ppo
residual: true
baseline: {shape_term: displacement, speed_mode: local}
residual_scale: 0.25
effort_cost: [0.0, 0.02]
extractor: formation
total_timesteps: 5000000
n_envs: 16
net_arch: [64, 64]
learning_rate: 0.0001
seed: 0
torch_threads: 1
gamma: 0.99
log_std_init: -2.0
algo_kwargs: {n_steps: 64, batch_size: 4096, n_epochs: 5, gae_lambda: 0.95, clip_range: 0.2}
eval_freq: 500000
eval_episodes: 10
checkpoint_freq: 1000000
env_overrides: {n_agents: 24, substeps: 5, max_cycles: 400, rewards: {formation: 20.0, collision: 50.0, agent_clearance: 5.0}}
eval_overrides: {n_agents: 24, substeps: 5, max_cycles: 1200}
best_metric: agent_collisions
# The selected model keeps the base's final distance error within 2x (on the N = 24 episodes only).
best_constraints: {final_distance_error: 2.0}
