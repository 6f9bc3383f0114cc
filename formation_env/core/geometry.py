"""Obstacles and the batched geometry queries on them.

An obstacle is a set of *parts*; each part is a capsule: a segment from
``a`` to ``b`` thickened by a radius ``r`` [m]. A wall segment has ``r = 0``,
a circle is a zero-length segment with ``r > 0``, a polygon is its closed
outline (a wall along each edge) and the paper's Π-shaped obstacle is three
segments. An obstacle is one thing for the potentials: the point nearest an
agent is taken over all its parts (SPEC §1: one nearest point, one term).

Packed form used by the batched core (``O`` obstacles of at most ``S`` parts):

| array | shape | unit | meaning |
|---|---|---|---|
| parts | (B, O, S, 5) | m | ax, ay, bx, by, r |
| part_mask | (B, O, S) | bool | the part exists |
| active | (B, O) | bool | the obstacle is present now |
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._math import sin_cos

# Padding parts sit far away so that they are never the nearest one.
_FAR = 1e9


@dataclass(frozen=True)
class Obstacle:
    """One obstacle made of capsule parts ``(ax, ay, bx, by, r)`` [m].

    Build it with :meth:`segment`, :meth:`polyline`, :meth:`polygon`,
    :meth:`circle` or :meth:`pi_shape`; each checks its geometry.
    """

    parts: tuple[tuple[float, float, float, float, float], ...]
    name: str = "obstacle"

    def __post_init__(self) -> None:
        if len(self.parts) == 0:
            raise ValueError(f"Obstacle {self.name!r} has no parts; give it at least one segment.")
        for k, part in enumerate(self.parts):
            if len(part) != 5:
                raise ValueError(
                    f"Obstacle {self.name!r} part {k} has {len(part)} numbers; "
                    "each part is (ax, ay, bx, by, radius)."
                )
            if not all(math.isfinite(v) for v in part):
                raise ValueError(f"Obstacle {self.name!r} part {k} is not finite: {part}.")
            ax, ay, bx, by, r = part
            if r < 0:
                raise ValueError(f"Obstacle {self.name!r} part {k} has negative radius {r}.")
            if math.hypot(bx - ax, by - ay) < 1e-9 and r <= 0:
                raise ValueError(
                    f"Obstacle {self.name!r} part {k} is degenerate: a zero-length segment "
                    "with zero radius. Give two distinct end points or a positive radius."
                )

    # ----------------------------------------------------------- builders
    @classmethod
    def segment(cls, a, b, name: str = "segment") -> Obstacle:
        """A wall from ``a`` to ``b`` [m]."""
        (ax, ay), (bx, by) = np.asarray(a, float), np.asarray(b, float)
        return cls(((float(ax), float(ay), float(bx), float(by), 0.0),), name)

    @classmethod
    def polyline(cls, points, name: str = "polyline") -> Obstacle:
        """Walls joining consecutive ``points`` (K, 2) [m], open."""
        pts = np.asarray(points, float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ValueError(f"{name}: points must have shape (K>=2, 2), got {pts.shape}.")
        parts = tuple(
            (float(p[0]), float(p[1]), float(q[0]), float(q[1]), 0.0)
            for p, q in zip(pts[:-1], pts[1:])
        )
        return cls(parts, name)

    @classmethod
    def polygon(cls, vertices, name: str = "polygon") -> Obstacle:
        """The closed outline of a polygon with ``vertices`` (K>=3, 2) [m]."""
        v = np.asarray(vertices, float)
        if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3:
            raise ValueError(f"{name}: a polygon needs vertices of shape (K>=3, 2), got {v.shape}.")
        area = 0.5 * abs(np.dot(v[:, 0], np.roll(v[:, 1], -1)) - np.dot(v[:, 1], np.roll(v[:, 0], -1)))
        if area < 1e-9:
            raise ValueError(f"{name}: the polygon has zero area; its vertices are collinear.")
        return cls.polyline(np.vstack([v, v[:1]]), name)

    @classmethod
    def circle(cls, center, radius: float, name: str = "circle") -> Obstacle:
        """A disc of ``radius`` [m] about ``center`` [m]."""
        if not radius > 0:
            raise ValueError(f"{name}: circle radius must be > 0, got {radius}.")
        cx, cy = np.asarray(center, float)
        return cls(((float(cx), float(cy), float(cx), float(cy), float(radius)),), name)

    @classmethod
    def pi_shape(
        cls, center, width: float, depth: float, heading: float = 0.0, name: str = "pi"
    ) -> Obstacle:
        """A Π: a bar of ``width`` [m] and two legs of ``depth`` [m].

        ``center`` is the middle of the bar; with ``heading = 0`` the bar is
        horizontal and the legs hang down (−y), i.e. the opening faces −y.
        ``heading`` [rad] rotates the whole shape about ``center``.
        """
        if not (width > 0 and depth > 0):
            raise ValueError(f"{name}: width and depth must be > 0, got {width}, {depth}.")
        w, d = width / 2.0, depth
        local = np.array([[-w, -d], [-w, 0.0], [w, 0.0], [w, -d]])
        s, c = sin_cos(heading)
        cx, cy = np.asarray(center, float)
        pts = np.stack([local[:, 0] * c - local[:, 1] * s + cx, local[:, 0] * s + local[:, 1] * c + cy], -1)
        return cls.polyline(pts, name)

    # ------------------------------------------------------------- helpers
    def as_array(self) -> np.ndarray:
        """Parts as a (S, 5) float array."""
        return np.asarray(self.parts, dtype=float)

    def outline(self, n_arc: int = 24) -> list[np.ndarray]:
        """Polylines (each (K, 2)) that draw the obstacle, for rendering."""
        lines = []
        for ax, ay, bx, by, r in self.parts:
            if r > 0:
                t = np.linspace(0, 2 * np.pi, n_arc + 1)
                if math.hypot(bx - ax, by - ay) < 1e-9:
                    lines.append(np.stack([ax + r * np.cos(t), ay + r * np.sin(t)], -1))
                else:  # capsule: its two rims and caps, roughly
                    lines.append(np.array([[ax, ay], [bx, by]]))
            else:
                lines.append(np.array([[ax, ay], [bx, by]]))
        return lines


def pack_obstacles(
    per_env: list[list[Obstacle]] | list[tuple[Obstacle, ...]],
    max_obstacles: int | None = None,
    max_parts: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Pack lists of obstacles (one list per env) into padded arrays.

    Returns ``parts (B, O, S, 5)`` and ``part_mask (B, O, S)``; an env with
    fewer obstacles gets padding parts that are masked out.
    """
    B = len(per_env)
    O = max([len(obs) for obs in per_env] + [max_obstacles or 0, 1])
    S = max([len(o.parts) for obs in per_env for o in obs] + [max_parts or 0, 1])
    parts = np.full((B, O, S, 5), _FAR)
    parts[..., 4] = 0.0
    mask = np.zeros((B, O, S), bool)
    for b, obs in enumerate(per_env):
        for o, ob in enumerate(obs):
            arr = ob.as_array()
            parts[b, o, : len(arr)] = arr
            mask[b, o, : len(arr)] = True
    return parts, mask


def nearest_points(
    p: np.ndarray, parts: np.ndarray, part_mask: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The point of each obstacle nearest to each agent, and its signed distance.

    | arg | shape | unit |
    |---|---|---|
    | p | (B, N, 2) | m |
    | parts | (B, O, S, 5) | m |
    | part_mask | (B, O, S) | bool |
    | return nearest | (B, N, O, 2) | m |
    | return distance | (B, N, O) | m, negative inside a capsule; +inf if the obstacle has no part |

    Inside a capsule (distance < 0) the nearest point is still on its rim.
    """
    a = parts[:, None, :, :, 0:2]  # (B,1,O,S,2)
    ab = parts[:, None, :, :, 2:4] - a
    r = parts[:, None, :, :, 4]
    ap = p[:, :, None, None, :] - a  # (B,N,O,S,2)
    ab2 = np.einsum("...k,...k->...", ab, ab)
    t = np.einsum("...k,...k->...", ap, ab) / np.where(ab2 > 0, ab2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    q = a + t[..., None] * ab  # nearest point on the axis segment
    pq = p[:, :, None, None, :] - q
    dist_axis = np.sqrt(np.einsum("...k,...k->...", pq, pq))
    dist = dist_axis - r
    dist = np.where(part_mask[:, None], dist, np.inf)
    # Gather the nearest part of each (agent, obstacle) with one flat index: the same values
    # as ``take_along_axis`` on each array, for a fraction of its per-call cost at small B.
    S = dist.shape[-1]
    k = np.argmin(dist, axis=-1).ravel()  # (B·N·O,)
    flat = np.arange(k.size) * S + k
    out_shape = dist.shape[:-1]
    d = dist.reshape(-1)[flat].reshape(out_shape)
    qk = q.reshape(-1, 2)[flat].reshape(out_shape + (2,))
    pqk = pq.reshape(-1, 2)[flat].reshape(out_shape + (2,))
    rk = np.broadcast_to(r, dist.shape).reshape(-1)[flat].reshape(out_shape)
    dak = dist_axis.reshape(-1)[flat].reshape(out_shape)
    # Move from the axis to the rim along the agent's direction.
    unit = pqk / np.where(dak > 0, dak, 1.0)[..., None]
    nearest = qk + rk[..., None] * unit
    return nearest, d


def pairwise_distances(p: np.ndarray) -> np.ndarray:
    """‖p_i − p_j‖ for all pairs: (B, N, N) [m] from p (B, N, 2)."""
    diff = p[:, :, None, :] - p[:, None, :, :]
    return np.sqrt(np.einsum("...k,...k->...", diff, diff))


def agent_collisions(p: np.ndarray, radius: float) -> np.ndarray:
    """How many other agents each agent overlaps: (B, N) int (discs of ``radius`` [m])."""
    d = pairwise_distances(p)
    n = p.shape[1]
    hit = d < 2.0 * radius
    hit[:, np.arange(n), np.arange(n)] = False
    return hit.sum(-1)
