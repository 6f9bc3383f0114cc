"""Benchmark episodes stepped as the rows of one batched world.

:func:`run_episodes` resets the episodes of a split (or any seeds) as the rows of one
:class:`~formation_env.core.FormationWorld` (per-row generators: row b draws exactly
what a batch-of-one world seeded with its seed draws, at reset and in the episode:
actuator and sensor noise, dropouts), calls the policy once per decision on the whole
batch, keeps stepping finished rows with zero actions (their records end where their
episode ended) until the last row ends, and scores every row with the metrics of
:mod:`.episode`, computed over all rows' states a block of states at a time as the rows step
(:class:`_Blocks`: the whole trajectory is recorded only where a result keeps it or the scoring
needs it). Each episode's metrics,
curves and trajectory are those of running it alone, bit for bit
(``tests/benchmark/test_batch.py``).

| policy | how it acts on a batch |
|---|---|
| ``batch_rows = True`` (the baseline family, the zero policy, SB3 models, exported BenchMARL actors) | one ``act_batch`` call per decision on all rows: row b's actions depend only on row b's observations and on the policy's state for row b |
| anything else (a stochastic policy, a user's callable) | one copy per row (``copy.deepcopy``), each reset with its row's policy seed and called on its row |

Rows are run in chunks that fit :data:`MEMORY_BUDGET` (at most what one row holds over its horizon:
:func:`row_bytes`; the blocks of states and their temporaries take about the same, whatever the rows).
"""

from __future__ import annotations

import contextlib
import copy
import math
import sys

import numpy as np

from ..core import FormationConfig, FormationWorld, metrics, relabel_policy, reset_policy
from .outcome import ARRIVAL_TOL, CURVE_POINTS, CURVES, ORIENTATION_TOL, SHAPE_TOL, EpisodeResult

MEMORY_BUDGET = 2**30  # [bytes] per chunk of rows


class Abandoned(Exception):
    """``should_stop()`` said so between two decisions: the chunk's episodes are dropped."""


def row_bytes(config: FormationConfig) -> int:
    """About how many bytes one row of a batch needs (an upper bound): its records over the
    horizon, its per-state errors and, below ``SPARSE_PAIRS_MIN_AGENTS``, its overlapping pairs
    (one bool per pair and state) and closest distances. The metrics' other temporaries come in
    blocks of states (:data:`BLOCK_POINTS`) whatever the rows, so they are not counted per row."""
    T, N = config.max_cycles + 1, config.n_agents
    O = len(config.obstacles) + config.random_obstacles
    pairs = N * (N - 1) // 2 + 8 if N < metrics.SPARSE_PAIRS_MIN_AGENTS else 0
    return T * (N * 3 * 8 * 3 + N * 2 * 4 + 48 + N * O * 2 + pairs)


def chunk_rows(config: FormationConfig, budget: int = MEMORY_BUDGET) -> int:
    """Rows per chunk within ``budget`` (at least 1)."""
    return max(1, int(budget // max(1, row_bytes(config))))


@contextlib.contextmanager
def _one_torch_thread():
    """torch (if loaded) on one thread while a batch acts: a forward pass split between
    threads sums in another order than the same rows alone."""
    torch = sys.modules.get("torch")
    if torch is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _actor(policy, policy_seeds):
    """``act(obs (B, N, D)) -> (B, N, 2)`` for the batch (see the module table) and the
    policies acting (one, or one per row)."""
    if getattr(policy, "batch_rows", False):
        reset_policy(policy, policy_seeds[0])
        return (lambda obs: np.asarray(policy.act_batch(obs), dtype=float)), [policy]
    copies = [policy] + [copy.deepcopy(policy) for _ in policy_seeds[1:]]
    for p, s in zip(copies, policy_seeds):
        reset_policy(p, s)
    if len(copies) == 1:
        return (lambda obs: np.asarray(policy.act_batch(obs), dtype=float)), copies

    def act(obs):
        return np.concatenate([np.asarray(p.act_batch(obs[b:b + 1]), dtype=float)
                               for b, p in enumerate(copies)])

    return act, copies


def _relabel(actors, order: np.ndarray) -> None:
    """Tell the acting policies of a re-assignment (``world.relabelled``): one policy for the
    batch takes ``order``, one copy per row its row's."""
    if len(actors) == 1:
        relabel_policy(actors[0], order)
        return
    for b, p in enumerate(actors):
        relabel_policy(p, order[b:b + 1])


def _safety_metrics(actors, B: int) -> list[dict]:
    """Per row, the safety filter's episode metrics (none when the policy has no filter)."""
    stats = [a.row_stats() for a in actors if hasattr(a, "row_stats")]
    if not stats or not stats[0]:
        return [{} for _ in range(B)]
    st = {k: np.concatenate([s[k] for s in stats]) for k in stats[0]}
    return [{"safety_interventions": float(st["changed"][b] / max(st["decisions"][b], 1)),
             "safety_correction": float(st["correction"][b] / st["changed"][b]) if st["changed"][b] else 0.0,
             "safety_relaxed": float(st["relaxed"][b])} for b in range(B)]


def run_episodes(config: FormationConfig, policy, seeds, policy_seeds=None, *, policy_name: str = "policy",
                 indices=None, shape_tol: float = SHAPE_TOL, orientation_tol: float = ORIENTATION_TOL,
                 options: dict | None = None, budget: int = MEMORY_BUDGET,
                 should_stop=None, trajectories=True) -> list[EpisodeResult]:
    """Run and score one episode per seed (reset seed ``seeds[k]``, policy seed
    ``policy_seeds[k]``, split index ``indices[k]``) as rows of batched worlds.

    ``options`` go to every row's reset. Returns the :class:`EpisodeResult` of each seed,
    in order, as :func:`~.episode.run_episode` gives it for that seed alone.
    ``should_stop()`` (optional) is asked before each decision; True raises :class:`Abandoned`.
    ``trajectories``: whether each result holds its trajectory (a bool for all, or one per
    seed); without, ``trajectory`` is ``{}`` (the metrics and curves are the same).
    """
    seeds = [int(s) for s in seeds]
    policy_seeds = [None] * len(seeds) if policy_seeds is None else list(policy_seeds)
    indices = list(range(len(seeds))) if indices is None else [int(i) for i in indices]
    keep = ([bool(trajectories)] * len(seeds) if isinstance(trajectories, (bool, np.bool_))
            else [bool(k) for k in trajectories])
    if not (len(seeds) == len(policy_seeds) == len(indices) == len(keep)):
        raise ValueError(f"run_episodes takes as many policy seeds, indices and trajectory flags as seeds, got "
                         f"{len(seeds)} seeds, {len(policy_seeds)} policy seeds, {len(indices)} indices and "
                         f"{len(keep)} trajectory flags.")
    n = chunk_rows(config, budget)
    out: list[EpisodeResult] = []
    for lo in range(0, len(seeds), n):
        out.extend(_run_rows(config, policy, seeds[lo:lo + n], policy_seeds[lo:lo + n], indices[lo:lo + n],
                             policy_name, shape_tol, orientation_tol, options, should_stop, keep[lo:lo + n]))
    return out


def _run_rows(config, policy, seeds, policy_seeds, indices, policy_name, shape_tol, orientation_tol,
              options, should_stop, keep) -> list[EpisodeResult]:
    B, T, N = len(seeds), config.max_cycles, config.n_agents
    world = FormationWorld(config, B, row_seeds=seeds)
    world.reset(options=options)
    act, actors = _actor(policy, policy_seeds)
    filtered = any(hasattr(a, "row_stats") for a in actors)
    safety = [None] * B  # a safety filter's counts, taken when each row ends

    def ended(rows):
        if filtered:
            now = _safety_metrics(actors, B)
            for b in np.flatnonzero(rows):
                safety[b] = now[b]
    ends = np.full(B, T)  # decisions each row took
    blocks = _Blocks(config, world, ends, keep)
    reward = np.empty((T, B))
    blocks.record(0)
    alive = np.ones(B, bool)
    left = np.zeros(B, bool)
    invalid = np.zeros(B, np.int64)
    t = 0
    finished = False  # some rows ended (and step with zero actions)
    obs = world.observe()
    with _one_torch_thread():
        while t < T:
            if should_stop is not None and should_stop():
                raise Abandoned
            action = act(obs)
            if action.shape != (B, N, 2):
                raise ValueError(f"Policy {policy_name!r} returned actions of shape {action.shape}; "
                                 f"expected ({B}, {N}, 2).")
            if not math.isfinite(action.sum()):  # one reduction; a NaN or infinity makes the sum one
                bad = ~np.isfinite(action).all(-1)
                stop = alive & bad.any(-1)
                if stop.any():  # never stepped with it: the episode ends before that decision
                    invalid[stop] = bad[stop].sum(-1)
                    ends[stop] = t
                    alive &= ~stop
                    ended(stop)
                    finished = True
                    if not alive.any():
                        break
            if finished:
                action = np.where(alive[:, None, None], action, 0.0)
            res = world.step(action)
            if world.relabelled is not None:
                _relabel(actors, world.relabelled)
            blocks.decided(t, world.command)
            np.add.reduce(res.rewards, axis=-1, out=reward[t])
            t += 1
            blocks.record(t)
            if res.terminated.any():
                term = alive & res.terminated
                left[term] = res.left_arena[term]
                ends[term] = t
                alive &= ~term
                ended(term)
                finished = True
                if not alive.any():
                    break
            blocks.flush(full_only=True)  # a full block, now that this state's row ends are known
            obs = world.observe()
    blocks.flush()
    out = _score(config, world, policy_name, seeds, indices, blocks, reward, ends, left, invalid,
                 shape_tol, orientation_tol, keep)
    ended(alive)
    for e, extra in zip(out, safety):
        e.metrics.update(extra or {})
    return out


class _Blocks:
    """What the metrics take of each state, in blocks of states as the rows step: the per-state
    errors of :func:`_per_state`, the path lengths, the contact onsets and the closest distance and
    clearance of each row over its states 0 … ends[b] (``ends`` is the runner's array, read at each
    flush: a row's end is known before its last state is flushed), and each decision's effort. The
    whole trajectory is recorded only where the scoring needs it: trajectories kept and the
    re-assigning formations (what follows a robot through its slots). From
    ``SPARSE_PAIRS_MIN_AGENTS`` robots on, each row's contacts are searched a block of states at a
    time (``metrics.contact_onsets_and_closest``).

    | attribute | shape | what |
    |---|---|---|
    | series | name -> (T + 1, B) | the per-state errors of :func:`_per_state` |
    | lengths | (B, N) | path lengths [m] (:func:`_path_lengths`) |
    | onsets, closest | (B,) | robot-robot contact onsets, smallest distance [m] (below ``SPARSE_PAIRS_MIN_AGENTS``) |
    | obstacle_onsets, clearance | (B,) | robot-obstacle contact onsets, smallest clearance [m] |
    | per_decision | (T, B) | Σ_i v_i² + ω_i² of each decision (``metrics.control_effort``) |
    | pose, contact, robots | (T + 1, B, ...) or None | the whole records, where needed |
    | command | (T, B, N, 2) float32 or None | the applied commands, for the trajectories kept (float32, as a trajectory holds them) |
    | goal | (T + 1, 2) | the leader's goal at each state (every row's the same) |
    """

    def __init__(self, config, world, ends, keep):
        T, B, N = config.max_cycles, len(ends), config.n_agents
        self.config, self.world, self.ends = config, world, ends
        self.sparse = N >= metrics.SPARSE_PAIRS_MIN_AGENTS
        reassign = config.reassign_every is not None
        self.n_obst = world.sense()["obstacle_dist"].shape[-1]  # 0 without obstacles
        # States per block: BLOCK_POINTS robot-states (the swarms' contacts are searched row by row, a
        # block at a time: 64 states), within BLOCK_BYTES of buffers, 2 at least, T + 1 at most.
        state_bytes = B * N * (3 + 2 + self.n_obst) * 8
        K = min(max(64 if self.sparse else 0, BLOCK_POINTS // (B * N)), BLOCK_BYTES // state_bytes)
        self.K = min(max(2, K), T + 1)
        self.buf = np.empty((self.K + 1, B, N, 3))  # [0]: the previous block's last state
        self.obst = np.empty((self.K, B, N, self.n_obst))
        self.cmd = np.empty((self.K, B, N, 2))
        self.lo = self.clo = 0  # the first state / decision not flushed
        self.hi = self.chi = 0  # states / decisions recorded
        self.pose = np.empty((T + 1, B, N, 3)) if (any(keep) or reassign) else None
        self.robots = np.empty((T + 1, B, N), np.int64) if reassign else None
        self.contact = np.empty((T + 1, B, N, self.n_obst), bool) if reassign else None
        self.command = np.empty((T, B, N, 2), np.float32) if any(keep) else None
        self.goal = world._goal_at(np.arange(T + 1) * config.substeps)  # step count k·substeps at state k
        self.series = {k: np.empty((T + 1, B)) for k in _series_names(config)}
        self.per_decision = np.empty((T, B))
        self.lengths = np.zeros((B, N))
        self.onsets, self.obstacle_onsets = np.zeros(B, np.int64), np.zeros(B, np.int64)
        self.closest, self.clearance = np.full(B, np.inf), np.full(B, np.inf)
        self._over = self._touch = None  # the last flushed state's overlapping pairs / obstacle contacts

    def record(self, k: int) -> None:
        """State k (the world as it is now)."""
        w, j = self.world, k - self.lo
        self.buf[j + 1] = w.pose
        if self.pose is not None:
            self.pose[k] = w.pose
        if self.robots is not None:
            self.robots[k] = w.robots
        if self.n_obst:
            self.obst[j] = w.sense_field("obstacle_dist")
        self.hi = k + 1

    def decided(self, t: int, command: np.ndarray) -> None:
        """Decision t's applied commands (B, N, 2)."""
        self.cmd[t - self.clo] = command
        self.chi = t + 1
        if self.chi - self.clo == self.K:
            self._efforts()

    def _efforts(self) -> None:
        if self.chi > self.clo:
            c = self.cmd[:self.chi - self.clo]
            self.per_decision[self.clo:self.chi] = metrics.control_effort(c[..., 0], c[..., 1])
            if self.command is not None:
                self.command[self.clo:self.chi] = c
        self.clo = self.chi

    def flush(self, full_only: bool = False) -> None:
        """Score the states recorded since the last flush (only a full block with ``full_only``)."""
        n, lo, hi = self.hi - self.lo, self.lo, self.hi
        if full_only and n < self.K:
            return
        if not full_only:
            self._efforts()
        if n == 0:
            return
        cfg, B, N = self.config, self.buf.shape[1], self.buf.shape[2]
        valid = np.arange(lo, hi)[:, None] <= self.ends[None, :]  # (n, B): states the rows count
        first = 1 if lo else 0  # the previous block's last state is buf[0]
        # One state alone would sum its pairs' errors in another order than a block of them
        # (_pair_stats' memory order): scored beside the one before it, whose numbers are dropped.
        pad = 1 if n * B == 1 and lo else 0
        goals = np.ascontiguousarray(np.broadcast_to(self.goal[lo - pad:hi, None], (n + pad, B, 2)))
        out, over, near = _per_state(cfg, self.buf[1 - pad:n + 1].reshape((n + pad) * B, N, 3),
                                     goals.reshape((n + pad) * B, 2))
        if pad:
            out = {k: v[1:] for k, v in out.items()}
            over, near = (None, None) if over is None else (over[1:], near[1:])
        for k, v in out.items():
            self.series[k][lo:hi] = v.reshape(n, B)
        if over is not None:
            over = over.reshape(n, B, -1)
            self.onsets += _onsets(over, self._over, valid)
            self._over = over[-1].copy()
            self.closest = np.minimum(self.closest, np.where(valid, near.reshape(n, B), np.inf).min(0))
        if self.sparse and self.robots is None:  # each row's grid search over its states of the block
            for b in np.flatnonzero(valid[0]):
                m = int(valid[:, b].sum())  # states lo … lo + m − 1 (a row's valid states are the first)
                p = np.ascontiguousarray(self.buf[1 - first:m + 1, b, :, :2])
                on, near = metrics.contact_onsets_and_closest(p, cfg.robot_radius)
                if first:  # the previous state's contacts began before this block
                    on -= metrics.contact_onsets_and_closest(p[:1], cfg.robot_radius)[0]
                self.onsets[b] += on
                self.closest[b] = min(self.closest[b], near.min())
        if self.n_obst:
            d = self.obst[:n]
            touch = d < cfg.robot_radius
            if self.contact is not None:
                self.contact[lo:hi] = touch
            self.obstacle_onsets += _onsets(touch.reshape(n, B, -1), self._touch, valid)
            self._touch = touch[-1].reshape(B, -1).copy()
            self.clearance = np.minimum(self.clearance, np.where(valid, d.reshape(n, B, -1).min(-1), np.inf).min(0))
        # The steps into this block's states (from the previous block's last one, after the first block).
        self.lengths = _path_lengths(self.buf[1 - first:n + 1], self.ends, start=lo - first, length=self.lengths)
        self.buf[0] = self.buf[n]
        self.lo = hi


def _onsets(active: np.ndarray, before, valid: np.ndarray) -> np.ndarray:
    """(B,) the onsets (``metrics.count_onsets``) in ``active`` (n, B, P) bool of each row's valid
    states (``valid`` (n, B)), the state before the first ``before`` (B, P) (None: this is state 0)."""
    prev = np.empty_like(active)
    prev[0] = False if before is None else before
    prev[1:] = active[:-1]
    return ((active & ~prev).sum(-1) * valid).sum(0)


def _pair_stats(config, p, sparse: bool):
    """(distance error (S,), overlapping pairs (S, P) bool, smallest distance (S,)) of the states
    ``p`` (S, N, 2), the last two None when ``sparse`` (each row's trajectory gives them,
    ``metrics.contact_onsets_and_closest``): the numbers of ``metrics.distance_error``,
    ``overlapping_pairs`` (its i < j entries) and ``min_interagent_distance``, the distances in
    one compiled pass when numba is on, else from one distance array."""
    from ..core import accel, geometry

    f, N = config.formation, config.n_agents
    two_r = 2.0 * config.robot_radius
    if accel.numba_enabled():
        same = f.edges is None
        e = np.stack(np.triu_indices(N, 1), -1) if same else np.asarray(f.edges)
        # All pairs for the contacts and the closest pair below SPARSE_PAIRS_MIN_AGENTS; above,
        # those come from the grid searches of metrics (per row, below) and only the error here.
        ai, aj = np.triu_indices(N, 1) if not sparse else (np.zeros(0, np.int64), np.zeros(0, np.int64))
        same = same and not sparse
        delta = np.ascontiguousarray(np.asarray(f.distances, float)[e[:, 0], e[:, 1]])
        # The squares in numpy's memory order of them, which the mean's summation follows.
        probe = metrics.squared_pair_errors(metrics.pair_distances(p[:2], f.edges), f.distances, f.edges, N)
        sq = np.empty((e.shape[0], len(p))).T if probe.flags.f_contiguous else np.empty((len(p), e.shape[0]))
        over, closest = accel.kernels().pair_metrics(
            p, np.ascontiguousarray(e[:, 0], np.int64), np.ascontiguousarray(e[:, 1], np.int64), delta,
            ai.astype(np.int64), aj.astype(np.int64), two_r, sq, same)
        if sparse:
            return np.sqrt(np.mean(sq, axis=-1)), None, None
        return np.sqrt(np.mean(sq, axis=-1)), over, closest
    dist = metrics.distance_error(p, f.distances, f.edges)
    if sparse:
        return dist, None, None
    d = geometry.pairwise_distances(p)
    iu = np.triu_indices(N, 1)
    over = d[:, iu[0], iu[1]] < two_r
    d[:, np.arange(N), np.arange(N)] = np.inf
    return dist, over, d.min(axis=(-1, -2))


#: States per block of the per-state errors, times the robots: each block's temporaries take a few MB,
#: so they stay in the cache and in memory the allocator reuses (a block as large as a whole chunk
#: is mapped afresh, page by page, for every temporary).
BLOCK_POINTS = 2**17
#: Bytes of the runner's per-block buffers (poses, commands, obstacle distances) at most, but for 2 states.
BLOCK_BYTES = 2**26


def _series_names(config) -> list[str]:
    """The per-state errors :func:`_per_state` gives for ``config``: orientation with θ_ref, tracking with a goal."""
    return ["dist", "shape", "fit"] + ["orient"] * (config.theta_ref is not None) + [
        "track"] * (config.trajectory is not None)


def _per_state(config, poses: np.ndarray, goals: np.ndarray):
    """The errors of every state of ``poses`` (M, N, 3) (the leader's goal ``goals`` (M, 2)):
    ({"dist", "shape", "fit"[, "orient"][, "track"]: (M,)}, overlapping pairs (M, P) or None,
    closest distance (M,) or None), in blocks of states of at least ``BLOCK_POINTS / N`` (64 at
    least; each block contiguous as the whole was, so every number is the one the whole gives)."""
    M, N = poses.shape[0], poses.shape[1]
    f = config.formation
    sparse = N >= metrics.SPARSE_PAIRS_MIN_AGENTS
    size = max(64, BLOCK_POINTS // N)
    cuts = np.linspace(0, M, max(1, M // size) + 1).round().astype(int)
    out = {k: np.empty(M) for k in _series_names(config)}
    overlap = closest = None
    for lo, hi in zip(cuts[:-1], cuts[1:]):
        p = np.ascontiguousarray(poses[lo:hi, :, :2])
        dist, over, near = _pair_stats(config, p, sparse)
        # Without θ_ref only the distances δ_ij are asked for, and the mirror image meets them too
        # (metrics.shape_error_up_to_reflection); with it, the heading of the fit gives the orientation.
        heading, shape, fit = metrics.shape_fit(p, f.coords, mirror=config.theta_ref is None)
        out["dist"][lo:hi], out["shape"][lo:hi], out["fit"][lo:hi] = dist, shape, fit
        if config.theta_ref is not None:  # metrics.orientation_error from the same fit
            out["orient"][lo:hi] = np.abs(metrics.wrap_angle(heading - config.theta_ref))
        if config.trajectory is not None:
            out["track"][lo:hi] = metrics.tracking_error(p, goals[lo:hi])
        if over is not None:
            if overlap is None:
                overlap, closest = np.empty((M,) + over.shape[1:], bool), np.empty(M)
            overlap[lo:hi], closest[lo:hi] = over, near
    return out, overlap, closest


def _path_lengths(pose: np.ndarray, ends: np.ndarray, start: int = 0, length: np.ndarray | None = None) -> np.ndarray:
    """(B, N) each robot's path length [m] over its row's states 0 … ends[b] of ``pose``
    (S, B, N, 3): ``metrics.path_length`` of each row alone, for all rows at once in blocks of
    states. The same numbers: the steps' lengths are numpy's elementwise ones, added in time
    order as numpy's sum over the time axis adds them (a row's steps after its end count as +0.0).
    With ``start`` and ``length``: ``pose`` holds states start … start + S − 1 and their steps are
    added to ``length``, the lengths up to state ``start`` (block after block, the same numbers)."""
    S, B, N = pose.shape[0], pose.shape[1], pose.shape[2]
    size = max(1, BLOCK_POINTS // max(1, B * N))
    length = np.zeros((B, N)) if length is None else length
    for lo in range(0, S - 1, size):
        hi = min(S - 1, lo + size)
        steps = np.diff(pose[lo:hi + 1, :, :, :2], axis=0)
        d = np.sqrt(np.einsum("t...k,t...k->t...", steps, steps))
        d[np.arange(start + lo, start + hi)[:, None] >= ends[None, :]] = 0.0
        length = np.concatenate([length[None], d]).sum(axis=0)  # length + d[0] + d[1] + … in order
    return length


def _by_robot(x: np.ndarray, robots: np.ndarray) -> np.ndarray:
    """``x`` (S, N, ...) held in slot order as held by robot: row k's ``robots[k, i]`` gets ``x[k, i]``."""
    out = np.empty_like(x)
    np.put_along_axis(out, robots.reshape(robots.shape + (1,) * (x.ndim - 2)), x, axis=1)
    return out


def _score(config, world, policy_name, seeds, indices, blocks, reward, ends, left, invalid,
           shape_tol, orientation_tol, keep) -> list[EpisodeResult]:
    """Each row's :class:`EpisodeResult` from the per-state errors and the counts of ``blocks``
    (:class:`_Blocks`), each row's own over its states 0 … ends[b]. With ``blocks.robots``
    (S, B, N: which robot held each slot) the errors are of the slots, and what follows one robot
    through time (contact onsets, path length) is counted per robot: a pair that swapped slots
    while touching has one onset, not a new one."""
    T, B, N = config.max_cycles, len(seeds), config.n_agents
    pose, goal, robots, n_obst = blocks.pose, blocks.goal, blocks.robots, blocks.n_obst
    sparse = blocks.sparse
    ddt = config.decision_dt
    stride = max(1, -(-T // CURVE_POINTS))
    out = []
    for b in range(B):
        t = int(ends[b])
        row = {k: np.ascontiguousarray(v[:t + 1, b]) for k, v in blocks.series.items()}
        nan = np.full(t + 1, np.nan)
        dist_err, shape_err, fit_err = row["dist"], row["shape"], row["fit"]
        orient_err, track_err = row.get("orient", nan), row.get("track", nan)
        moved = robots is not None and bool((robots[:t + 1, b] != np.arange(N)).any())
        whole = moved or (sparse and robots is not None)  # contacts from the row's whole track
        p = np.ascontiguousarray(pose[:t + 1, b, :, :2]) if whole else None
        obst_coll, clearance = int(blocks.obstacle_onsets[b]), blocks.clearance[b]
        if moved:  # the robots' own tracks
            p = np.ascontiguousarray(_by_robot(p, robots[:t + 1, b]))
            obst_coll = metrics.count_onsets(_by_robot(blocks.contact[:t + 1, b], robots[:t + 1, b]))
        if whole:
            agent_coll, row_closest = metrics.contact_onsets_and_closest(p, config.robot_radius)
            row_closest = row_closest.min()
        else:
            agent_coll, row_closest = int(blocks.onsets[b]), blocks.closest[b]
        in_formation = fit_err[-1] <= shape_tol
        if config.theta_ref is not None:
            in_formation = in_formation and orient_err[-1] <= orientation_tol
        if config.trajectory is not None:  # and the fleet got there: the leader at its goal
            in_formation = in_formation and track_err[-1] <= ARRIVAL_TOL
        effort = float(np.ascontiguousarray(blocks.per_decision[:t, b]).sum() * ddt) if t else 0.0
        lft, inv = bool(left[b]), int(invalid[b])
        m = {
            "success": float(in_formation and not lft and not inv and agent_coll == 0 and obst_coll == 0),
            "final_distance_error": float(dist_err[-1]),
            "mean_distance_error": float(dist_err.mean()),
            "final_shape_error": float(shape_err[-1]),
            "mean_shape_error": float(shape_err.mean()),
            "final_orientation_error": float(orient_err[-1]),
            "mean_orientation_error": float(orient_err.mean()),
            "final_tracking_error": float(track_err[-1]),
            "mean_tracking_error": float(track_err.mean()),
            "settling_time": metrics.settling_time(fit_err, shape_tol, ddt),
            "agent_collisions": float(agent_coll),
            "obstacle_collisions": float(obst_coll),
            "min_interagent_distance": float(row_closest),
            "min_clearance": float(clearance) if n_obst else float("nan"),
            "path_length": float((metrics.path_length(p) if moved else blocks.lengths[b]).mean()),
            "control_effort": effort,
            "return": float(np.ascontiguousarray(reward[:t, b]).sum()),
            "left_arena": float(lft),
            "invalid_actions": float(inv),
            "duration": float(t * ddt),
        }
        curves = {}
        for name, series in zip(CURVES, (dist_err, shape_err, orient_err, track_err)):
            c = np.full(-(-(T + 1) // stride), np.nan, np.float32)
            s = series[::stride]
            c[: len(s)] = s
            curves[name] = c
        if not keep[b]:
            out.append(EpisodeResult(policy_name, config.name, int(indices[b]), int(seeds[b]), m, curves, stride, {}))
            continue
        trajectory = {
            "pose": pose[:t + 1, b].astype(np.float32),
            "command": blocks.command[:t, b].copy(),
            "reward": reward[:t, b].astype(np.float32),
            "goal": goal[:t + 1].astype(np.float32),
            "parts": world.parts[b].copy(),
            "part_mask": world.part_mask[b].copy(),
            "appear_step": world.appear_step[b].copy(),
            "fail_step": world.fail_step[b].copy(),
        }
        if robots is not None:  # (T+1, N) int64: which robot held each slot; failures per robot
            trajectory["robots"] = robots[:t + 1, b].copy()
            trajectory["fail_step"][world.robots[b]] = world.fail_step[b]
        out.append(EpisodeResult(policy_name, config.name, int(indices[b]), int(seeds[b]), m, curves, stride,
                                 trajectory))
    return out
