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
| success | 0/1 | every action finite, stayed in the arena, no collision, final fit error ≤ ``shape_tol``, when θ_ref is set final orientation error ≤ ``orientation_tol``, and with a goal the leader arrived: final tracking error ≤ :data:`ARRIVAL_TOL` (0.5 m) |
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

from ..core import FormationConfig
from .batch import run_episodes
from .outcome import (  # noqa: F401  (the metrics' names and units, re-exported here)
    ARRIVAL_TOL,
    CURVE_POINTS,
    CURVES,
    METRIC_UNITS,
    METRICS,
    ORIENTATION_TOL,
    SAFETY_METRICS,
    SHAPE_TOL,
    EpisodeResult,
)


def run_episode(config: FormationConfig, policy, seed: int, policy_seed: int | None = None,
                *, policy_name: str = "policy", index: int = 0, shape_tol: float = SHAPE_TOL,
                orientation_tol: float = ORIENTATION_TOL, options: dict | None = None) -> EpisodeResult:
    """Run ``policy`` for one episode of ``config`` drawn with ``seed`` and score it.

    ``options`` are passed to ``world.reset`` (e.g. ``initial_poses``); the
    benchmark's splits use none. :func:`~formation_env.benchmark.batch.run_episodes`
    with one seed: a batch of one row.

    ``trajectory`` holds (float32 unless noted): ``pose`` (T+1, N, 3),
    ``command`` (T, N, 2), ``reward`` (T,) team reward, ``goal`` (T+1, 2),
    and the episode's obstacles ``parts`` (O, S, 5) float64, ``part_mask``
    (O, S), ``appear_step`` (O,), ``fail_step`` (N,) int64.
    """
    return run_episodes(config, policy, [seed], [policy_seed], policy_name=policy_name, indices=[index],
                        shape_tol=shape_tol, orientation_tol=orientation_tol, options=options)[0]
