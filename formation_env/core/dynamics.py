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

from ._math import sin_cos, wrap_angle
from .kernel_layout import ROBOT_MODELS as _MODEL_CODES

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
    s0, c0 = sin_cos(th)
    # Axle position A = C − d (cos θ, sin θ); A moves on an arc.
    ax, ay = x - offset * c0, y - offset * s0
    dth = omega * dt
    th1 = th + dth
    s1, c1 = sin_cos(th1)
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


class RobotModel:
    """One kind of robot: how a normalised action moves it (the numpy reference).

    | member | meaning |
    |---|---|
    | name | the config's ``dynamics`` value |
    | kernel | the robot's code in the compiled substep kernel (``kernel_layout.ROBOT_MODELS``; −1: numpy only) |
    | control | which of the paper's laws drives it: ``"kanayama"`` (v, ω) or ``"velocity"`` (vx, vy) |
    | noise_batch_axis | the axis of ``noise_shape(B, N)`` that counts the envs (per-row generators draw each env's part) |
    | noise_shape(B, N) | standard normals drawn per integration step for ``actuator_noise`` |
    | advance(pose, a, cfg, frozen, z) | one integration step → (pose, command) |
    | command_bounds(cfg) | (lo, hi) of the observed command |

    ``a`` is the clipped action (B, N, 2), ``frozen`` (B, N) robots get a zero
    command, ``z`` the draws of ``noise_shape`` (None without actuator noise).
    Register another with :func:`register_robot_model`; ``kernel = -1`` models run
    their ``advance`` in every step (the compiled plan then steps on numpy).
    """

    name: str = ""
    kernel: int = -1
    control: str = "kanayama"
    noise_batch_axis: int = 0  # the axis of noise_shape(B, N) that is B

    def noise_shape(self, B: int, N: int) -> tuple[int, ...]:
        raise NotImplementedError

    def advance(self, pose, a, cfg, frozen, z):
        raise NotImplementedError

    def command_bounds(self, cfg):
        raise NotImplementedError


class Unicycle(RobotModel):
    """Eq. 15: (v, ω) = (a₀·v_limit, a₁·omega_limit), noise multiplies each."""

    name, kernel, noise_batch_axis = "unicycle", _MODEL_CODES.at.unicycle, 1

    def noise_shape(self, B, N):
        return (2, B, N)  # v then ω

    def advance(self, pose, a, cfg, frozen, z):
        v, w = scale_unicycle_action(a, cfg.v_limit, cfg.omega_limit)
        if z is not None:
            v = v * (1.0 + cfg.actuator_noise * z[0])
            w = w * (1.0 + cfg.actuator_noise * z[1])
        v = np.where(frozen, 0.0, v)
        w = np.where(frozen, 0.0, w)
        return unicycle_step(pose, v, w, cfg.dt, cfg.offset), np.stack([v, w], -1)

    def command_bounds(self, cfg):
        k = 1 + 5 * cfg.actuator_noise
        return ([-cfg.v_limit * k, -cfg.omega_limit * k], [cfg.v_limit * k, cfg.omega_limit * k])


class Holonomic(RobotModel):
    """Material points: velocity (a₀, a₁)·v_limit, speed capped at v_limit, θ unchanged."""

    name, kernel, control = "holonomic", _MODEL_CODES.at.holonomic, "velocity"

    def noise_shape(self, B, N):
        return (B, N, 2)

    def advance(self, pose, a, cfg, frozen, z):
        vel = scale_holonomic_action(a, cfg.v_limit)
        if z is not None:
            vel = vel * (1.0 + cfg.actuator_noise * z)
        vel = np.where(frozen[..., None], 0.0, vel)
        return holonomic_step(pose, vel, cfg.dt), vel

    def command_bounds(self, cfg):
        lim = cfg.v_limit * (1 + 5 * cfg.actuator_noise)
        return (-lim, lim)


ROBOT_MODELS: dict[str, RobotModel] = {m.name: m for m in (Unicycle(), Holonomic())}


def robot_model(name: str) -> RobotModel:
    """The registered model called ``name`` (``ValueError`` listing them otherwise)."""
    try:
        return ROBOT_MODELS[name]
    except (KeyError, TypeError):
        raise ValueError(f"dynamics must be one of {sorted(ROBOT_MODELS)}, got {name!r}.") from None


def register_robot_model(model: RobotModel) -> None:
    """Make ``model`` available as ``FormationConfig(dynamics=model.name)``."""
    if not isinstance(model, RobotModel) or not model.name:
        raise ValueError("register_robot_model takes a RobotModel instance with a name.")
    if model.name in ROBOT_MODELS:
        raise ValueError(f"A robot model named {model.name!r} exists already.")
    ROBOT_MODELS[model.name] = model
