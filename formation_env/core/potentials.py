"""The paper's potentials and their exact gradients (SPEC §1, eq. 4-14), batched.

Every function works on arrays with arbitrary leading batch axes ``...``.
Two forms are given for each term:

* ``*_from_offsets`` take offsets *as seen by the agent* (``p_other - p_i``),
  which is what an agent observes; the scripted baseline uses these.
* the world-frame forms take all positions ``p`` of shape ``(B, N, 2)``.

The world-frame forms are written on top of the offset forms, so the
baseline and the core compute the same numbers.

| symbol | meaning | unit |
|---|---|---|
| p | positions | m |
| δ_ij | desired inter-agent distance | m |
| α_i1 | desired bearing from agent i to the leader, relative to θ_ref | rad |
| δ_io | obstacle detection range = desired clearance | m |
"""

from __future__ import annotations

import numpy as np

from ._math import atan2, wrap_angle

# Below this squared distance [m²] the bearing to the leader is undefined and
# the orientation gradient is taken as zero instead of blowing up as 1/r.
_BEARING_EPS2 = 1e-12


# --------------------------------------------------------------------- shape
def shape_gradient_from_offsets(
    offsets: np.ndarray, desired: np.ndarray, mask: np.ndarray | None = None
) -> np.ndarray:
    """∇_{p_i} J_δ from the offsets ``p_j - p_i`` (eq. 5).

    | arg | shape | unit |
    |---|---|---|
    | offsets | (..., M, 2) | m |
    | desired | (..., M) δ_ij | m |
    | mask | (..., M) bool, optional: which neighbours count | |
    | return | (..., 2) | m³ |
    """
    sq = np.einsum("...k,...k->...", offsets, offsets)
    w = sq - desired * desired
    if mask is not None:
        w = np.where(mask, w, 0.0)
    return -np.einsum("...mk,...m->...k", offsets, w)


def pairwise_offsets(p: np.ndarray) -> np.ndarray:
    """``offsets[..., i, j] = p_j - p_i``, shape (..., N, N, 2)."""
    return p[..., None, :, :] - p[..., :, None, :]


def shape_gradient(p: np.ndarray, distances: np.ndarray) -> np.ndarray:
    """∇_{p_i} J_δ for all agents: (B, N, 2) from p (B, N, 2), δ (N, N) or (B, N, N)."""
    return shape_gradient_from_offsets(pairwise_offsets(p), distances)


def shape_potential(p: np.ndarray, distances: np.ndarray) -> np.ndarray:
    """J_δ = ¼ Σ_{i<j} (‖p_i − p_j‖² − δ_ij²)², shape (B,)."""
    off = pairwise_offsets(p)
    w = np.einsum("...k,...k->...", off, off) - distances * distances
    return 0.125 * np.einsum("...ij,...ij->...", w, w)


# --------------------------------------------------------------- orientation
def bearing_errors_from_offsets(
    to_leader: np.ndarray, alpha: np.ndarray, theta_ref: np.ndarray | float
) -> np.ndarray:
    """e_i = wrap(θ_ref + α_i1 − θ_i1) from ``to_leader = p_1 − p_i`` (..., 2) [rad]."""
    theta_i1 = atan2(to_leader[..., 1], to_leader[..., 0])
    return wrap_angle(np.asarray(theta_ref) + alpha - theta_i1)


def orientation_gradient_from_offsets(
    to_leader: np.ndarray, alpha: np.ndarray, theta_ref: np.ndarray | float
) -> np.ndarray:
    """∇_{p_i} J_α for a follower from ``to_leader = p_1 − p_i`` (eq. 8, corrected).

    | arg | shape | unit |
    |---|---|---|
    | to_leader | (..., 2) | m |
    | alpha | (...) α_i1 | rad |
    | theta_ref | (...) or scalar | rad |
    | return | (..., 2) | rad²/m |

    Where the follower sits on the leader (r² < 1e-12 m²) the bearing is
    undefined and the gradient is zero.
    """
    e = bearing_errors_from_offsets(to_leader, alpha, theta_ref)
    r2 = np.einsum("...k,...k->...", to_leader, to_leader)
    ok = r2 > _BEARING_EPS2
    scale = np.where(ok, e / np.where(ok, r2, 1.0), 0.0)
    g = np.empty(to_leader.shape, dtype=np.result_type(to_leader, float))
    g[..., 0] = -scale * to_leader[..., 1]
    g[..., 1] = scale * to_leader[..., 0]
    return g


def _leader_offsets(p: np.ndarray, theta_ref, leader: int):
    """``p_leader − p_i`` (..., N, 2) and θ_ref broadcast over the agents."""
    theta_ref = np.asarray(theta_ref)
    if theta_ref.ndim:
        theta_ref = theta_ref[..., None]
    return p[..., leader : leader + 1, :] - p, theta_ref


def orientation_gradient(
    p: np.ndarray, alpha: np.ndarray, theta_ref: np.ndarray | float, leader: int = 0
) -> np.ndarray:
    """∇_{p_i} J_α for every agent (B, N, 2); the leader's row is zero."""
    to_leader, theta_ref = _leader_offsets(p, theta_ref, leader)
    g = orientation_gradient_from_offsets(to_leader, alpha, theta_ref)
    g[..., leader, :] = 0.0
    return g


def orientation_potential(
    p: np.ndarray, alpha: np.ndarray, theta_ref: np.ndarray | float, leader: int = 0
) -> np.ndarray:
    """J_α = ½ Σ_{i≠leader} e_i², shape (B,)."""
    to_leader, theta_ref = _leader_offsets(p, theta_ref, leader)
    e = bearing_errors_from_offsets(to_leader, alpha, theta_ref)
    e[..., leader] = 0.0
    return 0.5 * np.einsum("...i,...i->...", e, e)


# ------------------------------------------------------------------ obstacles
def obstacle_gradient_from_offsets(
    offsets: np.ndarray, valid: np.ndarray, delta_io: float
) -> np.ndarray:
    """∇_{p_i} J_o from offsets ``p_o − p_i`` to each obstacle's nearest point (eq. 10).

    | arg | shape | unit |
    |---|---|---|
    | offsets | (..., K, 2) | m |
    | valid | (..., K) bool: a real obstacle in that slot | |
    | delta_io | scalar | m |
    | return | (..., 2) | m³ |

    Only obstacles closer than δ_io count.
    """
    sq = np.einsum("...k,...k->...", offsets, offsets)
    d2 = delta_io * delta_io
    w = np.where(valid & (sq < d2), sq - d2, 0.0)
    return -np.einsum("...mk,...m->...k", offsets, w)


def obstacle_potential_from_offsets(
    offsets: np.ndarray, valid: np.ndarray, delta_io: float
) -> np.ndarray:
    """J_o's share of agent i: ¼ Σ_o (‖p_i − p_o‖² − δ_io²)² over obstacles in range."""
    sq = np.einsum("...k,...k->...", offsets, offsets)
    d2 = delta_io * delta_io
    w = np.where(valid & (sq < d2), sq - d2, 0.0)
    return 0.25 * np.einsum("...m,...m->...", w, w)


# ----------------------------------------------------------------------- goal
def goal_gradient_from_offset(to_goal: np.ndarray) -> np.ndarray:
    """∇_{p_l} J_g = (p_l − p_g)‖p_l − p_g‖² from ``to_goal = p_g − p_l`` (..., 2) (eq. 12)."""
    sq = np.einsum("...k,...k->...", to_goal, to_goal)
    return -to_goal * sq[..., None]


def goal_potential_from_offset(to_goal: np.ndarray) -> np.ndarray:
    """J_g = ¼ ‖p_l − p_g‖⁴ (eq. 11 with δ_lg = 0)."""
    sq = np.einsum("...k,...k->...", to_goal, to_goal)
    return 0.25 * sq * sq
