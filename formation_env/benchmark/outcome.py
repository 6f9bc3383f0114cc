"""What a benchmark episode is scored on: the tolerances, the metrics and their units, and
:class:`EpisodeResult` (the metrics' definitions: :mod:`.episode`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SHAPE_TOL = 0.1  # [m] shape error for "in formation" (a tenth of the paper triangle's 1 m side)
ARRIVAL_TOL = 0.5  # [m] the leader's final distance to its goal for "arrived" (half the 1 m spacing)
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
#: Reported by episodes run through the CBF safety filter (``--safety cbf``, :class:`baselines.SafetyFilter`).
SAFETY_METRICS = {"safety_interventions": "1", "safety_correction": "1", "safety_relaxed": "count"}
METRIC_UNITS.update(SAFETY_METRICS)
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
