"""The registered variants: one frozen :class:`FormationConfig` each.

``VARIANTS`` maps a variant name to a function returning its config; the
registered ids are ``formation/<name>-v0``. Keyword arguments of ``make``
override config fields (e.g. ``theta_ref``) and are validated.

The paper's experiments (SPEC §4) use its gains, Δt = 0.01 s,
v_max = 0.6 m/s and δ_io = 2.2 m. The paper gives neither its reference
trajectory nor its obstacle's position; ours are chosen so that the
behaviour the paper describes shows: the tracking path is a sine, and in
Fig. 7 the leader's straight path runs beside a Π-shaped obstacle whose
legs reach into the formation's width, so that the formation has to deform
around it and re-form after it.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable

from .core import ControllerGains, FormationConfig, Line, Obstacle, Sine, make_formation, sin_cos
from .core.formations import paper_triangle
from .core.validation import check_number

VERSION = 0

# ---------------------------------------------------------------- the paper
_MATERIAL = dict(
    dynamics="holonomic",
    v_limit=0.6,
    omega_limit=1.0,
    max_cycles=2500,
    spawn_center=(0.0, 0.0),
    spawn_half_extent=3.0,
    arena_half_size=15.0,
)
_UNICYCLE = dict(dynamics="unicycle", v_limit=2.0, omega_limit=20.0)

def _rot(p, a: float) -> tuple[float, float]:
    """``p`` turned by ``a`` [rad] about the origin."""
    s, c = sin_cos(a)
    return (c * p[0] - s * p[1], s * p[0] + c * p[1])


def tracking_scene(heading: float = 0.0) -> dict:
    """Fig. 6 scene: a sine along ``heading`` from the origin; robots spawn 1.5 m behind its start.

    With an orientation target the scene is turned to run along θ_ref, so the
    formation travels apex (leader) first. Run sideways or backwards, the
    leader has to drive through its followers while they swing round it, and
    a follower gets trapped on the leader (J_α's gradient ∝ e/r blows up as
    r → 0 and eq. 21 then slows everyone else, the leader included).
    """
    return dict(
        trajectory=Sine(start=(0.0, 0.0), heading=heading, speed=0.25, amplitude=2.0, period=40.0),
        spawn_center=_rot((-1.5, 0.0), heading), spawn_half_extent=2.0,
        arena_center=_rot((7.5, 0.0), heading), arena_half_size=12.0,
    )


def obstacle_scene(heading: float = 0.0) -> dict:
    """Fig. 7 scene, turned by ``heading`` about the origin (θ_ref in 7b, for the reason above).

    Unturned: the leader's goal runs along y = 0 from (−4, 0) at 0.25 m/s;
    the Π (a 3 m bar at y = 2.1 m, 1.6 m legs, opening toward the path)
    reaches to 0.5 m of the path: inside δ_io of the leader and across the
    formation's ±1 m width, so the formation deforms around it and re-forms.
    """
    return dict(
        trajectory=Line(start=_rot((-4.0, 0.0), heading), heading=heading, speed=0.25),
        obstacles=(Obstacle.pi_shape(center=_rot((3.0, 2.1), heading), width=3.0, depth=1.6,
                                     heading=heading, name="pi"),),
        spawn_center=_rot((-5.5, 0.0), heading), spawn_half_extent=1.5,
        arena_center=_rot((3.0, 0.0), heading), arena_half_size=12.0,
    )


TRACKING_PATH = tracking_scene(0.0)["trajectory"]
OBSTACLE_PATH = obstacle_scene(0.0)["trajectory"]


def aggregation(**kw) -> FormationConfig:
    """Fig. 4a: material points gather into the triangle under J_δ (k_δ = 1)."""
    base = FormationConfig(
        name="Aggregation", formation=paper_triangle(),
        gains=ControllerGains(k_delta=1.0, k_alpha=0.0, k_g=0.0), **_MATERIAL,
    )
    return base.replace(**kw)


def aggregation_anchored(**kw) -> FormationConfig:
    """Fig. 4b: as 4a with agent 1 (the leader, index 0) held still."""
    return aggregation(name="AggregationAnchored", anchored=(0,)).replace(**kw)


def _scene_heading(variant: str, theta_ref) -> float:
    """θ_ref of a variant whose scene is turned to run along it: a finite number."""
    if theta_ref is None:
        raise ValueError(f"{variant} turns its scene along theta_ref, so theta_ref must be a number "
                         "[rad], not None; for a task without orientation control use the variant "
                         "without 'Oriented'.")
    return check_number(variant, "theta_ref", theta_ref, upper=1e3)


def oriented_aggregation(theta_ref: float = 0.0, **kw) -> FormationConfig:
    """Fig. 5: k_δ J_δ + k_α J_α with k_δ = 1, k_α = 20; θ_ref = 0 (5a) or π/2 (5b)."""
    return aggregation(
        name="OrientedAggregation", theta_ref=theta_ref,
        gains=ControllerGains(k_delta=1.0, k_alpha=20.0, k_g=0.0),
    ).replace(**kw)


def tracking(**kw) -> FormationConfig:
    """Fig. 6a: unicycles, the leader tracks a sine; k_δ = 10, k_g = 100, k_α = 0."""
    base = FormationConfig(
        name="Tracking", formation=paper_triangle(), max_cycles=6000,
        gains=ControllerGains(k_delta=10.0, k_alpha=0.0, k_g=100.0),
        **tracking_scene(0.0), **_UNICYCLE,
    )
    return base.replace(**kw)


def oriented_tracking(theta_ref: float = 3 * math.pi / 4, **kw) -> FormationConfig:
    """Fig. 6b: as 6a with k_α = 100 and θ_ref = 3π/4; the scene is turned to run along θ_ref."""
    return tracking(
        name="OrientedTracking", theta_ref=theta_ref,
        gains=ControllerGains(k_delta=10.0, k_alpha=100.0, k_g=100.0),
        **tracking_scene(_scene_heading("OrientedTracking", theta_ref)),
    ).replace(**kw)


_FIG7_GAINS = dict(k_delta=10.0, k_g=100.0, k_o_leader=100.0, k_o_follower=3.0, delta_io=2.2)


def obstacle_tracking(**kw) -> FormationConfig:
    """Fig. 7a: tracking beside a Π-shaped obstacle; k_o^L = 100, k_o^F = 3, δ_io = 2.2 m."""
    base = FormationConfig(
        name="ObstacleTracking", formation=paper_triangle(), max_cycles=6000,
        gains=ControllerGains(k_alpha=0.0, **_FIG7_GAINS),
        **obstacle_scene(0.0), **_UNICYCLE,
    )
    return base.replace(**kw)


def oriented_obstacle_tracking(theta_ref: float = -math.pi / 2, **kw) -> FormationConfig:
    """Fig. 7b: as 7a with k_α = 100 and θ_ref = −π/2; the scene is turned to run along θ_ref."""
    return obstacle_tracking(
        name="OrientedObstacleTracking", theta_ref=theta_ref,
        gains=ControllerGains(k_alpha=100.0, **_FIG7_GAINS),
        **obstacle_scene(_scene_heading("OrientedObstacleTracking", theta_ref)),
    ).replace(**kw)


# ------------------------------------------------------- beyond the paper
_OBSTACLE_GAINS = ControllerGains(k_delta=10.0, k_alpha=0.0, k_g=100.0, k_o_leader=100.0,
                                  k_o_follower=3.0, delta_io=2.2)


def random_obstacles(**kw) -> FormationConfig:
    """Tracking while 4 circular obstacles (r = 0.3-0.6 m) appear at random times near the path."""
    return tracking(
        name="RandomObstacles", random_obstacles=4, gains=_OBSTACLE_GAINS,
    ).replace(**kw)


def narrow_gap(**kw) -> FormationConfig:
    """A straight path through a 2.4 m wide, 4 m long corridor: the 2 m wide triangle must squeeze."""
    walls = (
        Obstacle.segment((4.0, 1.2), (8.0, 1.2), name="wall_left"),
        Obstacle.segment((4.0, -1.2), (8.0, -1.2), name="wall_right"),
    )
    return obstacle_tracking(
        name="NarrowGap", obstacles=walls, gains=_OBSTACLE_GAINS,
    ).replace(**kw)


def blocked_path(**kw) -> FormationConfig:
    """Fig. 7a's scene with a 3 m wall straight across the leader's path at x = 3 m.

    SPEC §5 predicts that the repulsion loses to the cubic goal pull once the
    goal runs far enough past the wall: the baseline collides here.
    """
    return obstacle_tracking(
        name="BlockedPath", obstacles=(Obstacle.segment((3.0, -1.5), (3.0, 1.5), name="wall"),),
    ).replace(**kw)


def swarm(**kw) -> FormationConfig:
    """24 unicycles in a circle formation (1 m between neighbours) tracking a slow line."""
    base = FormationConfig(
        name="Swarm", formation=make_formation("circle", 24, spacing=1.0),
        trajectory=Line(start=(0.0, 0.0), heading=0.0, speed=0.15), max_cycles=6000,
        spawn_center=(-4.0, 0.0), spawn_half_extent=4.0, spawn_min_separation=0.5,
        arena_center=(4.0, 0.0), arena_half_size=15.0,
        gains=ControllerGains(k_delta=10.0, k_alpha=0.0, k_g=100.0), **_UNICYCLE,
    )
    return base.replace(**kw)


def _scale_scene(name: str, n: int, spacing: float, max_cycles: int) -> FormationConfig:
    """A disc of ``n`` unicycles on its Delaunay graph behind a leader on a slow line, spawned
    scattered in a square about as wide as the disc (see :func:`large_swarm`)."""
    formation = make_formation("disc", n, spacing=spacing, graph="delaunay")
    radius = float(formation.coords[:, 0].min()) / -2.0  # the disc's radius (leader in front)
    return FormationConfig(
        name=name, formation=formation, neighbours=8,
        trajectory=Line(start=(0.0, 0.0), heading=0.0, speed=0.05), max_cycles=max_cycles,
        spawn_center=(-radius, 0.0), spawn_half_extent=1.1 * radius, spawn_min_separation=0.5,
        arena_center=(0.0, 0.0), arena_half_size=4.0 * radius + 10.0,
        gains=ControllerGains(k_delta=10.0, k_alpha=0.0, k_g=100.0), **_UNICYCLE,
    )


MAX_SWARM = 5000  # robots; a ParallelEnv of one world holds about 1.4 GiB at 5000 (0.24 GiB at 1000)


def _swarm_size(variant: str, n_agents) -> int:
    """``n_agents`` of a swarm scene: an integer in [9, 5000] (each robot observes its 8 nearest).

    Memory grows faster than N: one world's ParallelEnv measured 0.24 GiB at N = 1000, 0.71 GiB at
    3000 and 1.35 GiB at 5000 (resident, numba path); 10 000 robots would need about 5.4 GiB.
    """
    if isinstance(n_agents, bool) or not isinstance(n_agents, numbers.Integral) or not 9 <= n_agents <= MAX_SWARM:
        raise ValueError(f"{variant} n_agents must be an integer in [9, {MAX_SWARM}] (the robots of its disc; each "
                         f"observes its 8 nearest; 5000 robots take about 1.4 GiB), got {n_agents!r}.")
    return int(n_agents)


def large_swarm(n_agents: int = 200, **kw) -> FormationConfig:
    """200 unicycles in a disc (1 m triangular lattice) on its Delaunay graph, tracking a slow line.

    ``n_agents`` rebuilds the same scene for another team size (the disc, its
    spawn square and arena scaled with it; the observation, 8 nearest robots
    and the graph slots, keeps its size), e.g. ``n_agents=24`` to train a
    policy that is then evaluated at the variant's 200.
    """
    return _scale_scene("LargeSwarm", _swarm_size("LargeSwarm", n_agents), 1.0, 6000).replace(**kw)


def huge_swarm(n_agents: int = 1000, **kw) -> FormationConfig:
    """1000 unicycles in a disc (1 m triangular lattice) on its Delaunay graph, tracking a slow line
    (``n_agents`` as in :func:`large_swarm`)."""
    return _scale_scene("HugeSwarm", _swarm_size("HugeSwarm", n_agents), 1.0, 18000).replace(**kw)


def unlabelled_aggregation(**kw) -> FormationConfig:
    """Fig. 4a with alike robots: each start goes to a slot of the triangle by an optimal assignment."""
    return aggregation(name="UnlabelledAggregation", unlabelled=True).replace(**kw)


def unlabelled_swarm(**kw) -> FormationConfig:
    """:func:`swarm` with alike robots (slots by an optimal assignment at reset) that also sense
    their 6 nearest robots (``observe_nearby``)."""
    return swarm(name="UnlabelledSwarm", unlabelled=True, observe_nearby=6).replace(**kw)


def unlabelled_large_swarm(n_agents: int = 200, **kw) -> FormationConfig:
    """:func:`large_swarm` with alike robots (slots by an optimal assignment at reset) that also
    sense their 6 nearest robots (``observe_nearby``)."""
    return large_swarm(n_agents, name="UnlabelledLargeSwarm", unlabelled=True, observe_nearby=6).replace(**kw)


def unlabelled_huge_swarm(n_agents: int = 1000, **kw) -> FormationConfig:
    """:func:`huge_swarm` with alike robots (slots by an optimal assignment at reset) that also
    sense their 6 nearest robots (``observe_nearby``)."""
    return huge_swarm(n_agents, name="UnlabelledHugeSwarm", unlabelled=True, observe_nearby=6).replace(**kw)


def lossy_comms(**kw) -> FormationConfig:
    """Fig. 6a where each robot's observation of each other robot drops out with p = 0.3 per step."""
    return tracking(name="LossyComms", dropout=0.3).replace(**kw)


def noisy_tracking(**kw) -> FormationConfig:
    """Fig. 6a with noisy sensing (σ = 5 cm on observed positions) and actuation (σ = 10 % on v, ω)."""
    return tracking(name="NoisyTracking", sensor_noise=0.05, actuator_noise=0.1).replace(**kw)


def follower_failure(**kw) -> FormationConfig:
    """Fig. 6a where one random follower's actuators fail for good between t = 15 s and 35 s."""
    return tracking(name="FollowerFailure", failure_time=(15.0, 35.0)).replace(**kw)


VARIANTS: dict[str, Callable[..., FormationConfig]] = {
    "Aggregation": aggregation,
    "AggregationAnchored": aggregation_anchored,
    "OrientedAggregation": oriented_aggregation,
    "Tracking": tracking,
    "OrientedTracking": oriented_tracking,
    "ObstacleTracking": obstacle_tracking,
    "OrientedObstacleTracking": oriented_obstacle_tracking,
    "RandomObstacles": random_obstacles,
    "NarrowGap": narrow_gap,
    "BlockedPath": blocked_path,
    "Swarm": swarm,
    "NoisyTracking": noisy_tracking,
    "FollowerFailure": follower_failure,
    "LargeSwarm": large_swarm,
    "HugeSwarm": huge_swarm,
    "LossyComms": lossy_comms,
    "UnlabelledAggregation": unlabelled_aggregation,
    "UnlabelledSwarm": unlabelled_swarm,
    "UnlabelledLargeSwarm": unlabelled_large_swarm,
    "UnlabelledHugeSwarm": unlabelled_huge_swarm,
}

PAPER_VARIANTS = [
    "Aggregation", "AggregationAnchored", "OrientedAggregation",  # Fig. 4a, 4b, 5
    "Tracking", "OrientedTracking",  # Fig. 6a, 6b
    "ObstacleTracking", "OrientedObstacleTracking",  # Fig. 7a, 7b
]
"""The variants of the paper's experiments, by name (``benchmark --variants paper``)."""


# ------------------------------------------------------------------ names and configs
NAMESPACE = "formation"


def env_id(name: str) -> str:
    """``"Tracking"`` → ``"formation/Tracking-v0"``."""
    return f"{NAMESPACE}/{name}-v{VERSION}"


def variant_name(env_id_or_name: str) -> str:
    """``"formation/Tracking-v0"`` or ``"Tracking"`` → ``"Tracking"`` (ValueError if unknown)."""
    name = env_id_or_name
    if not isinstance(name, str):
        raise ValueError(f"A variant is a name or id string, got {name!r}.")
    if name.startswith(NAMESPACE + "/"):
        name = name[len(NAMESPACE) + 1 :]
    if name.endswith(f"-v{VERSION}"):
        name = name[: -len(f"-v{VERSION}")]
    if name not in VARIANTS:
        raise ValueError(f"Unknown variant {env_id_or_name!r}; registered ids are "
                         f"{[env_id(n) for n in VARIANTS]}.")
    return name


def make_config(variant: str, **overrides) -> FormationConfig:
    """The frozen config of a variant (name or id), with validated overrides."""
    return VARIANTS[variant_name(variant)](**overrides)
