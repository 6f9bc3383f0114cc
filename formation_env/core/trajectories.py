"""Time-indexed reference trajectories for the leader's goal p_g(t).

Each trajectory is a frozen dataclass with ``position(t)`` for an array of
times ``t`` [s] → positions (..., 2) [m]. The batched core samples it once
per episode into a table at the integration step (``table(n, dt)``), so that
stepping costs one array lookup; past its end a trajectory holds its last
point.

| class | parameters |
|---|---|
| :class:`StaticGoal` | point [m] |
| :class:`Line` | start [m], heading [rad], speed [m/s] |
| :class:`Sine` | start [m], heading [rad], speed [m/s] along the axis, amplitude [m], period [s] |
| :class:`Circle` | center [m], radius [m], speed [m/s], phase [rad] |
| :class:`Lemniscate` | center [m], scale [m], period [s] |
| :class:`Waypoints` | points (K, 2) [m], speed [m/s] |
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._math import cos, sin


def _finite(name: str, **values) -> None:
    for k, v in values.items():
        if not np.all(np.isfinite(np.asarray(v, float))):
            raise ValueError(f"{name}: {k} must be finite, got {v!r}.")


def _positive(name: str, **values) -> None:
    for k, v in values.items():
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name}: {k} must be > 0, got {v!r}.")


@dataclass(frozen=True)
class Trajectory:
    """Base class: a goal position as a function of time."""

    def position(self, t: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def table(self, n: int, dt: float) -> np.ndarray:
        """Positions at t = 0, dt, …, (n−1)·dt: (n, 2) [m]."""
        return self.position(np.arange(n) * dt)


@dataclass(frozen=True)
class StaticGoal(Trajectory):
    point: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        _finite("StaticGoal", point=self.point)

    def position(self, t):
        t = np.asarray(t, float)
        return np.broadcast_to(np.asarray(self.point, float), t.shape + (2,)).copy()


@dataclass(frozen=True)
class Line(Trajectory):
    start: tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0
    speed: float = 0.25

    def __post_init__(self):
        _finite("Line", start=self.start, heading=self.heading)
        _positive("Line", speed=self.speed)

    def position(self, t):
        t = np.asarray(t, float)[..., None]
        u = np.array([cos(self.heading), sin(self.heading)])
        return np.asarray(self.start, float) + self.speed * t * u


@dataclass(frozen=True)
class Sine(Trajectory):
    start: tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0
    speed: float = 0.25
    amplitude: float = 1.5
    period: float = 40.0

    def __post_init__(self):
        _finite("Sine", start=self.start, heading=self.heading, amplitude=self.amplitude)
        _positive("Sine", speed=self.speed, period=self.period)

    def position(self, t):
        t = np.asarray(t, float)
        s = self.speed * t
        lat = self.amplitude * sin(2 * math.pi * t / self.period)
        c, si = cos(self.heading), sin(self.heading)
        x = self.start[0] + c * s - si * lat
        y = self.start[1] + si * s + c * lat
        return np.stack([x, y], -1)


@dataclass(frozen=True)
class Circle(Trajectory):
    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 3.0
    speed: float = 0.25
    phase: float = -math.pi / 2

    def __post_init__(self):
        _finite("Circle", center=self.center, phase=self.phase)
        _positive("Circle", radius=self.radius, speed=self.speed)

    def position(self, t):
        a = self.phase + self.speed / self.radius * np.asarray(t, float)
        return np.stack(
            [self.center[0] + self.radius * cos(a), self.center[1] + self.radius * sin(a)], -1
        )


@dataclass(frozen=True)
class Lemniscate(Trajectory):
    """Lemniscate of Gerono: x = s·sin(φ), y = s·sin(φ)cos(φ), φ = 2πt/period."""

    center: tuple[float, float] = (0.0, 0.0)
    scale: float = 4.0
    period: float = 80.0

    def __post_init__(self):
        _finite("Lemniscate", center=self.center)
        _positive("Lemniscate", scale=self.scale, period=self.period)

    def position(self, t):
        ph = 2 * math.pi * np.asarray(t, float) / self.period
        return np.stack(
            [
                self.center[0] + self.scale * sin(ph),
                self.center[1] + self.scale * sin(ph) * cos(ph),
            ],
            -1,
        )


@dataclass(frozen=True)
class Waypoints(Trajectory):
    """Through ``points`` in order at constant ``speed``; holds the last point."""

    points: tuple[tuple[float, float], ...] = field(default=((0.0, 0.0),))
    speed: float = 0.25

    def __post_init__(self):
        pts = np.asarray(self.points, float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) == 0:
            raise ValueError(
                f"Waypoints: points must have shape (K>=1, 2), got {pts.shape}; "
                "give at least one (x, y) point."
            )
        _finite("Waypoints", points=pts)
        _positive("Waypoints", speed=self.speed)
        object.__setattr__(self, "points", tuple(map(tuple, pts.tolist())))

    def position(self, t):
        pts = np.asarray(self.points, float)
        t = np.asarray(t, float)
        if len(pts) == 1:
            return np.broadcast_to(pts[0], t.shape + (2,)).copy()
        seg = np.sqrt(((pts[1:] - pts[:-1]) ** 2).sum(-1))
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        s = np.clip(self.speed * t, 0.0, arc[-1])
        return np.stack([np.interp(s, arc, pts[:, 0]), np.interp(s, arc, pts[:, 1])], -1)


class GoalTable:
    """The goal at integration step k (t = k·dt) for k = 0..n−1, held at its last point after.

    Up to :attr:`MAX_ROWS` steps the trajectory is sampled once into a table
    (stepping costs one lookup); longer horizons keep only the first
    :attr:`MAX_ROWS` rows and evaluate ``position(k·dt)`` for later steps, so memory
    does not grow with the horizon. Both give the same numbers: ``table(n, dt)`` is
    ``position(arange(n)·dt)``, elementwise.
    """

    MAX_ROWS = 1 << 20  # 16 MiB of goals at most

    def __init__(self, trajectory: Trajectory, n: int, dt: float):
        if not isinstance(trajectory, Trajectory):
            raise ValueError(f"trajectory must be a Trajectory, got {type(trajectory).__name__}.")
        self.trajectory, self.n, self.dt = trajectory, int(n), float(dt)
        rows = min(self.n, self.MAX_ROWS)
        self.table = np.ascontiguousarray(trajectory.table(rows, dt), dtype=float)
        if not np.all(np.isfinite(self.table)):
            raise ValueError("The trajectory produced non-finite points.")
        self.complete = rows == self.n

    def at(self, steps) -> np.ndarray:
        """(..., 2) goals at integration steps ``steps`` (an int array) [m]."""
        k = np.asarray(np.minimum(steps, self.n - 1))
        if self.complete or k.max(initial=0) < len(self.table):
            return self.table[k]
        out = self.table[np.minimum(k, len(self.table) - 1)]
        late = k >= len(self.table)
        if np.any(late):
            pts = np.asarray(self.trajectory.position(k[late] * self.dt), float)
            if not np.all(np.isfinite(pts)):
                raise ValueError("The trajectory produced non-finite points.")
            out[late] = pts
        return out

    def path(self, max_points: int = 4096) -> np.ndarray:
        """(P, 2) points along the whole horizon, for drawing [m]."""
        if self.complete:
            return self.table
        k = np.unique(np.linspace(0, self.n - 1, max_points).round().astype(np.int64))
        return self.at(k)
