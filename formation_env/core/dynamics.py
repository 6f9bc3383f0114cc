"""Robot kinematics, batched over (B, N) (SPEC eq. 15).

Two kinds of robot:

* ``unicycle``: pose (x, y, θ) of the reference point C that lies ``d`` [m]
  ahead of the wheel axle (``d = 0`` is the plain unicycle). Inputs are the
  forward speed ``v`` [m/s] of the axle and the turn rate ``ω`` [rad/s]:
  ``ẋ = v cos θ − d ω sin θ``, ``ẏ = v sin θ + d ω cos θ``, ``θ̇ = ω``.
* ``holonomic``: the paper's "material points" (Fig. 4-5); inputs are the
  velocity (vx, vy) [m/s]; θ is left unchanged.

Both are integrated *exactly* for inputs held constant over the step (zero
order hold): the axle moves on a circular arc of radius v/ω, so a constant
command draws an exact circle and ω = 0 an exact straight line. With the
paper's Δt = 0.01 s this differs from the paper's forward Euler by O(Δt²).
"""

from __future__ import annotations

import numpy as np

from ._math import wrap_angle

# Below this |ω·Δt| [rad] the arc is integrated with a series expansion.
_SMALL_TURN = 1e-6


def unicycle_step(
    pose: np.ndarray, v: np.ndarray, omega: np.ndarray, dt: float, offset: float = 0.0
) -> np.ndarray:
    """Advance unicycle poses by ``dt`` [s].

    | arg | shape | unit |
    |---|---|---|
    | pose | (..., 3) x, y, θ of point C | m, m, rad |
    | v, omega | (...) | m/s, rad/s |
    | offset | scalar d | m |
    | return | (..., 3), θ wrapped to (−π, π] | |
    """
    x, y, th = pose[..., 0], pose[..., 1], pose[..., 2]
    c0, s0 = np.cos(th), np.sin(th)
    # Axle position A = C − d (cos θ, sin θ); A moves on an arc.
    ax, ay = x - offset * c0, y - offset * s0
    dth = omega * dt
    th1 = th + dth
    c1, s1 = np.cos(th1), np.sin(th1)
    small = np.abs(dth) < _SMALL_TURN
    safe = np.where(small, 1.0, dth)
    # sin(θ+Δ) − sin θ = Δ·(cos θ − Δ/2 sin θ) + O(Δ³); likewise for cos.
    fx = np.where(small, c0 - 0.5 * dth * s0, (s1 - s0) / safe)
    fy = np.where(small, s0 + 0.5 * dth * c0, (c0 - c1) / safe)
    ax = ax + v * dt * fx
    ay = ay + v * dt * fy
    out = np.empty(np.broadcast_shapes(pose.shape), dtype=np.result_type(pose, v, float))
    out[..., 0] = ax + offset * c1
    out[..., 1] = ay + offset * s1
    out[..., 2] = wrap_angle(th1)
    return out


def holonomic_step(pose: np.ndarray, velocity: np.ndarray, dt: float) -> np.ndarray:
    """Advance material points by ``velocity`` (..., 2) [m/s] for ``dt`` [s]; θ unchanged."""
    out = pose.copy()
    out[..., 0:2] += velocity * dt
    return out


def scale_unicycle_action(action: np.ndarray, v_limit: float, omega_limit: float):
    """Normalised action (..., 2) in [-1, 1]² → (v [m/s], ω [rad/s])."""
    a = np.clip(action, -1.0, 1.0)
    return a[..., 0] * v_limit, a[..., 1] * omega_limit


def scale_holonomic_action(action: np.ndarray, v_limit: float) -> np.ndarray:
    """Normalised action (..., 2) in [-1, 1]² → velocity (..., 2) [m/s], speed ≤ ``v_limit``."""
    vel = np.clip(action, -1.0, 1.0) * v_limit
    speed = np.sqrt(np.einsum("...k,...k->...", vel, vel))
    over = speed > v_limit
    if np.any(over):
        vel = np.where(over[..., None], vel * (v_limit / np.where(over, speed, 1.0))[..., None], vel)
    return vel
