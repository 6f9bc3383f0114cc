"""Episode generation: reset options, starting poses, appearing obstacles, follower failures.

Every draw comes from the generator passed in (the world's ``rng``), in a fixed
order per env: poses, appearing obstacles, failure. :func:`parse_options`
validates ``reset(options=...)`` completely before anything is drawn or
changed, so a reset that raises leaves the world as it was.

| option | value | applies to |
|---|---|---|
| initial_poses | (N, 3) or (N, 2) array: x, y [m] (and θ [rad]) | the envs reset now |
| obstacles | list of :class:`Obstacle` replacing the config's static obstacles | the envs reset now |
| trajectory | a :class:`Trajectory` (or None) for the goal | the whole batch (one goal table) until a full reset without it |
| failure | (follower index, time [s]) or None: a follower's actuators fail | the envs reset now |

Options hold for the episodes they start: a later reset without them uses the
config's values again.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping

import numpy as np

from .geometry import Obstacle, pack_obstacles
from .trajectories import GoalTable, Trajectory
from .validation import MAX_LENGTH, check_int, check_number

NEVER = np.iinfo(np.int64).max // 2  # a step that never comes
OPTIONS = ("initial_poses", "obstacles", "trajectory", "failure")


def parse_options(options, config) -> dict:
    """Validated reset options (a new dict); ``ValueError`` naming the bad key otherwise.

    Keys of other libraries are ignored (as Gymnasium envs do), but a near miss of
    one of ours is a typo that would silently do nothing: that is an error.
    """
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict (or None), got {type(options).__name__}: "
                         f"{options!r}. Valid keys are {list(OPTIONS)}.")
    out = {}
    for key in options:
        if key in OPTIONS:
            continue
        close = difflib.get_close_matches(str(key), OPTIONS, n=1, cutoff=0.75)
        if close:
            raise ValueError(f"Unknown reset option {key!r}; did you mean {close[0]!r}? "
                             f"Valid options are {sorted(OPTIONS)}.")
    N = config.n_agents
    if options.get("initial_poses") is not None:
        out["initial_poses"] = check_poses(options["initial_poses"], N)
    if "obstacles" in options:
        out["obstacles"] = check_obstacles(options["obstacles"], config, "reset option 'obstacles'")
    if "trajectory" in options:
        t = options["trajectory"]
        if t is not None and not isinstance(t, Trajectory):
            raise ValueError(f"reset option 'trajectory' must be a Trajectory or None, "
                             f"got {type(t).__name__}.")
        out["trajectory"] = t
    if "failure" in options:
        out["failure"] = check_failure(options["failure"], config)
    return out


def check_poses(value, n_agents: int) -> np.ndarray:
    """(N, 3) float poses from an (N, 3) or (N, 2) array of finite real numbers (θ = 0 if absent)."""
    if isinstance(value, (Mapping, str, bytes)):
        raise ValueError(f"initial_poses must be an array of shape ({n_agents}, 3) or ({n_agents}, 2), "
                         f"got a {type(value).__name__}.")
    try:
        arr = np.asarray(value)
    except Exception as e:  # ragged lists and the like
        raise ValueError(f"initial_poses must be an array of shape ({n_agents}, 3): {e}") from None
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"initial_poses must hold real numbers, got dtype {arr.dtype}.")
    poses = arr.astype(float)
    if poses.ndim != 2 or poses.shape[0] != n_agents or poses.shape[1] not in (2, 3):
        raise ValueError(f"initial_poses must have shape ({n_agents}, 3) or ({n_agents}, 2) for "
                         f"N = {n_agents} agents, got {poses.shape}.")
    if not np.all(np.isfinite(poses)):
        raise ValueError("initial_poses must be finite.")
    if np.any(np.abs(poses[:, :2]) > MAX_LENGTH):
        raise ValueError(f"initial_poses: positions must be within ±{MAX_LENGTH:g} m.")
    out = np.zeros((n_agents, 3))
    out[:, :poses.shape[1]] = poses
    return out


def check_obstacles(value, config, what: str) -> tuple[Obstacle, ...]:
    """A tuple of :class:`Obstacle` from a list/tuple of them (None: none)."""
    if value is None:
        return ()
    if isinstance(value, Obstacle):
        raise ValueError(f"{what} must be a list of Obstacle objects; wrap the single obstacle: [obstacle].")
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__iter__"):
        raise ValueError(f"{what} must be a list of Obstacle objects, got {type(value).__name__}.")
    obstacles = tuple(value)
    for ob in obstacles:
        if not isinstance(ob, Obstacle):
            raise ValueError(f"{what} must hold Obstacle objects, got {type(ob).__name__}.")
    if obstacles and config.sensing_range < config.gains.delta_io:
        raise ValueError(f"{what}: sensing_range ({config.sensing_range} m) is shorter than delta_io "
                         f"({config.gains.delta_io} m); raise sensing_range.")
    return obstacles


def check_failure(value, config):
    """(follower index, integration step) from (index, time [s]), or None."""
    if value is None:
        return None
    N = config.n_agents
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__") or len(value) != 2:
        raise ValueError(f"reset option 'failure' must be (follower index, time [s]) or None, "
                         f"got {value!r}.")
    i, t = value
    i = check_int("reset option 'failure'", "agent", i)
    if not 1 <= i < N:
        raise ValueError(f"reset option 'failure': the agent must be a follower 1..{N - 1}, got {i}.")
    t = check_number("reset option 'failure'", "time", t, nonneg=True)
    if t > config.horizon:
        raise ValueError(f"reset option 'failure': time must be within the episode, 0..{config.horizon:g} s, "
                         f"got {t}.")
    return i, int(round(t / config.dt))


def goal_table(trajectory, config) -> GoalTable | None:
    """The goal table of ``trajectory`` over the config's horizon (None: no goal)."""
    if trajectory is None:
        return None
    return GoalTable(trajectory, config.max_cycles * config.substeps + 1, config.dt)


def sample_poses(rng, config) -> np.ndarray:
    """(N, 3) starting poses: uniform in the spawn square, ``spawn_min_separation`` apart."""
    N = config.n_agents
    c = np.asarray(config.spawn_center, float)
    h = config.spawn_half_extent
    sep2 = config.spawn_min_separation**2
    pts = np.zeros((N, 2))
    for i in range(N):
        for _ in range(1000):
            q = c + rng.uniform(-h, h, 2)
            if i == 0 or np.min(((pts[:i] - q) ** 2).sum(-1)) >= sep2:
                break
        else:
            raise ValueError(
                f"Could not place {N} robots {config.spawn_min_separation} m apart in a square of "
                f"half-size {h} m; enlarge spawn_half_extent or reduce spawn_min_separation."
            )
        pts[i] = q
    th = rng.uniform(*config.spawn_heading_range, N)
    return np.concatenate([pts, th[:, None]], -1)


def check_near_starts(value) -> tuple[float, float] | None:
    """``(noise, share)`` checked for :func:`sample_near_formation` (None: off); ``ValueError``
    naming the bad field otherwise: noise ≥ 0 [m], share in (0, 1]."""
    if value is None:
        return None
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ValueError(f"near_starts must be (noise [m], share) or None, got {value!r}.")
    noise = check_number("near_starts", "noise", value[0], nonneg=True)
    share = check_number("near_starts", "share", value[1], positive=True)
    if share > 1.0:
        raise ValueError("near_starts share must be in (0, 1] (the share of resets that start in the "
                         "formation); use None to turn the near starts off.")
    return float(noise), float(share)


def sample_near_formation(rng, config, noise: float) -> np.ndarray:
    """(N, 3) starting poses in the formation, for curricula: the desired shape (turned by
    θ_ref, else by a uniform angle) with its leader at a uniform point of the spawn square,
    each position moved by N(0, ``noise``²) [m]; headings uniform in the spawn range."""
    N = config.n_agents
    c = np.asarray(config.spawn_center, float)
    h = config.spawn_half_extent
    lead = c + rng.uniform(-h, h, 2)
    angle = config.theta_ref if config.theta_ref is not None else rng.uniform(-np.pi, np.pi)
    pts = config.formation.placed(lead, float(angle)) + rng.normal(0.0, noise, (N, 2))
    th = rng.uniform(*config.spawn_heading_range, N)
    return np.concatenate([pts, th[:, None]], -1)


def _slot_shape(config) -> np.ndarray:
    """(N, 2) the formation's coordinates about their mean, turned by θ_ref when set [m]."""
    from .formations import _rotate

    c = np.asarray(config.formation.coords, float)
    c = c - c.mean(0)
    return c if config.theta_ref is None else _rotate(c, np.float64(config.theta_ref))


def _optimal_order(p: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(N,) ``order[s]`` = the index of the point of ``p`` (N, 2) that the optimal assignment
    to the slots ``target`` (N, 2) gives slot s (squared distances, ``linear_sum_assignment``)."""
    from scipy.optimize import linear_sum_assignment

    cost = ((p[:, None, :] - target[None, :, :]) ** 2).sum(-1)  # point k → slot s
    starts, slots = linear_sum_assignment(cost)
    order = np.empty(len(p), np.intp)
    order[slots] = starts
    return order


def assign_slots(poses: np.ndarray, config) -> np.ndarray:
    """The start poses (N, 3) reordered for an unlabelled formation: row i is the pose that the
    optimal assignment of the poses to the formation's slots gives slot i.

    The slots are the shape's coordinates about their mean, turned by θ_ref when set, placed on
    the poses' centroid; the cost is the squared distance (``linear_sum_assignment``, exact).
    """
    p = poses[:, :2]
    return poses[_optimal_order(p, p.mean(0) + _slot_shape(config))]


def reassigned_order(positions: np.ndarray, config, rounds: int = 20) -> np.ndarray:
    """(N,) ``order[i]`` = which of the robots at ``positions`` (N, 2), held in slot order, takes
    slot i in the re-assignment (``reassign_every``); the identity when the fleet keeps its slots.

    The slots are the shape fitted to the fleet: placed on its centroid, turned by θ_ref when set,
    else by the best rotation under the assignment (or, when its mirror image fits better, the
    mirrored shape: the same distances δ_ij). Then the optimal assignment to those slots (squared
    distances, exact), and without θ_ref fit and assignment again in turn (each round lowers the
    fit's residual) until the assignment stays, at most ``rounds`` times.
    """
    from .formations import _rotate
    from .metrics import _procrustes

    p = np.asarray(positions, float)
    c = _slot_shape(config)
    centre = p.mean(0)
    if config.theta_ref is not None:
        return _optimal_order(p, centre + c)
    shapes = (c, c * np.array([1.0, -1.0]))
    order = np.arange(len(p))
    for _ in range(rounds):
        q = p[order][None]
        fits = [_procrustes(q, shape[None]) for shape in shapes]
        k = 1 if fits[1][1][0] < fits[0][1][0] else 0
        new = _optimal_order(p, centre + _rotate(shapes[k], np.float64(fits[k][0][0])))
        if np.array_equal(new, order):
            break
        order = new
    return order


def place_random_obstacles(rng, config, goal: GoalTable, parts, mask, appear, first: int) -> None:
    """Draw one env's appearing circles into its rows ``parts[first:]`` (O, S, 5) etc., in place.

    Each appears at a random time and sits ahead of the leader's goal, beside the path.
    """
    horizon = goal.n - 1
    for o in range(config.random_obstacles):
        at = int(rng.uniform(0.1, 0.7) * horizon)
        ahead = min(horizon, at + int(round(rng.uniform(4.0, 8.0) / config.dt)))
        base, after, before = goal.at(np.array([ahead, min(horizon, ahead + 1), max(0, ahead - 1)]))
        nxt = after - before
        nrm = np.sqrt(nxt[0] * nxt[0] + nxt[1] * nxt[1])
        normal = np.array([-nxt[1], nxt[0]]) / nrm if nrm > 0 else np.array([0.0, 1.0])
        r = rng.uniform(*config.random_obstacle_radius)
        lateral = rng.uniform(-1.5, 1.5)
        center = base + lateral * normal
        k = first + o
        S = parts.shape[1]
        parts[k] = 1e9
        parts[k, 0, :] = (center[0], center[1], center[0], center[1], r)
        parts[k, :, 4] = np.where(np.arange(S) == 0, r, 0.0)
        mask[k] = np.arange(S) == 0
        appear[k] = at


def sample_failure(rng, config):
    """(follower index, integration step) of the config's random failure, or None."""
    if config.failure_time is None:
        return None
    i = rng.integers(1, config.n_agents)
    t = rng.uniform(*config.failure_time)
    return int(i), int(round(t / config.dt))


# ------------------------------------------------------------------ obstacle arrays
def max_parts(obstacles) -> int:
    """The most parts (segments/capsules) any of these obstacles has (at least 1)."""
    return max([len(o.parts) for o in obstacles] + [1])


def obstacle_rows(per_env, cap: int, S: int, n_random: int):
    """``parts (E, O, S, 5), mask (E, O, S), appear (E, O)`` for E envs' static obstacles.

    ``cap`` static slots (padded), then ``n_random`` slots for appearing obstacles
    (``appear`` = never until :func:`place_random_obstacles` draws them); O ≥ 1.
    """
    n = cap + n_random
    parts, mask = pack_obstacles([list(o) for o in per_env], max_obstacles=n, max_parts=S)
    counts = np.array([len(o) for o in per_env])[:, None]
    appear = np.where(np.arange(parts.shape[1])[None, :] < counts, 0, NEVER).astype(np.int64)
    if n == 0:
        appear[:] = NEVER
    return parts, mask, appear


def grow_obstacles(parts, mask, appear, old_cap: int, cap: int, S: int, n_random: int):
    """The arrays regrown to ``cap`` static slots and S parts, every env's rows kept."""
    B = parts.shape[0]
    n = max(cap + n_random, 1)
    new_parts, new_mask = pack_obstacles([[]] * B, max_obstacles=n, max_parts=S)
    new_appear = np.full((B, n), NEVER, np.int64)
    old_S, R = parts.shape[2], n_random
    for src, dst in ((slice(0, old_cap), slice(0, old_cap)),
                     (slice(old_cap, old_cap + R), slice(cap, cap + R))):
        new_parts[:, dst, :old_S] = parts[:, src]
        new_mask[:, dst, :old_S] = mask[:, src]
        new_appear[:, dst] = appear[:, src]
    return new_parts, new_mask, new_appear


def write_obstacle_rows(parts, mask, appear, ids, rows) -> None:
    """Write the rows of :func:`obstacle_rows` (possibly smaller) into the envs ``ids``, in place."""
    r_parts, r_mask, r_appear = rows
    pad_parts, pad_mask = pack_obstacles([[]] * len(ids), max_obstacles=parts.shape[1],
                                         max_parts=parts.shape[2])
    pad_parts[:, :r_parts.shape[1], :r_parts.shape[2]] = r_parts
    pad_mask[:, :r_parts.shape[1], :r_parts.shape[2]] = r_mask
    pad_appear = np.full((len(ids), appear.shape[1]), NEVER, np.int64)
    pad_appear[:, :r_appear.shape[1]] = r_appear
    parts[ids], mask[ids], appear[ids] = pad_parts, pad_mask, pad_appear


class RowGenerators:
    """One ``numpy.random.Generator`` per row of a world, so that row b draws exactly what a
    batch-of-one world seeded with ``seeds[b]`` draws (resets and in-episode noise alike).

    The world's draws that span the batch (``standard_normal``, ``random``: the batch on
    axis 0; :func:`draw_normal` for another axis) take each row's part from that row's
    generator, in the batch-of-one world's order. ``rows[b]`` is row b's generator;
    :meth:`subset` the generators of some rows (the same objects). ``bit_generator.state``
    reads and restores all of them at once (a step that raises is undone with it).
    """

    def __init__(self, seeds=None, rows=None):
        self.rows = [np.random.default_rng(s) for s in seeds] if rows is None else list(rows)
        self.bit_generator = _RowStates(self.rows)

    def __len__(self) -> int:
        return len(self.rows)

    def subset(self, ids) -> RowGenerators:
        return RowGenerators(rows=[self.rows[int(b)] for b in ids])

    def _batched(self, draw, shape, axis: int) -> np.ndarray:
        shape = (shape,) if np.isscalar(shape) else tuple(shape)
        if shape[axis] != len(self.rows):
            raise ValueError(f"A draw over {shape[axis]} rows from the generators of {len(self.rows)} rows.")
        one = shape[:axis] + (1,) + shape[axis + 1:]
        return np.concatenate([draw(g, one) for g in self.rows], axis=axis)

    def standard_normal(self, shape, axis: int = 0) -> np.ndarray:
        return self._batched(lambda g, s: g.standard_normal(s), shape, axis)

    def random(self, shape, axis: int = 0) -> np.ndarray:
        return self._batched(lambda g, s: g.random(s), shape, axis)


class _RowStates:
    """``RowGenerators.bit_generator``: ``state`` is the list of the rows' states."""

    def __init__(self, rows):
        self._rows = rows

    @property
    def state(self):
        return [g.bit_generator.state for g in self._rows]

    @state.setter
    def state(self, states):
        for g, s in zip(self._rows, states):
            g.bit_generator.state = s


def draw_normal(rng, shape, axis: int = 0) -> np.ndarray:
    """``rng.standard_normal(shape)``; for :class:`RowGenerators` with the batch on ``axis``."""
    if isinstance(rng, RowGenerators):
        return rng.standard_normal(shape, axis)
    return rng.standard_normal(shape)


def row_generator(rng, b: int):
    """The generator that row ``b``'s reset draws from: its own, or the world's one."""
    return rng.rows[b] if isinstance(rng, RowGenerators) else rng
