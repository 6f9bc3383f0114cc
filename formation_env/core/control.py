"""The paper's control pieces, batched: reference carts and the Kanayama law.

These are the maths of the scripted baseline (``baselines/``); they live in
the core so that the baseline, tests and analysis share one copy.

| symbol | meaning | unit |
|---|---|---|
| g | ∇J at an agent | m³ (units of the potential's gradient) |
| v_max | the speed of the fastest cart under eq. 21 | m/s |
| k1, k2, k3 | Kanayama gains | 1/s, 1/m², 1/m |
"""

from __future__ import annotations

import numpy as np

from ._math import atan2, sin_cos, wrap_angle


def cart_velocity(
    gradient: np.ndarray,
    v_max: float,
    mode: str = "normalize",
    include: np.ndarray | None = None,
    gain: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Reference heading θ_r and speed v_r of each cart from its gradient (eq. 19-21).

    | arg | shape | meaning |
    |---|---|---|
    | gradient | (B, N, 2) | ∇_{p_i} J |
    | include | (B, N) bool | which agents take part in eq. 21's max (default all) |
    | return theta_r, v_r | (B, N) each | rad, m/s |

    ``mode="normalize"`` is eq. 21: v_r,i = ‖g_i‖ / max_j ‖g_j‖ · v_max (the
    fastest cart always runs at v_max). ``mode="saturate"`` is the gentler
    alternative v_r,i = min(gain·‖g_i‖, v_max), which lets the formation come
    to rest. Where every gradient is zero the carts stand still.
    """
    norm = np.sqrt(np.einsum("...k,...k->...", gradient, gradient))
    theta_r = atan2(-gradient[..., 1], -gradient[..., 0])
    if mode == "normalize":
        ref = norm if include is None else np.where(include, norm, 0.0)
        top = ref.max(axis=-1, keepdims=True)
        v_r = np.where(top > 0, norm / np.where(top > 0, top, 1.0), 0.0) * v_max
    elif mode == "saturate":
        v_r = np.minimum(gain * norm, v_max)
    else:
        raise ValueError(f"Unknown cart speed mode {mode!r}; use 'normalize' (eq. 21) or 'saturate'.")
    return theta_r, v_r


def advance_carts(
    carts: np.ndarray, theta_r: np.ndarray, v_r: np.ndarray, dt: float
) -> np.ndarray:
    """Eq. 22: move carts (B, N, 3) = (x_r, y_r, θ_r) along θ_r at v_r for ``dt`` [s]."""
    out = np.empty_like(carts)
    s, c = sin_cos(theta_r)
    out[..., 0] = carts[..., 0] + v_r * c * dt
    out[..., 1] = carts[..., 1] + v_r * s * dt
    out[..., 2] = theta_r
    return out


def tracking_error(pose: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Eq. 16: (e1, e2, e3) of reference ``ref`` seen from ``pose`` (both (..., 3))."""
    s, c = sin_cos(pose[..., 2])
    dx = ref[..., 0] - pose[..., 0]
    dy = ref[..., 1] - pose[..., 1]
    e = np.empty(np.broadcast_shapes(pose.shape, ref.shape))
    e[..., 0] = c * dx + s * dy
    e[..., 1] = -s * dx + c * dy
    e[..., 2] = wrap_angle(ref[..., 2] - pose[..., 2])
    return e


def kanayama_control(
    pose: np.ndarray,
    ref: np.ndarray,
    v_r: np.ndarray,
    omega_r: np.ndarray | float,
    k1: float,
    k2: float,
    k3: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 17: v = v_r cos e3 + k1 e1, ω = ω_r + k2 v_r e2 + k3 v_r sin e3.

    | arg | shape | unit |
    |---|---|---|
    | pose, ref | (..., 3) | m, m, rad |
    | v_r, omega_r | (...) | m/s, rad/s |
    | return v, ω | (...) | m/s, rad/s |
    """
    e = tracking_error(pose, ref)
    s3, c3 = sin_cos(e[..., 2])
    v = v_r * c3 + k1 * e[..., 0]
    w = omega_r + k2 * v_r * e[..., 1] + k3 * v_r * s3
    return v, w
