"""One benchmark episode: run a policy in a batch-of-one world and score it.

:func:`run_episode` steps a :class:`~formation_env.core.FormationWorld` with
``B = 1`` (the same world the PettingZoo env wraps; ``reset(seed=s)`` of the
env and ``FormationWorld(config, 1, seed=s).reset()`` draw the same episode),
records the trajectory and computes the metrics below with
:mod:`formation_env.core.metrics`. States are s_0 (after reset) … s_T (after
the last step); "mean" is the average over these T + 1 states.

A policy that returns a non-finite action (NaN or ±inf) is never stepped
with it: the episode stops before that decision, ``invalid_actions`` counts
the robots concerned and the episode is not a success (the metrics cover
the decisions before). The benchmark's summary lists such episodes.

| metric | unit | definition |
|---|---|---|
| success | 0/1 | every action finite, stayed in the arena, no collision, final fit error ≤ ``shape_tol`` and, when θ_ref is set, final orientation error ≤ ``orientation_tol`` |
| final_distance_error, mean_distance_error | m | RMS over pairs (a formation graph: over its edges) of abs(‖p_i − p_j‖ − δ_ij) |
| final_shape_error, mean_shape_error | m | Procrustes residual (best rotation + translation) |
| final_orientation_error, mean_orientation_error | rad | abs(formation heading − θ_ref); NaN when θ_ref is not set |
| final_tracking_error, mean_tracking_error | m | ‖p_leader − p_goal‖; NaN without a goal |
| settling_time | s | first time from which the fit error stays ≤ ``shape_tol``; NaN if it never does |
| agent_collisions | count | onsets of overlap (distance < 2·robot_radius) per pair of robots |
| obstacle_collisions | count | onsets of contact (distance < robot_radius) per robot and obstacle |
| min_interagent_distance | m | smallest distance between two robot centres |
| min_clearance | m | smallest robot-centre-to-obstacle distance; NaN without obstacles |
| path_length | m | mean over robots of the distance travelled |
| control_effort | (m/s)² s + (rad/s)² s | ∫ Σ_i v_i² + ω_i² dt (holonomic: vx² + vy²) |
| return | 1 | Σ_t Σ_i r_i, the team's undiscounted return |
| left_arena | 0/1 | the episode was terminated because a robot left the arena |
| invalid_actions | count | robots whose action was not finite (NaN or ±inf) at the decision that stopped the episode; 0 when every action was finite |
| duration | s | simulated time |
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core import FormationConfig, FormationWorld, metrics
from .policies import reset_policy

SHAPE_TOL = 0.1  # [m] shape error for "in formation" (a tenth of the paper triangle's 1 m side)
ORIENTATION_TOL = float(np.deg2rad(5.0))  # [rad]
CURVE_POINTS = 400  # samples per error-over-time curve

METRIC_UNITS = {
    "success": "0/1",
    "final_distance_error": "m",
    "mean_distance_error": "m",
    "final_shape_error": "m",
    "mean_shape_error": "m",
    "final_orientation_error": "rad",
    "mean_orientation_error": "rad",
    "final_tracking_error": "m",
    "mean_tracking_error": "m",
    "settling_time": "s",
    "agent_collisions": "count",
    "obstacle_collisions": "count",
    "min_interagent_distance": "m",
    "min_clearance": "m",
    "path_length": "m",
    "control_effort": "m²/s + rad²/s",
    "return": "1",
    "left_arena": "0/1",
    "invalid_actions": "count",
    "duration": "s",
}
METRICS = tuple(METRIC_UNITS)
CURVES = ("distance_error", "shape_error", "orientation_error", "tracking_error")


@dataclass
class EpisodeResult:
    """One scored episode.

    | field | meaning |
    |---|---|
    | policy, variant, index, seed | what was run: episode ``index`` of the split, reset seed |
    | metrics | {name: float} (see the module table) |
    | curves | {name: (CURVE_POINTS,) float32} errors every ``curve_stride`` decisions, NaN after the end |
    | trajectory | arrays to replay the episode (see :func:`run_episode`) |
    """

    policy: str
    variant: str
    index: int
    seed: int
    metrics: dict
    curves: dict = field(default_factory=dict)
    curve_stride: int = 1
    trajectory: dict = field(default_factory=dict)


def run_episode(config: FormationConfig, policy, seed: int, policy_seed: int | None = None,
                *, policy_name: str = "policy", index: int = 0, shape_tol: float = SHAPE_TOL,
                orientation_tol: float = ORIENTATION_TOL, options: dict | None = None) -> EpisodeResult:
    """Run ``policy`` for one episode of ``config`` drawn with ``seed`` and score it.

    ``options`` are passed to ``world.reset`` (e.g. ``initial_poses``); the
    benchmark's splits use none.

    ``trajectory`` holds (float32 unless noted): ``pose`` (T+1, N, 3),
    ``command`` (T, N, 2), ``reward`` (T,) team reward, ``goal`` (T+1, 2),
    and the episode's obstacles ``parts`` (O, S, 5) float64, ``part_mask``
    (O, S), ``appear_step`` (O,), ``fail_step`` (N,) int64.
    """
    world = FormationWorld(config, 1, seed=seed)
    world.reset(options=options)
    reset_policy(policy, policy_seed)
    T, N = config.max_cycles, config.n_agents
    # Recorded as the episode goes (not preallocated for the horizon: memory follows the steps taken).
    poses, goals, commands, rewards, obst_contact, clearance = [], [], [], [], [], []
    n_obst = world.sense()["obstacle_dist"].shape[-1]  # 0 without obstacles

    def record():
        poses.append(world.pose[0].copy())
        goals.append(world.goal()[0].copy())
        if n_obst:
            d = world.sense()["obstacle_dist"][0]
            obst_contact.append(d < config.robot_radius)
            clearance.append(d.min())

    record()
    left = False
    invalid = 0
    t = 0
    obs = world.observe()
    while t < T:
        action = np.asarray(policy.act_batch(obs), dtype=float)
        if action.shape != (1, N, 2):
            raise ValueError(f"Policy {policy_name!r} returned actions of shape {action.shape}; "
                             f"expected (1, {N}, 2).")
        bad = ~np.isfinite(action[0]).all(-1)
        if bad.any():
            invalid = int(bad.sum())
            break
        res = world.step(action)
        commands.append(world.command[0].copy())
        rewards.append(res.rewards[0].sum())
        t += 1
        record()
        if res.terminated[0]:
            left = bool(res.left_arena[0])
            break
        obs = world.observe()
    poses, goals = np.array(poses, float), np.array(goals, float)
    commands = np.array(commands, float).reshape(t, N, 2)
    rewards = np.array(rewards, float).reshape(t)
    obst_contact = np.array(obst_contact, bool).reshape(t + 1, N, n_obst)
    clearance = np.array(clearance, float)

    p = poses[..., :2]
    f = config.formation
    dist_err = metrics.distance_error(p, f.distances, f.edges)
    shape_err = metrics.shape_error(p, f.coords)
    # Without θ_ref only the distances δ_ij are asked for, and the mirror image meets them too.
    fit_err = shape_err if config.theta_ref is not None else metrics.shape_error_up_to_reflection(p, f.coords)
    nan = np.full(len(p), np.nan)
    orient_err = metrics.orientation_error(p, f.coords, config.theta_ref) if config.theta_ref is not None else nan
    track_err = metrics.tracking_error(p, goals) if config.trajectory is not None else nan
    agent_coll = metrics.contact_onsets(p, config.robot_radius)
    obst_coll = metrics.count_onsets(obst_contact)
    in_formation = fit_err[-1] <= shape_tol
    if config.theta_ref is not None:
        in_formation = in_formation and orient_err[-1] <= orientation_tol
    ddt = config.decision_dt
    effort = float(metrics.control_effort(commands[..., 0], commands[..., 1]).sum() * ddt) if t else 0.0
    m = {
        "success": float(in_formation and not left and not invalid and agent_coll == 0 and obst_coll == 0),
        "final_distance_error": float(dist_err[-1]),
        "mean_distance_error": float(dist_err.mean()),
        "final_shape_error": float(shape_err[-1]),
        "mean_shape_error": float(shape_err.mean()),
        "final_orientation_error": float(orient_err[-1]),
        "mean_orientation_error": float(orient_err.mean()),
        "final_tracking_error": float(track_err[-1]),
        "mean_tracking_error": float(track_err.mean()),
        "settling_time": metrics.settling_time(fit_err, shape_tol, ddt),
        "agent_collisions": float(agent_coll),
        "obstacle_collisions": float(obst_coll),
        "min_interagent_distance": float(metrics.min_interagent_distance(p).min()),
        "min_clearance": float(clearance.min()) if n_obst else float("nan"),
        "path_length": float(metrics.path_length(p).mean()),
        "control_effort": effort,
        "return": float(rewards.sum()),
        "left_arena": float(left),
        "invalid_actions": float(invalid),
        "duration": float(t * ddt),
    }
    stride = max(1, -(-T // CURVE_POINTS))
    curves = {}
    for name, series in zip(CURVES, (dist_err, shape_err, orient_err, track_err)):
        c = np.full(-(-(T + 1) // stride), np.nan, np.float32)
        s = series[::stride]
        c[: len(s)] = s
        curves[name] = c
    trajectory = {
        "pose": poses.astype(np.float32),
        "command": commands.astype(np.float32),
        "reward": rewards.astype(np.float32),
        "goal": goals.astype(np.float32),
        "parts": world.parts[0].copy(),
        "part_mask": world.part_mask[0].copy(),
        "appear_step": world.appear_step[0].copy(),
        "fail_step": world.fail_step[0].copy(),
    }
    return EpisodeResult(policy_name, config.name, int(index), int(seed), m, curves, stride, trajectory)
