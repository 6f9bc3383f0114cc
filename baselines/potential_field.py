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

The policy's only state is its carts, initialised at the robots on the first
observation of an episode (time = 0) or after :meth:`reset`.

| parameter | default | meaning |
|---|---|---|
| k_delta, k_alpha, k_g, k_o_leader, k_o_follower | the variant's | potential weights |
| delta_io | the variant's (2.2 m) | obstacle range [m] |
| theta_ref | the variant's | formation orientation [rad]; None = not controlled |
| k1, k2, k3 | 10, 64, 16 | Kanayama gains |
| v_max | 0.6 m/s | eq. 21 speed |
| gradient_at | ``"carts"`` | or ``"robots"``: where ∇J is evaluated |
| speed_mode | ``"normalize"`` | eq. 21; or ``"saturate"``: v_r = min(saturation_gain·‖g‖, v_max) |
| saturation_gain | 1.0 | [m/s per unit gradient] for ``"saturate"`` |
| turn_feedforward | False | ω_r from the cart's turning rate instead of ω_r = 0 |
| leader_uses_shape | None (= no goal) | whether the leader also follows J_δ |

Every option is off by default, so the default is the paper.

**Neighbour-limited variants** (``config.neighbours = k``): each robot
observes only its k nearest others, so J_δ is restricted to them: robot i's
shape gradient sums over its k observed neighbours j (their carts, picked by
the observed ``neighbours`` indices) instead of all N − 1. This is a local
approximation of the paper's all-pairs J_δ (exact when k = N − 1).
"""

from __future__ import annotations

import numpy as np

from formation_env.core import accel, control, potentials
from formation_env.core._math import wrap_angle
from formation_env.core.world import ObservationLayout

from ._base import BatchPolicy

_kernels = None


def _policy_kernels():
    """The compiled kernels (imports numba on first call)."""
    global _kernels
    if _kernels is None:
        from . import _numba_policy

        _kernels = _numba_policy
    return _kernels


_GAIN_KEYS = ("k_delta", "k_alpha", "k_g", "k_o_leader", "k_o_follower", "delta_io",
              "k1", "k2", "k3", "v_max")


class PotentialFieldPolicy(BatchPolicy):
    """The paper's potential-field + Kanayama controller (see module docs)."""

    def __init__(
        self,
        config,
        *,
        theta_ref: float | None | str = "variant",
        gradient_at: str = "carts",
        speed_mode: str = "normalize",
        saturation_gain: float = 1.0,
        turn_feedforward: bool = False,
        leader_uses_shape: bool | None = None,
        **gains,
    ):
        super().__init__(config)
        cfg = self.config
        if cfg is None:
            raise ValueError("PotentialFieldPolicy needs the variant's config or env.")
        unknown = set(gains) - set(_GAIN_KEYS)
        if unknown:
            raise ValueError(f"Unknown gain(s) {sorted(unknown)}; valid ones are {list(_GAIN_KEYS)}.")
        self.gains = cfg.gains.replace(**gains)  # validates: finite, non-negative
        if gradient_at not in ("carts", "robots"):
            raise ValueError(f"gradient_at must be 'carts' or 'robots', got {gradient_at!r}.")
        if speed_mode not in ("normalize", "saturate"):
            raise ValueError(f"speed_mode must be 'normalize' or 'saturate', got {speed_mode!r}.")
        if not (np.isfinite(saturation_gain) and saturation_gain > 0):
            raise ValueError(f"saturation_gain must be > 0, got {saturation_gain}.")
        self.theta_ref = cfg.theta_ref if theta_ref == "variant" else theta_ref
        self.gradient_at = gradient_at
        self.speed_mode = speed_mode
        self.saturation_gain = float(saturation_gain)
        self.turn_feedforward = bool(turn_feedforward)
        has_goal = cfg.trajectory is not None
        self.leader_uses_shape = (not has_goal) if leader_uses_shape is None else bool(leader_uses_shape)
        self.layout = ObservationLayout(cfg.n_agents, cfg.obstacle_slots, cfg.neighbours)
        self.dt = cfg.decision_dt
        self._rows = np.arange(cfg.n_agents)[:, None]
        self._others = self._others_idx(cfg.n_agents)
        self._include = np.ones(cfg.n_agents, bool)
        self._include[list(cfg.anchored)] = False
        self.carts: np.ndarray | None = None  # (B, N, 3)
        self.last_v_r: np.ndarray | None = None

    def reset(self, seed: int | None = None) -> None:
        self.carts = None

    # ------------------------------------------------------------ maths
    def gradients(self, points: np.ndarray, obs: dict) -> np.ndarray:
        """∇J of every agent's total potential at ``points`` (B, N, 2) [m].

        ``obs`` is the unpacked observation; obstacle points and the goal are
        taken from it (they are observed relative to the robots).
        """
        g = self.gains
        N = points.shape[-2]
        pos = obs["position"]
        if self.layout.neighbours is None:
            off = points[:, None, :, :] - points[:, :, None, :]
            off = off[:, self._rows, self._others]  # (B, N, N−1, 2)
        else:  # only the observed neighbours' carts: a local J_δ (see module docs)
            idx = np.rint(obs["neighbours"]).astype(np.intp)  # (B, N, k)
            off = points[np.arange(points.shape[0])[:, None, None], idx] - points[:, :, None, :]
        grad = g.k_delta * potentials.shape_gradient_from_offsets(off, obs["desired_distances"])
        if self.theta_ref is not None and g.k_alpha > 0:
            to_leader = points[:, :1] - points
            grad_a = potentials.orientation_gradient_from_offsets(
                to_leader, obs["bearing"], self.theta_ref
            )
            grad_a[:, 0] = 0.0
            grad = grad + g.k_alpha * grad_a
        slots = obs["obstacles"]
        obst_pts = pos[:, :, None, :] + slots[..., :2]
        to_obst = obst_pts - points[:, :, None, :]
        grad_o = potentials.obstacle_gradient_from_offsets(to_obst, slots[..., 2] > 0.5, g.delta_io)
        k_o = np.full(N, g.k_o_follower)
        k_o[0] = g.k_o_leader
        grad = grad + k_o[None, :, None] * grad_o
        if not self.leader_uses_shape:
            goal = pos[:, 0] + obs["goal"][:, 0]
            grad_g = potentials.goal_gradient_from_offset(goal - points[:, 0])
            grad[:, 0] = g.k_o_leader * grad_o[:, 0] + g.k_g * grad_g
        return grad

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
        head = obs_arr[..., sl["heading"]].astype(np.float64)
        theta = np.arctan2(head[..., 1], head[..., 0])
        init = self.carts is None or self.carts.shape[0] != B
        if init:
            self.carts = np.empty((B, N, 3))
        use_robots = self.gradient_at != "carts"
        at = np.array([sl["position"].start, sl["others"].start, sl["desired_distances"].start,
                       sl["neighbours"].start if lay.neighbours is not None else -1,
                       sl["bearing"].start, sl["obstacles"].start, sl["goal"].start,
                       sl["time"].start, lay.observed_agents], np.int64)
        theta_ref = 0.0 if self.theta_ref is None else float(self.theta_ref)
        par = np.array([g.k_delta, g.k_alpha, g.k_g, g.k_o_leader, g.k_o_follower, g.delta_io,
                        theta_ref, g.k1, g.k2, g.k3, g.v_max, self.saturation_gain, self.dt,
                        cfg.v_limit, cfg.omega_limit], np.float64)
        pose, to_leader = kern.begin(obs_arr, theta, self.carts, init, use_robots, at)
        orient = self.theta_ref is not None and g.k_alpha > 0
        theta_i1 = np.arctan2(to_leader[..., 1], to_leader[..., 0]) if orient else theta
        grad = kern.gradient(obs_arr, pose, self.carts, use_robots, self._others, to_leader,
                             theta_i1, orient, self.leader_uses_shape, lay.obstacle_slots, par, at)
        theta_r = np.arctan2(-grad[..., 1], -grad[..., 0])
        action, self.carts, self.last_v_r = kern.finish(
            grad, theta_r, self.carts, pose, self._include, self.speed_mode == "normalize",
            self.turn_feedforward, cfg.dynamics == "holonomic", par)
        return action

    def _act_batch_numpy(self, obs_arr: np.ndarray) -> np.ndarray:
        """The numpy reference path of :meth:`act_batch` (``obs_arr`` float64, checked)."""
        cfg, g = self.config, self.gains
        obs = self.layout.unpack(obs_arr)
        B = obs_arr.shape[0]
        pose = np.concatenate(
            [obs["position"], np.arctan2(obs["heading"][..., 1], obs["heading"][..., 0])[..., None]], -1
        )
        if self.carts is None or self.carts.shape[0] != B:
            self.carts = pose.copy()
        fresh = obs["time"][:, 0] <= 0.0  # a new episode started in these envs
        if np.any(fresh):
            self.carts[fresh] = pose[fresh]
        points = self.carts[..., :2] if self.gradient_at == "carts" else pose[..., :2]
        grad = self.gradients(points, obs)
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
        if cfg.dynamics == "holonomic":
            vel = (self.carts[..., :2] - pose[..., :2]) / self.dt
            action = vel / cfg.v_limit
        else:
            omega_r = wrap_angle(theta_r - prev_heading) / self.dt if self.turn_feedforward else 0.0
            v, w = control.kanayama_control(pose, self.carts, v_r, omega_r, g.k1, g.k2, g.k3)
            action = np.stack([v / cfg.v_limit, w / cfg.omega_limit], -1)
        action = np.where(self._include[None, :, None], action, 0.0)
        return np.clip(action, -1.0, 1.0).astype(np.float32)
