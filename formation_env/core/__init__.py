"""The batched, pure-numpy core of formation-env.

Nothing in this package imports Gymnasium or PettingZoo. Arrays are batched
``(B, N, ...)``: B envs of N agents; a single env is a batch of one.

| module | contents |
|---|---|
| ``dynamics`` | unicycle (eq. 15) and holonomic kinematics, action scaling |
| ``geometry`` | obstacles (segments, polygons, circles, Π), nearest points, collisions |
| ``formations`` | :class:`Formation` and the formation library |
| ``trajectories`` | time-indexed goal trajectories |
| ``potentials`` | J_δ, J_α, J_o, J_g and their gradients (SPEC §1) |
| ``control`` | reference carts (eq. 19-22) and the Kanayama law (eq. 17) |
| ``metrics`` | distance, shape, orientation, tracking errors, clearance, effort |
| ``config`` | the frozen :class:`FormationConfig` of a task |
| ``world`` | :class:`FormationWorld`, the batched simulation |
"""

from . import control, dynamics, formations, geometry, metrics, potentials, trajectories
from ._math import wrap_angle
from .config import ControllerGains, FormationConfig, RewardWeights
from .formations import Formation, make_formation, paper_triangle
from .geometry import Obstacle
from .trajectories import Circle, Lemniscate, Line, Sine, StaticGoal, Trajectory, Waypoints
from .world import FormationWorld, ObservationLayout, StepResult

__all__ = [
    "control", "dynamics", "formations", "geometry", "metrics", "potentials", "trajectories",
    "wrap_angle", "ControllerGains", "FormationConfig", "RewardWeights", "Formation",
    "make_formation", "paper_triangle", "Obstacle", "Circle", "Lemniscate", "Line", "Sine",
    "StaticGoal", "Trajectory", "Waypoints", "FormationWorld", "ObservationLayout", "StepResult",
]
