"""Sensing: offsets to the observed agents, obstacle distances and contacts (numpy reference).

:func:`numpy_sense` computes the sensing dict that observations, rewards and
metrics share; the compiled ``sense`` kernel (``_numba_kernels.sense``)
computes the same numbers in the same order. :func:`neighbour_indices` picks
each agent's k nearest others in the neighbour-limited mode.

| key | shape | meaning |
|---|---|---|
| others | (B, N, M, 2) | p_j − p_i of the observed agents (M = N−1, or k nearest) |
| dist | (B, N, M) | their distances [m] |
| neighbours, desired | (1 or B, N, M) | their indices and δ_ij [m] |
| formation_error | (B, N) or None | mean abs(dist − desired) (the kernels' by-product; None on numpy) |
| nearest, obstacle_dist | (B, N, O, 2), (B, N, O) | nearest point of each obstacle, distance [m] (inf: absent) |
| obstacle_hits, agent_hits | (B, N) int | obstacles touched, robots overlapped now (in neighbour mode: among the k nearest; with a formation graph: among the k nearest, or all others without k, not the graph's slots) |
| clearance | (B, N) | nearest obstacle distance [m] |
| goal | (B, 2) | the goal point [m] |
"""

from __future__ import annotations

import numpy as np

from .geometry import nearest_points

# From this many agents on, the numpy neighbour search uses a k-d tree instead of all pairs.
KDTREE_MIN_AGENTS = 128


def neighbour_indices(pos: np.ndarray, k: int) -> np.ndarray:
    """(B, N, k) intp: each agent's k nearest other agents, nearest first (neighbour mode).

    All pairs sorted by (squared distance, index) for N < 128, a
    ``scipy.spatial.cKDTree`` per env from N = 128 on. The compiled kernel
    searches a uniform grid in the same (squared distance, index) order, so both
    paths pick the same neighbours (with a k-d tree: unless two are exactly equally
    distant).
    """
    B, N = pos.shape[:2]
    if N >= KDTREE_MIN_AGENTS:
        from scipy.spatial import cKDTree

        out = np.empty((B, N, k), np.intp)
        me = np.arange(N)[:, None]
        for b in range(B):
            _, idx = cKDTree(pos[b]).query(pos[b], k=k + 1)
            drop = idx == me
            # Robots on the same spot may push an agent's own index out of its k + 1
            # nearest; then its farthest hit is dropped instead.
            drop[~drop.any(1), -1] = True
            out[b] = idx[~drop].reshape(N, k)
        return out
    diff = pos[:, None, :, :] - pos[:, :, None, :]
    d2 = np.einsum("bijk,bijk->bij", diff, diff)
    d2[:, np.arange(N), np.arange(N)] = np.inf
    return np.argsort(d2, axis=-1, kind="stable")[..., :k]


def numpy_sense(pose, nbr, desired, others_index, parts, part_mask, active, n_obstacles: int,
                robot_radius: float, goal, near=None) -> dict:
    """The sensing dict (module docstring) of the envs whose arrays are given.

    ``others_index`` (N, N−1) is the all-pairs index table (None in neighbour mode,
    where ``nbr`` (B, N, k) holds each env's neighbours). ``near`` (1 or B, N, K): the
    agents contacts are sensed among when they are not the observed ones (a formation
    graph), else None.
    """
    pos = pose[..., :2]
    if others_index is not None:
        others = pos[:, others_index] - pos[:, :, None, :]  # p_j − p_i: (B, N, N−1, 2)
    else:
        others = pos[np.arange(pos.shape[0])[:, None, None], nbr] - pos[:, :, None, :]
    dist = np.sqrt(np.einsum("bnmk,bnmk->bnm", others, others))
    if n_obstacles:
        nearest, d = nearest_points(pos, parts, part_mask)
        d = np.where(active[:, None, :], d, np.inf)
        obstacle_hits = (d < robot_radius).sum(-1)
        clearance = d.min(-1) if d.shape[-1] else np.full(pos.shape[:2], np.inf)
    else:
        nearest = np.zeros(pos.shape[:2] + (0, 2))
        d = np.zeros(pos.shape[:2] + (0,))
        obstacle_hits = np.zeros(pos.shape[:2], np.int64)
        clearance = np.full(pos.shape[:2], np.inf)
    if near is None:
        hits = (dist < 2 * robot_radius).sum(-1)
    else:
        rows = np.arange(pos.shape[0])[:, None, None] if near.shape[0] > 1 else 0
        off = pos[rows, near] - pos[:, :, None, :]
        hits = (np.sqrt(np.einsum("bnmk,bnmk->bnm", off, off)) < 2 * robot_radius).sum(-1)
    return {
        "others": others, "dist": dist, "neighbours": nbr, "desired": desired,
        "formation_error": None, "nearest": nearest, "obstacle_dist": d,
        "obstacle_hits": obstacle_hits, "agent_hits": hits, "clearance": clearance, "goal": goal,
    }
