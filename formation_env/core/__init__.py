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
| ``rewards`` | the reward-term table, :class:`RewardWeights`, the numpy reference |
| ``observation`` | the observation-field table, :class:`ObservationLayout`, the numpy reference |
| ``sensing`` | offsets, obstacle distances, contacts, neighbour search (numpy reference) |
| ``episodes`` | reset options, starting poses, appearing obstacles, failures |
| ``validation`` | the checks of user-given numbers, flags and pairs |
| ``world`` | :class:`FormationWorld`: the state and the step plan |
| ``accel`` | the numba switch; ``_numba_kernels`` the compiled twins of the numpy references |
| ``kernel_layout`` | the named slots of what the compiled kernels and their callers exchange |
| ``safety`` | the decentralised CBF safety filter's barriers and exact 2-D QP |
| ``hooks`` | a policy's optional ``reset`` / ``relabel``, called where it may lack them |
"""

from . import (
               accel,
               control,
               dynamics,
               episodes,
               formations,
               geometry,
               kernel_layout,
               metrics,
               observation,
               potentials,
               rewards,
               safety,
               sensing,
               trajectories,
)
from ._math import atan2, cos, sin, sin_cos, wrap_angle
from .config import ControllerGains, FormationConfig
from .dynamics import RobotModel, register_robot_model, robot_model
from .formations import Formation, make_formation, paper_triangle
from .geometry import Obstacle
from .hooks import relabel_policy, reset_policy
from .observation import OBSERVATION_FIELDS, ObservationLayout
from .plan import StepResult
from .rewards import (
               REWARD_TERMS,
               RewardTerm,
               RewardWeights,
               register_reward_term,
               unregister_reward_term,
)
from .trajectories import Circle, Lemniscate, Line, Sine, StaticGoal, Trajectory, Waypoints
from .world import FormationWorld

__all__ = [
    "accel", "kernel_layout", "safety", "control", "dynamics", "episodes", "formations", "geometry", "metrics",
    "observation", "potentials", "rewards", "sensing", "trajectories", "wrap_angle",
    "atan2", "cos", "sin", "sin_cos",
    "RobotModel", "register_robot_model", "robot_model", "OBSERVATION_FIELDS", "REWARD_TERMS",
    "RewardTerm", "register_reward_term", "unregister_reward_term", "ControllerGains", "FormationConfig", "RewardWeights", "Formation",
    "make_formation", "paper_triangle", "Obstacle", "Circle", "Lemniscate", "Line", "Sine",
    "StaticGoal", "Trajectory", "Waypoints", "FormationWorld", "ObservationLayout", "StepResult",
    "relabel_policy", "reset_policy",
]
