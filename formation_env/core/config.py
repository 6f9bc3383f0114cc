"""Frozen, validated configuration of one formation task (one registered variant).

A variant is one :class:`FormationConfig`; per-episode changes go through
``reset(options=...)``, and a changed copy is made with
:meth:`FormationConfig.replace`, which validates again. Every field is listed
below with its unit.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
from dataclasses import dataclass, field

from .dynamics import ROBOT_MODELS
from .formations import Formation, paper_triangle
from .geometry import Obstacle
from .rewards import RewardWeights
from .trajectories import Trajectory
from .validation import (
    MAX_LENGTH,
    MAX_SPEED,
    MAX_WEIGHT,
    check_bool,
    check_int,
    check_number,
    check_pair,
)


def _replace(obj, **changes):
    valid = [f.name for f in dataclasses.fields(obj)]
    unknown = [k for k in changes if k not in valid]
    if unknown:
        raise ValueError(
            f"Unknown {type(obj).__name__} key(s) {unknown}; valid keys are {valid}."
        )
    return dataclasses.replace(obj, **changes)


@dataclass(frozen=True)
class ControllerGains:
    """The paper's controller parameters for a variant (SPEC §2-4).

    | field | meaning | unit |
    |---|---|---|
    | k_delta | weight of J_δ (shape) | 1 |
    | k_alpha | weight of J_α (orientation) | 1 |
    | k_g | weight of J_g (goal, leader) | 1 |
    | k_o_leader, k_o_follower | weights of J_o (obstacles) | 1 |
    | delta_io | obstacle detection range = desired clearance | m |
    | k1, k2, k3 | Kanayama gains (eq. 17) | 1/s, 1/m², 1/m |
    | v_max | speed of the fastest reference cart (eq. 21) | m/s |
    """

    k_delta: float = 10.0
    k_alpha: float = 0.0
    k_g: float = 100.0
    k_o_leader: float = 0.0
    k_o_follower: float = 0.0
    delta_io: float = 2.2
    k1: float = 10.0
    k2: float = 64.0
    k3: float = 16.0
    v_max: float = 0.6

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            check_number("ControllerGains", f.name, getattr(self, f.name), nonneg=True,
                          upper=MAX_WEIGHT)
            object.__setattr__(self, f.name, float(getattr(self, f.name)))
        check_number("ControllerGains", "v_max", self.v_max, positive=True)
        check_number("ControllerGains", "delta_io", self.delta_io, positive=True)

    def replace(self, **changes) -> ControllerGains:
        return _replace(self, **changes)


@dataclass(frozen=True)
class FormationConfig:
    """One formation task.

    | field | meaning | unit / default |
    |---|---|---|
    | name | variant name | str |
    | formation | desired shape, agent 0 is the leader | :class:`Formation` |
    | dynamics | ``"unicycle"`` (eq. 15) or ``"holonomic"`` (material points) | |
    | offset | unicycle reference point ahead of the axle, d | m, 0 |
    | dt | integration step Δt | s, 0.01 (the paper's) |
    | substeps | integration steps per ``step()`` (decision interval = substeps·dt) | 1 |
    | max_cycles | decisions per episode before truncation | 3000 |
    | v_limit | actuator limit: action 1 ↦ this speed | m/s |
    | omega_limit | actuator limit: action 1 ↦ this turn rate (unicycles) | rad/s |
    | theta_ref | desired formation orientation θ_ref, or None (not controlled) | rad |
    | trajectory | the leader's goal p_g(t), or None (no goal) | :class:`Trajectory` |
    | obstacles | static obstacles | tuple of :class:`Obstacle` |
    | sensing_range | obstacles closer than this are observed | m, 3.0 |
    | obstacle_slots | observed obstacles per agent (nearest first, padded) | 4 |
    | neighbours | None: every agent observes all N−1 others (the paper); k: only its k nearest others (large swarms). With a formation graph (``formation.edges``) the observed others are the graph neighbours and k only limits contact sensing to the k nearest | count, None |
    | dropout | probability p that an agent's observation of another robot (a neighbour slot) drops out, per agent, slot and observation; a dropped slot reads (0, 0) with ``valid`` 0 (the ``leader`` offset, the leader's broadcast, is not dropped; sensing, rewards and metrics are unaffected); drawn from the world's generator | 1, 0 |
    | observe_velocities | add a ``velocities`` observation field: v_j − v_i, each observed robot's world-frame velocity (from its last applied command) less the agent's own, with the ``others`` slots (unicycles only) | False |
    | observe_nearby | L > 0 adds a ``nearby`` observation field: p_j − p_i of the L nearest other robots, nearest first, whatever the ``others`` slots hold (on a formation graph those are the graph neighbours, rarely the robots about to touch); exact (no sensor noise, no dropout: proximity sensing, not communication); with ``observe_velocities`` also their v_j − v_i (``nearby_velocities``) | count, 0 |
    | robot_radius | robots are discs of this radius for collisions | m, 0.1 |
    | arena_center, arena_half_size | leaving this square ends the episode | m |
    | spawn_center, spawn_half_extent | initial positions uniform in this square | m |
    | spawn_min_separation | minimum initial distance between robots | m |
    | spawn_heading_range | initial headings uniform in (lo, hi) | rad, (−π, π) |
    | anchored | agents held still (their actions are ignored) | indices |
    | unlabelled | the robots are alike and take the formation's slots by an optimal assignment at reset: robot i is the one whose drawn start the assignment gives slot i (``scipy.optimize.linear_sum_assignment`` on the squared distances from the starts to the shape placed on their centroid, turned by θ_ref when set); the observations, rewards and metrics then hold as for a labelled formation | False |
    | reassign_every | with ``unlabelled``: every T seconds (at the first decision at or after each multiple of T) the slots are assigned again, on the shape fitted to the fleet as it stands (best rotation, and reflection without θ_ref, turned by θ_ref when set); the robots then swap slots, so agent i is always whoever holds slot i (``FormationWorld.robots`` and the ``robot`` info name which robot that is); None: only at reset | s, None |
    | terminate_on_collision | end the episode on any collision | False |
    | sensor_noise | std of Gaussian noise on observed positions | m, 0 |
    | actuator_noise | std of multiplicative noise on (v, ω) | 1, 0 |
    | random_obstacles | circles that appear during the episode near the goal path | count, 0 |
    | random_obstacle_radius | their radius range (lo, hi) | m |
    | failure_time | a follower fails (stops for good) at a time uniform in (lo, hi), or None | s |
    | gains | the paper's controller parameters for this task | :class:`ControllerGains` |
    | rewards | reward weights | :class:`RewardWeights` |
    """

    name: str = "custom"
    formation: Formation = field(default_factory=paper_triangle)
    dynamics: str = "unicycle"
    offset: float = 0.0
    dt: float = 0.01
    substeps: int = 1
    max_cycles: int = 3000
    v_limit: float = 2.0
    omega_limit: float = 20.0
    theta_ref: float | None = None
    trajectory: Trajectory | None = None
    obstacles: tuple[Obstacle, ...] = ()
    sensing_range: float = 3.0
    obstacle_slots: int = 4
    neighbours: int | None = None
    dropout: float = 0.0
    observe_velocities: bool = False
    observe_nearby: int = 0
    robot_radius: float = 0.1
    arena_center: tuple[float, float] = (0.0, 0.0)
    arena_half_size: float = 15.0
    spawn_center: tuple[float, float] = (0.0, 0.0)
    spawn_half_extent: float = 3.0
    spawn_min_separation: float = 0.4
    spawn_heading_range: tuple[float, float] = (-math.pi, math.pi)
    anchored: tuple[int, ...] = ()
    unlabelled: bool = False
    reassign_every: float | None = None
    terminate_on_collision: bool = False
    sensor_noise: float = 0.0
    actuator_noise: float = 0.0
    random_obstacles: int = 0
    random_obstacle_radius: tuple[float, float] = (0.3, 0.6)
    failure_time: tuple[float, float] | None = None
    gains: ControllerGains = field(default_factory=ControllerGains)
    rewards: RewardWeights = field(default_factory=RewardWeights)

    def __post_init__(self) -> None:
        own = "FormationConfig"
        put = functools.partial(object.__setattr__, self)
        if not isinstance(self.name, str):
            raise ValueError(f"{own}.name must be a str, got {type(self.name).__name__}.")
        if not isinstance(self.formation, Formation):
            raise ValueError(f"{own}.formation must be a Formation, got {type(self.formation).__name__}.")
        if not isinstance(self.dynamics, str) or self.dynamics not in ROBOT_MODELS:
            raise ValueError(f"{own}.dynamics must be one of {sorted(ROBOT_MODELS)}, got {self.dynamics!r}.")
        for name, kw in (("offset", dict(nonneg=True, upper=MAX_LENGTH)),
                         ("dt", dict(positive=True, upper=10.0)),
                         ("v_limit", dict(positive=True, upper=MAX_SPEED)),
                         ("omega_limit", dict(positive=True, upper=MAX_SPEED)),
                         ("sensing_range", dict(positive=True, upper=MAX_LENGTH)),
                         ("robot_radius", dict(positive=True, upper=MAX_LENGTH)),
                         ("arena_half_size", dict(positive=True, upper=MAX_LENGTH)),
                         ("spawn_half_extent", dict(nonneg=True, upper=MAX_LENGTH)),
                         ("spawn_min_separation", dict(nonneg=True, upper=MAX_LENGTH)),
                         ("sensor_noise", dict(nonneg=True, upper=100.0)),
                         ("actuator_noise", dict(nonneg=True, upper=1.0)),
                         ("dropout", dict(nonneg=True, upper=1.0))):
            put(name, check_number(own, name, getattr(self, name), **kw))
        put("substeps", check_int(own, "substeps", self.substeps, low=1, high=10_000))
        put("max_cycles", check_int(own, "max_cycles", self.max_cycles, low=1, high=1 << 40))
        put("obstacle_slots", check_int(own, "obstacle_slots", self.obstacle_slots, low=1, high=1024))
        if not isinstance(self.unlabelled, bool):
            raise ValueError(f"{own}.unlabelled must be True or False, got {self.unlabelled!r}.")
        if self.unlabelled and self.anchored:
            raise ValueError(f"{own}.unlabelled cannot hold robots still (anchored={self.anchored!r}): "
                             "an assignment may give an anchored robot's slot to another; drop one of the two.")
        if self.reassign_every is not None:
            if not self.unlabelled:
                raise ValueError(f"{own}.reassign_every={self.reassign_every!r} re-assigns the slots of an "
                                 "unlabelled formation; set unlabelled=True or reassign_every=None.")
            put("reassign_every", check_number(own, "reassign_every", self.reassign_every, positive=True,
                                               upper=1e9))
        if not isinstance(self.observe_velocities, bool):
            raise ValueError(f"{own}.observe_velocities must be True or False, got {self.observe_velocities!r}.")
        if self.observe_velocities and self.dynamics != "unicycle":
            raise ValueError(f"{own}.observe_velocities is implemented for unicycles only, got dynamics "
                             f"{self.dynamics!r}; set observe_velocities=False.")
        put("observe_nearby", check_int(own, "observe_nearby", self.observe_nearby, low=0,
                                        high=max(self.formation.n - 1, 0)))
        if self.dropout >= 1.0:
            raise ValueError(f"{own}.dropout must be a probability in [0, 1), got {self.dropout!r}; "
                             "with 1 no other robot is ever observed.")
        if self.neighbours is not None:
            k = self.neighbours
            if isinstance(k, bool) or not isinstance(k, numbers.Integral) or not 1 <= k <= self.formation.n - 1:
                raise ValueError(
                    f"{own}.neighbours must be None (observe all others) or an integer "
                    f"1 <= k <= N - 1 = {self.formation.n - 1}, got {k!r}."
                )
            put("neighbours", int(k))
        if self.theta_ref is not None:
            put("theta_ref", check_number(own, "theta_ref", self.theta_ref, upper=1e3))
        if self.trajectory is not None and not isinstance(self.trajectory, Trajectory):
            raise ValueError(f"{own}.trajectory must be a Trajectory or None, "
                             f"got {type(self.trajectory).__name__}.")
        if self.obstacles is not None and not isinstance(self.obstacles, (list, tuple)):
            if isinstance(self.obstacles, Obstacle):
                raise ValueError(f"{own}.obstacles must be a tuple of Obstacle objects; wrap the "
                                 "single obstacle: (obstacle,).")
            raise ValueError(f"{own}.obstacles must be a tuple of Obstacle objects, "
                             f"got {type(self.obstacles).__name__}.")
        for ob in self.obstacles or ():
            if not isinstance(ob, Obstacle):
                raise ValueError(f"{own}.obstacles must hold Obstacle objects, got {type(ob).__name__}.")
        put("obstacles", tuple(self.obstacles or ()))
        for name in ("arena_center", "spawn_center"):
            put(name, check_pair(own, name, getattr(self, name)))
        put("spawn_heading_range", check_pair(own, "spawn_heading_range", self.spawn_heading_range,
                                              ordered=True, upper=1e3))
        n = self.formation.n
        if isinstance(self.anchored, (str, bytes)) or not isinstance(self.anchored, (tuple, list)):
            raise ValueError(f"{own}.anchored must be a tuple of agent indices, e.g. (0,), "
                             f"got {self.anchored!r}.")
        anchored = tuple(check_int(own, "anchored[]", i) for i in self.anchored)
        bad = [i for i in anchored if not 0 <= i < n]
        if bad:
            raise ValueError(f"{own}.anchored has indices {bad} outside 0..{n - 1}.")
        put("anchored", anchored)
        put("terminate_on_collision", check_bool(own, "terminate_on_collision",
                                                 self.terminate_on_collision))
        put("random_obstacles", check_int(own, "random_obstacles", self.random_obstacles, low=0,
                                          high=1024))
        if self.random_obstacles and self.trajectory is None:
            raise ValueError(f"{own}.random_obstacles need a trajectory to place them along.")
        put("random_obstacle_radius", check_pair(own, "random_obstacle_radius",
                                                 self.random_obstacle_radius, ordered=True,
                                                 positive=True))
        if self.failure_time is not None:
            put("failure_time", check_pair(own, "failure_time", self.failure_time, ordered=True,
                                           low=0.0))
            if n < 2:
                raise ValueError(f"{own}.failure_time needs a follower (N >= 2).")
        if not isinstance(self.gains, ControllerGains):
            raise ValueError(f"{own}.gains must be ControllerGains.")
        if not isinstance(self.rewards, RewardWeights):
            raise ValueError(f"{own}.rewards must be RewardWeights.")
        uses_obstacles = self.obstacles or self.random_obstacles
        if uses_obstacles and self.sensing_range < self.gains.delta_io:
            raise ValueError(
                f"{own}.sensing_range ({self.sensing_range} m) is shorter than the obstacle "
                f"range delta_io ({self.gains.delta_io} m); the controller could not see what it "
                "must avoid. Raise sensing_range."
            )

    @property
    def n_agents(self) -> int:
        return self.formation.n

    @property
    def decision_dt(self) -> float:
        """Seconds covered by one ``step()``."""
        return self.dt * self.substeps

    @property
    def horizon(self) -> float:
        """Episode length [s] at truncation."""
        return self.max_cycles * self.decision_dt

    def replace(self, **changes) -> FormationConfig:
        """A validated copy with ``changes``; ``gains`` and ``rewards`` may be dicts of overrides."""
        for key in ("gains", "rewards"):
            if isinstance(changes.get(key), dict):
                changes[key] = getattr(self, key).replace(**changes[key])
        return _replace(self, **changes)
