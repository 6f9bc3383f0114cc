"""numba kernels of :class:`baselines.PotentialFieldPolicy` (see :mod:`formation_env.core.accel`).

``PotentialFieldPolicy.act_batch`` is ~90 numpy calls per step on the numpy
path (the reference). These kernels do the same maths in the same
floating-point order, one loop over (env, agent) each:

| kernel | does | numpy reference |
|---|---|---|
| :func:`begin` | the task (leader, θ_ref, J_α on/off, goal or not) per env, pose from the observation, carts re-initialised on fresh episodes, offsets to the leader | ``PotentialFieldPolicy.task``, ``act_batch`` up to ``gradients`` |
| :func:`gradient` | ∇J: shape (all pairs or observed neighbours), orientation, obstacles, goal | ``PotentialFieldPolicy.gradients`` |
| :func:`finish` | eq. 21 cart speeds, eq. 22 cart update, Kanayama law (or the holonomic drive), clip | ``act_batch`` after ``gradients`` |
| :func:`displacement` | the swarm option's shape term (``shape_term="displacement"``) | ``_slot_offsets``, ``_displacement_gradient`` |
| :func:`local_tops` | eq. 21's maximum over each robot's neighbourhood (``speed_mode="local"``) | ``_local_tops`` |

The three ``atan2`` of the step (heading, bearing to the leader, cart
heading) are :func:`formation_env.core._math.atan2` between the kernels (its
compiled twin, ``_numba_kernels.atan2_array``, bit for bit);
cos and sin inside them are the core's ``sin_cos`` kernel, the numpy
path's :func:`formation_env.core._math.sin_cos` bit for bit. The einsum reductions of
:mod:`formation_env.core.potentials` add their terms left to right from 0,
which the loops here repeat, so both paths give bit-identical actions and
carts (``tests/baselines/test_numba_policy.py``).

Indices (``at``) and scalars (``par``) are packed by the caller by name, in the
slots of :data:`formation_env.core.kernel_layout.POLICY_AT` and ``POLICY_PAR`` (read
here as ``at[A.position]``, ``par[P.k_delta]``, …); the task read from the observation
by :func:`begin` comes as ``task`` (B, 4) per env: leader index, θ_ref [rad], orient
(J_α applies, 0/1) and leader_shape (the leader follows J_δ, no goal; 0/1).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from formation_env.core import kernel_layout as _layout
from formation_env.core.accel import kernels

A, P = _layout.POLICY_AT.at, _layout.POLICY_PAR.at  # the packed arrays' slots, by name
_DIGEST = _layout.DIGEST

_wrap = kernels().wrap_angle  # the core's numba angle wrap (numpy's wrap_angle bit for bit)
_sin_cos = kernels().sin_cos  # formation_env.core._math.sin_cos bit for bit

_CACHE = __name__ == "baselines._numba_policy"
_BEARING_EPS2 = 1e-12  # as in potentials.py


@njit(cache=_CACHE)
def begin(obs, theta, carts, init, use_robots, at, par):
    """The task read from the observation, the pose and the offsets to the leader, per env.

    First the task, as ``PotentialFieldPolicy.task``, packed in ``task``
    (B, 4): leader index, θ_ref [rad], orient (0/1), leader_shape (0/1); from
    ``at``'s ``theta_mode`` (0: observed, with ``par``'s ``theta_hints`` = cos, sin of
    the config's θ_ref in float64 and in float32, and θ_ref, NaN if unset;
    1: not controlled; 2: ``par``'s ``theta_fixed``) and ``shape_mode`` (−1: goal from the
    observation, 0/1: ``leader_uses_shape``). ``ok`` is False (and nothing
    else is done) when an env's ``is_leader`` marks other than one robot.
    An observed θ_ref pair that is no rounding of the config's gets θ_ref
    NaN and ``any_need``: the caller fills in numpy's ``arctan2`` (numba's
    differs in the last bit). ``any_orient``: J_α applies somewhere.

    Then the pose (B, N, 3) and the offsets to ``leader[b]`` (B, N, 2) from the
    points ∇J is taken at; ``carts`` (B, N, 3) is overwritten by the pose in
    every env when ``init``, else in the envs whose observed time (agent 0)
    is <= 0 (a new episode).
    """
    B, N = obs.shape[0], obs.shape[1]
    a_pos, a_goal, a_time, a_lead, a_theta = (at[A.position], at[A.goal], at[A.time], at[A.is_leader],
                                              at[A.theta_ref])
    theta_mode, shape_mode = at[A.theta_mode], at[A.shape_mode]
    k_alpha, fixed = par[P.k_alpha], par[P.theta_fixed]
    h = P.theta_hints
    c64, s64, c32, s32, hint = par[h], par[h + 1], par[h + 2], par[h + 3], par[h + 4]
    has_hint = not math.isnan(hint)
    task = np.zeros((B, 4))
    pose = np.empty((B, N, 3))
    to_leader = np.empty((B, N, 2))
    any_orient = any_need = False
    for b in range(B):
        count = 0
        lead = 0
        for i in range(N):
            if np.float64(obs[b, i, a_lead]) > 0.5:
                count += 1
                lead = i
        if count != 1:
            return False, pose, to_leader, task, any_orient, any_need
        task[b, 0] = lead
        orient = False
        if theta_mode == 0:
            c = np.float64(obs[b, lead, a_theta])
            s = np.float64(obs[b, lead, a_theta + 1])
            if c != 0.0 or s != 0.0:  # (0, 0): not controlled; NaN counts, as in numpy's any()
                orient = k_alpha > 0
                if has_hint and (c == c64 or c == c32) and (s == s64 or s == s32):
                    task[b, 1] = hint
                else:
                    task[b, 1] = np.nan
                    any_need = True
        elif theta_mode == 2:
            task[b, 1] = fixed
            orient = k_alpha > 0
        task[b, 2] = 1.0 if orient else 0.0
        any_orient = any_orient or orient
        if shape_mode < 0:
            shape = (np.float64(obs[b, lead, a_goal]) == 0.0
                     and np.float64(obs[b, lead, a_goal + 1]) == 0.0)
        else:
            shape = shape_mode == 1
        task[b, 3] = 1.0 if shape else 0.0
    for b in range(B):
        fresh = init or np.float64(obs[b, 0, a_time]) <= 0.0
        for i in range(N):
            pose[b, i, 0] = obs[b, i, a_pos]
            pose[b, i, 1] = obs[b, i, a_pos + 1]
            pose[b, i, 2] = theta[b, i]
            if fresh:
                carts[b, i, 0] = pose[b, i, 0]
                carts[b, i, 1] = pose[b, i, 1]
                carts[b, i, 2] = pose[b, i, 2]
        pts = pose if use_robots else carts
        lead = int(task[b, 0])
        lx, ly = pts[b, lead, 0], pts[b, lead, 1]
        for i in range(N):
            to_leader[b, i, 0] = lx - pts[b, i, 0]
            to_leader[b, i, 1] = ly - pts[b, i, 1]
    return True, pose, to_leader, task, any_orient, any_need


@njit(cache=_CACHE)
def gradient(obs, pose, carts, use_robots, others, to_leader, theta_i1, task, slots, par, at,
             shape):
    """∇J (B, N, 2) of every agent's total potential, as ``PotentialFieldPolicy.gradients``.

    ``others`` (N, N−1) are the all-pairs neighbour indices (ignored when
    ``at``'s ``neighbours`` ≥ 0: the observed ``neighbours`` field is used); ``theta_i1``
    (B, N) is ``arctan2`` of ``to_leader`` (read only where ``orient``). ``shape``
    (B, N, 2): the already weighted shape term (``shape_term="displacement"``, computed
    on numpy) used instead of J_δ; (0, 0, 0): J_δ.
    """
    B, N = obs.shape[0], obs.shape[1]
    a_pos, a_des, a_ids, a_bear, a_obs, a_goal = (at[A.position], at[A.desired_distances],
                                                  at[A.neighbours], at[A.bearing], at[A.obstacles],
                                                  at[A.goal])
    M = at[A.observed_agents]
    a_valid = at[A.valid]
    given = shape.shape[0] > 0
    k_delta, k_alpha, k_g, k_ol, k_of, delta_io = (par[P.k_delta], par[P.k_alpha], par[P.k_g],
                                                   par[P.k_o_leader], par[P.k_o_follower],
                                                   par[P.delta_io])
    d2 = delta_io * delta_io
    pts = pose if use_robots else carts
    grad = np.empty((B, N, 2))
    go0 = go1 = 0.0
    for b in range(B):
        lead = int(task[b, 0])
        theta_ref = task[b, 1]
        orient = task[b, 2] > 0.5
        for i in range(N):
            px, py = pts[b, i, 0], pts[b, i, 1]
            # J_δ: −Σ_m off_m (‖off_m‖² − δ_m²), summed from 0 in m order (einsum's order)
            s0 = 0.0
            s1 = 0.0
            for m in range(0 if given else M):
                if a_ids < 0:
                    j = others[i, m]
                else:
                    j = int(np.rint(np.float64(obs[b, i, a_ids + m])))
                ox = pts[b, j, 0] - px
                oy = pts[b, j, 1] - py
                if a_valid >= 0 and not np.float64(obs[b, i, a_valid + m]) > 0.5:
                    ox = 0.0
                    oy = 0.0
                dd = np.float64(obs[b, i, a_des + m])
                w = (ox * ox + oy * oy) - dd * dd
                s0 += ox * w
                s1 += oy * w
            if given:
                g0 = shape[b, i, 0]
                g1 = shape[b, i, 1]
            else:
                g0 = k_delta * -s0
                g1 = k_delta * -s1
            # J_α (followers; the leader's term is an explicit zero, as in numpy)
            if orient:
                ga0 = 0.0
                ga1 = 0.0
                if i != lead:
                    tx, ty = to_leader[b, i, 0], to_leader[b, i, 1]
                    e = _wrap((theta_ref + np.float64(obs[b, i, a_bear])) - theta_i1[b, i])
                    r2 = tx * tx + ty * ty
                    scale = e / r2 if r2 > _BEARING_EPS2 else 0.0
                    ga0 = -scale * ty
                    ga1 = scale * tx
                g0 = g0 + k_alpha * ga0
                g1 = g1 + k_alpha * ga1
            # J_o: obstacle points are observed relative to the robot's own position
            qx = np.float64(obs[b, i, a_pos])
            qy = np.float64(obs[b, i, a_pos + 1])
            s0 = 0.0
            s1 = 0.0
            for k in range(slots):
                c = a_obs + 3 * k
                tx = (qx + np.float64(obs[b, i, c])) - px
                ty = (qy + np.float64(obs[b, i, c + 1])) - py
                sq = tx * tx + ty * ty
                w = sq - d2 if (np.float64(obs[b, i, c + 2]) > 0.5 and sq < d2) else 0.0
                s0 += tx * w
                s1 += ty * w
            o0 = -s0
            o1 = -s1
            k_o = k_ol if i == lead else k_of
            grad[b, i, 0] = g0 + k_o * o0
            grad[b, i, 1] = g1 + k_o * o1
            if i == lead:
                go0, go1 = o0, o1
        if task[b, 3] < 0.5:  # the leader follows J_o and J_g only (not leader_shape)
            tx = (np.float64(obs[b, lead, a_pos]) + np.float64(obs[b, lead, a_goal])) - pts[b, lead, 0]
            ty = ((np.float64(obs[b, lead, a_pos + 1]) + np.float64(obs[b, lead, a_goal + 1]))
                  - pts[b, lead, 1])
            sq = tx * tx + ty * ty
            grad[b, lead, 0] = k_ol * go0 + k_g * (-tx * sq)
            grad[b, lead, 1] = k_ol * go1 + k_g * (-ty * sq)
    return grad


@njit(cache=_CACHE)
def finish(grad, theta_r, carts, pose, include, normalize, feedforward, holonomic, par, tops):
    """Eq. 21 speeds, eq. 22 carts and the actions, as the end of ``act_batch``.

    ``tops`` (B, N): each robot's own eq. 21 maximum (``speed_mode="local"``, from numpy);
    (0, 0): the maximum over all robots.
    Returns ``action (B, N, 2) float32`` (clipped to [-1, 1], zero where not
    ``include``), the new carts (B, N, 3) and ``v_r`` (B, N) [m/s].
    """
    B, N = grad.shape[0], grad.shape[1]
    k1, k2, k3, v_max, gain, dt, v_limit, w_limit = (
        par[P.k1], par[P.k2], par[P.k3], par[P.v_max], par[P.saturation_gain], par[P.dt],
        par[P.v_limit], par[P.omega_limit])
    action = np.empty((B, N, 2), np.float32)
    new = np.empty((B, N, 3))
    v_r = np.empty((B, N))
    norm = np.empty(N)
    local = tops.shape[0] > 0
    for b in range(B):
        top = -np.inf
        nan = False
        for i in range(N):
            g0, g1 = grad[b, i, 0], grad[b, i, 1]
            norm[i] = math.sqrt(g0 * g0 + g1 * g1)
            r = norm[i] if include[i] else 0.0
            if math.isnan(r):
                nan = True  # np.max propagates NaN; v_r is then 0 (top > 0 is False)
            elif r > top:
                top = r
        if nan:
            top = np.nan
        for i in range(N):
            if local:
                top = tops[b, i]
            if normalize:
                v = (norm[i] / top if top > 0 else 0.0) * v_max
            else:
                v = gain * norm[i]
                if v > v_max:
                    v = v_max
            th_r = carts[b, i, 2] if v <= 0.0 else theta_r[b, i]  # no gradient: keep heading
            if not include[i]:
                v = 0.0
            v_r[b, i] = v
            prev = carts[b, i, 2]
            sr, cr = _sin_cos(th_r)
            cx = carts[b, i, 0] + v * cr * dt
            cy = carts[b, i, 1] + v * sr * dt
            new[b, i, 0] = cx
            new[b, i, 1] = cy
            new[b, i, 2] = th_r
            if holonomic:
                a0 = ((cx - pose[b, i, 0]) / dt) / v_limit
                a1 = ((cy - pose[b, i, 1]) / dt) / v_limit
            else:
                w_r = _wrap(th_r - prev) / dt if feedforward else 0.0
                th = pose[b, i, 2]
                s, c = _sin_cos(th)
                dx = cx - pose[b, i, 0]
                dy = cy - pose[b, i, 1]
                e1 = c * dx + s * dy
                e2 = -s * dx + c * dy
                e3 = _wrap(th_r - th)
                s3, c3 = _sin_cos(e3)
                a0 = (v * c3 + k1 * e1) / v_limit
                a1 = ((w_r + k2 * v * e2) + k3 * v * s3) / w_limit
            if not include[i]:
                a0 = 0.0
                a1 = 0.0
            # np.clip, NaN passing through
            a0 = -1.0 if a0 < -1.0 else (1.0 if a0 > 1.0 else a0)
            a1 = -1.0 if a1 < -1.0 else (1.0 if a1 > 1.0 else a1)
            action[b, i, 0] = a0
            action[b, i, 1] = a1
    return action, new, v_r


@njit(cache=_CACHE)
def _slot_agent(obs, at, others, b, i, m):
    """The agent index observed in slot m of robot i (the ``neighbours`` field, else all others)."""
    if at[A.neighbours] < 0:
        return others[i, m]
    return int(np.rint(np.float64(obs[b, i, at[A.neighbours] + m])))


@njit(cache=_CACHE)
def _slot_valid(obs, at, b, i, m):
    return at[A.valid] < 0 or np.float64(obs[b, i, at[A.valid] + m]) > 0.5


@njit(cache=_CACHE)
def displacement(obs, pts, at, coords, others, co, si, k_delta):
    """The weighted displacement shape term (B, N, 2), ``k_delta`` · ∇_{p_i} J_d =
    −k_delta Σ_j ((p_j − p_i) − R(θ_b)(c_j − c_i)) over the valid slots, with ``co``/``si``
    (B,) cos/sin of each env's θ_ref (numpy's), summed over the slots in order as
    ``PotentialFieldPolicy._displacement_gradient`` (numpy's ``sum(-2)``) does."""
    B, N = pts.shape[0], pts.shape[1]
    M = at[A.observed_agents]
    out = np.empty((B, N, 2))
    for b in range(B):
        c, s = co[b], si[b]
        for i in range(N):
            px, py = pts[b, i, 0], pts[b, i, 1]
            cx, cy = coords[i, 0], coords[i, 1]
            acc0 = acc1 = 0.0
            for m in range(M):
                e0 = e1 = 0.0
                if _slot_valid(obs, at, b, i, m):
                    j = _slot_agent(obs, at, others, b, i, m)
                    d0, d1 = coords[j, 0] - cx, coords[j, 1] - cy
                    e0 = (pts[b, j, 0] - px) - (c * d0 - s * d1)
                    e1 = (pts[b, j, 1] - py) - (s * d0 + c * d1)
                if m == 0:
                    acc0, acc1 = e0, e1
                else:
                    acc0 += e0
                    acc1 += e1
            out[b, i, 0] = k_delta * -acc0
            out[b, i, 1] = k_delta * -acc1
    return out


@njit(cache=_CACHE)
def local_tops(grad, obs, at, include, others):
    """(B, N) eq. 21's maximum of ‖g‖ over each robot and its valid observed neighbours
    (``PotentialFieldPolicy._local_tops``; robots not ``include``d count 0, NaN propagates)."""
    B, N = grad.shape[0], grad.shape[1]
    M = at[A.observed_agents]
    ref = np.empty(N)
    tops = np.empty((B, N))
    for b in range(B):
        for i in range(N):
            g0, g1 = grad[b, i, 0], grad[b, i, 1]
            ref[i] = math.sqrt(g0 * g0 + g1 * g1) if include[i] else 0.0
        for i in range(N):
            t = ref[i]
            nan = math.isnan(t)
            for m in range(M):
                v = ref[_slot_agent(obs, at, others, b, i, m)] if _slot_valid(obs, at, b, i, m) else 0.0
                if math.isnan(v):
                    nan = True
                elif v > t:
                    t = v
            tops[b, i] = np.nan if nan else t
    return tops


@njit(cache=_CACHE)
def layout_digest():
    """``kernel_layout.DIGEST`` as it was when this module was compiled (see ``check_compiled``)."""
    return _DIGEST
