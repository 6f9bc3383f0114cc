"""A decentralised control-barrier-function safety filter: each robot's nominal action, changed
as little as needed to keep it apart from the robots and obstacle points it observes.

Every robot i keeps, for each observed robot j and each observed obstacle point q, a barrier

| pair | barrier h (≥ 0 is safe) | constraint on u_i, the velocity of robot i's point p_i |
|---|---|---|
| robot j | ‖p_i − c_j‖² − (2r + m + ℓ)² | 2 (p_i − c_j) · (u_i − ĉ_j) ≥ −γ h |
| obstacle point q | (n · (p_i − q))² − (r + m + ℓ)², n the surface normal at q | 2 n (n · (p_i − q)) · u_i ≥ −γ h |

p_i is the point ℓ ahead of robot i's centre c_i along its heading (a unicycle's point is
fully actuated there: u = v·(cos θ, sin θ) + ℓ·ω·(−sin θ, cos θ)); material points use
their centres (ℓ = 0, u = the velocity). c_j are the other robots' centres and q the
obstacle points as robot i observes them, and ĉ_j robot j's velocity as robot i sees it
(its observed ``velocities`` field, else the change of its observed offset since the last
decision plus robot i's own last command), so it needs nothing beyond its observations:
each robot treats the others as obstacles moving on, and keeps clear of them itself. With
‖p_i − c_j‖ ≥ 2r + m + ℓ the discs of radius r stay m apart. Only robots and points
closer to p_i than ``activation`` are constrained (a formation's neighbours, 1 m apart in
the paper's, are left alone).

The QP per robot, min ‖u − u_nom‖² over u subject to A u ≥ b, is two-dimensional and solved
exactly (:func:`project_half_planes`): u_nom if it satisfies every constraint (the cost of a
robot that needs no correction is that check), else the best of the projections onto one
constraint and the intersections of two. When no point satisfies all of them (robots
boxed in), the constraints are relaxed by the smallest common slack found among those
candidates, and the robot is reported ``relaxed``. A corrected velocity then also slides
along the barrier that corrected it (:func:`slide`, clockwise), where that keeps every
constraint: without it two robots whose nominal actions drive them into each other stay
nose to nose for good. Last, the command is checked over the whole decision it is held for
(:func:`hold_check`): the robot's centre is moved along its exact path (an arc for a
unicycle) to four times within the decision, and its speed is scaled by the first of
:data:`HOLD_FACTORS` that keeps it out of contact there (a coarse decision with a fast
turn is where the velocity constraints above stop describing the motion).

| parameter | meaning | unit | default |
|---|---|---|---|
| gamma | the barrier's decay rate γ: ḣ ≥ −γ h | 1/s | 2.0 |
| margin | m, the gap kept between discs | m | 0.05 |
| lookahead | ℓ, the controlled point ahead of a unicycle's centre | m | 0.1 |
| activation | distance from which a barrier is considered (robots further apart, e.g. in formation, are left alone) | m | 0.6 |
| slide | deadlock breaking: a corrected velocity also moves by this × its correction turned 90° clockwise, along the barrier that made it (:func:`slide`; 0: off) | 1 | 1.0 |
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

TOL = 1e-9  # a constraint counts as met within this slack (m²/s)


@dataclass(frozen=True)
class CBFParams:
    """The filter's parameters (see the module table); each is checked at construction."""

    gamma: float = 2.0
    margin: float = 0.05
    lookahead: float = 0.1
    activation: float = 0.6
    slide: float = 1.0

    def __post_init__(self):
        for name, low, strict in (("gamma", 0.0, True), ("margin", 0.0, False), ("lookahead", 0.0, True),
                                  ("activation", 0.0, True), ("slide", 0.0, False)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) or not math.isfinite(v) \
                    or (v <= low if strict else v < low):
                raise ValueError(f"CBF {name} must be a finite number {'>' if strict else '>='} {low:g}, "
                                 f"got {v!r}.")
            object.__setattr__(self, name, float(v))


def project_half_planes(u_nom: np.ndarray, A: np.ndarray, b: np.ndarray, active: np.ndarray):
    """The exact solution of min ‖u − u_nom‖² s.t. A_k · u ≥ b_k for the ``active`` k, per row.

    ``u_nom`` (R, 2), ``A`` (R, K, 2), ``b`` (R, K), ``active`` (R, K) bool. Returns ``u``
    (R, 2), ``relaxed`` (R,) bool (no u met every constraint: the candidate with the
    smallest largest violation, then the closest, is taken) and ``violation`` (R,) that
    largest violation (0 where not relaxed).
    """
    R, K = b.shape
    u = np.array(u_nom, dtype=float)
    relaxed = np.zeros(R, bool)
    violation = np.zeros(R)
    if K == 0 or R == 0:
        return u, relaxed, violation
    slack = np.einsum("rkc,rc->rk", A, u) - b
    bad = np.flatnonzero((active & (slack < -TOL)).any(-1))
    if bad.size == 0:
        return u, relaxed, violation
    A_, b_, act, un = A[bad], b[bad], active[bad], u[bad]
    n2 = np.einsum("rkc,rkc->rk", A_, A_)
    s = slack[bad]
    step = np.where(act & (n2 > 0), np.maximum(-s, 0.0) / np.where(n2 > 0, n2, 1.0), 0.0)
    proj = un[:, None, :] + step[..., None] * A_  # (r, K, 2)
    ok_proj = act & (n2 > 0)
    k, l = np.triu_indices(K, 1)
    a1, a2 = A_[:, k], A_[:, l]
    det = a1[..., 0] * a2[..., 1] - a1[..., 1] * a2[..., 0]
    good = act[:, k] & act[:, l] & (np.abs(det) > 1e-12)
    d = np.where(good, det, 1.0)
    b1, b2 = b_[:, k], b_[:, l]
    vert = np.stack([(b1 * a2[..., 1] - b2 * a1[..., 1]) / d, (a1[..., 0] * b2 - a2[..., 0] * b1) / d], -1)
    cand = np.concatenate([un[:, None], proj, vert], 1)  # (r, 1 + K + P, 2)
    usable = np.concatenate([np.ones((len(bad), 1), bool), ok_proj, good], 1)
    viol = np.where(act[:, None, :], b_[:, None, :] - np.einsum("rkc,rjc->rjk", A_, cand), -np.inf).max(-1)
    viol = np.where(usable, np.maximum(viol, 0.0), np.inf)
    cost = ((cand - un[:, None]) ** 2).sum(-1)
    feasible = viol <= TOL
    any_ok = feasible.any(-1)
    pick_ok = np.where(feasible, cost, np.inf).argmin(-1)
    # Relaxed: the smallest largest violation, ties broken by the cost.
    best = viol.min(-1, keepdims=True)
    pick_relax = np.where(viol <= best + TOL, cost, np.inf).argmin(-1)
    pick = np.where(any_ok, pick_ok, pick_relax)
    rows = np.arange(len(bad))
    u[bad] = cand[rows, pick]
    relaxed[bad] = ~any_ok
    violation[bad] = np.where(any_ok, 0.0, viol[rows, pick])
    return u, relaxed, violation


def slide(u_nom: np.ndarray, u: np.ndarray, A: np.ndarray, b: np.ndarray, active: np.ndarray, gain: float,
          robots: int):
    """Deadlock breaking: each corrected velocity ``u`` plus ``gain`` × its correction turned 90°
    clockwise, where that still meets every active constraint (else ``u`` unchanged), for the
    robots corrected by other robots only (the first ``robots`` constraints): one held by an
    obstacle is left to its policy's own way round it.

    A correction pushes robot i straight back from what it would hit; two robots whose nominal
    actions drive them into each other are held there for good (each one's correction cancels
    its nominal push). The clockwise turn is along the boundary of the constraint that made
    the correction, so it costs that barrier nothing, and two robots facing each other turn it
    in opposite world directions: they slide round each other (both keep to their right).
    Shapes as :func:`project_half_planes`; returns the new ``u`` (R, 2).
    """
    if gain == 0.0 or u.shape[0] == 0:
        return u
    d = u - u_nom
    at_obstacle = (active[:, robots:] & (np.einsum("rkc,rc->rk", A[:, robots:], u) - b[:, robots:] <= 1e-7)).any(-1)
    rows = np.flatnonzero((d != 0.0).any(-1) & ~at_obstacle)
    if rows.size == 0:
        return u
    cand = u[rows] + gain * np.stack([d[rows, 1], -d[rows, 0]], -1)
    slack = np.einsum("rkc,rc->rk", A[rows], cand) - b[rows]
    ok = ~(active[rows] & (slack < -TOL)).any(-1)
    out = u.copy()
    out[rows[ok]] = cand[ok]
    return out


def surface_normals(obstacles: np.ndarray) -> np.ndarray:
    """n = (c_i − q)/‖c_i − q‖ of observed obstacle points ``obstacles`` (…, 2) = q − c_i: the
    surface normal at the point nearest to the robot's centre (unit; 0 where q is the centre)."""
    return -obstacles / np.maximum(np.linalg.norm(obstacles, axis=-1, keepdims=True), 1e-12)


HOLD_FACTORS = (1.0, 0.5, 0.25, 0.0, -0.25, -0.5)  # the speeds tried by :func:`hold_check`, × the filtered one


def hold_check(disp, taus, others, others_valid, others_velocity, obstacles, obstacles_valid, robot_radius: float,
               params: CBFParams):
    """The discrete-time check of a decision held for its whole length: which candidate speed keeps
    the robot's centre out of contact at the sampled times ``taus`` of the decision.

    The constraints of :func:`barrier_constraints` hold for the velocity at the decision's start;
    a command held for a 0.1 s decision while the robot turns at 15 rad/s moves it on an arc
    that they do not describe, and two robots that both change course within one decision are
    not described either. Here the robot's centre after τ under each candidate command
    (``disp``: its displacement, exact for the robot's dynamics) is compared with where each
    observed robot will be (``others`` + τ · ``others_velocity`` where that robot comes closer;
    where it moves away it is taken as standing, so that two filtered robots cannot both spend
    the room the other's retreat seems to make) and with the observed obstacle piece (the line
    through q along its surface). The centre barriers (distance² − (2r + m)² to robots,
    signed distance² − (r + m)² to obstacles) must stay ≥ 0 at every τ, or not fall where
    they already are below, with the robot's own displacement counted twice against robots
    (the other may do the same towards it: between them they then keep clear).

    | argument | shape | meaning |
    |---|---|---|
    | disp | (R, C, T, 2) | the robot's centre displacement under candidate c after ``taus[t]`` [m] |
    | taus | (T,) | times within the decision [s] |
    | others, others_valid, others_velocity | (R, M, 2), (R, M), (R, M, 2) | as :func:`barrier_constraints` |
    | obstacles, obstacles_valid | (R, O, 2), (R, O) | as :func:`barrier_constraints` |

    Returns ``pick`` (R,), the first candidate meeting every barrier (else the one with the
    smallest summed violation over the pairs and times), and ``relaxed`` (R,) bool (no
    candidate met them).
    """
    taus = np.asarray(taus, float)
    d_r, d_o = 2 * robot_radius + params.margin, robot_radius + params.margin
    rel0 = -np.asarray(others, float)  # c_i − c_j
    towards = np.einsum("rmk,rmk->rm", others_velocity, rel0) > 0.0
    vel = np.where(towards[..., None], others_velocity, 0.0)
    moved = rel0[:, None, None] - taus[None, None, :, None, None] * vel[:, None, None]  # (R, 1, T, M, 2)
    h_r = ((2.0 * disp[:, :, :, None, :] + moved) ** 2).sum(-1) - d_r ** 2  # (R, C, T, M)
    need_r = np.minimum((rel0 ** 2).sum(-1) - d_r ** 2, 0.0)[:, None, None, :]
    gap = np.where(others_valid[:, None, None, :], need_r - h_r, -np.inf)  # (R, C, T, M)
    viol = gap.max((-1, -2))  # (R, C)
    total = np.maximum(gap, 0.0).sum((-1, -2))
    if obstacles.shape[1]:
        normal = surface_normals(obstacles)
        s0 = np.einsum("rok,rok->ro", -obstacles, normal)  # the centre's distance to the piece
        s = s0[:, None, None, :] + np.einsum("rctk,rok->rcto", disp, normal)
        h_o = s * np.abs(s) - d_o ** 2
        need_o = np.minimum(s0 * np.abs(s0) - d_o ** 2, 0.0)[:, None, None, :]
        gap_o = np.where(obstacles_valid[:, None, None, :], need_o - h_o, -np.inf)
        viol = np.maximum(viol, gap_o.max((-1, -2)))
        total = total + np.maximum(gap_o, 0.0).sum((-1, -2))
    ok = viol <= TOL
    any_ok = ok.any(-1)
    pick = np.where(any_ok, ok.argmax(-1), total.argmin(-1))
    return pick, ~any_ok


def barrier_constraints(offset, others, others_valid, obstacles, obstacles_valid, robot_radius: float,
                        params: CBFParams, others_velocity=None):
    """The constraints A u ≥ b of every robot from what it observes.

    | argument | shape | meaning |
    |---|---|---|
    | offset | (R, 2) or None | p_i − c_i: ℓ·(cos θ, sin θ) for unicycles, None for material points [m] |
    | others | (R, M, 2) | c_j − c_i of the observed robots [m] |
    | others_valid | (R, M) bool | slots that hold an observed robot |
    | obstacles | (R, O, 2) | q − c_i of the observed obstacle points [m] |
    | obstacles_valid | (R, O) bool | slots that hold a point |
    | others_velocity | (R, M, 2) or None | ĉ_j, the observed robots' velocities (world frame) [m/s]; None: at rest |

    Returns ``A`` (R, M + O, 2), ``b`` (R, M + O) and ``active`` (R, M + O).
    """
    ell = 0.0 if offset is None else params.lookahead
    off = np.zeros((others.shape[0], 2)) if offset is None else np.asarray(offset, float)
    rel_r = off[:, None, :] - others  # p_i − c_j
    # p_i − q along the obstacle's normal at q, n = (c_i − q)/‖c_i − q‖: the point of the surface
    # nearest to p_i for a flat piece (q is the one nearest to c_i, which slides with the robot).
    normal = surface_normals(obstacles)
    rel_o = normal * np.einsum("rok,rok->ro", off[:, None, :] - obstacles, normal)[..., None]
    d_r = 2 * robot_radius + params.margin + ell
    d_o = robot_radius + params.margin + ell
    n_r, n_o = (rel_r ** 2).sum(-1), (rel_o ** 2).sum(-1)
    h_r, h_o = n_r - d_r ** 2, n_o - d_o ** 2
    act_r = others_valid & (n_r < params.activation ** 2)
    act_o = obstacles_valid & (n_o < params.activation ** 2)
    A = np.concatenate([2 * rel_r, 2 * rel_o], 1)
    b_r = -params.gamma * h_r
    if others_velocity is not None:
        b_r = b_r + 2 * np.einsum("rmc,rmc->rm", rel_r, others_velocity)
    b = np.concatenate([b_r, -params.gamma * h_o], 1)
    return A, b, np.concatenate([act_r, act_o], 1)


def parse_params(safety) -> dict | None:
    """The filter's parameters from ``"cbf"``, ``"cbf:gamma=5,margin=0.03"``, a dict of them or
    None (no filter): all of :class:`CBFParams`' fields, checked (``ValueError`` naming a bad one)."""
    if safety is None or safety is False:
        return None
    if isinstance(safety, str):
        kind, _, rest = safety.partition(":")
        if kind.strip() != "cbf":
            raise ValueError(f"safety must be 'cbf' (optionally 'cbf:gamma=2,margin=0.05'), got {safety!r}.")
        params = {}
        for item in filter(None, (s.strip() for s in rest.split(","))):
            key, eq, value = item.partition("=")
            try:
                params[key.strip()] = float(value)
            except ValueError:
                raise ValueError(f"safety parameter {item!r} must be name=number, e.g. gamma=2.") from None
            if not eq:
                raise ValueError(f"safety parameter {item!r} must be name=number, e.g. gamma=2.")
        safety = params
    if not isinstance(safety, dict):
        raise ValueError(f"safety must be 'cbf', a dict of its parameters or None, got {safety!r}.")
    known = [f.name for f in dataclasses.fields(CBFParams)]
    unknown = sorted(set(safety) - set(known))
    if unknown:
        raise ValueError(f"safety has unknown parameter(s) {unknown}; the CBF filter takes {known}.")
    return dataclasses.asdict(CBFParams(**safety))
