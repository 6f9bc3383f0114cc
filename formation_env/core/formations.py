"""Desired formations: inter-agent distances δ_ij and leader bearings α_i1.

A :class:`Formation` is defined by desired coordinates in the *formation
frame*: the leader (agent 0) at the origin, the formation pointing along +x
when θ_ref = 0. From them follow δ_ij = ‖c_i − c_j‖ and
α_i1 = atan2(c_1 − c_i) (the bearing from agent i to the leader, measured
from the formation's reference orientation). A formation can also be given
as a distance matrix (plus bearings); it is then checked to be realisable in
the plane and embedded by classical multidimensional scaling.

**Interaction graphs.** By default every pair (i, j) interacts (the complete
graph: the paper's J_δ over all pairs). :meth:`Formation.with_graph` gives a
formation a sparse interaction graph instead: edges (i, j) with their δ_ij,
built from the desired shape (``"delaunay"``: the Delaunay triangulation of
the desired coordinates; an integer k: each agent's k nearest in the desired
shape) or given as an edge list. The graph must be *generically rigid* in the
plane (:func:`check_rigid`), so that meeting δ_ij on its edges fixes the shape
up to a rotation, a translation and a mirror image; otherwise ``ValueError``
names the problem (an out-of-range index, a disconnected or a flexible graph).
With a graph, the observation's neighbour slots, J_δ of the baseline, the
reward's formation term, the distance metric and the renderer's ghost all use
its edges.

The library covers any N: :func:`paper_triangle` (SPEC §4), :func:`triangle`,
:func:`line`, :func:`column`, :func:`wedge`, :func:`diamond`,
:func:`circle`, :func:`grid`.
"""

from __future__ import annotations

import functools
import math
import numbers
from dataclasses import dataclass

import numpy as np

from ._math import atan2, cos, sin, sin_cos, wrap_angle

# Tolerance [m] for a distance matrix to count as realisable in the plane.
REALISABLE_TOL = 1e-6
# Seed of the generic placement the rigidity check draws (fixed: the check is deterministic).
RIGIDITY_SEED = 20240
# Up to this many agents the rigidity matrix's rank is computed densely (SVD), above by
# the smallest eigenvalues of the sparse RᵀR (shift-invert Lanczos).
DENSE_RIGIDITY_MAX = 150


@dataclass(frozen=True, eq=False)
class Formation:
    """A desired formation of N ≥ 2 agents; agent 0 is the leader.

    | field | shape | unit |
    |---|---|---|
    | coords | (N, 2), leader at the origin, pointing along +x | m |
    | name | str | |
    | edges | (E, 2) int pairs i < j of a rigid interaction graph, or None: the complete graph | |

    Derived (read-only): ``distances`` (N, N) δ_ij [m], ``bearings`` (N,)
    α_i1 [rad] (0 for the leader), ``graph_edges`` (the edges, all pairs when
    complete), :meth:`neighbour_table` (the fixed neighbour slots).
    Give a graph with :meth:`with_graph` (it checks rigidity); ``edges`` given
    directly are checked the same way.
    """

    coords: np.ndarray
    name: str = "custom"
    edges: np.ndarray | None = None

    def __post_init__(self) -> None:
        c = np.array(self.coords, dtype=float)
        if c.ndim != 2 or c.shape[1] != 2:
            raise ValueError(f"Formation coords must have shape (N, 2), got {c.shape}.")
        if len(c) < 2:
            raise ValueError("A formation needs at least 2 agents.")
        if not np.all(np.isfinite(c)):
            raise ValueError("Formation coords must be finite.")
        if np.any(np.abs(c) > 1e6):
            raise ValueError("Formation coords must be within ±1e6 m (a formation, not a map).")
        c = c - c[0]
        d = _distance_matrix(c)
        off = d[~np.eye(len(c), dtype=bool)]
        if off.min() < 1e-6:
            i, j = np.argwhere((d < 1e-6) & ~np.eye(len(c), dtype=bool))[0]
            raise ValueError(
                f"Formation {self.name!r}: agents {i} and {j} have the same desired position; "
                "every agent needs its own place."
            )
        c.setflags(write=False)
        d.setflags(write=False)
        object.__setattr__(self, "coords", c)
        object.__setattr__(self, "_distances", d)
        b = atan2(-c[:, 1], -c[:, 0])
        b[0] = 0.0
        b = wrap_angle(b)
        b.setflags(write=False)
        object.__setattr__(self, "_bearings", b)
        if self.edges is not None:
            e = _edge_array(self.edges, len(c), self.name)
            check_rigid(e, len(c), self.name)
            e.setflags(write=False)
            object.__setattr__(self, "edges", e)

    @property
    def n(self) -> int:
        return len(self.coords)

    @property
    def distances(self) -> np.ndarray:
        return self._distances

    @property
    def bearings(self) -> np.ndarray:
        return self._bearings

    def placed(self, leader_xy, theta_ref: float = 0.0) -> np.ndarray:
        """Desired world positions (N, 2) with the leader at ``leader_xy`` rotated by θ_ref."""
        return _rotate(self.coords, theta_ref) + np.asarray(leader_xy, float)

    def scaled(self, factor: float) -> Formation:
        return Formation(self.coords * factor, f"{self.name}x{factor:g}", self.edges)

    # ------------------------------------------------------- the graph
    @property
    def complete(self) -> bool:
        """Whether every pair interacts (no sparse graph: the paper's formations)."""
        return self.edges is None

    @property
    def graph_edges(self) -> np.ndarray:
        """(E, 2) the interacting pairs i < j: the graph's edges, or all pairs when complete."""
        if self.edges is not None:
            return self.edges
        return np.stack(np.triu_indices(self.n, 1), -1)

    def with_graph(self, graph) -> Formation:
        """This formation with a sparse rigid interaction graph (see the module docstring).

        | ``graph`` | edges |
        |---|---|
        | ``"delaunay"`` | the Delaunay triangulation of the desired coordinates |
        | an int k ≥ 2 | each agent to its k nearest in the desired shape (ties: lower index) |
        | (E, 2) pairs | exactly these (any order; (i, j) and (j, i) are one edge) |
        | None | the complete graph |

        Raises ``ValueError`` when the graph is not generically rigid in the plane.
        """
        if graph is None:
            return Formation(self.coords, self.name)
        if isinstance(graph, str):
            if graph != "delaunay":
                raise ValueError(f"graph must be 'delaunay', an int k (k nearest in the desired "
                                 f"shape) or an edge list, got {graph!r}.")
            edges = delaunay_edges(self.coords)
        elif isinstance(graph, numbers.Integral) and not isinstance(graph, bool):
            edges = knn_edges(self.coords, int(graph))
        else:
            edges = graph
        return Formation(self.coords, self.name, edges)

    def neighbour_table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The fixed neighbour slots of the graph: ``nbr`` (N, M) intp, ``desired`` (N, M) δ_ij [m]
        and ``degree`` (N,) int, M the largest degree.

        Row i lists agent i's graph neighbours in increasing index order; a row shorter
        than M is padded with i itself and δ = 0 (its offset and error are then exactly 0).
        """
        cached = self.__dict__.get("_table")
        if cached is None:
            n = self.n
            e = self.graph_edges
            adj = [[] for _ in range(n)]
            for i, j in e.tolist():
                adj[i].append(j)
                adj[j].append(i)
            deg = np.array([len(a) for a in adj], np.int64)
            m = int(deg.max())
            nbr = np.repeat(np.arange(n, dtype=np.intp)[:, None], m, 1)
            for i, a in enumerate(adj):
                nbr[i, : len(a)] = sorted(a)
            desired = self._distances[np.arange(n)[:, None], nbr]
            for a in (nbr, desired, deg):
                a.setflags(write=False)
            cached = (nbr, desired, deg)
            object.__setattr__(self, "_table", cached)
        return cached

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Formation) or not np.array_equal(self.coords, other.coords):
            return False
        if self.edges is None or other.edges is None:
            return self.edges is None and other.edges is None
        return np.array_equal(self.edges, other.edges)

    def __hash__(self) -> int:
        return hash(self.coords.tobytes())

    def __repr__(self) -> str:
        graph = "" if self.edges is None else f", edges={len(self.edges)}"
        return f"Formation(name={self.name!r}, n={self.n}{graph})"

    # ------------------------------------------------------- constructors
    @classmethod
    def from_distances(
        cls, distances, bearings=None, name: str = "custom", n: int | None = None
    ) -> Formation:
        """A formation from a distance matrix (N, N) [m] and optional bearings α_i1 (N,) [rad].

        The matrix must be symmetric, have a zero diagonal and be realisable
        in the plane (classical MDS embeds it; the embedding must reproduce
        every distance to 1e-6 m). Without bearings the formation's
        orientation is arbitrary (agent 1 is put on the −x side). With
        bearings the embedding is rotated (and mirrored if needed) to match
        them, and they must then agree with the distances.
        """
        d = np.array(distances, dtype=float)
        if d.ndim != 2 or d.shape[0] != d.shape[1]:
            raise ValueError(f"The distance matrix must be square (N, N), got shape {d.shape}.")
        if n is not None and d.shape[0] != n:
            raise ValueError(
                f"The distance matrix is for {d.shape[0]} agents but the env has N = {n}; "
                "give one row and column per agent."
            )
        if not np.all(np.isfinite(d)) or np.any(d < 0):
            raise ValueError("Distances must be finite and non-negative.")
        if not np.allclose(d, d.T, atol=1e-9):
            i, j = np.unravel_index(np.argmax(np.abs(d - d.T)), d.shape)
            raise ValueError(
                f"The distance matrix is not symmetric: δ[{i},{j}] = {d[i, j]} but "
                f"δ[{j},{i}] = {d[j, i]}. Make δ_ij = δ_ji."
            )
        if np.any(np.abs(np.diag(d)) > 1e-12):
            raise ValueError("The distance matrix must have a zero diagonal (δ_ii = 0).")
        coords = _embed_planar(d)
        err = np.abs(_distance_matrix(coords) - d).max()
        if err > REALISABLE_TOL * max(1.0, d.max()):
            raise ValueError(
                f"The distance matrix is not realisable in the plane: the best planar "
                f"embedding misses a distance by {err:.3g} m. Check the triangle "
                "inequalities and that the points can lie in 2-D."
            )
        coords = coords - coords[0]
        if bearings is None:
            # Put agent 1 (the first follower) behind the leader, along −x.
            ang = atan2(coords[1, 1], coords[1, 0])
            coords = _rotate(coords, math.pi - ang)
            return cls(coords, name)
        b = np.asarray(bearings, dtype=float)
        if b.shape != (len(d),):
            raise ValueError(f"bearings must have shape ({len(d)},), got {b.shape}.")
        best = None
        for mirror in (False, True):
            c = coords * np.array([1.0, -1.0]) if mirror else coords
            actual = atan2(-c[1:, 1], -c[1:, 0])
            rot = atan2(sin(b[1:] - actual).mean(), cos(b[1:] - actual).mean())
            cr = _rotate(c, rot)
            res = np.abs(wrap_angle(atan2(-cr[1:, 1], -cr[1:, 0]) - b[1:])).max()
            if best is None or res < best[0]:
                best = (res, cr)
        if best[0] > 1e-6:
            raise ValueError(
                f"The bearings α_i1 do not agree with the distances (off by {best[0]:.3g} rad "
                "at best). Derive both from one set of coordinates."
            )
        return cls(best[1], name)


# ------------------------------------------------------------- graphs
def _edge_array(edges, n: int, name: str = "custom") -> np.ndarray:
    """(E, 2) intp pairs i < j, sorted and unique, or ``ValueError`` naming what is wrong."""
    try:
        e = np.array(edges)
    except (TypeError, ValueError):
        e = None
    if e is None or e.ndim != 2 or e.shape[1] != 2 or len(e) == 0:
        shape = None if e is None else e.shape
        raise ValueError(f"Formation {name!r}: edges must be a non-empty list of (i, j) pairs, "
                         f"shape (E, 2), got shape {shape}.")
    if e.dtype.kind not in "iu":
        if e.dtype.kind != "f" or not np.all(np.isfinite(e)) or np.any(e != np.round(e)):
            raise ValueError(f"Formation {name!r}: edges must hold integer agent indices.")
    e = e.astype(np.int64)
    bad = (e < 0) | (e >= n)
    if bad.any():
        k = int(np.argwhere(bad)[0][0])
        raise ValueError(f"Formation {name!r}: edge {tuple(e[k].tolist())} has an index out of "
                         f"range; agents are 0..{n - 1}.")
    loops = e[:, 0] == e[:, 1]
    if loops.any():
        i = int(e[loops][0, 0])
        raise ValueError(f"Formation {name!r}: edge ({i}, {i}) joins agent {i} to itself; "
                         "an edge needs two different agents.")
    e = np.unique(np.sort(e, axis=1), axis=0)
    return e.astype(np.intp)


def delaunay_edges(coords) -> np.ndarray:
    """(E, 2) the edges i < j of the Delaunay triangulation of ``coords`` (N, 2)."""
    c = np.asarray(coords, float)
    if len(c) < 3:
        return np.stack(np.triu_indices(len(c), 1), -1).astype(np.intp)
    from scipy.spatial import Delaunay

    try:
        s = Delaunay(c).simplices
    except Exception as err:  # collinear points (scipy's QhullError): no triangulation
        raise ValueError("A Delaunay graph needs desired coordinates that are not all on one "
                         f"line ({err.__class__.__name__}); give an edge list instead.") from None
    e = np.concatenate([s[:, [0, 1]], s[:, [1, 2]], s[:, [0, 2]]])
    return np.unique(np.sort(e, axis=1), axis=0).astype(np.intp)


def knn_edges(coords, k: int) -> np.ndarray:
    """(E, 2) each agent joined to its k nearest others in ``coords`` (ties to the lower index)."""
    c = np.asarray(coords, float)
    n = len(c)
    if not 1 <= k <= n - 1:
        raise ValueError(f"graph = k needs 1 <= k <= N - 1 = {n - 1}, got {k}.")
    d = _distance_matrix(c)
    d[np.arange(n), np.arange(n)] = np.inf
    near = np.argsort(d, axis=1, kind="stable")[:, :k]
    e = np.stack([np.repeat(np.arange(n), k), near.ravel()], -1)
    return np.unique(np.sort(e, axis=1), axis=0).astype(np.intp)


def rigidity_rank(edges: np.ndarray, n: int) -> int:
    """Rank of the rigidity matrix of ``edges`` at a generic placement (fixed seed).

    Row (i, j) of the E × 2N matrix holds p_i − p_j at agent i's columns and
    p_j − p_i at j's, for positions drawn uniformly in the unit square by
    ``numpy.random.default_rng(RIGIDITY_SEED)``. Up to ``DENSE_RIGIDITY_MAX``
    agents the rank is the SVD's; above, 2N minus the number of (near-)zero
    eigenvalues of the sparse RᵀR among its 8 smallest (so a result of 2N − 8 or less
    means "at least 5 motions beyond the 3 rigid ones").
    """
    p = np.random.default_rng(RIGIDITY_SEED).random((n, 2))
    d = p[edges[:, 0]] - p[edges[:, 1]]
    rows = np.repeat(np.arange(len(edges)), 4)
    cols = np.stack([2 * edges[:, 0], 2 * edges[:, 0] + 1, 2 * edges[:, 1], 2 * edges[:, 1] + 1],
                    1).ravel()
    vals = np.concatenate([d, -d], 1).ravel()
    if n <= DENSE_RIGIDITY_MAX:
        r = np.zeros((len(edges), 2 * n))
        r[rows, cols] = vals
        return int(np.linalg.matrix_rank(r))
    import scipy.sparse as sp
    from scipy.sparse.linalg import eigsh

    r = sp.csr_matrix((vals, (rows, cols)), shape=(len(edges), 2 * n))
    a = (r.T @ r).tocsc()
    w = eigsh(a, k=8, sigma=-1e-3, which="LM", return_eigenvectors=False)
    tol = 1e-10 * float(a.diagonal().max())
    return 2 * n - int((w < tol).sum())


def check_rigid(edges: np.ndarray, n: int, name: str = "custom") -> None:
    """``ValueError`` unless the graph ``edges`` (E, 2) on n agents is generically rigid in the plane.

    Checked in order: connected (scipy's connected components), at least 2N − 3
    edges, and :func:`rigidity_rank` = 2N − 3 (only the rigid motions move it).
    Results are cached per graph (the check of N = 1000 takes ~0.1 s).
    """
    _check_rigid_cached(np.asarray(edges, np.intp).tobytes(), n, name)


@functools.lru_cache(maxsize=64)
def _check_rigid_cached(key: bytes, n: int, name: str) -> None:
    edges = np.frombuffer(key, np.intp).reshape(-1, 2)
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    adj = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    parts, label = connected_components(adj, directed=False)
    if parts > 1:
        alone = np.flatnonzero(label != label[0])
        raise ValueError(
            f"Formation {name!r}: the interaction graph is disconnected ({parts} parts; e.g. "
            f"agent {int(alone[0])} is not linked to agent 0), so the parts can move apart; "
            "add edges between them, or use graph='delaunay'.")
    need = 2 * n - 3
    if n >= 2 and len(edges) < need:
        raise ValueError(
            f"Formation {name!r}: the interaction graph is flexible: {len(edges)} edges, but a "
            f"rigid graph on N = {n} agents needs at least 2N − 3 = {need}; add edges, or use "
            "graph='delaunay'.")
    rank = rigidity_rank(edges, n) if n >= 3 else need
    if rank < need:
        raise ValueError(
            f"Formation {name!r}: the interaction graph is flexible: its rigidity matrix has rank "
            f"{rank} < 2N − 3 = {need} at a generic placement, so the shape can deform while every "
            "edge keeps its length; add edges (e.g. diagonals), or use graph='delaunay'.")


def _distance_matrix(c: np.ndarray) -> np.ndarray:
    diff = c[:, None] - c[None]
    return np.sqrt((diff**2).sum(-1))


def _rotate(c: np.ndarray, ang: float) -> np.ndarray:
    si, co = sin_cos(ang)  # written out: a matrix product's rounding follows the BLAS build
    return np.stack([c[:, 0] * co - c[:, 1] * si, c[:, 0] * si + c[:, 1] * co], -1)


def _embed_planar(d: np.ndarray) -> np.ndarray:
    """Classical MDS into 2-D."""
    n = len(d)
    j = np.eye(n) - np.ones((n, n)) / n
    g = -0.5 * j @ (d**2) @ j
    w, v = np.linalg.eigh(g)
    idx = np.argsort(w)[::-1][:2]
    lam = np.clip(w[idx], 0.0, None)
    return v[:, idx] * np.sqrt(lam)


# ------------------------------------------------------------- library
def paper_triangle() -> Formation:
    """The paper's 6-agent triangle (SPEC §4), leader at the apex, 1 m sides."""
    c30, s30 = cos(math.pi / 6), sin(math.pi / 6)
    p2 = np.array([-c30, -s30])
    p6 = np.array([-c30, s30])
    coords = np.array([[0.0, 0.0], p2, 2 * p2, [-math.sqrt(3), 0.0], 2 * p6, p6])
    return Formation(coords, "paper_triangle")


def triangle(n: int, spacing: float = 1.0) -> Formation:
    """A filled triangle: rows of 1, 2, 3, … agents behind the apex leader."""
    pts = []
    row = 0
    while len(pts) < n:
        for k in range(row + 1):
            if len(pts) < n:
                pts.append((-row * spacing * math.sqrt(3) / 2, (k - row / 2) * spacing))
        row += 1
    return Formation(np.array(pts), f"triangle{n}")


def line(n: int, spacing: float = 1.0) -> Formation:
    """Side by side (abreast), leader in the middle of the line, along y."""
    offs = np.arange(n) - (n - 1) // 2
    order = np.argsort(np.abs(offs), kind="stable")
    y = offs[order] * spacing
    return Formation(np.stack([np.zeros(n), y], -1), f"line{n}")


def column(n: int, spacing: float = 1.0) -> Formation:
    """One behind the other along −x, leader in front."""
    return Formation(np.stack([-np.arange(n) * spacing, np.zeros(n)], -1), f"column{n}")


def wedge(n: int, spacing: float = 1.0, angle: float = math.pi / 6) -> Formation:
    """A V: two arms behind the leader, each at ``angle`` [rad] from −x."""
    pts = [(0.0, 0.0)]
    k = 1
    while len(pts) < n:
        for side in (1, -1):
            if len(pts) < n:
                pts.append((-k * spacing * cos(angle), side * k * spacing * sin(angle)))
        k += 1
    return Formation(np.array(pts), f"wedge{n}")


def diamond(n: int = 4, spacing: float = 1.0) -> Formation:
    """A rhombus lattice behind the leader, rows 1, 2, …, m, …, 2, 1 (n = 4: the classic diamond)."""
    m = 1
    while m * m < n:
        m += 1
    widths = list(range(1, m + 1)) + list(range(m - 1, 0, -1))
    h = spacing * math.sqrt(3) / 2
    pts = [
        (-k * h, (j - (w - 1) / 2) * spacing) for k, w in enumerate(widths) for j in range(w)
    ][:n]
    return Formation(np.array(pts), f"diamond{n}")


def circle(n: int, radius: float = 1.0) -> Formation:
    """Agents evenly on a circle; the leader at its front (+x)."""
    a = 2 * math.pi * np.arange(n) / n
    pts = np.stack([radius * cos(a) - radius, radius * sin(a)], -1)
    return Formation(pts, f"circle{n}")


def grid(n: int, spacing: float = 1.0, cols: int | None = None) -> Formation:
    """Rows of ``cols`` agents behind the leader (front-left corner)."""
    cols = cols or int(math.ceil(math.sqrt(n)))
    k = np.arange(n)
    pts = np.stack([-(k // cols) * spacing, -(k % cols) * spacing], -1).astype(float)
    return Formation(pts, f"grid{n}")


LIBRARY = {
    "triangle": triangle,
    "line": line,
    "column": column,
    "wedge": wedge,
    "diamond": diamond,
    "circle": lambda n, spacing=1.0: circle(n, spacing / (2 * sin(math.pi / n))),
    "grid": grid,
}


def make_formation(name: str, n: int, spacing: float = 1.0, graph=None) -> Formation:
    """A library formation by name for ``n`` agents with neighbour ``spacing`` [m].

    ``"paper_triangle"`` is the paper's 6-agent triangle (``n`` must be 6).
    ``graph`` (see :meth:`Formation.with_graph`): None, the complete graph, or a
    sparse rigid interaction graph.
    """
    if name == "paper_triangle":
        if n != 6:
            raise ValueError(f"paper_triangle has 6 agents, not {n}; use 'triangle' for other N.")
        f = paper_triangle().scaled(spacing) if spacing != 1.0 else paper_triangle()
    elif name not in LIBRARY:
        raise ValueError(f"Unknown formation {name!r}; choose one of {sorted(LIBRARY) + ['paper_triangle']}.")
    else:
        f = LIBRARY[name](n, spacing)
    return f if graph is None else f.with_graph(graph)


def disc(n: int, spacing: float = 1.0) -> Formation:
    """A filled disc: a triangular lattice of ``spacing`` [m], the n lattice points nearest its
    centre; the leader at the front (largest x, then smallest |y|)."""
    r = int(math.ceil(math.sqrt(n))) + 2
    h = math.sqrt(3) / 2
    pts = np.array([((j + 0.5 * (k % 2)) * spacing, k * h * spacing)
                    for k in range(-r, r + 1) for j in range(-r, r + 1)])
    d2 = np.round((pts**2).sum(1), 9)
    order = np.lexsort((atan2(pts[:, 1], pts[:, 0]), d2))
    pts = pts[order[:n]]
    lead = int(np.lexsort((np.abs(pts[:, 1]), -np.round(pts[:, 0], 9)))[0])
    pts[[0, lead]] = pts[[lead, 0]]
    return Formation(pts, f"disc{n}")


LIBRARY["disc"] = disc
