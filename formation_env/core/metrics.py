"""Formation metrics, batched over (B, N, 2) positions.

| metric | unit | definition |
|---|---|---|
| :func:`distance_error` | m | RMS over pairs i<j (or a formation graph's edges) of ‖p_i−p_j‖ − δ_ij |
| :func:`shape_error` | m | RMS position residual after the best rotation + translation (Procrustes, no mirror, no scale) |
| :func:`formation_heading` | rad | rotation of that best fit: the formation's orientation |
| :func:`orientation_error` | rad | abs(wrap(formation_heading − θ_ref)) |
| :func:`bearing_error` | rad | RMS over followers of e_i = wrap(θ_ref + α_i1 − θ_i1) |
| :func:`tracking_error` | m | ‖p_leader − p_goal‖ |
| :func:`min_interagent_distance` | m | smallest ‖p_i − p_j‖ |
| :func:`control_effort` | (m/s)² + (rad/s)² | Σ_i v_i² + ω_i² |
"""

from __future__ import annotations

import numpy as np

from ._math import atan2, sin_cos, wrap_angle
from .geometry import pairwise_distances
from .potentials import bearing_errors_from_offsets


def distance_error(p: np.ndarray, distances: np.ndarray, edges: np.ndarray | None = None) -> np.ndarray:
    """(B,) RMS of |‖p_i − p_j‖ − δ_ij| over the pairs i < j [m], or over ``edges`` (E, 2)
    (a formation graph's: ``Formation.edges``) when given."""
    return error_of_pair_distances(pair_distances(p, edges), distances, edges, p.shape[-2])


def pair_distances(p: np.ndarray, edges: np.ndarray | None = None) -> np.ndarray:
    """(B, P) ‖p_i − p_j‖ [m] of the pairs :func:`distance_error` averages: i < j, or ``edges``."""
    if edges is not None:
        e = np.asarray(edges)
        diff = p[..., e[:, 0], :] - p[..., e[:, 1], :]
        return np.sqrt(np.einsum("...k,...k->...", diff, diff))
    iu = np.triu_indices(p.shape[-2], 1)
    return pairwise_distances(p)[:, iu[0], iu[1]]


def error_of_pair_distances(d: np.ndarray, distances: np.ndarray, edges, n: int) -> np.ndarray:
    """(B,) :func:`distance_error` from its pair distances ``d`` (B, P) (:func:`pair_distances`)."""
    return np.sqrt(np.mean(squared_pair_errors(d, distances, edges, n), axis=-1))


def squared_pair_errors(d: np.ndarray, distances: np.ndarray, edges, n: int) -> np.ndarray:
    """(B, P) (‖p_i − p_j‖ − δ_ij)² from the pair distances ``d``: what :func:`distance_error`
    averages (the mean's summation order follows this array's memory order)."""
    if edges is not None:
        e = np.asarray(edges)
        return (d - np.asarray(distances)[e[:, 0], e[:, 1]]) ** 2
    iu = np.triu_indices(n, 1)
    delta = np.broadcast_to(distances, d.shape[:-1] + (n, n))[..., iu[0], iu[1]]
    return (d - delta) ** 2


def _procrustes(p: np.ndarray, coords: np.ndarray, pc: np.ndarray | None = None):
    """Best rotation angle (B,) and RMS residual (B,) mapping ``coords`` onto ``p`` (``pc``:
    ``p`` already centred, when several shapes are fitted to the same states)."""
    pc = _centred(p) if pc is None else pc
    cc = coords - coords.mean(-2, keepdims=True)
    # 2-D rotation that best maps cc onto pc: angle of Σ (c × p, c · p).
    dot = np.einsum("...nk,...nk->...", cc, pc)
    crs = np.einsum("...n,...n->...", cc[..., 0], pc[..., 1]) - np.einsum(
        "...n,...n->...", cc[..., 1], pc[..., 0]
    )
    ang = atan2(crs, dot)
    s, c = sin_cos(ang)
    if _compiled(pc) and cc.ndim == 2 and cc.shape[0] == pc.shape[1]:  # the same operations per element
        from . import accel

        res = accel.kernels().fit_residuals(pc, np.ascontiguousarray(cc, dtype=float), c, s)
        return ang, np.sqrt(res.mean(-1))
    c, s = c[..., None], s[..., None]
    fx = c * cc[..., 0] - s * cc[..., 1]
    fy = s * cc[..., 0] + c * cc[..., 1]
    res = (pc[..., 0] - fx) ** 2 + (pc[..., 1] - fy) ** 2
    return ang, np.sqrt(res.mean(-1))


def _compiled(p) -> bool:
    """Whether the compiled twins take the states ``p``: numba on, ``p`` a C-contiguous (M, N, 2)
    float64 array of many states (below 64 states, calling a kernel costs more than numpy)."""
    if not (isinstance(p, np.ndarray) and p.ndim == 3 and p.shape[-1] == 2 and p.shape[0] >= 64
            and p.shape[1] > 0 and p.dtype == np.float64 and p.flags.c_contiguous):
        return False
    from . import accel

    return accel.numba_enabled()


def _centred(p: np.ndarray) -> np.ndarray:
    """``p − p.mean(-2, keepdims=True)``: the states centred on their centroid."""
    if _compiled(p):
        from . import accel

        return accel.kernels().centred(p)
    return p - p.mean(-2, keepdims=True)


def shape_error(p: np.ndarray, coords: np.ndarray) -> np.ndarray:
    """(B,) RMS residual [m] after the best rotation and translation of the desired shape."""
    return _procrustes(p, coords)[1]


def shape_fit(p: np.ndarray, coords: np.ndarray, mirror: bool):
    """(heading (B,) [rad], shape error (B,) [m], fit error (B,) [m]) of the states ``p``:
    :func:`formation_heading`, :func:`shape_error` and, with ``mirror``,
    :func:`shape_error_up_to_reflection` (without, the shape error again), the same numbers
    with ``p`` centred once."""
    pc = _centred(p)
    heading, shape = _procrustes(p, coords, pc)
    if not mirror:
        return heading, shape, shape
    mirrored = np.asarray(coords, dtype=float) * np.array([1.0, -1.0])
    return heading, shape, np.minimum(shape, _procrustes(p, mirrored, pc)[1])


def formation_heading(p: np.ndarray, coords: np.ndarray) -> np.ndarray:
    """(B,) the rotation [rad] of the best fit of the desired shape onto ``p``."""
    return _procrustes(p, coords)[0]


def orientation_error(p: np.ndarray, coords: np.ndarray, theta_ref) -> np.ndarray:
    """(B,) |wrap(formation heading − θ_ref)| [rad]."""
    return np.abs(wrap_angle(formation_heading(p, coords) - theta_ref))


def bearing_error(p: np.ndarray, bearings: np.ndarray, theta_ref, leader: int = 0) -> np.ndarray:
    """(B,) RMS over followers of the bearing error e_i [rad]."""
    to_leader = p[..., leader : leader + 1, :] - p
    e = bearing_errors_from_offsets(to_leader, bearings, np.asarray(theta_ref)[..., None])
    e = np.delete(e, leader, axis=-1)
    return np.sqrt(np.mean(e**2, axis=-1))


def tracking_error(p: np.ndarray, goal: np.ndarray, leader: int = 0) -> np.ndarray:
    """(B,) ‖p_leader − p_goal‖ [m]."""
    d = p[..., leader, :] - goal
    return np.sqrt(np.einsum("...k,...k->...", d, d))


# From this many agents on, the episode metrics over all pairs use a k-d tree per state
# (the (T, N, N) distance array of a 1000-robot episode would not fit in memory).
SPARSE_PAIRS_MIN_AGENTS = 128


def min_interagent_distance(p: np.ndarray) -> np.ndarray:
    """(B,) the smallest distance between two agents [m]."""
    n = p.shape[-2]
    if n >= SPARSE_PAIRS_MIN_AGENTS:
        from . import accel

        flat = np.ascontiguousarray(np.reshape(p, (-1, n, 2)), dtype=float)
        if accel.numba_enabled():  # a grid search, the same numbers
            return accel.kernels().pair_summary(flat, 0.0, False)[1].reshape(p.shape[:-2])
        from scipy.spatial import cKDTree

        out = np.array([cKDTree(x).query(x, k=2)[0][:, 1].min() for x in flat])
        return out.reshape(p.shape[:-2])
    d = pairwise_distances(p)
    n = p.shape[-2]
    d[..., np.arange(n), np.arange(n)] = np.inf
    return d.min(axis=(-1, -2))


def control_effort(v: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """(B,) Σ_i v_i² + ω_i² for one instant; integrate over time for ∫(v²+ω²)dt."""
    return np.sum(v * v + omega * omega, axis=-1)


# ------------------------------------------------- over a whole trajectory
# The functions below take a time axis first: arrays shaped (T, ...).


def path_length(positions: np.ndarray) -> np.ndarray:
    """(..., N) length [m] of each agent's path; ``positions`` is (T, ..., N, 2)."""
    steps = np.diff(np.asarray(positions, dtype=float), axis=0)
    return np.sqrt(np.einsum("t...k,t...k->t...", steps, steps)).sum(axis=0)


def settling_time(errors: np.ndarray, tolerance: float, dt: float) -> float:
    """First time [s] from which ``errors`` (T,) stay ≤ ``tolerance`` to the end; NaN if never.

    Sample k is at time k·dt; if the last sample is above the tolerance the
    series has not settled and the result is NaN.
    """
    e = np.asarray(errors, dtype=float)
    if e.ndim != 1 or len(e) == 0:
        raise ValueError(f"settling_time needs a non-empty (T,) series, got shape {e.shape}.")
    above = np.flatnonzero(~(e <= tolerance))
    if len(above) == 0:
        return 0.0
    last = int(above[-1])
    return float("nan") if last == len(e) - 1 else (last + 1) * dt


def count_onsets(active: np.ndarray) -> int:
    """Number of times a condition switches on: ``active`` is (T, ...) bool over time.

    Each element (e.g. a pair of robots) counts once per contiguous run of
    True; a run already on at t = 0 counts once. Used for collisions: two
    robots overlapping for many steps are one collision.
    """
    a = np.asarray(active, dtype=bool)
    if a.ndim == 0 or len(a) == 0:
        return 0
    starts = a[0].sum() + (a[1:] & ~a[:-1]).sum()
    return int(starts)


def contact_onsets(p: np.ndarray, radius: float) -> int:
    """Onsets of overlap over a trajectory ``p`` (T, N, 2): ``count_onsets(overlapping_pairs(p, radius))``.

    From ``SPARSE_PAIRS_MIN_AGENTS`` robots on, the touching pairs of each state come from a
    grid search (numba) or a k-d tree (``query_pairs``, then the exact test
    ‖p_i − p_j‖ < 2·radius) instead of the (T, N, N) array; the count is the same.
    """
    p = np.asarray(p, float)
    n = p.shape[-2]
    if n < SPARSE_PAIRS_MIN_AGENTS:
        return count_onsets(overlapping_pairs(p, radius))
    from . import accel

    if accel.numba_enabled():  # a grid search of each state's touching pairs, the same count
        return int(accel.kernels().pair_summary(np.ascontiguousarray(p), 2.0 * radius, True)[0])
    from scipy.spatial import cKDTree

    onsets, before = 0, set()
    for x in p:
        pairs = cKDTree(x).query_pairs(2 * radius, output_type="ndarray")
        diff = x[pairs[:, 0]] - x[pairs[:, 1]]
        pairs = pairs[np.sqrt(np.einsum("pk,pk->p", diff, diff)) < 2 * radius]
        now = set(map(tuple, pairs.tolist()))
        onsets += len(now - before)
        before = now
    return onsets


def contact_onsets_and_closest(p: np.ndarray, radius: float) -> tuple[int, np.ndarray]:
    """(:func:`contact_onsets`, :func:`min_interagent_distance`) of a trajectory ``p`` (T, N, 2):
    from ``SPARSE_PAIRS_MIN_AGENTS`` robots on with numba, one grid search per state for both."""
    n = p.shape[-2]
    if n >= SPARSE_PAIRS_MIN_AGENTS:
        from . import accel

        if accel.numba_enabled():
            onsets, closest = accel.kernels().pair_summary(np.ascontiguousarray(p, dtype=float), 2.0 * radius, True)
            return int(onsets), closest
    return contact_onsets(p, radius), min_interagent_distance(p)


def overlapping_pairs(p: np.ndarray, radius: float) -> np.ndarray:
    """(..., N, N) bool: i < j and the discs of ``radius`` [m] around p_i and p_j overlap."""
    d = pairwise_distances(p)
    n = p.shape[-2]
    upper = np.triu(np.ones((n, n), bool), 1)
    return (d < 2 * radius) & upper


def shape_error_up_to_reflection(p: np.ndarray, coords: np.ndarray) -> np.ndarray:
    """(B,) the smaller :func:`shape_error` of the shape and its mirror image [m].

    Desired distances δ_ij alone do not fix a formation's handedness: the
    mirror image of the shape meets every δ_ij, so without θ_ref it is as
    good a formation as the shape itself.
    """
    return shape_fit(p, coords, mirror=True)[2]
