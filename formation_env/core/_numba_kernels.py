"""numba kernels of the world's hot per-step maths (see :mod:`formation_env.core.accel`).

Each kernel does what a stretch of numpy code in :mod:`formation_env.core.world`
does, in the same floating-point order (sums of reductions follow numpy's
pairwise summation), one loop over (env, agent) instead of dozens of numpy
calls. Imported only when numba is installed and enabled.

The on-disk cache records the module's import name, so it is used only when
this module is imported as ``formation_env.core._numba_kernels`` (a copy of
the core loaded under another name compiles afresh instead of reading, or
overwriting, a cache that points at the package).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.experimental import structref
from numpy.lib.stride_tricks import as_strided

from . import _math as _m
from .kernel_layout import DIGEST as _DIGEST
from .kernel_layout import (
    OBSERVE,
    REWARD_CODES,
    ROBOT_MODELS,
    SENSE,
    SENSOR_NOISE,
    STEP_FLOATS,
    STEP_INTS,
)

# The slots of the packed arrays, by name (kernel_layout, the one table of them).
F, I, SEN, OBS, RC, MODEL = (STEP_FLOATS.at, STEP_INTS.at, SENSE.at, OBSERVE.at, REWARD_CODES.at,
                           ROBOT_MODELS.at)
NOISE = SENSOR_NOISE.at
_NOISE_COUNT = SENSOR_NOISE.size
_SENSE_COUNT = len(SENSE.fields)
_SENSE_DIMS = SENSE.dims

_CACHE = __name__ == "formation_env.core._numba_kernels"
_SMALL_TURN = 1e-6  # as in dynamics.py
_PI = math.pi
_TWO_PI = 2.0 * math.pi


@njit(cache=_CACHE, inline="always")
def _wrap(a):
    """numpy's ``wrap_angle`` (mod(a + π, 2π) − π, −π ↦ π), bit for bit.

    For 0 <= a + π < 2π the modulo returns its argument exactly (fmod of a
    smaller magnitude), so the division is skipped there: the common case.
    The baseline's kernels (``baselines/_numba_policy.py``) use this one too.
    """
    s = a + _PI
    if 0.0 <= s < _TWO_PI:
        w = s - _PI
    else:
        w = s % _TWO_PI - _PI  # numba's float % follows Python's (= numpy's) signs
    if w == -_PI:
        return _PI
    return w


wrap_angle = _wrap  # the public name (the baseline's kernels call it)


@njit(cache=_CACHE, inline="always")
def sin_cos(a):
    """(sin a, cos a) of :func:`formation_env.core._math.sin_cos`, bit for bit (a scalar)."""
    fn = np.floor(a * _m.INVPIO2 + 0.5)
    t = a - fn * _m.PIO2_1
    w = fn * _m.PIO2_2
    r = t - w
    w = fn * _m.PIO2_2T - ((t - r) - w)
    y0 = r - w
    y1 = (r - y0) - w
    z = y0 * y0
    v = z * y0
    rs = _m.S2 + z * (_m.S3 + z * (_m.S4 + z * (_m.S5 + z * _m.S6)))
    ks = y0 - ((z * (0.5 * y1 - v * rs) - y1) - v * _m.S1)
    rc = z * (_m.C1 + z * (_m.C2 + z * (_m.C3 + z * (_m.C4 + z * (_m.C5 + z * _m.C6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    kc = w + (((1.0 - w) - hz) + (z * rc - y0 * y1))
    q = fn - 4.0 * np.floor(fn * 0.25)
    if q == 0.0:
        return ks, kc
    if q == 1.0:
        return kc, -ks
    if q == 2.0:
        return -ks, -kc
    if q == 3.0:
        return -kc, ks
    return a - a, a - a  # a not finite: NaN, NaN


@njit(cache=_CACHE, inline="always")
def atan2(y, x):
    """:func:`formation_env.core._math.atan2`, bit for bit (scalars)."""
    ax, ay = abs(x), abs(y)
    swap = ay > ax
    num, den = (ax, ay) if swap else (ay, ax)
    a = num / (1.0 if den == 0.0 else den)
    mid = a >= 0.4375
    top = a >= 0.6875
    if top:
        u = (a - 1.0) / (a + 1.0)
    elif mid:
        u = (2.0 * a - 1.0) / (2.0 + a)
    else:
        u = a
    z = u * u
    w = z * z
    s1 = z * (_m.AT0 + w * (_m.AT2 + w * (_m.AT4 + w * (_m.AT6 + w * (_m.AT8 + w * _m.AT10)))))
    s2 = w * (_m.AT1 + w * (_m.AT3 + w * (_m.AT5 + w * (_m.AT7 + w * _m.AT9))))
    if top:
        r = _m.ATAN_ONE_HI - ((u * (s1 + s2) - _m.ATAN_ONE_LO) - u)
    elif mid:
        r = _m.ATAN_HALF_HI - ((u * (s1 + s2) - _m.ATAN_HALF_LO) - u)
    else:
        r = u - u * (s1 + s2)
    if swap:
        r = _m.PIO2_HI - (r - _m.PIO2_LO)
    if np.signbit(x):
        r = _m.PI_HI - (r - _m.PI_LO)
    return math.copysign(r, y)


@njit(cache=_CACHE, inline="always")
def _pairwise_leaf(a, lo, n):
    """numpy's pairwise summation of ``a[lo:lo+n]`` for n <= 128 (one block)."""
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    stop = n - (n % 8)
    while i < stop:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=_CACHE, inline="always")
def _reduce_sum(a, n):
    """``np.add.reduce`` of a contiguous ``a[:n]``: bit-identical up to n = 128.

    Longer sums add 128-element blocks left to right where numpy splits them
    recursively (numba cannot cache a recursive function): the same value to
    round-off.
    """
    if n <= 128:
        return _pairwise_leaf(a, 0, n)
    res = 0.0
    lo = 0
    while lo < n:
        m = min(128, n - lo)
        res += _pairwise_leaf(a, lo, m)
        lo += m
    return res


@njit(cache=_CACHE)
def unicycle_substep(pose, a, v_limit, omega_limit, dt, offset, frozen, v_noise, w_noise,
                     actuator_noise, command, lo, hi, outside):
    """One integration step of every unicycle, in place in ``pose``; writes ``command`` and,
    per env, whether a robot is outside the arena ``lo``..``hi`` (2,) [m] into ``outside``.

    ``a`` (B, N, 2) already clipped; ``v_noise``/``w_noise`` (B, N) standard normals
    (ignored when ``actuator_noise`` is 0); ``frozen`` (B, N) robots get (0, 0).
    """
    B, N = pose.shape[0], pose.shape[1]
    noisy = actuator_noise > 0.0
    for b in range(B):
        outside[b] = False
        for i in range(N):
            v = a[b, i, 0] * v_limit
            w = a[b, i, 1] * omega_limit
            if noisy:
                v = v * (1.0 + actuator_noise * v_noise[b, i])
                w = w * (1.0 + actuator_noise * w_noise[b, i])
            if frozen[b, i]:
                v = 0.0
                w = 0.0
            x, y, th = pose[b, i, 0], pose[b, i, 1], pose[b, i, 2]
            s0, c0 = sin_cos(th)
            ax = x - offset * c0
            ay = y - offset * s0
            dth = w * dt
            th1 = th + dth
            s1, c1 = sin_cos(th1)
            if abs(dth) < _SMALL_TURN:
                fx = c0 - 0.5 * dth * s0
                fy = s0 + 0.5 * dth * c0
            else:
                fx = (s1 - s0) / dth
                fy = (c0 - c1) / dth
            ax = ax + v * dt * fx
            ay = ay + v * dt * fy
            x1 = ax + offset * c1
            y1 = ay + offset * s1
            pose[b, i, 0] = x1
            pose[b, i, 1] = y1
            pose[b, i, 2] = _wrap(th1)
            command[b, i, 0] = v
            command[b, i, 1] = w
            if x1 < lo[0] or y1 < lo[1] or x1 > hi[0] or y1 > hi[1]:
                outside[b] = True


@njit(cache=_CACHE)
def sense(pose, nbr, desired, parts, part_mask, active, use_obstacles, robot_radius, near, degree):
    """Offsets to the observed agents, distances, nearest obstacle points, hits, formation error.

    | arg | shape |
    |---|---|
    | pose | (B, N, 3) |
    | nbr | (1 or B, N, M) indices of the observed agents |
    | desired | (1 or B, N, M) their δ_ij |
    | parts, part_mask, active | (B, O, S, 5), (B, O, S), (B, O) |
    | near | (1 or B, N, K): contacts are counted among these agents; K = 0: among ``nbr`` |
    | degree | (N,) the divisor of each agent's formation error (a graph's degrees); (0,): M |

    Returns ``others (B,N,M,2), dist (B,N,M), nearest (B,N,O',2), obstacle_dist (B,N,O'),
    obstacle_hits (B,N), agent_hits (B,N), clearance (B,N), formation_error (B,N)`` with
    O' = O if ``use_obstacles`` else 0 (:func:`sense_into` writing fresh arrays).
    """
    B, N = pose.shape[0], pose.shape[1]
    M = nbr.shape[2]
    O = parts.shape[1] if use_obstacles else 0
    others = np.empty((B, N, M, 2))
    dist = np.empty((B, N, M))
    nearest = np.empty((B, N, O, 2))
    od = np.empty((B, N, O))
    ohits = np.empty((B, N), np.int64)
    ahits = np.empty((B, N), np.int64)
    clearance = np.empty((B, N))
    ferr = np.empty((B, N))
    sense_into(pose, nbr, desired, parts, part_mask, active, robot_radius, near, degree,
               others, dist, nearest, od, ohits, ahits, clearance, ferr)
    return others, dist, nearest, od, ohits, ahits, clearance, ferr


@njit(cache=_CACHE, inline="always")  # see fused_step
def sense_into(pose, nbr, desired, parts, part_mask, active, robot_radius, near, degree,
               others, dist, nearest, od, ohits, ahits, clearance, ferr):
    """:func:`sense` into given arrays (the obstacles counted are ``od.shape[2]``)."""
    B, N = pose.shape[0], pose.shape[1]
    M = nbr.shape[2]
    O = od.shape[2]
    S = parts.shape[2]
    err = np.empty(max(M, 1))
    two_r = 2.0 * robot_radius
    bn = nbr.shape[0] > 1
    bd = desired.shape[0] > 1
    K = near.shape[2]
    bk = near.shape[0] > 1
    per_degree = degree.shape[0] > 0
    for b in range(B):
        nb = b if bn else 0
        db = b if bd else 0
        kb = b if bk else 0
        for i in range(N):
            px, py = pose[b, i, 0], pose[b, i, 1]
            hits = 0
            for m in range(K):
                j = near[kb, i, m]
                dx = pose[b, j, 0] - px
                dy = pose[b, j, 1] - py
                if math.sqrt(dx * dx + dy * dy) < two_r:
                    hits += 1
            for m in range(M):
                j = nbr[nb, i, m]
                dx = pose[b, j, 0] - px
                dy = pose[b, j, 1] - py
                others[b, i, m, 0] = dx
                others[b, i, m, 1] = dy
                r = math.sqrt(dx * dx + dy * dy)
                dist[b, i, m] = r
                if K == 0 and r < two_r:
                    hits += 1
                err[m] = abs(r - desired[db, i, m])
            ahits[b, i] = hits
            if per_degree:
                ferr[b, i] = _reduce_sum(err, M) / degree[i]
            else:
                ferr[b, i] = _reduce_sum(err, M) / M if M > 0 else np.nan
            clear = np.inf
            oh = 0
            for o in range(O):
                best = 0
                bdist = np.inf
                bqx = bqy = bpx = bpy = br = bdax = 0.0
                for s in range(S):
                    ax, ay = parts[b, o, s, 0], parts[b, o, s, 1]
                    abx, aby = parts[b, o, s, 2] - ax, parts[b, o, s, 3] - ay
                    rad = parts[b, o, s, 4]
                    apx, apy = px - ax, py - ay
                    ab2 = abx * abx + aby * aby
                    t = (apx * abx + apy * aby) / (ab2 if ab2 > 0 else 1.0)
                    if t < 0.0:
                        t = 0.0
                    elif t > 1.0:
                        t = 1.0
                    qx, qy = ax + t * abx, ay + t * aby
                    pqx, pqy = px - qx, py - qy
                    dax = math.sqrt(pqx * pqx + pqy * pqy)
                    d = dax - rad if part_mask[b, o, s] else np.inf
                    if s == 0 or d < bdist:
                        best = s
                        bdist, bqx, bqy, bpx, bpy, br, bdax = d, qx, qy, pqx, pqy, rad, dax
                _ = best
                den = bdax if bdax > 0 else 1.0
                nearest[b, i, o, 0] = bqx + br * (bpx / den)
                nearest[b, i, o, 1] = bqy + br * (bpy / den)
                d = bdist if active[b, o] else np.inf
                od[b, i, o] = d
                if d < robot_radius:
                    oh += 1
                if d < clear:
                    clear = d
            ohits[b, i] = oh
            clearance[b, i] = clear


@njit(cache=_CACHE)
def holonomic_substep(pose, a, v_limit, dt, frozen, z, actuator_noise, command, lo, hi, outside):
    """One integration step of every material point (``dynamics.Holonomic.advance``), in
    place in ``pose``.

    ``a`` (B, N, 2) already clipped; ``z`` (B, N, 2) standard normals (ignored when
    ``actuator_noise`` is 0). Writes ``command`` and, per env, whether a robot is outside
    the arena into ``outside``.
    """
    B, N = pose.shape[0], pose.shape[1]
    noisy = actuator_noise > 0.0
    for b in range(B):
        outside[b] = False
        for i in range(N):
            vx = a[b, i, 0] * v_limit
            vy = a[b, i, 1] * v_limit
            speed = np.sqrt(vx * vx + vy * vy)
            if speed > v_limit:
                f = v_limit / speed
                vx = vx * f
                vy = vy * f
            if noisy:
                vx = vx * (1.0 + actuator_noise * z[b, i, 0])
                vy = vy * (1.0 + actuator_noise * z[b, i, 1])
            if frozen[b, i]:
                vx = 0.0
                vy = 0.0
            x1 = pose[b, i, 0] + vx * dt
            y1 = pose[b, i, 1] + vy * dt
            pose[b, i, 0] = x1
            pose[b, i, 1] = y1
            command[b, i, 0] = vx
            command[b, i, 1] = vy
            if x1 < lo[0] or y1 < lo[1] or x1 > hi[0] or y1 > hi[1]:
                outside[b] = True




@njit(cache=_CACHE, inline="always")  # see fused_step
def advance(pose, action, command, steps, cycles, fail_step, anchored, fc, ic, noise, arena,
            goal_table, a, goal):
    """Clip the actions, integrate ``substeps`` steps of the robot model, advance the counters.

    Returns ``ok, outside``, writes the clipped actions into ``a`` (B, N, 2), the goal
    into ``goal`` (B, 2) and the new poses into ``pose``; ``ok`` is
    False (and nothing is changed) when an action is NaN or infinite. ``noise`` (substeps, ...) holds the actuator
    draws of every integration step (the model's ``noise_shape``). The goal is the
    table's row at the new step, or with ``ic[I.goal_given]`` row b for env b.
    """
    B, N = pose.shape[0], pose.shape[1]
    outside = np.zeros(B, np.bool_)
    for b in range(B):
        for i in range(N):
            for k in range(2):
                v = action[b, i, k]
                if not math.isfinite(v):
                    return False, outside
                if v < -1.0:
                    v = -1.0
                elif v > 1.0:
                    v = 1.0
                a[b, i, k] = v
    substeps, model, any_anchored = ic[I.substeps], ic[I.model], ic[I.anchored] != 0
    act_noise = fc[F.actuator_noise]
    frozen = np.empty((B, N), np.bool_)
    zero = np.zeros((B, N) if model == MODEL.unicycle else (0, 0))  # noise-free draws of the model
    zero2 = np.zeros((B, N, 2) if model != MODEL.unicycle else (0, 0, 0))
    lo, hi = arena[0], arena[1]
    for s in range(substeps):
        for b in range(B):
            for i in range(N):
                frozen[b, i] = fail_step[b, i] <= steps[b] or (any_anchored and anchored[i])
        if model == MODEL.unicycle:
            if act_noise > 0.0:
                unicycle_substep(pose, a, fc[F.v_limit], fc[F.omega_limit], fc[F.dt], fc[F.offset],
                                 frozen, noise[s, 0], noise[s, 1], act_noise, command, lo, hi,
                                 outside)
            else:
                unicycle_substep(pose, a, fc[F.v_limit], fc[F.omega_limit], fc[F.dt], fc[F.offset],
                                 frozen, zero, zero, 0.0, command, lo, hi, outside)
        else:
            if act_noise > 0.0:
                holonomic_substep(pose, a, fc[F.v_limit], fc[F.dt], frozen, noise[s], act_noise,
                                  command, lo, hi, outside)
            else:
                holonomic_substep(pose, a, fc[F.v_limit], fc[F.dt], frozen, zero2, 0.0, command,
                                  lo, hi, outside)
        for b in range(B):
            steps[b] += 1
    last = goal_table.shape[0] - 1
    given = ic[I.goal_given] != 0
    for b in range(B):
        cycles[b] += 1
        k = b if given else min(steps[b], last)
        goal[b, 0] = goal_table[k, 0]
        goal[b, 1] = goal_table[k, 1]
    return True, outside


@njit(cache=_CACHE, inline="always")  # see fused_step
def rewards_into(rec, pose, a, ferr, ahits, ohits, goal, has_goal, weights, codes, pre, theta_ref,
                 alpha):
    """Write the reward table ``rec`` (1 + T, B, N): their sum at 0, then the weighted
    terms in table order.

    ``codes[t]`` names what term t is (``rewards.REWARD_TERMS[t].kernel``), computed here
    as the numpy reference does (the codes of ``kernel_layout.REWARD_CODES``): formation,
    tracking, collision, effort, and orientation from θ_ref and ``alpha`` (N,) α_i1
    (``_math.atan2``); −1: the already weighted values ``pre[t]`` (B, N), computed on numpy.
    """
    B, N = pose.shape[0], pose.shape[1]
    T = codes.shape[0]
    for b in range(B):
        lx, ly = pose[b, 0, 0], pose[b, 0, 1]
        for i in range(N):
            acc = 0.0
            for t in range(T):
                c = codes[t]
                w = weights[t]
                if c == RC.formation:
                    v = w * -ferr[b, i]
                elif c == RC.tracking:
                    r = 0.0
                    if has_goal and i == 0:
                        dx, dy = lx - goal[b, 0], ly - goal[b, 1]
                        r = -math.sqrt(dx * dx + dy * dy)
                    v = w * r
                elif c == RC.collision:
                    v = w * -float(ahits[b, i] + ohits[b, i])
                elif c == RC.effort:
                    a0, a1 = a[b, i, 0], a[b, i, 1]
                    v = w * -(a0 * a0 + a1 * a1)
                elif c == RC.orientation:
                    r = 0.0
                    if i > 0:
                        th = atan2(ly - pose[b, i, 1], lx - pose[b, i, 0])
                        r = -abs(_wrap((theta_ref + alpha[i]) - th))
                    v = w * r
                else:
                    v = pre[t, b, i]
                rec[1 + t, b, i] = v
                acc = v if t == 0 else acc + v
            rec[0, b, i] = acc


@njit(cache=_CACHE, inline="always")  # see fused_step
def observe(obs, template, pose, command, others, nbr, desired, goal, has_goal, tsec, nearest, od,
            slots, sensing_range, bounds, at, noise, sigma, drop, nearby):
    """Fill the float32 observations ``obs`` (B, N, D) like ``observation.numpy_observe``.

    ``at`` holds the start index of the fields of ``kernel_layout.OBSERVE`` (−1 when
    absent; ``neighbours`` is absent in the full mode, where the template holds δ_ij). With ``sigma`` > 0, ``noise`` holds the
    standard normals of the noisy fields, drawn field after field over the whole batch:
    position (B, N, 2), others (B, N, 2M), leader (B, N, 2), goal (B, N, 2), obstacles
    (B, N, K, 2). ``drop`` (B, N, M) bool, or (0, 0, 0): the slots whose observation
    dropped out (``others`` (0, 0) after the noise, ``valid`` set to 0).
    ``velocities``: the observed robots' velocities relative to the agent's.
    ``nearby`` (B, N, L) int64: the L nearest other robots, whose offsets go to the ``nearby``
    field and (when present) relative velocities to ``nearby_velocities``; (0, 0, 0) without them.
    Each row is assembled in float64, rounded to float32 and clipped to the (float32)
    ``bounds`` (2, D): numpy's order.
    """
    B, N, D = obs.shape
    M = others.shape[2]
    O = od.shape[2]
    kk = min(slots, O)
    used = np.zeros(max(O, 1), np.bool_)
    row = np.empty(D)
    a_pos, a_head, a_cmd, a_oth, a_lead, a_des, a_ids, a_obs, a_goal, a_time = (
        at[OBS.position], at[OBS.heading], at[OBS.command], at[OBS.others], at[OBS.leader],
        at[OBS.desired_distances], at[OBS.neighbours], at[OBS.obstacles], at[OBS.goal], at[OBS.time])
    a_valid, a_vel, a_near, a_nvel = (at[OBS.valid], at[OBS.velocities], at[OBS.nearby],
                                      at[OBS.nearby_velocities])
    L = nearby.shape[2] if a_near >= 0 else 0
    dropping = drop.shape[0] > 0
    write_neighbours = a_ids >= 0
    noisy = sigma > 0.0
    BN = B * N
    z_pos = z_oth = z_lead = z_goal = z_obs = 0
    if noisy:  # where each field's normals start: the fields' sizes summed in SENSOR_NOISE order
        size = np.empty(_NOISE_COUNT, np.int64)
        size[NOISE.position], size[NOISE.others], size[NOISE.leader] = 2 * BN, 2 * M * BN, 2 * BN
        size[NOISE.goal], size[NOISE.obstacles] = 2 * BN, 2 * slots * BN
        start = np.zeros(_NOISE_COUNT, np.int64)
        for k in range(1, _NOISE_COUNT):
            start[k] = start[k - 1] + size[k - 1]
        z_pos, z_oth, z_lead = start[NOISE.position], start[NOISE.others], start[NOISE.leader]
        z_goal, z_obs = start[NOISE.goal], start[NOISE.obstacles]
    bd = desired.shape[0] > 1
    bn = nbr.shape[0] > 1
    for b in range(B):
        db = b if bd else 0
        nb = b if bn else 0
        for i in range(N):
            q = b * N + i
            for k in range(D):
                row[k] = template[i, k]
            px, py = pose[b, i, 0], pose[b, i, 1]
            if noisy:
                row[a_pos] = px + sigma * noise[z_pos + 2 * q]
                row[a_pos + 1] = py + sigma * noise[z_pos + 2 * q + 1]
            else:
                row[a_pos] = px
                row[a_pos + 1] = py
            th = pose[b, i, 2]
            sth, cth = sin_cos(th)
            row[a_head] = cth
            row[a_head + 1] = sth
            row[a_cmd] = command[b, i, 0]
            row[a_cmd + 1] = command[b, i, 1]
            for m in range(M):
                if noisy:
                    row[a_oth + 2 * m] = others[b, i, m, 0] + sigma * noise[z_oth + 2 * M * q + 2 * m]
                    row[a_oth + 2 * m + 1] = (others[b, i, m, 1]
                                              + sigma * noise[z_oth + 2 * M * q + 2 * m + 1])
                else:
                    row[a_oth + 2 * m] = others[b, i, m, 0]
                    row[a_oth + 2 * m + 1] = others[b, i, m, 1]
                if a_vel >= 0:  # v_j − v_i, v = command v · (cos θ, sin θ)
                    j = nbr[nb, i, m]
                    vi, vj = command[b, i, 0], command[b, j, 0]
                    sj, cj = sin_cos(pose[b, j, 2])
                    row[a_vel + 2 * m] = vj * cj - vi * cth
                    row[a_vel + 2 * m + 1] = vj * sj - vi * sth
                if dropping and drop[b, i, m]:
                    row[a_oth + 2 * m] = 0.0
                    row[a_oth + 2 * m + 1] = 0.0
                    row[a_valid + m] = 0.0
                    if a_vel >= 0:
                        row[a_vel + 2 * m] = 0.0
                        row[a_vel + 2 * m + 1] = 0.0
            for m in range(L):
                j = nearby[b, i, m]
                row[a_near + 2 * m] = pose[b, j, 0] - px
                row[a_near + 2 * m + 1] = pose[b, j, 1] - py
                if a_nvel >= 0:
                    vi, vj = command[b, i, 0], command[b, j, 0]
                    sj, cj = sin_cos(pose[b, j, 2])
                    row[a_nvel + 2 * m] = vj * cj - vi * cth
                    row[a_nvel + 2 * m + 1] = vj * sj - vi * sth
            lx = pose[b, 0, 0] - px
            ly = pose[b, 0, 1] - py
            if noisy:
                lx = lx + sigma * noise[z_lead + 2 * q]
                ly = ly + sigma * noise[z_lead + 2 * q + 1]
            row[a_lead] = lx
            row[a_lead + 1] = ly
            if write_neighbours:
                for m in range(M):
                    row[a_des + m] = desired[db, i, m]
                    row[a_ids + m] = float(nbr[nb, i, m])
            if kk > 0:
                for o in range(O):
                    used[o] = False
                for k in range(kk):
                    best = -1
                    for o in range(O):  # a stable selection: ties go to the lower index
                        if not used[o] and (best < 0 or od[b, i, o] < od[b, i, best]):
                            best = o
                    used[best] = True
                    c = a_obs + 3 * k
                    if od[b, i, best] < sensing_range:
                        ox = nearest[b, i, best, 0] - px
                        oy = nearest[b, i, best, 1] - py
                        if noisy:
                            ox = ox + sigma * noise[z_obs + 2 * slots * q + 2 * k] * 1.0
                            oy = oy + sigma * noise[z_obs + 2 * slots * q + 2 * k + 1] * 1.0
                        row[c] = ox
                        row[c + 1] = oy
                        row[c + 2] = 1.0
                    else:
                        row[c] = 0.0
                        row[c + 1] = 0.0
                        row[c + 2] = 0.0
            if has_goal:
                gx = goal[b, 0] - px
                gy = goal[b, 1] - py
                if noisy:
                    gx = gx + sigma * noise[z_goal + 2 * q]
                    gy = gy + sigma * noise[z_goal + 2 * q + 1]
                row[a_goal] = gx
                row[a_goal + 1] = gy
            row[a_time] = tsec[b]
            for k in range(D):
                v = np.float32(row[k])
                if v < bounds[0, k]:
                    v = bounds[0, k]
                if v > bounds[1, k]:
                    v = bounds[1, k]
                obs[b, i, k] = v
    return obs


@njit(cache=_CACHE)
def _grid(x, n, h, G, x0, y0, cell, start, members, fill):
    """Bucket the points ``x`` (n, 2) into a G × G grid of cells ``h`` wide from (x0, y0):
    ``members[start[c]:start[c + 1]]`` are the points of cell c (``fill``: a buffer as long as
    ``start``, so that a call allocates nothing)."""
    start[:G * G + 1] = 0
    for i in range(n):
        cx = min(int((x[i, 0] - x0) / h), G - 1)
        cy = min(int((x[i, 1] - y0) / h), G - 1)
        cell[i] = cy * G + cx
        start[cell[i] + 1] += 1
    for c in range(G * G):
        start[c + 1] += start[c]
    fill[:G * G] = start[:G * G]
    for i in range(n):
        members[fill[cell[i]]] = i
        fill[cell[i]] += 1


@njit(cache=_CACHE)
def _extent(x, n):
    x0, y0 = x[0, 0], x[0, 1]
    x1, y1 = x0, y0
    for i in range(n):
        x0, x1 = min(x0, x[i, 0]), max(x1, x[i, 0])
        y0, y1 = min(y0, x[i, 1]), max(y1, x[i, 1])
    return x0, y0, max(x1 - x0, y1 - y0)


@njit(cache=_CACHE)
def _block(c, G, start, members, out):
    """The points of grid cell ``c`` and its (up to) 8 adjacent cells (:func:`_grid`) into
    ``out``; returns how many."""
    cx, cy = c % G, c // G
    n = 0
    for gy in range(max(cy - 1, 0), min(cy + 2, G)):
        for gx in range(max(cx - 1, 0), min(cx + 2, G)):
            g = gy * G + gx
            for q in range(start[g], start[g + 1]):
                out[n] = members[q]
                n += 1
    return n


@njit(cache=_CACHE)
def _closest_over_cells(x, N, x0, y0, span, h, G0, cell, start, members, near, fill):
    """The smallest ‖x_i − x_j‖ over the pairs in adjacent cells of a grid of cells ``h`` wide
    (at most G0 × G0 of them): exact when under ``h`` (a closer pair is in adjacent cells),
    else coarser grids (cells twice as wide) until it is, all pairs at one cell."""
    while True:
        G = max(1, min(int(span / h), G0)) if span > 0 else 1
        h = max(h, span / G) if span > 0 else 1.0
        _grid(x, N, h, G, x0, y0, cell, start, members, fill)
        best = np.inf
        for i in range(N):
            for q in range(_block(cell[i], G, start, members, near)):
                j = near[q]
                if j > i:
                    dx = x[i, 0] - x[j, 0]
                    dy = x[i, 1] - x[j, 1]
                    d = math.sqrt(dx * dx + dy * dy)
                    if d < best:
                        best = d
        if best < h * (1.0 - 1e-9) or G <= 2:  # G ≤ 2: every pair is in adjacent cells
            return best
        h = 2.0 * h


@njit(cache=_CACHE)
def pair_summary(p, two_r, count):
    """(onsets, closest (T,)) of a trajectory ``p`` (T, N ≥ 2, 2): the onsets of overlap
    (‖p_i − p_j‖ < ``two_r``) like ``metrics.contact_onsets`` when ``count`` (else 0) and the
    smallest ‖p_i − p_j‖ of each state like ``metrics.min_interagent_distance``, from one
    grid per state of up to 9·N cells (at least ``two_r`` wide), searched over
    each point's own and 8 adjacent cells: each state's touching pairs i < j as sorted codes
    i·N + j, the codes not among the previous state's counted; the smallest distance exact
    when under the cell width, else from coarser grids (:func:`_closest_over_cells`)."""
    T, N = p.shape[0], p.shape[1]
    G0 = max(1, int(3.0 * math.sqrt(N)))  # 9 cells per point: few points per block in a pile
    cell = np.empty(N, np.int64)
    members = np.empty(N, np.int64)
    near = np.empty(N, np.int64)  # the points of a 3 × 3 block of cells
    start = np.empty(G0 * G0 + 1, np.int64)
    fill = np.empty(G0 * G0 + 1, np.int64)
    prev = np.empty(0, np.int64)
    codes = np.empty(4 * N + 16, np.int64)
    closest = np.empty(T)
    onsets = 0
    for t in range(T):
        x = p[t]
        x0, y0, span = _extent(x, N)
        h = max(two_r * (1.0 + 1e-9), span / G0)
        G = max(1, min(G0, int(span / h))) if span > 0 else 1
        h = max(h, span / G) if span > 0 else 1.0
        _grid(x, N, h, G, x0, y0, cell, start, members, fill)
        n = 0
        best = np.inf
        for i in range(N):  # _block's loops inline, as in overlap_counts (its copy cost this kernel ~40 %)
            xi, yi = x[i, 0], x[i, 1]
            cx, cy = cell[i] % G, cell[i] // G
            for gy in range(max(cy - 1, 0), min(cy + 2, G)):
                for gx in range(max(cx - 1, 0), min(cx + 2, G)):
                    g = gy * G + gx
                    for q in range(start[g], start[g + 1]):
                        j = members[q]
                        if j > i:
                            dx = xi - x[j, 0]
                            dy = yi - x[j, 1]
                            d = math.sqrt(dx * dx + dy * dy)
                            if d < best:
                                best = d
                            if count and d < two_r:
                                if n == codes.shape[0]:
                                    bigger = np.empty(2 * n, np.int64)
                                    bigger[:n] = codes
                                    codes = bigger
                                codes[n] = i * N + j
                                n += 1
        if not (best < h * (1.0 - 1e-9) or G <= 2):  # a pair farther apart than a cell may be nearer
            best = _closest_over_cells(x, N, x0, y0, span, 2.0 * h, G0, cell, start, members, near, fill)
        closest[t] = best
        if count:
            now = np.sort(codes[:n])
            a = 0
            for c in now:
                while a < prev.shape[0] and prev[a] < c:
                    a += 1
                if a == prev.shape[0] or prev[a] != c:
                    onsets += 1
            prev = now
    return onsets, closest


@njit(cache=_CACHE)
def overlap_counts(pose, two_r, cap, ahits):
    """``ahits[b, i]`` = min(cap, the robots j ≠ i with ‖p_j − p_i‖ < ``two_r``): the robots
    robot i overlaps among its ``cap`` nearest, without finding the nearest.

    The same count as looking among the ``cap`` nearest (:func:`nearest_neighbours`): the
    distance is a non-decreasing function of the squared distance the nearest are ranked
    by, so every overlapping robot ranks before every other one, and the ``cap`` nearest hold
    min(cap, all overlapping) of them. A uniform grid of cells at least ``two_r`` wide
    (at most about 4 per robot) is searched over each robot's own and 8 adjacent cells.
    """
    B, N = pose.shape[0], pose.shape[1]
    G0 = max(1, int(2.0 * math.sqrt(N)))
    cell = np.empty(N, np.int64)
    members = np.empty(N, np.int64)
    start = np.empty(G0 * G0 + 1, np.int64)
    fill = np.empty(G0 * G0 + 1, np.int64)
    for b in range(B):
        x0, y0, span = _extent(pose[b], N)
        # Cells a hair wider than 2r: a touching pair's cells are adjacent despite rounding.
        G = max(1, min(G0, int(span / (two_r * (1.0 + 1e-9))))) if two_r > 0 else 1
        h = span / G if span > 0 else 1.0
        _grid(pose[b], N, h, G, x0, y0, cell, start, members, fill)
        for i in range(N):  # _block's loops inline: its copy costs this per-step kernel ~20 %
            xi, yi = pose[b, i, 0], pose[b, i, 1]
            cx, cy = cell[i] % G, cell[i] // G
            hits = 0
            for gy in range(max(cy - 1, 0), min(cy + 2, G)):
                for gx in range(max(cx - 1, 0), min(cx + 2, G)):
                    g = gy * G + gx
                    for q in range(start[g], start[g + 1]):
                        j = members[q]
                        if j != i:
                            dx = pose[b, j, 0] - xi
                            dy = pose[b, j, 1] - yi
                            if math.sqrt(dx * dx + dy * dy) < two_r:
                                hits += 1
            ahits[b, i] = min(hits, cap)


@njit(cache=_CACHE)
def nearest_neighbours(pose, k, coords):
    """Each agent's k nearest other agents, ordered by (squared distance, index), and their δ_ij.

    A uniform grid of about one robot per cell (coordinates stored in cell order)
    is searched ring by ring around each robot, keeping a sorted list of the k best,
    until no unseen cell can hold a nearer one. Returns ``nbr (B, N, k)`` int64 and
    ``desired (B, N, k)``, δ_ij recomputed from the formation's ``coords`` (N, 2) as
    ``Formation.distances`` computes them (reading the (N, N) matrix at random would
    miss the cache for every neighbour at large N).
    """
    B, N = pose.shape[0], pose.shape[1]
    nbr = np.empty((B, N, k), np.int64)
    desired = np.empty((B, N, k))
    nearest_neighbours_into(pose, k, coords, nbr, desired)
    return nbr, desired


@njit(cache=_CACHE)
def nearest_neighbours_into(pose, k, coords, nbr, desired):
    """:func:`nearest_neighbours` into given ``nbr`` (B, N, k) and ``desired`` (B, N, k)."""
    B, N = pose.shape[0], pose.shape[1]
    G = max(1, int(math.sqrt(N)))
    cell = np.empty(N, np.int64)
    start = np.empty(G * G + 1, np.int64)
    members = np.empty(N, np.int64)
    xs = np.empty(N)
    ys = np.empty(N)
    bd = np.empty(k)
    bi = np.empty(k, np.int64)
    for b in range(B):
        x0, y0 = pose[b, 0, 0], pose[b, 0, 1]
        x1, y1 = x0, y0
        for i in range(N):
            x, y = pose[b, i, 0], pose[b, i, 1]
            x0, x1, y0, y1 = min(x0, x), max(x1, x), min(y0, y), max(y1, y)
        span = max(x1 - x0, y1 - y0)
        h = span / G if span > 0 else 1.0
        start[:] = 0
        for i in range(N):
            cx = min(int((pose[b, i, 0] - x0) / h), G - 1)
            cy = min(int((pose[b, i, 1] - y0) / h), G - 1)
            cell[i] = cy * G + cx
            start[cell[i] + 1] += 1
        for c in range(G * G):
            start[c + 1] += start[c]
        fill = start[:-1].copy()
        for i in range(N):
            q = fill[cell[i]]
            members[q] = i
            xs[q] = pose[b, i, 0]
            ys[q] = pose[b, i, 1]
            fill[cell[i]] += 1
        for i in range(N):
            xi, yi = pose[b, i, 0], pose[b, i, 1]
            cx, cy = cell[i] % G, cell[i] // G
            found = 0
            for m in range(k):
                bd[m] = np.inf
                bi[m] = N
            worst_d, worst_j = np.inf, N  # bd[k - 1], bi[k - 1]
            r = 0
            while True:
                for gy in range(cy - r, cy + r + 1):
                    if gy < 0 or gy >= G:
                        continue
                    step = 1 if (gy == cy - r or gy == cy + r) else 2 * r
                    gx = cx - r
                    while gx <= cx + r:
                        if 0 <= gx < G:
                            g = gy * G + gx
                            for q in range(start[g], start[g + 1]):
                                dx = xs[q] - xi
                                dy = ys[q] - yi
                                d2 = dx * dx + dy * dy
                                if d2 > worst_d:
                                    continue
                                j = members[q]
                                if j == i or (d2 == worst_d and j > worst_j):
                                    continue
                                m = k - 1  # insertion into the sorted best list
                                while m > 0 and (d2 < bd[m - 1] or (d2 == bd[m - 1] and j < bi[m - 1])):
                                    bd[m] = bd[m - 1]
                                    bi[m] = bi[m - 1]
                                    m -= 1
                                bd[m] = d2
                                bi[m] = j
                                worst_d, worst_j = bd[k - 1], bi[k - 1]
                                found += 1
                        gx += step
                # Cells beyond ring r are at least r·h away from robot i (less a hair for
                # the rounding of the cell index).
                reach = max(r - 1e-6, 0.0) * h
                if (found >= k and worst_d < reach * reach) or r > G:
                    break
                r += 1
            for m in range(k):
                nbr[b, i, m] = bi[m]
                j = bi[m]
                dx = coords[i, 0] - coords[j, 0]
                dy = coords[i, 1] - coords[j, 1]
                desired[b, i, m] = math.sqrt(dx * dx + dy * dy)


@njit(cache=_CACHE, inline="always")  # see fused_step
def _sense_fits(ends, B, N, M, O):
    """Whether the SENSE fields, ending at ``ends`` in the buffer, have their dims' sizes."""
    lo = 0
    for f in range(_SENSE_COUNT):
        n = 1
        for d in range(4):
            c = _SENSE_DIMS[f, d]
            n *= B if c == -1 else (N if c == -2 else (M if c == -3 else (O if c == -4 else c)))
        if ends[f] - lo != n:
            return False
        lo = ends[f]
    return True


@njit(cache=_CACHE, inline="always")  # see fused_step
def _field(fbuf, ends, k):
    """The flat part of ``fbuf`` that holds SENSE field ``k``."""
    return fbuf[ends[k - 1] if k > 0 else 0:ends[k]]


@njit(cache=_CACHE)
def fused_step(pose, action, command, steps, cycles, fail_step, noise, goal_table, parts, part_mask,
               appear_step, obs_noise, obs_drop, codes, flags, rec, hits, fbuf, ibuf, obs, anchored,
               fc, ic, arena, nbr, desired, coords, weights, pre, alpha, obs_tb, near, degree):
    """A whole step in one call: :func:`advance`, the neighbour search (``ic[I.neighbours]``
    = k > 0), :func:`sense`, :func:`rewards_into` and, with ``ic[I.observe]``, :func:`observe`
    (with the sensor noise's standard normals ``obs_noise`` and the dropouts ``obs_drop``)
    — the same arithmetic as calling them one after the other. With a formation graph
    (``ic[I.graph]``) ``nbr``/``desired`` stay the graph's slots, and with k > 0 the contacts
    among the k nearest come from :func:`overlap_counts` (the same counts, no search).

    With ``codes`` of length 0 the rewards and the observation are skipped (the caller
    computes numpy terms first and finishes with :func:`finish`).
    Writes the new poses into ``pose`` and the step's outputs into the arrays the caller
    allocated (``StepPlan.out_shapes``: fresh ones each step, so a step's results stay valid
    after the next); returns ``ok``, False when an action was NaN or infinite (then nothing
    changed and the outputs are not written):

    | output | shape | |
    |---|---|---|
    | flags | (3, B) bool | left the arena, terminated, truncated |
    | rec | (1 + T, B, N) | reward sum, then the weighted terms (:func:`rewards_into`) |
    | hits | (2, B, N) int64 | agent_hits, obstacle_hits |
    | fbuf, ibuf | flat float64, int64 | the rest of the sensing (``plan.sense_buffer``; its starts in ``ic[I.sense_ends:]``) |
    | obs | (B, N, D) float32 | the next observation (written only with ``codes``) |

    The stages it calls are inlined (numba's ``inline="always"``): a call of a compiled
    function with a dozen array arguments costs about 0.2 µs, and inlining them took a
    fifth off this kernel's time at 6 robots (bit-identical; 1 s more to compile).

    Outputs passed in, not returned: an array handed back to Python costs about as much
    as the arithmetic of a small step, one allocated by the caller a fifth of that. The
    arguments from ``anchored`` on are the world's constants (``StepPlan.consts``, one
    tuple); those before change between steps. Each array argument costs about 60 ns to
    pass, so two pairs travel as one: ``ic`` ends with the observation's field starts
    (from ``ic[I.obs_at]``), and ``obs_tb`` (N + 2, D) float32 is the observation template
    (N rows) followed by its bounds (2 rows).
    """
    B, N = pose.shape[0], pose.shape[1]
    obs_template, obs_bounds, obs_at = obs_tb[:N], obs_tb[N:], ic[I.obs_at:]
    k = ic[I.neighbours]
    computed = k > 0 and ic[I.graph] == 0
    M = k if computed else nbr.shape[2]
    O = parts.shape[1] if ic[I.obstacles] != 0 else 0
    ends = ic[I.sense_ends:I.sense_ends + _SENSE_COUNT]  # where each SENSE field ends in fbuf
    # C-ordered views of the flat buffer, by their strides [bytes] (numba's reshape calls a
    # C helper, about 30 ns each); as_strided checks no size, so the layout is checked here
    # against SENSE's dims (a state array replaced with other shapes, not through
    # set_state, would not fit it).
    if (not _sense_fits(ends, B, N, M, O) or fbuf.shape[0] < ends[_SENSE_COUNT - 1]
            or flags.shape[1] != B or rec.shape[1] != B or rec.shape[2] != N or hits.shape[1] != B
            or hits.shape[2] != N or obs.shape[0] != B or obs.shape[1] != N
            or action.shape[0] != B or action.shape[1] != N):
        raise ValueError("The world's state arrays do not fit its step plan's layout (a state "
                         "array replaced with another shape?); change them with set_state().")
    others = as_strided(_field(fbuf, ends, SEN.others), shape=(B, N, M, 2),
                        strides=(16 * N * M, 16 * M, 16, 8))
    dist = as_strided(_field(fbuf, ends, SEN.dist), shape=(B, N, M), strides=(8 * N * M, 8 * M, 8))
    nearest = as_strided(_field(fbuf, ends, SEN.nearest), shape=(B, N, O, 2),
                         strides=(16 * N * O, 16 * O, 16, 8))
    od = as_strided(_field(fbuf, ends, SEN.obstacle_dist), shape=(B, N, O), strides=(8 * N * O, 8 * O, 8))
    clearance = as_strided(_field(fbuf, ends, SEN.clearance), shape=(B, N), strides=(8 * N, 8))
    ferr = as_strided(_field(fbuf, ends, SEN.formation_error), shape=(B, N), strides=(8 * N, 8))
    goal = as_strided(_field(fbuf, ends, SEN.goal), shape=(B, 2), strides=(16, 8))
    a = as_strided(_field(fbuf, ends, SEN.action), shape=(B, N, 2), strides=(16 * N, 16, 8))
    ok, outside = advance(pose, action, command, steps, cycles, fail_step, anchored, fc, ic, noise,
                          arena, goal_table, a, goal)
    if not ok:
        return ok
    active = np.empty((B, appear_step.shape[1]), np.bool_)
    for b in range(B):
        for o in range(appear_step.shape[1]):
            active[b, o] = appear_step[b, o] <= steps[b]
    if computed:
        nbr = ibuf.reshape((B, N, M))
        desired = fbuf[ends[_SENSE_COUNT - 1]:].reshape((B, N, M))
        nearest_neighbours_into(pose, k, coords, nbr, desired)
    elif k > 0:  # a graph's slots are observed; contacts among the k nearest: counted below
        near = near[:, :, :0]
    ahits, ohits = hits[0], hits[1]
    sense_into(pose, nbr, desired, parts, part_mask, active, fc[F.robot_radius], near, degree,
               others, dist, nearest, od, ohits, ahits, clearance, ferr)
    if k > 0 and not computed:  # sense_into counted among the graph's slots: the k nearest's
        overlap_counts(pose, 2.0 * fc[F.robot_radius], k, ahits)
    for b in range(B):
        hit = False
        if ic[I.terminate] != 0:
            for i in range(N):
                if ahits[b, i] + ohits[b, i] > 0:
                    hit = True
        flags[0, b] = outside[b]
        flags[1, b] = outside[b] or hit
        flags[2, b] = cycles[b] >= ic[I.max_cycles] and not flags[1, b]
    if codes.shape[0] > 0:
        finish(rec, pose, command, steps, a, goal, nbr, desired, others, nearest, od, ohits,
               ahits, ferr, fc, ic, weights, codes, pre, alpha, obs_template, obs_bounds,
               obs_at, obs_noise, obs_drop, obs,
               nearby_of(pose, ic[I.nearby], coords, nbr))
    return ok


# The arrays ``fused_step`` takes besides the action and the outputs, in its order: what
# a world's plan binds once (its state arrays, the noise-free placeholders, the constants).
STATE_FIELDS = ("pose", "command", "steps", "cycles", "fail_step", "noise", "goal_table", "parts",
                "part_mask", "appear_step", "obs_noise", "obs_drop", "codes", "anchored", "fc",
                "ic", "arena", "nbr", "desired", "coords", "weights", "pre", "alpha", "obs_tb",
                "near", "degree")


@structref.register
class StepStateType(types.StructRef):
    """numba's type of a :class:`StepState` (one per combination of its arrays' types)."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class StepState(structref.StructRefProxy):
    """The arrays of :data:`STATE_FIELDS` as one object (made by :func:`new_state`), so that
    :func:`fused_state` takes 8 arguments where :func:`fused_step` takes 33.

    It holds the arrays themselves (numpy's buffers, no copies): a step through it writes
    the world's ``pose``, ``steps``, … in place, as ``fused_step`` does. Each array argument
    costs about 60 ns to pass and the struct one such, about 1.5 µs of a 6-robot step.
    """


structref.define_boxing(StepStateType, StepState)
structref.define_constructor(StepState, StepStateType, STATE_FIELDS)  # StepState(...) in njit code


@njit(cache=_CACHE)
def new_state(*arrays):
    """A :class:`StepState` of the arrays of :data:`STATE_FIELDS`, in that order (compiled and
    cached on disk like the kernels: the proxy's own constructor compiles in every process)."""
    return StepState(*arrays)


@njit(cache=_CACHE)
def fused_state(st, action, flags, rec, hits, fbuf, ibuf, obs):
    """:func:`fused_step` with the arrays of the :class:`StepState` ``st``: the same call."""
    return fused_draws(st, action, st.noise, st.obs_noise, st.obs_drop, flags, rec, hits, fbuf,
                       ibuf, obs)


@njit(cache=_CACHE, inline="always")
def fused_draws(st, action, noise, obs_noise, obs_drop, flags, rec, hits, fbuf, ibuf, obs):
    """:func:`fused_state` with this step's random draws (actuator ``noise``, sensor
    ``obs_noise``, dropouts ``obs_drop``) in place of ``st``'s noise-free placeholders."""
    return fused_step(st.pose, action, st.command, st.steps, st.cycles, st.fail_step, noise,
                      st.goal_table, st.parts, st.part_mask, st.appear_step, obs_noise, obs_drop,
                      st.codes, flags, rec, hits, fbuf, ibuf, obs, st.anchored, st.fc, st.ic,
                      st.arena, st.nbr, st.desired, st.coords, st.weights, st.pre, st.alpha,
                      st.obs_tb, st.near, st.degree)


@njit(cache=_CACHE)
def nearby_of(pose, L, coords, none):
    """(B, N, L) the L nearest other robots (:func:`nearest_neighbours`); for L = 0 the int64
    array ``none`` (any 3-d one: it is not read), so that nothing is allocated then."""
    if L == 0:
        return none
    return nearest_neighbours(pose, L, coords)[0]


@njit(cache=_CACHE, inline="always")  # see fused_step
def finish(rec, pose, command, steps, a, goal, nbr, desired, others, nearest, od, ohits, ahits,
           ferr, fc, ic, weights, codes, pre, alpha, obs_template, obs_bounds, obs_at, obs_noise,
           obs_drop, obs, nearby):
    """The end of a step: :func:`rewards_into` ``rec`` and, with ``ic[I.observe]``,
    :func:`observe` into ``obs`` (B, N, D) (sensor noise from ``obs_noise``, dropouts
    ``obs_drop``, the nearby robots ``nearby``: :func:`nearby_of`; read only when the
    observation has a ``nearby`` field)."""
    B = pose.shape[0]
    has_goal = ic[I.has_goal] != 0
    rewards_into(rec, pose, a, ferr, ahits, ohits, goal, has_goal, weights, codes, pre,
                 fc[F.theta_ref], alpha)
    if ic[I.observe] != 0:
        tsec = np.empty(B)
        for b in range(B):
            tsec[b] = steps[b] * fc[F.dt]
        observe(obs, obs_template, pose, command, others, nbr, desired, goal, has_goal, tsec,
                nearest, od, ic[I.obstacle_slots], fc[F.sensing_range], obs_bounds, obs_at, obs_noise,
                fc[F.sensor_noise], obs_drop, nearby)


@njit(cache=_CACHE)
def layout_digest():
    """``kernel_layout.DIGEST`` as it was when this module was compiled (see ``check_compiled``)."""
    return _DIGEST


@njit(cache=_CACHE)
def atan2_array(y, x):
    """:func:`formation_env.core._math.atan2` of two arrays of one shape, bit for bit."""
    out = np.empty(y.shape)
    fy, fx, fo = y.reshape(-1), x.reshape(-1), out.reshape(-1)
    for k in range(fo.shape[0]):
        fo[k] = atan2(fy[k], fx[k])
    return out


@njit(cache=_CACHE)
def pair_metrics(p, ei, ej, delta, ai, aj, two_r, sq, same):
    """Per state s of ``p`` (S, N, 2): (‖p_i − p_j‖ − ``delta``)² of the pairs (``ei``, ``ej``)
    into ``sq`` (S, E), any memory order (``metrics.squared_pair_errors``), and over the pairs
    (``ai``, ``aj``; with ``same`` they are those pairs) whether they overlap (distance <
    ``two_r``) and the smallest distance (``metrics.overlapping_pairs``' i < j entries,
    ``min_interagent_distance``). Distances as ``geometry.pairwise_distances``: sqrt(dx·dx +
    dy·dy) of p_i − p_j; the square as numpy's ``** 2``, x·x."""
    S, E, P = p.shape[0], ei.shape[0], ai.shape[0]
    over = np.empty((S, P), np.bool_)
    dmin = np.empty(S)
    for s in range(S):
        m = np.inf
        for e in range(E):
            dx = p[s, ei[e], 0] - p[s, ej[e], 0]
            dy = p[s, ei[e], 1] - p[s, ej[e], 1]
            r = math.sqrt(dx * dx + dy * dy)
            x = r - delta[e]
            sq[s, e] = x * x
            if same:
                over[s, e] = r < two_r
                if r < m:
                    m = r
        if not same:
            for k in range(P):
                dx = p[s, ai[k], 0] - p[s, aj[k], 0]
                dy = p[s, ai[k], 1] - p[s, aj[k], 1]
                r = math.sqrt(dx * dx + dy * dy)
                over[s, k] = r < two_r
                if r < m:
                    m = r
        dmin[s] = m
    return over, dmin


@njit(cache=_CACHE)
def centred(p):
    """``p − p.mean(-2, keepdims=True)`` of ``p`` (M, N, 2) (``metrics.shape_fit``), bit for bit:
    numpy sums over the middle axis robot after robot, then divides by N."""
    M, N = p.shape[0], p.shape[1]
    out = np.empty((M, N, 2))
    for m in range(M):
        for k in range(2):
            acc = p[m, 0, k]
            for n in range(1, N):
                acc += p[m, n, k]
            mean = acc / N
            for n in range(N):
                out[m, n, k] = p[m, n, k] - mean
    return out


@njit(cache=_CACHE)
def fit_residuals(pc, cc, c, s):
    """(M, N) (pc_x − fx)² + (pc_y − fy)², f = the shape ``cc`` (N, 2) turned by the angle of
    (``c``, ``s``) (M,) (``metrics._procrustes``), each operation as numpy's, in its order."""
    M, N = pc.shape[0], pc.shape[1]
    out = np.empty((M, N))
    for m in range(M):
        cm, sm = c[m], s[m]
        for n in range(N):
            fx = cm * cc[n, 0] - sm * cc[n, 1]
            fy = sm * cc[n, 0] + cm * cc[n, 1]
            dx = pc[m, n, 0] - fx
            dy = pc[m, n, 1] - fy
            out[m, n] = dx * dx + dy * dy
    return out


# ------------------------------------------------------------------ the CBF safety filter
@njit(cache=_CACHE, inline="always")
def _cbf_violates(Ax, Ay, b, act, K, ux, uy, tol):
    """Whether (ux, uy) misses an active constraint A_k · u ≥ b_k by more than ``tol``."""
    for k in range(K):
        if act[k] and (Ax[k] * ux + Ay[k] * uy) - b[k] < -tol:
            return True
    return False


@njit(cache=_CACHE, inline="always")
def _cbf_project(Ax, Ay, b, act, K, ux, uy, tol, cand, usable, viol, cost):
    """``safety.project_half_planes`` of one robot whose u_nom misses a constraint: (ux, uy, relaxed)."""
    C = 1 + K + K * (K - 1) // 2
    cand[0, 0], cand[0, 1] = ux, uy
    usable[0] = True
    for k in range(K):
        n2 = Ax[k] * Ax[k] + Ay[k] * Ay[k]
        ok = act[k] and n2 > 0
        s = (Ax[k] * ux + Ay[k] * uy) - b[k]
        step = max(-s, 0.0) / (n2 if n2 > 0 else 1.0) if ok else 0.0
        cand[1 + k, 0] = ux + step * Ax[k]
        cand[1 + k, 1] = uy + step * Ay[k]
        usable[1 + k] = ok
    j = 1 + K
    for k in range(K):
        for l in range(k + 1, K):
            det = Ax[k] * Ay[l] - Ay[k] * Ax[l]
            good = act[k] and act[l] and abs(det) > 1e-12
            d = det if good else 1.0
            cand[j, 0] = (b[k] * Ay[l] - b[l] * Ay[k]) / d
            cand[j, 1] = (Ax[k] * b[l] - Ax[l] * b[k]) / d
            usable[j] = good
            j += 1
    any_ok = False
    best = np.inf
    for j in range(C):
        v = -np.inf
        for k in range(K):
            if act[k]:
                g = b[k] - (Ax[k] * cand[j, 0] + Ay[k] * cand[j, 1])
                if g > v:
                    v = g
        viol[j] = max(v, 0.0) if usable[j] else np.inf
        dx, dy = cand[j, 0] - ux, cand[j, 1] - uy
        cost[j] = dx * dx + dy * dy
        if viol[j] <= tol:
            any_ok = True
        if viol[j] < best:
            best = viol[j]
    pick, low = 0, np.inf
    for j in range(C):  # the first of the cheapest (numpy's argmin)
        c = cost[j] if (viol[j] <= tol if any_ok else viol[j] <= best + tol) else np.inf
        if j == 0 or c < low:
            pick, low = j, c
    return cand[pick, 0], cand[pick, 1], not any_ok


@njit(cache=_CACHE)
def cbf_filter(a_nom, heading, others, valid, vel, obst, obst_valid, unicycle, v_limit, omega_limit, offset,
               ell, gamma, d_r2, d_o2, act2, gain, tol, taus, factors, h_r2, h_o2):
    """``baselines.SafetyFilter.filter``'s actions, bit for bit, per robot in one pass: the
    barriers (``safety.barrier_constraints``), the exact QP (``project_half_planes``), the slide,
    the command, then the held-decision check (``hold_check``: the command as it is, the other
    ``factors`` only where it fails). ``d_r2``, ``d_o2``: the squared barrier distances with the
    lookahead, ``h_r2``, ``h_o2`` without (the held-decision check's centres). Returns the actions
    (R, 2), changed (R,) and relaxed (R,)."""
    R, M, O = a_nom.shape[0], others.shape[1], obst.shape[1]
    K = M + O
    T, NF = taus.shape[0], factors.shape[0]
    out = np.empty((R, 2))
    changed = np.zeros(R, np.bool_)
    relaxed = np.zeros(R, np.bool_)
    Ax, Ay, bb = np.empty(K), np.empty(K), np.empty(K)
    act = np.empty(K, np.bool_)
    C = 1 + K + K * (K - 1) // 2
    cand, usable, viol, cost = np.empty((C, 2)), np.empty(C, np.bool_), np.empty(C), np.empty(C)
    nx, ny = np.empty(O), np.empty(O)
    dispx, dispy = np.empty(T), np.empty(T)
    fx, fy, oc1, os1 = np.empty(T), np.empty(T), np.empty(T), np.empty(T)  # a unicycle's arc, per time
    gaps_r, gaps_o = np.empty(T * M), np.empty(T * O)
    for r in range(R):
        c, s = heading[r, 0], heading[r, 1]
        if unicycle:
            v = a_nom[r, 0] * v_limit
            w = a_nom[r, 1] * omega_limit
            unx, uny = v * c - ell * w * s, v * s + ell * w * c
            offx, offy = ell * c, ell * s
        else:
            unx, uny = a_nom[r, 0] * v_limit, a_nom[r, 1] * v_limit
            offx, offy = 0.0, 0.0
        for m in range(M):
            rx, ry = offx - others[r, m, 0], offy - others[r, m, 1]
            n_r = rx * rx + ry * ry
            Ax[m], Ay[m] = 2 * rx, 2 * ry
            bb[m] = -gamma * (n_r - d_r2) + 2 * (rx * vel[r, m, 0] + ry * vel[r, m, 1])
            act[m] = valid[r, m] and n_r < act2
        for o in range(O):
            qx, qy = obst[r, o, 0], obst[r, o, 1]
            norm = max(math.sqrt(qx * qx + qy * qy), 1e-12)
            nx[o], ny[o] = -qx / norm, -qy / norm
            proj = (offx - qx) * nx[o] + (offy - qy) * ny[o]
            rx, ry = nx[o] * proj, ny[o] * proj
            n_o = rx * rx + ry * ry
            Ax[M + o], Ay[M + o] = 2 * rx, 2 * ry
            bb[M + o] = -gamma * (n_o - d_o2)
            act[M + o] = obst_valid[r, o] and n_o < act2
        ux, uy, rel = unx, uny, False
        if _cbf_violates(Ax, Ay, bb, act, K, unx, uny, tol):
            ux, uy, rel = _cbf_project(Ax, Ay, bb, act, K, unx, uny, tol, cand, usable, viol, cost)
            if not rel and gain != 0.0:  # the slide, for corrections by robots only
                dx, dy = ux - unx, uy - uny
                at_obstacle = False
                for k in range(M, K):
                    if act[k] and (Ax[k] * ux + Ay[k] * uy) - bb[k] <= 1e-7:
                        at_obstacle = True
                if (dx != 0.0 or dy != 0.0) and not at_obstacle:
                    sx, sy = ux + gain * dy, uy + gain * -dx
                    if not _cbf_violates(Ax, Ay, bb, act, K, sx, sy, tol):
                        ux, uy = sx, sy
        ch = ux != unx or uy != uny
        a0, a1 = a_nom[r, 0], a_nom[r, 1]
        if ch:
            if unicycle:
                a0 = (ux * c + uy * s) / v_limit
                a1 = ((-ux * s + uy * c) / ell) / omega_limit
            else:
                cx, cy = ux / v_limit, uy / v_limit
                sc = max(1.0, math.sqrt(cx * cx + cy * cy))
                a0, a1 = cx / sc, cy / sc
        a0, a1 = min(max(a0, -1.0), 1.0), min(max(a1, -1.0), 1.0)
        # The held decision: the command as it is, then the slower candidates if it fails.
        # ``dynamics.unicycle_step`` from the origin: the turn (the same for every speed factor)
        # once per time; the holonomic velocity as the robot will move (a0, a1 already clipped).
        if unicycle:
            th = atan2(s, c)
            s0, c0 = sin_cos(th)
            ax0, ay0 = 0.0 - offset * c0, 0.0 - offset * s0
            ww = a1 * omega_limit
            for t in range(T):
                dth = ww * taus[t]
                s1, c1 = sin_cos(th + dth)
                if abs(dth) < _SMALL_TURN:
                    fx[t], fy[t] = c0 - 0.5 * dth * s0, s0 + 0.5 * dth * c0
                else:
                    fx[t], fy[t] = (s1 - s0) / dth, (c0 - c1) / dth
                oc1[t], os1[t] = offset * c1, offset * s1
        else:
            hx, hy = a0 * v_limit, a1 * v_limit
            sp = math.sqrt(hx * hx + hy * hy)
            if sp > v_limit:
                hx, hy = hx * (v_limit / sp), hy * (v_limit / sp)
        pick, best_total, found = 0, np.inf, False
        for f in range(NF):
            k = factors[f]
            violation = -np.inf
            for t in range(T):  # the displacements of this candidate
                tau = taus[t]
                if unicycle:
                    vv = (a0 * v_limit) * k
                    dx_ = (ax0 + vv * tau * fx[t]) + oc1[t]
                    dy_ = (ay0 + vv * tau * fy[t]) + os1[t]
                else:
                    dx_, dy_ = hx * k * tau, hy * k * tau
                dispx[t], dispy[t] = dx_, dy_
                for m in range(M):
                    rx0, ry0 = -others[r, m, 0], -others[r, m, 1]
                    vx, vy = vel[r, m, 0], vel[r, m, 1]
                    if not vx * rx0 + vy * ry0 > 0.0:
                        vx, vy = 0.0, 0.0
                    mx, my = rx0 - tau * vx, ry0 - tau * vy
                    px, py = 2.0 * dx_ + mx, 2.0 * dy_ + my
                    h = (px * px + py * py) - h_r2
                    need = min((rx0 * rx0 + ry0 * ry0) - h_r2, 0.0)
                    g = need - h if valid[r, m] else -np.inf
                    violation = max(violation, g)
                    gaps_r[t * M + m] = max(g, 0.0)
            total = _reduce_sum(gaps_r, T * M)  # numpy's sum over (T, M): one contiguous block
            if O:
                for t in range(T):
                    gx, gy = dispx[t], dispy[t]
                    for o in range(O):
                        qx, qy = obst[r, o, 0], obst[r, o, 1]
                        s_0 = -qx * nx[o] + -qy * ny[o]
                        s_t = s_0 + (gx * nx[o] + gy * ny[o])
                        h = s_t * abs(s_t) - h_o2
                        need = min(s_0 * abs(s_0) - h_o2, 0.0)
                        g = need - h if obst_valid[r, o] else -np.inf
                        violation = max(violation, g)
                        gaps_o[t * O + o] = max(g, 0.0)
                total = total + _reduce_sum(gaps_o, T * O)
            if violation <= tol:
                pick, found = f, True
                break
            if f == 0 or total < best_total:  # none met: the smallest summed violation (argmin)
                pick, best_total = f, total
        factor = factors[pick]
        if factor != 1.0:
            if unicycle:
                a0 = a0 * factor
            else:
                a0, a1 = a0 * factor, a1 * factor
            ch = True
        out[r, 0], out[r, 1] = a0, a1
        changed[r] = ch
        relaxed[r] = rel or not found
    return out, changed, relaxed
