"""The paper's controller as a scripted policy that acts from observations only.

For each robot a reference cart is moved along the negative gradient of the
robot's total potential (SPEC §2):

* leader: ``k_o^L J_o + k_g J_g`` (with a goal; without one, e.g. in the
  aggregation experiments, every agent including the leader follows
  ``k_δ J_δ (+ k_α J_α for followers)``: the paper's "uniform agents");
* followers: ``k_δ J_δ + k_α J_α + k_o^F J_o``;

then eq. 21 normalises the cart speeds over all agents, eq. 22 integrates
the carts and the Kanayama law (eq. 17) turns each cart into (v, ω) for its
unicycle, converted to the env's normalised action. Material points
(holonomic robots) are driven straight onto their carts.

**What it reads from the observation, every step and per env** (so a goal
or a θ_ref changed for one episode, e.g. through
``reset(options={"trajectory": StaticGoal(...)})``, is honoured):

| observed field | decides |
|---|---|
| ``is_leader`` | which robot is the leader (exactly one per env, else ``ValueError``) |
| ``goal`` of the leader | whether there is a goal: the leader chases it unless the offset is exactly (0, 0) (the core writes zero when there is none) |
| ``theta_ref`` (cos, sin) | θ_ref = atan2(sin, cos); (0, 0) = orientation not controlled. When the pair equals the config's θ_ref rounded to the observation's float32, the config's exact float64 value is used (the same direction, without the rounding) |

A leader exactly on its goal (offset exactly zero, where J_g's gradient is
zero anyway) is treated as having no goal for that step. From its config
the policy takes only what the observation does not carry: the robot model
(dynamics, decision Δt, v/ω limits), the anchored robots, the layout and the
default gains.

The policy's only state is its carts, initialised at the robots on the first
observation of an episode (time = 0) or after :meth:`reset`.

| parameter | default | meaning |
|---|---|---|
| k_delta, k_alpha, k_g, k_o_leader, k_o_follower | the variant's | potential weights, each in [0, 1e6] |
| delta_io | the variant's (2.2 m) | obstacle range [m], in (0, 1e6] |
| theta_ref | ``"observed"`` | formation orientation [rad]: ``"observed"`` (from the observation, see above), a finite number (held whatever is observed) or None (not controlled) |
| k1, k2, k3 | 10, 64, 16 | Kanayama gains, each in [0, 1e6] |
| v_max | 0.6 m/s | eq. 21 speed, in (0, 1e6] |
| gradient_at | ``"carts"`` | or ``"robots"``: where ∇J is evaluated |
| speed_mode | ``"normalize"`` | eq. 21; or ``"saturate"``: v_r = min(saturation_gain·‖g‖, v_max) |
| saturation_gain | 1.0 | [m/s per unit gradient] for ``"saturate"``, in (0, 1e6] |
| turn_feedforward | False | ω_r from the cart's turning rate instead of ω_r = 0 |
| leader_uses_shape | None (= from the observed goal) | True: the leader follows J_δ (ignores any goal); False: it follows J_o and J_g only |
| shape_term | ``"distance"`` | J_δ of eq. 5; or ``"displacement"``: J_d = ½ Σ_j ‖(p_j − p_i) − R(θ)(c_j − c_i)‖² over the observed neighbours j (c: the desired coordinates, θ: θ_ref, 0 when not controlled), see below |
| speed_mode ``"local"`` | | eq. 21 per neighbourhood: v_r,i = ‖g_i‖ / max over i and its observed neighbours of ‖g_j‖ · v_max |
| k_sep | 0 (off) | weight of J_s, the other robots as obstacles (see below), in [0, 1e6] |
| delta_sep | 0.4 m | J_s's range δ_s [m], in (0, 1e6] |
| k_sep_obstacles | 0 (off) | weight of the same short-range term on the observed obstacle points, for every robot, in [0, 1e6] |
| goal_cap | None (off) | [m] J_g's pull grows as e³ only up to a goal error e = goal_cap, then keeps k_g·goal_cap³ (see below), in (0, 1e6] |
| k_circulation | 0 (off) | weight of the leader's obstacle term turned by +90° while an obstacle stands between it and its goal (see below), in [0, 1e6] |

Every option is off by default, so the default is the paper.

**Robots as each other's obstacles** (``k_sep`` > 0, off by default): J_s = k_sep · ¼ Σ_j
(‖p_i − p_j‖² − δ_s²)² over the observed robots j closer than δ_s, eq. 10's J_o with the
other robots in place of the obstacle points. It reads the robots' own observed offsets
p_j − p_i (the ``nearby`` field when the config observes it, else the ``others`` slots
that are ``valid``), so it pushes the carts of robots that come close apart whatever the
carts' positions. The paper's potentials have no such term: on Tracking the baseline's
robots touch in the transient (success 0.26-0.28). With ``k_sep`` = 3e4 and δ_s = 0.4 m
(two contact distances), :func:`separated_policy`, the first evaluations gave no contact
in 10 of 10 episodes at the same final errors (README, "The baseline policy").
``k_sep_obstacles`` > 0 adds the same short-range term (range δ_s) on the observed
obstacle points, for the leader and the followers alike. Eq. 10's push
k·d(δ² − d²) peaks at d = δ/√3 and fades to 0 at contact: with δ_io = 2.2 m the paper's
J_o peaks 1.27 m out, this term (δ_s = 0.4 m) at 0.23 m, just outside a contact of two
0.1 m discs (0.2 m between centres), and with a far larger weight.

**Going round an obstacle** (``goal_cap``, ``k_circulation``, off by default). The paper's
leader cannot be stopped by an obstacle across its path (``BlockedPath``): eq. 10's push
k_o^L·d(δ_io² − d²) is bounded (about 410 at its peak) and fades to 0 at contact, while the
goal's cubic pull k_g·e³ grows without bound as the goal runs on, so the leader is pulled
through the wall. ``goal_cap`` bounds that pull: beyond e = goal_cap it points at the goal
with the magnitude k_g·goal_cap³, which the obstacle terms can balance. ``k_circulation``
then turns the leader off the obstacle instead of leaving it stuck there: while it chases a
goal that is farther than its nearest observed obstacle point (within δ_io) and its obstacle
gradient g_o = k_o^L ∇J_o (which points at the obstacle points) leans toward the goal, it adds
k_circulation · max(0, ĝ_o·ê) · R(+90°) g_o (ê: the unit vector to the goal), a push along
the obstacle with a fixed handedness (counter-clockwise round it, x right and y up), which
carries the leader along a wall, round its end and back to its goal; the followers keep
their formation on it. A goal in front of an obstacle (nearer than the obstacle point) adds
nothing, so the rest points of the paper's potentials there stay as they are. Both read
only observed offsets (the goal, the obstacle points). :func:`detour_policy` is the separated controller
with the short-range obstacle term, ``goal_cap`` 1 m and ``k_circulation`` 1.

**Valid values.** Numbers may be Python or numpy scalars; booleans must be
``True``/``False`` (``"False"`` is refused). Anything else, NaN, ±inf or a
value outside the ranges above raises ``ValueError`` naming the argument.
The upper bound 1e6 (the paper's gains are ≤ 100) keeps the arithmetic
finite: for observed coordinates up to X in magnitude ‖∇J‖ is at most
~1e6 · 30 N X³, so ‖∇J‖² stays inside float64 for X up to ~1e40 m (any
arena is far smaller), and the Kanayama terms are at most ~1e12 × the cart
distance; the actions are then finite (and clipped) wherever the
observations are.

**Neighbour-limited variants** (``config.neighbours = k``): each robot
observes only its k nearest others, so J_δ is restricted to them: robot i's
shape gradient sums over its k observed neighbours j (their carts, picked by
the observed ``neighbours`` indices) instead of all N − 1. This is a local
approximation of the paper's all-pairs J_δ (exact when k = N − 1).

**Formation graphs** (``Formation.with_graph``): the observed slots are robot
i's fixed graph neighbours, so J_δ sums over the graph's edges at i, the
potential whose minima are the formation when the graph is rigid. Slots whose
``valid`` flag is 0 (padding, or a dropout in ``LossyComms``) do not pull.

**Options for large swarms.** A rigid graph fixes the shape only *locally*:
from scattered starts J_δ over a sparse graph settles in folded realisations
(triangles flipped over, edges near their lengths, the shape wrong), and
eq. 21's global max makes the whole swarm crawl while one robot is far off.
``shape_term="displacement"`` replaces J_δ by the desired offsets turned by θ
(a consensus potential, quadratic and convex: no folded minima, for any
connected graph; it fixes the formation's orientation to θ, which the
distance-only variants leave free); ``speed_mode="local"`` normalises eq. 21
over each robot's neighbourhood. Both are off by default (the paper). On the
compiled path their pieces (the displacement gradient, the local maxima) are
numpy code handed to the kernels, so both paths still agree bit for bit.
"""

from __future__ import annotations

import numbers

import numpy as np

from formation_env.core import (
    ObservationLayout,
    accel,
    atan2,
    control,
    cos,
    kernel_layout,
    potentials,
    robot_model,
    sin,
    wrap_angle,
)

from ._base import BatchPolicy, _as_config

_kernels = None
_NO_SHAPE = np.zeros((0, 0, 0))  # the kernels' "not given" arrays
_NO_TOPS = np.zeros((0, 0))


def _atan2_compiled(y, x) -> np.ndarray:
    """``atan2(y, x)`` (:func:`formation_env.core.atan2`, bit for bit) in the core's compiled loop."""
    return accel.kernels().atan2_array(np.ascontiguousarray(y, np.float64), np.ascontiguousarray(x, np.float64))


def _policy_kernels():
    """The compiled kernels (imports numba on first call)."""
    global _kernels
    if _kernels is None:
        from . import _numba_policy

        kernel_layout.check_compiled(_numba_policy)  # a disk cache of another layout is compiled again
        _kernels = _numba_policy
    return _kernels


_GAIN_KEYS = ("k_delta", "k_alpha", "k_g", "k_o_leader", "k_o_follower", "delta_io",
              "k1", "k2", "k3", "v_max")
_POSITIVE = ("delta_io", "v_max")  # the others may be 0
_ONE_LEADER = ("The observations' is_leader field must mark exactly one robot per env (1 for the "
               "leader, 0 for the others); are they this variant's observations?")
MAX_GAIN = 1e6  # upper bound of every gain, v_max, delta_io and saturation_gain (see module docs)


def _number(name: str, value, *, positive: bool = False, where: str = "") -> float:
    """``value`` as a float, or ``ValueError`` naming ``name`` and the valid range."""
    rng = f"{'(' if positive else '['}0, {MAX_GAIN:g}]"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a number in {rng}, got {value!r}{where}.")
    v = _as_float(value)
    if not np.isfinite(v) or (v <= 0 if positive else v < 0) or v > MAX_GAIN:
        raise ValueError(f"{name} must be finite and in {rng}, got {value!r}{where}.")
    return v


def _as_float(value) -> float:
    """A real number as a float; an int too large for one becomes ±inf (refused by the callers)."""
    try:
        return float(value)
    except OverflowError:
        return float("inf") if value > 0 else float("-inf")


def _flag(name: str, value, allow_none: bool = False):
    """``value`` as a bool (None kept if ``allow_none``), or ``ValueError``: no truthy strings."""
    if value is None and allow_none:
        return None
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    valid = "True, False or None" if allow_none else "True or False"
    raise ValueError(f"{name} must be {valid}, got {value!r}.")


def _theta_ref(value):
    """The ``theta_ref`` argument checked: ``"observed"``, None or a finite angle [rad] as a float."""
    if value is None or (isinstance(value, str) and value == "observed"):
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real) \
            or not np.isfinite(_as_float(value)):
        raise ValueError(
            "theta_ref must be 'observed' (read it from the observation), None (orientation not "
            f"controlled) or a finite angle in rad, got {value!r}."
        )
    return float(value)



def _cube(x: np.ndarray) -> np.ndarray:
    """x³ as two products (numpy's ``**`` calls ``power``, whose SIMD code follows the CPU)."""
    return x * x * x

class PotentialFieldPolicy(BatchPolicy):
    """The paper's potential-field + Kanayama controller (see module docs)."""

    batch_rows = True  # deterministic; its carts are kept per row

    def __init__(
        self,
        config,
        *,
        theta_ref: float | None | str = "observed",
        gradient_at: str = "carts",
        speed_mode: str = "normalize",
        saturation_gain: float = 1.0,
        turn_feedforward: bool = False,
        leader_uses_shape: bool | None = None,
        shape_term: str = "distance",
        k_sep: float = 0.0,
        delta_sep: float = 0.4,
        k_sep_obstacles: float = 0.0,
        goal_cap: float | None = None,
        k_circulation: float = 0.0,
        **gains,
    ):
        super().__init__(config)
        cfg = self.config
        if cfg is None:
            raise ValueError("PotentialFieldPolicy needs the variant's config or env.")
        unknown = set(gains) - set(_GAIN_KEYS)
        if unknown:
            raise ValueError(f"Unknown gain(s) {sorted(unknown)}; valid ones are {list(_GAIN_KEYS)}.")
        given = {k: _number(k, v, positive=k in _POSITIVE) for k, v in gains.items()}
        self.gains = cfg.gains.replace(**given)
        for k in set(_GAIN_KEYS) - set(given):  # the config's too: the range keeps the maths finite
            _number(k, getattr(self.gains, k), positive=k in _POSITIVE,
                    where=f" (from the config's gains; pass {k}=... to override it)")
        if gradient_at not in ("carts", "robots"):
            raise ValueError(f"gradient_at must be 'carts' or 'robots', got {gradient_at!r}.")
        if speed_mode not in ("normalize", "saturate", "local"):
            raise ValueError(f"speed_mode must be 'normalize', 'saturate' or 'local', got "
                             f"{speed_mode!r}.")
        if shape_term not in ("distance", "displacement"):
            raise ValueError(f"shape_term must be 'distance' (eq. 5) or 'displacement', got "
                             f"{shape_term!r}.")
        self.shape_term = shape_term
        self.k_sep = _number("k_sep", k_sep)
        self.delta_sep = _number("delta_sep", delta_sep, positive=True)
        self.k_sep_obstacles = _number("k_sep_obstacles", k_sep_obstacles)
        self.goal_cap = None if goal_cap is None else _number("goal_cap", goal_cap, positive=True)
        self.k_circulation = _number("k_circulation", k_circulation)
        self.saturation_gain = _number("saturation_gain", saturation_gain, positive=True)
        self.theta_ref = _theta_ref(theta_ref)
        self.gradient_at = gradient_at
        self.speed_mode = speed_mode
        self.turn_feedforward = _flag("turn_feedforward", turn_feedforward)
        self.leader_uses_shape = _flag("leader_uses_shape", leader_uses_shape, allow_none=True)
        self.layout = ObservationLayout.from_config(cfg)
        self.dt = cfg.decision_dt
        self._rows = np.arange(cfg.n_agents)[:, None]
        self._others = self._others_idx(cfg.n_agents)
        self._coords = np.ascontiguousarray(cfg.formation.coords, dtype=float)  # (N, 2) c_i [m]
        self._include = np.ones(cfg.n_agents, bool)
        self._include[list(cfg.anchored)] = False
        hint = cfg.theta_ref  # (the numba task kernel's θ_ref hint: cos, sin in float64, float32, θ)
        self._hints = (np.full(5, np.nan) if hint is None else np.array(
            [cos(hint), sin(hint), np.float32(cos(hint)), np.float32(sin(hint)), hint]))
        self._at: dict[tuple[int, int], np.ndarray] = {}  # the numba path's indices, per mode
        self.carts: np.ndarray | None = None  # (B, N, 3)
        self.last_v_r: np.ndarray | None = None

    def reset(self, seed: int | None = None) -> None:
        self.carts = None

    def relabel(self, order: np.ndarray) -> None:
        """Each robot keeps its reference cart (and its last v_r) when it takes another slot."""
        rows = np.arange(order.shape[0])[:, None]
        if self.carts is not None and self.carts.shape[:2] == order.shape:
            self.carts = self.carts[rows, order]
        if self.last_v_r is not None and np.shape(self.last_v_r)[:2] == order.shape:
            self.last_v_r = np.asarray(self.last_v_r)[rows, order]

    # ------------------------------------------------------------ the task, observed
    def task(self, obs: dict) -> dict[str, np.ndarray]:
        """What this step's task is, per env, from the unpacked observation ``obs`` (see module docs).

        | key | shape | meaning |
        |---|---|---|
        | leader | (B,) int | index of the robot whose ``is_leader`` is set |
        | theta_ref | (B,) float | θ_ref [rad] (0 where not controlled) |
        | orient | (B,) bool | J_α applies: θ_ref controlled and k_α > 0 |
        | leader_shape | (B,) bool | the leader follows J_δ (no goal, or ``leader_uses_shape=True``) |
        """
        is_leader = obs["is_leader"] > 0.5  # (B, N)
        B = is_leader.shape[0]
        if is_leader[:, 0].all() and not is_leader[:, 1:].any():
            # robot 0 leads everywhere (every registered variant): views, no gather
            leader = np.zeros(B, np.intp)
            theta_obs, goal_obs = obs["theta_ref"][:, 0], obs["goal"][:, 0]
        else:
            if not np.all(is_leader.sum(axis=1) == 1):
                raise ValueError(_ONE_LEADER)
            leader = np.argmax(is_leader, axis=1)
            rows = np.arange(B)
            theta_obs, goal_obs = obs["theta_ref"][rows, leader], obs["goal"][rows, leader]
        if isinstance(self.theta_ref, str):  # "observed"
            cs = np.asarray(theta_obs, dtype=np.float64)  # (B, 2) cos, sin
            controlled = cs.any(axis=1)  # (0, 0): not controlled
            hint, theta_ref = self.config.theta_ref, None
            if hint is not None:  # the config's exact angle where the observed pair is its rounding
                exact = np.array([cos(hint), sin(hint)])
                same = ((cs == exact) | (cs == exact.astype(np.float32))).all(axis=1)
                if same.all():
                    theta_ref = np.full(B, float(hint))
            if theta_ref is None:
                theta_ref = atan2(cs[:, 1], cs[:, 0])
                if hint is not None:
                    theta_ref = np.where(same, hint, theta_ref)
                theta_ref = np.where(controlled, theta_ref, 0.0)
        elif self.theta_ref is None:
            controlled, theta_ref = np.zeros(B, bool), np.zeros(B)
        else:
            controlled, theta_ref = np.ones(B, bool), np.full(B, float(self.theta_ref))
        if self.leader_uses_shape is None:
            leader_shape = ~goal_obs.any(axis=1)  # no goal: the offset is exactly (0, 0)
        else:
            leader_shape = np.full(B, bool(self.leader_uses_shape))
        return {"leader": leader, "theta_ref": theta_ref,
                "orient": controlled & (self.gains.k_alpha > 0), "leader_shape": leader_shape}

    # ------------------------------------------------------------ maths
    def gradients(self, points: np.ndarray, obs: dict, task: dict | None = None) -> np.ndarray:
        """∇J of every agent's total potential at ``points`` (B, N, 2) [m].

        ``obs`` is the unpacked observation; obstacle points and the goal are
        taken from it (they are observed relative to the robots), and so is
        the ``task`` (:meth:`task`) unless given.
        """
        g = self.gains
        task = self.task(obs) if task is None else task
        B, N = points.shape[0], points.shape[1]
        leader = task["leader"]
        # Where robot 0 leads in every env (the registered variants) slices do what the
        # gathers at (rows, leader) do in general; the numbers are the same either way.
        at = (slice(None), 0) if not leader.any() else (np.arange(B), leader)
        pos = obs["position"]
        off = self._slot_offsets(points, obs)
        if self.shape_term == "displacement":
            grad = g.k_delta * self._displacement_gradient(off, obs, task)
        else:
            grad = g.k_delta * potentials.shape_gradient_from_offsets(off, obs["desired_distances"])
        orient = task["orient"]
        if orient.any():
            to_leader = points[at][:, None, :] - points
            grad_a = potentials.orientation_gradient_from_offsets(
                to_leader, obs["bearing"], task["theta_ref"][:, None]
            )
            grad_a[at] = 0.0
            grad_a = g.k_alpha * grad_a
            grad = grad + grad_a if orient.all() else np.where(orient[:, None, None], grad + grad_a, grad)
        slots = obs["obstacles"]
        obst_pts = pos[:, :, None, :] + slots[..., :2]
        to_obst = obst_pts - points[:, :, None, :]
        grad_o = potentials.obstacle_gradient_from_offsets(to_obst, slots[..., 2] > 0.5, g.delta_io)
        k_o = np.full((B, N), g.k_o_follower)
        k_o[at] = g.k_o_leader
        grad = grad + k_o[..., None] * grad_o
        shape = task["leader_shape"]
        if not shape.all():  # the leaders of the other envs follow J_o and J_g only
            goal = pos[at] + obs["goal"][at]
            grad_g = potentials.goal_gradient_from_offset(goal - points[at])
            lead_grad = g.k_o_leader * grad_o[at] + g.k_g * grad_g
            grad[at] = lead_grad if not shape.any() else np.where(shape[:, None], grad[at], lead_grad)
        return self._add_separation(self._add_detour(grad, points, obs, task), obs)

    def _add_detour(self, grad: np.ndarray, points: np.ndarray, obs: dict, task: dict) -> np.ndarray:
        """``grad`` (B, N, 2) with the detour options that are on (``goal_cap``, then
        ``k_circulation``, module docs) applied, from the carts or robots ``points``
        (B, N, 2) [m], the unpacked float64 ``obs`` and the ``task``; both paths of
        :meth:`act_batch` call it on their full gradient, before :meth:`_add_separation`."""
        if self.goal_cap is None and self.k_circulation == 0:
            return grad
        g = self.gains
        B = points.shape[0]
        rows, leader = np.arange(B), task["leader"]
        pos = obs["position"]
        chase = ~task["leader_shape"]  # the envs whose leader chases a goal
        if not chase.any():
            return grad
        grad = grad.copy()
        p = points[rows, leader]
        to_goal = pos[rows, leader] + obs["goal"][rows, leader] - p
        e = np.sqrt(np.einsum("bk,bk->b", to_goal, to_goal))
        lead = grad[rows, leader]
        if self.goal_cap is not None:  # J_g's pull stops growing at e = goal_cap
            over = chase & (e > self.goal_cap)
            if over.any():  # (added to the full pull: exact enough, eps·(e/cap)³ relative)
                scale = np.where(over, _cube(self.goal_cap / np.where(over, e, 1.0)) - 1.0, 0.0)
                lead = lead + (g.k_g * scale)[:, None] * potentials.goal_gradient_from_offset(to_goal)
        if self.k_circulation > 0:  # the leader's J_o turned by +90° while an obstacle is in the way
            slots = obs["obstacles"][rows, leader]  # (B, K, 3) dx, dy, valid from the leader
            to_obst = pos[rows, leader][:, None, :] + slots[..., :2] - p[:, None, :]
            valid = slots[..., 2] > 0.5
            g_o = g.k_o_leader * potentials.obstacle_gradient_from_offsets(to_obst, valid, g.delta_io)
            sq = np.einsum("bkc,bkc->bk", to_obst, to_obst)  # the nearest point J_o counts (< δ_io)
            closest = np.sqrt(np.where(valid & (sq < g.delta_io ** 2), sq, np.inf).min(axis=1))
            size = np.sqrt(np.einsum("bk,bk->b", g_o, g_o)) * e
            ahead = np.einsum("bk,bk->b", g_o, to_goal) / np.maximum(size, 1e-300)  # ∇J_o points at them
            ahead = np.where(chase & (e > closest), np.clip(ahead, 0.0, None), 0.0)
            turned = np.stack([-g_o[:, 1], g_o[:, 0]], -1)
            lead = lead + (self.k_circulation * ahead)[:, None] * turned
        grad[rows, leader] = lead
        return grad

    def _add_separation(self, grad: np.ndarray, obs: dict) -> np.ndarray:
        """``grad`` plus the short-range terms that are on (``k_sep``, then
        ``k_sep_obstacles``), from the unpacked float64 observation ``obs``; both paths of
        :meth:`act_batch` add them here, in this order."""
        if self.k_sep > 0:
            grad = grad + self._separation(obs.get("nearby"), obs["others"], obs.get("valid"))
        if self.k_sep_obstacles > 0:
            grad = grad + self._obstacle_separation(obs["obstacles"])
        return grad

    def _obstacle_separation(self, slots) -> np.ndarray:
        """(B, N, 2) the short-range term on the observed obstacle points: ``slots``
        (B, N, K, 3) dx, dy (p_o − p_i), valid."""
        return self.k_sep_obstacles * potentials.obstacle_gradient_from_offsets(
            slots[..., :2], slots[..., 2] > 0.5, self.delta_sep)

    def _separation(self, nearby, others, valid) -> np.ndarray:
        """(B, N, 2) k_sep ∇J_s (module docs) from the observed offsets: ``nearby``
        (B, N, L, 2) when observed (None otherwise), else the ``others`` slots (B, N, M, 2)
        whose ``valid`` flag (None: all) is set."""
        if nearby is not None:
            off, ok = nearby, np.ones(nearby.shape[:-1], bool)
        else:
            off = others
            ok = np.ones(off.shape[:-1], bool) if valid is None else valid > 0.5
        return self.k_sep * potentials.obstacle_gradient_from_offsets(off, ok, self.delta_sep)

    def _slot_offsets(self, points: np.ndarray, obs: dict) -> np.ndarray:
        """(B, N, M, 2) p_j − p_i at ``points`` for the observed slots; 0 where not valid."""
        if "neighbours" not in obs:
            off = points[:, None, :, :] - points[:, :, None, :]
            off = off[:, self._rows, self._others]  # (B, N, N−1, 2)
        else:  # only the observed neighbours' carts: a local J_δ (see module docs)
            idx = np.rint(obs["neighbours"]).astype(np.intp)  # (B, N, k)
            off = points[np.arange(points.shape[0])[:, None, None], idx] - points[:, :, None, :]
        if "valid" in obs:  # padding and dropped-out slots do not pull
            off = np.where(obs["valid"][..., None] > 0.5, off, 0.0)
        return off

    def _slot_indices(self, obs: dict) -> np.ndarray:
        """(B or 1, N, M) the agent index of each observed slot."""
        if "neighbours" not in obs:
            return self._others[None]
        return np.rint(obs["neighbours"]).astype(np.intp)

    def _displacement_gradient(self, off: np.ndarray, obs: dict, task: dict) -> np.ndarray:
        """∇_{p_i} J_d = −Σ_j ((p_j − p_i) − R(θ)(c_j − c_i)) over the slots (see module docs)."""
        c = self.config.formation.coords
        idx = self._slot_indices(obs)
        dc = c[idx] - c[None, :, None, :]  # (B or 1, N, M, 2)
        th = task["theta_ref"][:, None, None]
        co, si = cos(th), sin(th)
        target = np.stack([co * dc[..., 0] - si * dc[..., 1], si * dc[..., 0] + co * dc[..., 1]], -1)
        err = off - target
        if "valid" in obs:
            err = np.where(obs["valid"][..., None] > 0.5, err, 0.0)
        return -err.sum(-2)

    def _local_speeds(self, grad: np.ndarray, obs: dict) -> tuple[np.ndarray, np.ndarray]:
        """θ_r and v_r with eq. 21's max taken over each robot and its observed neighbours."""
        norm = np.sqrt(np.einsum("...k,...k->...", grad, grad))
        theta_r = atan2(-grad[..., 1], -grad[..., 0])
        top = self._local_tops(norm, obs)
        v_r = np.where(top > 0, norm / np.where(top > 0, top, 1.0), 0.0) * self.gains.v_max
        return theta_r, v_r

    def _local_tops(self, norm: np.ndarray, obs: dict) -> np.ndarray:
        """(B, N) eq. 21's maximum of ‖g‖ over each robot and its observed (valid) neighbours."""
        ref = np.where(self._include[None], norm, 0.0)
        idx = self._slot_indices(obs)
        B = norm.shape[0]
        rows = np.arange(B)[:, None, None] if idx.shape[0] > 1 else 0
        near = ref[rows, idx] if idx.shape[0] > 1 else ref[:, idx[0]]
        if "valid" in obs:
            near = np.where(obs["valid"] > 0.5, near, 0.0)
        return np.maximum(ref, near.max(-1))

    @staticmethod
    def _others_idx(n: int) -> np.ndarray:
        return np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=np.intp)

    def act_batch(self, obs_arr: np.ndarray) -> np.ndarray:
        """Actions (B, N, 2) float32 in [-1, 1] for observations (B, N, D); advances the carts.

        With numba enabled (:mod:`formation_env.core.accel`) the step runs as
        three compiled kernels (``baselines/_numba_policy.py``) that give the
        numpy path's actions and carts bit for bit; ``accel.use_numba(False)``
        or ``FORMATION_ENV_NUMBA=0`` selects the numpy reference.
        """
        cfg = self.config
        obs_arr = np.asarray(obs_arr)
        if obs_arr.ndim != 3 or obs_arr.shape[1:] != (cfg.n_agents, self.layout.size):
            raise ValueError(
                f"Expected observations of shape (B, {cfg.n_agents}, {self.layout.size}), "
                f"got {obs_arr.shape}."
            )
        if accel.numba_enabled():
            return self._act_batch_numba(obs_arr)
        return self._act_batch_numpy(np.asarray(obs_arr, dtype=float))

    def _act_batch_numba(self, obs_arr: np.ndarray) -> np.ndarray:
        """The compiled path of :meth:`act_batch` (same numbers as :meth:`_act_batch_numpy`)."""
        cfg, g, lay = self.config, self.gains, self.layout
        kern = _policy_kernels()
        if obs_arr.dtype not in (np.float32, np.float64):
            obs_arr = obs_arr.astype(np.float64)
        B, N = obs_arr.shape[0], obs_arr.shape[1]
        sl = lay.slices
        if isinstance(self.theta_ref, str):  # "observed"
            mode, fixed = 0, 0.0
        else:
            mode, fixed = (1, 0.0) if self.theta_ref is None else (2, float(self.theta_ref))
        head = obs_arr[..., sl["heading"]].astype(np.float64)
        theta = _atan2_compiled(head[..., 1], head[..., 0])
        init = self.carts is None or self.carts.shape[0] != B
        carts = np.empty((B, N, 3)) if init else self.carts
        use_robots = self.gradient_at != "carts"
        modes = (mode, -1 if self.leader_uses_shape is None else int(self.leader_uses_shape))
        at = self._at.get(modes)
        if at is None:  # the layout's indices and the modes (attributes may change after __init__)
            fields = ("position", "others", "desired_distances", "neighbours", "bearing", "obstacles",
                      "goal", "time", "is_leader", "theta_ref", "valid")
            at = self._at[modes] = kernel_layout.POLICY_AT.pack(
                observed_agents=lay.observed_agents, theta_mode=modes[0], shape_mode=modes[1],
                **{f: sl[f].start if f in sl else -1 for f in fields})
        par = kernel_layout.POLICY_PAR.pack(
            float, k_delta=g.k_delta, k_alpha=g.k_alpha, k_g=g.k_g, k_o_leader=g.k_o_leader,
            k_o_follower=g.k_o_follower, delta_io=g.delta_io, k1=g.k1, k2=g.k2, k3=g.k3,
            v_max=g.v_max, saturation_gain=self.saturation_gain, dt=self.dt, v_limit=cfg.v_limit,
            omega_limit=cfg.omega_limit, theta_fixed=fixed, theta_hints=self._hints)
        ok, pose, to_leader, task, any_orient, any_need = kern.begin(
            obs_arr, theta, carts, init, use_robots, at, par)
        if not ok:  # (the carts are untouched)
            raise ValueError(_ONE_LEADER)
        self.carts = carts
        if any_need:  # an observed θ_ref that is no rounding of the config's
            rows = np.flatnonzero(np.isnan(task[:, 1]))
            cs = obs_arr[rows, task[rows, 0].astype(np.intp), sl["theta_ref"]].astype(np.float64)
            task[rows, 1] = atan2(cs[:, 1], cs[:, 0])
        theta_i1 = _atan2_compiled(to_leader[..., 1], to_leader[..., 0]) if any_orient else theta
        shape = _NO_SHAPE
        if self.shape_term == "displacement":  # cos/sin of θ_ref (formation_env.core._math)
            th = task[:, 1]
            shape = kern.displacement(obs_arr, pose if use_robots else self.carts, at,
                                      self._coords, self._others, cos(th), sin(th),
                                      float(g.k_delta))
        grad = kern.gradient(obs_arr, pose, self.carts, use_robots, self._others, to_leader,
                             theta_i1, task, lay.obstacle_slots, par, at, shape)
        detour = self.goal_cap is not None or self.k_circulation > 0
        if detour or self.k_sep > 0 or self.k_sep_obstacles > 0:  # numpy's, on the float64 obs
            obs = lay.unpack(np.asarray(obs_arr, dtype=np.float64))
            if detour:
                points = (pose if use_robots else self.carts)[..., :2]
                grad = self._add_detour(grad, points, obs,  # the kernel's task: leader, leader_shape
                                        {"leader": task[:, 0].astype(np.intp),
                                         "leader_shape": task[:, 3] > 0.5})
            grad = self._add_separation(grad, obs)
        theta_r = _atan2_compiled(-grad[..., 1], -grad[..., 0])
        tops = _NO_TOPS
        if self.speed_mode == "local":
            tops = kern.local_tops(grad, obs_arr, at, self._include, self._others)
        action, self.carts, self.last_v_r = kern.finish(
            grad, theta_r, self.carts, pose, self._include, self.speed_mode != "saturate",
            self.turn_feedforward, robot_model(cfg.dynamics).control == "velocity", par, tops)
        return action

    def _act_batch_numpy(self, obs_arr: np.ndarray) -> np.ndarray:
        """The numpy reference path of :meth:`act_batch` (``obs_arr`` float64, checked)."""
        cfg, g = self.config, self.gains
        obs = self.layout.unpack(obs_arr)
        task = self.task(obs)  # (raises before any state changes)
        B = obs_arr.shape[0]
        pose = np.concatenate(
            [obs["position"], atan2(obs["heading"][..., 1], obs["heading"][..., 0])[..., None]], -1
        )
        if self.carts is None or self.carts.shape[0] != B:
            self.carts = pose.copy()
        fresh = obs["time"][:, 0] <= 0.0  # a new episode started in these envs
        if np.any(fresh):
            self.carts[fresh] = pose[fresh]
        points = self.carts[..., :2] if self.gradient_at == "carts" else pose[..., :2]
        grad = self.gradients(points, obs, task)
        if self.speed_mode == "local":
            theta_r, v_r = self._local_speeds(grad, obs)
        else:
            theta_r, v_r = control.cart_velocity(
                grad, g.v_max, self.speed_mode, self._include[None], self.saturation_gain
            )
        # Where a cart has no gradient it keeps its heading.
        still = v_r <= 0.0
        theta_r = np.where(still, self.carts[..., 2], theta_r)
        v_r = np.where(self._include[None], v_r, 0.0)
        prev_heading = self.carts[..., 2].copy()
        self.carts = control.advance_carts(self.carts, theta_r, v_r, self.dt)
        self.last_v_r = v_r
        if robot_model(cfg.dynamics).control == "velocity":
            vel = (self.carts[..., :2] - pose[..., :2]) / self.dt
            action = vel / cfg.v_limit
        else:
            omega_r = wrap_angle(theta_r - prev_heading) / self.dt if self.turn_feedforward else 0.0
            v, w = control.kanayama_control(pose, self.carts, v_r, omega_r, g.k1, g.k2, g.k3)
            action = np.stack([v / cfg.v_limit, w / cfg.omega_limit], -1)
        action = np.where(self._include[None, :, None], action, 0.0)
        return np.clip(action, -1.0, 1.0).astype(np.float32)


def separated_policy(config) -> PotentialFieldPolicy:
    """The paper's controller with the robots as each other's obstacles (module docs):
    ``k_sep=3e4``, ``delta_sep`` = 4 robot radii (0.4 m on the registered variants); for
    ``--policy baselines.potential_field:separated_policy``."""
    cfg = _as_config(config)
    if cfg is None:
        raise ValueError("separated_policy needs the variant's config or env.")
    return PotentialFieldPolicy(cfg, k_sep=3e4, delta_sep=4.0 * cfg.robot_radius)


def detour_policy(config) -> PotentialFieldPolicy:
    """:func:`separated_policy` that also goes round obstacles (module docs): ``k_sep_obstacles``
    3e4, ``goal_cap`` 1 m, ``k_circulation`` 1; for ``--policy
    baselines.potential_field:detour_policy``."""
    cfg = _as_config(config)
    if cfg is None:
        raise ValueError("detour_policy needs the variant's config or env.")
    return PotentialFieldPolicy(cfg, k_sep=3e4, delta_sep=4.0 * cfg.robot_radius,
                                k_sep_obstacles=3e4, goal_cap=1.0, k_circulation=1.0)


def swarm_policy(config) -> PotentialFieldPolicy:
    """The baseline with the large-swarm options (module docs): ``shape_term="displacement"``,
    ``speed_mode="local"``; for ``--policy baselines.potential_field:swarm_policy``."""
    return PotentialFieldPolicy(config, shape_term="displacement", speed_mode="local")
