"""A safety filter around any policy: :class:`SafetyFilter` (the CBF of :mod:`formation_env.core.safety`).

    from baselines import PotentialFieldPolicy, SafetyFilter
    policy = SafetyFilter(PotentialFieldPolicy(config), config, gamma=2.0, margin=0.05)

The wrapped policy acts; then each robot's action is corrected, from that robot's own
observation only (its heading, the observed robots' offsets, the ``nearby`` robots when
observed, the obstacle slots, the ``valid`` flags), as little as keeps its barriers
(module table of :mod:`formation_env.core.safety`). So it runs under LossyComms too: a
dropped slot is not avoided. Per env it counts how often it changed an action and by how
much (:meth:`SafetyFilter.row_stats`); the benchmark reports these as the episode metrics
``safety_interventions`` (the fraction of robot-decisions changed), ``safety_correction``
(the mean ‖Δa‖ of the changed ones, normalised units) and ``safety_relaxed`` (robot-decisions
at which no action met every barrier). With numba on (:mod:`formation_env.core.accel`) the
barriers, the QP, the slide and the held-decision check of every robot run as one compiled
pass (``_numba_kernels.cbf_filter``), the same numbers as numpy's, bit for bit.
"""

from __future__ import annotations

import numpy as np

from formation_env.core import (
    ObservationLayout,
    accel,
    atan2,
    relabel_policy,
    reset_policy,
    robot_model,
)
from formation_env.core import dynamics as _dynamics
from formation_env.core import safety as _cbf

from ._base import BatchPolicy, wrapper_config


class SafetyFilter(BatchPolicy):
    """``policy``'s actions through the CBF safety filter (see the module docs)."""

    def __init__(self, policy, config=None, gamma: float = 2.0, margin: float = 0.05, lookahead: float = 0.1,
                 activation: float = 0.6, slide: float = 1.0):
        cfg = wrapper_config(policy, config, "SafetyFilter")
        super().__init__(cfg)
        self.policy, self.params = policy, _cbf.CBFParams(gamma, margin, lookahead, activation, slide)
        self.layout = ObservationLayout.from_config(cfg)
        self.unicycle = robot_model(cfg.dynamics).control == "kanayama"
        self.batch_rows = bool(getattr(policy, "batch_rows", False))
        self._taus = cfg.decision_dt * np.array([0.25, 0.5, 0.75, 1.0])  # the held-decision check's times [s]
        self._factors = np.asarray(_cbf.HOLD_FACTORS, float)
        self._stats = None
        self._last = None  # the previous decision's observed offsets and slot ids, per row

    def reset(self, seed: int | None = None) -> None:
        reset_policy(self.policy, seed)
        self._stats = None
        self._last = None

    def relabel(self, order: np.ndarray) -> None:
        """The inner policy's state moves along; a re-assigned row's velocity estimates from the
        change of the observed offsets start again (its slots hold other robots now)."""
        relabel_policy(self.policy, order)
        if self._last is not None:
            moved = np.repeat((order != np.arange(order.shape[1])).any(-1), order.shape[1])
            if moved.any():
                valid = self._last[1].copy()
                valid[moved] = False
                self._last = (self._last[0], valid) + self._last[2:]

    def row_stats(self) -> dict:
        """Per env since the last reset: ``decisions`` (robot-decisions), ``changed``, ``correction`` (Σ ‖Δa‖), ``relaxed``."""
        return {} if self._stats is None else {k: v.copy() for k, v in self._stats.items()}

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        a_nom = np.asarray(self.policy.act_batch(obs), dtype=float)
        a = self.filter(obs, a_nom)
        return a.astype(np.float32)

    def filter(self, obs: np.ndarray, a_nom: np.ndarray) -> np.ndarray:
        """The filtered actions (B, N, 2) of the nominal ones for observations ``obs`` (B, N, D)."""
        cfg, lay = self.config, self.layout
        o = lay.unpack(np.asarray(obs, dtype=float))
        a_nom = np.asarray(a_nom, dtype=float)
        B, N = a_nom.shape[:2]
        R = B * N
        others = o["others"].reshape(R, -1, 2)
        valid = (others[..., 0] != 0.0) | (others[..., 1] != 0.0)  # (np.any over 2 is slow)
        if "valid" in o:
            valid &= o["valid"].reshape(R, -1) > 0.5
        if "nearby" in o:  # the nearest robots, observed exactly (swarm variants)
            near = o["nearby"].reshape(R, -1, 2)
            others = np.concatenate([others, near], 1)
            valid = np.concatenate([valid, (near[..., 0] != 0.0) | (near[..., 1] != 0.0)], 1)
        obst = o["obstacles"].reshape(R, -1, 3)
        heading = o["heading"].reshape(R, 2)
        vel = self._velocities(o, others, valid, heading, B, N)
        if accel.numba_enabled():  # the same numbers from one compiled pass per robot
            a, changed, relaxed = self._compiled(a_nom.reshape(R, 2), heading, others, valid, vel, obst)
            a = a.reshape(B, N, 2)
            self._count(B, N, changed.reshape(B, N), np.linalg.norm(a - a_nom, axis=-1), relaxed.reshape(B, N))
            return a
        if self.unicycle:
            ell = self.params.lookahead
            v, w = a_nom[..., 0].reshape(R) * cfg.v_limit, a_nom[..., 1].reshape(R) * cfg.omega_limit
            c, s = heading[:, 0], heading[:, 1]
            u_nom = np.stack([v * c - ell * w * s, v * s + ell * w * c], -1)
            offset = ell * heading
        else:
            u_nom = a_nom.reshape(R, 2) * cfg.v_limit
            offset = None
        A, b, active = _cbf.barrier_constraints(offset, others, valid, obst[..., :2], obst[..., 2] > 0.5,
                                              cfg.robot_radius, self.params, vel)
        u, relaxed, _ = _cbf.project_half_planes(u_nom, A, b, active)
        u = np.where(relaxed[:, None], u, _cbf.slide(u_nom, u, A, b, active, self.params.slide,
                                                                robots=others.shape[1]))
        changed = np.any(u != u_nom, -1)
        a = a_nom.reshape(R, 2).copy()
        if changed.any():
            if self.unicycle:
                c, s = heading[changed, 0], heading[changed, 1]
                uc = u[changed]
                v = uc[:, 0] * c + uc[:, 1] * s
                w = (-uc[:, 0] * s + uc[:, 1] * c) / self.params.lookahead
                a[changed] = np.stack([v / cfg.v_limit, w / cfg.omega_limit], -1)
            else:  # scaled into the speed limit as a whole: clipping each component would turn it
                ac = u[changed] / cfg.v_limit
                a[changed] = ac / np.maximum(1.0, np.linalg.norm(ac, axis=-1, keepdims=True))
        a = np.clip(a, -1.0, 1.0)
        factor, held_relaxed = self._hold(a, heading, others, valid, vel, obst)
        slowed = factor != 1.0
        if slowed.any():
            if self.unicycle:
                a[slowed, 0] *= factor[slowed]
            else:
                a[slowed] *= factor[slowed, None]
        changed |= slowed
        relaxed |= held_relaxed
        a = a.reshape(B, N, 2)
        self._count(B, N, changed.reshape(B, N), np.linalg.norm(a - a_nom, axis=-1), relaxed.reshape(B, N))
        return a

    def _compiled(self, a_nom, heading, others, valid, vel, obst):
        """The actions, changed and relaxed flags (R, ...) from ``_numba_kernels.cbf_filter``."""
        cfg, p = self.config, self.params
        ell = p.lookahead if self.unicycle else 0.0
        d_r, d_o = 2 * cfg.robot_radius + p.margin + ell, cfg.robot_radius + p.margin + ell
        h_r, h_o = 2 * cfg.robot_radius + p.margin, cfg.robot_radius + p.margin
        f8 = np.ascontiguousarray
        return accel.kernels().cbf_filter(
            f8(a_nom, float), f8(heading, float), f8(others, float), f8(valid), f8(vel, float),
            f8(obst[..., :2], float), f8(obst[..., 2] > 0.5), self.unicycle, float(cfg.v_limit),
            float(cfg.omega_limit), float(cfg.offset), ell, p.gamma, d_r ** 2, d_o ** 2, p.activation ** 2, p.slide,
            _cbf.TOL, self._taus, self._factors, h_r ** 2, h_o ** 2)

    def _hold(self, a, heading, others, valid, vel, obst):
        """The factor (R,) on each robot's speed that keeps its barriers over the whole decision
        (:func:`formation_env.core.safety.hold_check`), and whether none did. The command as it
        is is checked for every robot; the slower candidates only for the robots it fails."""
        k = self._factors
        factor, relaxed = np.ones(len(a)), np.zeros(len(a), bool)
        _, fails = self._hold_pick(a, heading, others, valid, vel, obst, k[:1])
        rows = np.flatnonzero(fails)
        if rows.size == 0:
            return factor, relaxed
        pick, relaxed[rows] = self._hold_pick(a[rows], heading[rows], others[rows], valid[rows], vel[rows],
                                              obst[rows], k)
        factor[rows] = k[pick]
        return factor, relaxed

    def _hold_pick(self, a, heading, others, valid, vel, obst, k):
        """:func:`~formation_env.core.safety.hold_check` of the speed factors ``k`` for these robots."""
        cfg, taus = self.config, self._taus
        if self.unicycle:
            theta = atan2(heading[:, 1], heading[:, 0])  # the host-independent twin
            pose = np.zeros((len(a), len(k), len(taus), 3))
            pose[..., 2] = theta[:, None, None]
            v = (a[:, 0] * cfg.v_limit)[:, None, None] * k[None, :, None]
            w = np.broadcast_to((a[:, 1] * cfg.omega_limit)[:, None, None], v.shape)
            disp = _dynamics.unicycle_step(pose, v, w, taus[None, None, :], cfg.offset)[..., :2]  # C started at 0
        else:
            own = _dynamics.scale_holonomic_action(a, cfg.v_limit)  # as the robot will move
            disp = own[:, None, None, :] * k[None, :, None, None] * taus[None, None, :, None]
        return _cbf.hold_check(disp, taus, others, valid, vel, obst[..., :2], obst[..., 2] > 0.5,
                               cfg.robot_radius, self.params)

    def _velocities(self, o, others, valid, heading, B, N):
        """ĉ_j (R, M, 2) of the observed robots: the ``velocities`` field (v_j − v_i) plus robot i's
        own, else the change of the offsets since the last decision (the same slot holding the
        same robot, valid both times; else 0) plus robot i's own from its last command. The
        ``nearby`` slots (nearest first: no fixed robot) get robot i's own velocity."""
        cfg, R = self.config, B * N
        cmd = o["command"].reshape(R, 2)
        own = cmd[:, :1] * heading if self.unicycle else cmd
        M0 = o["others"].shape[-2]
        rel = np.zeros_like(others)
        if "velocities" in o:
            rel[:, :M0] = o["velocities"].reshape(R, M0, 2)
        else:
            ids = o["neighbours"].reshape(R, M0) if "neighbours" in o else None
            last, self._last = self._last, (others[:, :M0].copy(), valid[:, :M0].copy(), ids, B)
            if last is not None and last[3] == B:
                same = valid[:, :M0] & last[1] & ~np.repeat(o["time"].reshape(B, N)[:, 0] <= 0.0, N)[:, None]
                if ids is not None:
                    same &= ids == last[2]
                rel[:, :M0] = np.where(same[..., None], (others[:, :M0] - last[0]) / cfg.decision_dt, 0.0)
        return own[:, None, :] + rel

    def _count(self, B, N, changed, delta, relaxed):
        if self._stats is None or self._stats["decisions"].shape[0] != B:
            self._stats = {k: np.zeros(B) for k in ("decisions", "changed", "correction", "relaxed")}
        st = self._stats
        st["decisions"] += N
        st["changed"] += changed.sum(-1)
        st["correction"] += np.where(changed, delta, 0.0).sum(-1)
        st["relaxed"] += relaxed.sum(-1)
