"""The batched formation world: the state of B envs and the plan that steps them.

:class:`FormationWorld` holds the state of ``B`` independent envs of one
:class:`~formation_env.core.config.FormationConfig` and advances them all
in one call. The PettingZoo env is a world with B = 1; the training VecEnv is
a world with B envs. Nothing here imports Gymnasium or PettingZoo. The maths
lives beside it, each with its numpy reference: ``dynamics`` (robot models),
``sensing``, ``rewards`` (the term table), ``observation`` (the field table),
``episodes`` (resets); ``_numba_kernels`` compiles the same arithmetic.

State arrays (all float64 unless noted):

| array | shape | unit |
|---|---|---|
| pose | (B, N, 3) x, y, θ | m, m, rad |
| command | (B, N, 2) last applied (v, ω) or (vx, vy) | m/s, rad/s |
| steps | (B,) int: integration steps taken; time = steps·dt | |
| cycles | (B,) int: decisions taken | |
| parts, part_mask | (B, O, S, 5), (B, O, S) obstacles | m |
| appear_step | (B, O) int: step at which each obstacle appears | |
| fail_step | (B, N) int: step at which each robot fails (never: a huge number) | |

**The step plan** (:mod:`~formation_env.core.plan`), chosen once in ``__init__``: with
numba a step is one compiled call (two where a reward term needs numpy between),
else each stage's numpy reference; both give the same numbers, bit for bit.

Randomness comes only from ``world.rng`` (a ``numpy.random.Generator``).
"""

from __future__ import annotations

import numpy as np

from . import accel
from ._math import sin_cos
from .config import FormationConfig
from .dynamics import robot_model
from .episodes import (
    NEVER,
    RowGenerators,
    assign_slots,
    check_near_starts,
    goal_table,
    grow_obstacles,
    max_parts,
    obstacle_rows,
    parse_options,
    place_random_obstacles,
    reassigned_order,
    row_generator,
    sample_failure,
    sample_near_formation,
    sample_poses,
    write_obstacle_rows,
)
from .observation import (
    ObsContext,
    ObservationLayout,
    dropout_mask,
    noise_shapes,
    numpy_observe,
    observation_bounds,
    observation_template,
)
from .plan import SenseRecord, StepPlan, StepResult
from .sensing import neighbour_indices, numpy_sense
from .validation import check_int, check_seed

_F64 = np.dtype(np.float64)


class FormationWorld:
    """B envs of one config, stepped together.

    | method | does |
    |---|---|
    | ``reset(env_ids=None, options=None)`` | new episodes for those envs (see :mod:`~formation_env.core.episodes`) |
    | ``step(action)`` | action (B, N, 2) in [-1, 1] → :class:`StepResult` |
    | ``observe(env_ids=None)`` | (B, N, D) float32 observations |
    | ``global_state()`` | (B, 6N + 5) float32 state for centralised critics |
    | ``sense()`` | the sensing dict of the current state |
    | ``set_state(...)`` | overwrite parts of the state (replays) |
    """

    def __init__(self, config: FormationConfig, batch_size: int = 1, seed: int | None = None, *,
                 row_seeds=None):
        if not isinstance(config, FormationConfig):
            raise ValueError(f"config must be a FormationConfig, got {type(config).__name__}.")
        B = check_int("FormationWorld", "batch_size", batch_size, low=1)
        self.config, self.batch_size = config, B
        self.n_agents = N = config.n_agents
        if row_seeds is None:
            self.rng = np.random.default_rng(check_seed(seed))
        else:  # each row draws as a batch-of-one world seeded with its seed would
            row_seeds = [check_seed(s) for s in row_seeds]
            if seed is not None or len(row_seeds) != B or None in row_seeds:
                raise ValueError(f"row_seeds takes one seed (an int >= 0) per row, {B} here, and no seed; "
                                 f"got seed={seed!r} and {len(row_seeds)} row seeds.")
            self.rng = RowGenerators(row_seeds)
        self.model = robot_model(config.dynamics)
        self.layout = lay = ObservationLayout.from_config(config)
        self.obs_dim, self.state_dim = lay.size, 6 * N + 5
        f = config.formation
        self._others = np.array([[j for j in range(N) if j != i] for i in range(N)], dtype=np.intp)
        self._nbr_all = np.ascontiguousarray(self._others[None])  # (1, N, N−1): one row for all envs
        self._desired_all = np.ascontiguousarray(f.distances[np.arange(N)[:, None], self._others][None])
        # The divisor of each agent's formation error: M slots (empty), or its graph degree.
        self._degree = np.zeros(0)
        self._near_all = np.zeros((1, N, 0), np.intp)  # contacts among the observed agents
        self.graph = not f.complete
        if self.graph:  # fixed slots: the graph's neighbours; contacts among all others (or k nearest)
            nbr, desired, degree = f.neighbour_table()
            self._nbr_all = np.ascontiguousarray(nbr[None], dtype=np.intp)
            self._desired_all = np.ascontiguousarray(desired[None])
            self._degree = degree.astype(float)
            self._near_all = self._others[None] if config.neighbours is None else np.zeros(
                (1, N, 1), np.intp)
            self._near_all = np.ascontiguousarray(self._near_all)
        self._coords = np.ascontiguousarray(f.coords, dtype=float)
        self._bounds = observation_bounds(config, lay)
        self._bounds2 = np.ascontiguousarray(np.stack(self._bounds))
        self._template = observation_template(config, lay, self._bounds)
        self._anchored = np.zeros(N, bool)
        self._anchored[list(config.anchored)] = True
        # State.
        self.pose = np.zeros((B, N, 3))
        self.command = np.zeros((B, N, 2))
        self.steps = np.zeros(B, np.int64)
        self.cycles = np.zeros(B, np.int64)
        self.fail_step = np.full((B, N), NEVER, np.int64)
        # Which robot holds each slot (its slot at reset); only an unlabelled formation's
        # re-assignment (config.reassign_every) changes it.
        self.robots = np.tile(np.arange(N, dtype=np.int64), (B, 1))
        self.relabelled = None  # (B, N) the last step's re-assignment order, or None
        self._reassign_period = 0 if config.reassign_every is None else max(
            1, int(round(config.reassign_every / config.dt)))  # [integration steps]
        self._static_cap = len(config.obstacles)
        self.parts, self.part_mask, self.appear_step = obstacle_rows(
            [config.obstacles] * B, self._static_cap, max_parts(config.obstacles),
            config.random_obstacles)
        self._n_obstacles = self._static_cap + config.random_obstacles
        self._goal = goal_table(config.trajectory, config)
        self.trajectory = config.trajectory
        self._near_starts = None  # (noise, share): a curriculum's starts in the formation
        self._cache = None  # the sensing of the current state
        self._ready_obs = None  # (sense, observations) computed by the step for this very state
        self._action_shape = (B, N, 2)
        self.plan = StepPlan(self)

    @property
    def compiled(self) -> bool:
        """Whether this world's plan has compiled kernels (used when numba is on)."""
        return self.plan.compiled

    def _fast(self) -> bool:
        return self.plan.fast()

    # ------------------------------------------------------------ queries
    @property
    def has_goal(self) -> bool:
        return self._goal is not None

    @property
    def goal_table(self) -> np.ndarray:
        """(K, 2) points of the goal path over the horizon [m] (for drawing)."""
        return self._goal.path() if self._goal is not None else np.zeros((1, 2))

    def goal(self) -> np.ndarray:
        """(B, 2) the current goal point [m] (zeros without a goal)."""
        return self._goal_at(self.steps)

    def _goal_at(self, steps) -> np.ndarray:
        if self._goal is None:
            return np.zeros((len(steps), 2))
        return self._goal.at(steps)

    def time(self) -> np.ndarray:
        return self.steps * self.config.dt

    def active_obstacles(self) -> np.ndarray:
        """(B, O) bool: which obstacles are present now."""
        return self.appear_step <= self.steps[:, None]

    def failed(self) -> np.ndarray:
        """(B, N) bool: robots whose actuators have failed."""
        return self.fail_step <= self.steps[:, None]

    @property
    def n_obstacles(self) -> int:
        """How many obstacle slots each env has (static + random); 0: no obstacle sensing."""
        return self._n_obstacles

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(D,) float32 low and high of one agent's observation; observations are clipped to them."""
        return self._bounds

    # ------------------------------------------------------------- reset
    def set_trajectory(self, trajectory) -> None:
        """Replace the goal trajectory of the whole batch (until the next full reset)."""
        self._goal = goal_table(trajectory, self.config)
        self.trajectory = trajectory
        self.plan.update(self)
        self._cache = self._ready_obs = None

    @property
    def near_starts(self) -> tuple[float, float] | None:
        """``(noise [m], share)``: that share of the resets from now on start in the formation
        (:func:`~formation_env.core.episodes.sample_near_formation`, one more draw of the row's
        generator), the others as the config says; None (the default): every reset as the config
        says. A training curriculum's switch (the ``near_starts`` recipe key), not a variant's."""
        return self._near_starts

    @near_starts.setter
    def near_starts(self, value) -> None:
        self._near_starts = check_near_starts(value)

    def reset(self, env_ids=None, options: dict | None = None, seed: int | None = None) -> None:
        """Start new episodes for ``env_ids`` (default: all); ``options`` for those episodes.

        See :mod:`~formation_env.core.episodes` for the options. ``seed`` (an int >= 0)
        restarts the world's generator before the draws. Everything is validated and
        drawn before the state changes: a reset that raises leaves the world, its
        generator included, as it was.
        """
        seed = check_seed(seed)
        ids = self._env_ids(env_ids)
        opts = parse_options(options, self.config)
        if seed is not None and isinstance(self.rng, RowGenerators):
            raise ValueError("This world draws each row from its own generator (row_seeds); "
                             "reset(seed=...) would replace them: build a new world to reseed.")
        rng = self.rng if seed is None else np.random.default_rng(seed)
        cfg, B, N = self.config, self.batch_size, self.n_agents
        full = len(ids) == B
        if "trajectory" in opts:
            goal, traj = goal_table(opts["trajectory"], cfg), opts["trajectory"]
        elif full and self.trajectory is not cfg.trajectory:
            goal, traj = goal_table(cfg.trajectory, cfg), cfg.trajectory
        else:
            goal, traj = self._goal, self.trajectory
        if len(ids) == 0:
            return
        static = opts.get("obstacles", cfg.obstacles)
        if cfg.random_obstacles and goal is None:
            raise ValueError("This variant places random obstacles along the goal path; "
                             "a trajectory of None leaves nowhere to put them.")
        cap, S = len(static), max_parts(static)
        if not full:  # the other envs keep their rows: grow to fit both
            cap, S = max(cap, self._static_cap), max(S, self.parts.shape[2])
        parts, mask, appear = obstacle_rows([static] * len(ids), cap, S, cfg.random_obstacles)
        poses = np.empty((len(ids), N, 3))
        fail = np.full((len(ids), N), NEVER, np.int64)
        for k in range(len(ids)):
            r = row_generator(rng, ids[k])
            if "initial_poses" in opts:
                poses[k] = opts["initial_poses"]
            elif self._near_starts is not None and r.uniform() < self._near_starts[1]:
                poses[k] = sample_near_formation(r, cfg, self._near_starts[0])
            else:
                poses[k] = sample_poses(r, cfg)
            if cfg.unlabelled and "initial_poses" not in opts:  # the slots by an optimal assignment
                poses[k] = assign_slots(poses[k], cfg)
            if cfg.random_obstacles:
                place_random_obstacles(r, cfg, goal, parts[k], mask[k], appear[k], cap)
            failure = opts["failure"] if "failure" in opts else sample_failure(r, cfg)
            if failure is not None:
                fail[k, failure[0]] = failure[1]
        # Commit: nothing above changed the world.
        self.rng = rng
        if goal is not self._goal:
            self._goal, self.trajectory = goal, traj
        if full:
            self.parts, self.part_mask, self.appear_step = parts, mask, appear
            self._static_cap = cap
        else:
            if (cap, S) != (self._static_cap, self.parts.shape[2]):
                self.parts, self.part_mask, self.appear_step = grow_obstacles(
                    self.parts, self.part_mask, self.appear_step, self._static_cap, cap, S,
                    cfg.random_obstacles)
                self._static_cap = cap
            write_obstacle_rows(self.parts, self.part_mask, self.appear_step, ids,
                                (parts, mask, appear))
        self._n_obstacles = self._static_cap + cfg.random_obstacles
        self.pose[ids] = poses
        self.fail_step[ids] = fail
        self.robots[ids] = np.arange(N)
        self.relabelled = None
        self.command[ids] = 0.0
        self.steps[ids] = 0
        self.cycles[ids] = 0
        self.plan.update(self)
        self._cache = self._ready_obs = None

    def _env_ids(self, env_ids) -> np.ndarray:
        if env_ids is None:
            return np.arange(self.batch_size)
        ids = np.atleast_1d(np.asarray(env_ids))
        if ids.size == 0:
            return np.zeros(0, np.intp)
        if ids.dtype.kind not in "iu" or ids.ndim != 1:
            raise ValueError(f"env_ids must be a 1-d array of env indices, got {env_ids!r}.")
        if ids.min() < 0 or ids.max() >= self.batch_size:
            raise ValueError(f"env_ids must be in 0..{self.batch_size - 1}, got {env_ids!r}.")
        return ids.astype(np.intp)

    def set_state(self, *, pose=None, steps=None, parts=None, part_mask=None,
                  appear_step=None, fail_step=None) -> None:
        """Overwrite parts of the state (e.g. to replay a saved episode); arrays over the batch.

        | argument | shape | unit |
        |---|---|---|
        | pose | (B, N, 3) | m, m, rad |
        | steps | (B,) int | integration steps |
        | parts, part_mask, appear_step | (B, O, S, 5), (B, O, S), (B, O) | m |
        | fail_step | (B, N) int | integration step |

        The sensing cache is dropped, so the next ``sense()``/``observe()`` sees the new state.
        """
        B, N = self.batch_size, self.n_agents
        if pose is not None:
            self.pose[...] = np.broadcast_to(np.asarray(pose, float), (B, N, 3))
        if steps is not None:
            self.steps[...] = np.asarray(steps, np.int64)
        if parts is not None:
            parts = np.asarray(parts, float)
            if parts.ndim != 4 or parts.shape[0] != B or parts.shape[-1] != 5:
                raise ValueError(f"parts must have shape ({B}, O, S, 5), got {parts.shape}.")
            self.parts = np.ascontiguousarray(parts)
            self.part_mask = np.ascontiguousarray(np.asarray(part_mask, bool))
            self.appear_step = np.ascontiguousarray(np.asarray(appear_step, np.int64))
            self._n_obstacles = self._static_cap = parts.shape[1]
            self.plan.update(self)
        if fail_step is not None:
            self.fail_step[...] = np.asarray(fail_step, np.int64)
        self._cache = self._ready_obs = None
        self.relabelled = None

    # -------------------------------------------------------------- step
    def step(self, action) -> StepResult:
        """Advance all envs by one decision (``substeps`` integration steps).

        ``action`` (B, N, 2) normalised to [-1, 1] (or any shape that broadcasts to it);
        values outside are clipped; NaN or infinite values raise ``ValueError`` and leave
        the world unchanged.
        """
        plan = self.plan
        return StepResult(*self._step(self._check_action(action)), plan.names)

    def _step(self, a: np.ndarray):
        """``plan.step``, then the slots' re-assignment where one is due; with a registered reward
        term (user code, which may raise after the dynamics ran), the state and the generator are
        restored when the step raises."""
        plan = self.plan
        if not plan.numpy_terms:  # only the built-in terms: nothing here can raise after the dynamics
            out = plan.step(self, a)
        else:
            saved = (self.pose.copy(), self.command.copy(), self.steps.copy(), self.cycles.copy(),
                     self.rng.bit_generator.state)
            try:
                out = plan.step(self, a)
            except BaseException:
                self.pose[...], self.command[...], self.steps[...], self.cycles[...] = saved[:4]
                self.rng.bit_generator.state = saved[4]
                self._cache = self._ready_obs = None
                raise
        if self._reassign_period:
            self._reassign()
        return out

    def _reassign(self) -> None:
        """Re-assign the slots of the rows whose clock passed a multiple of ``reassign_every``
        in this step (:func:`~.episodes.reassigned_order`): each robot's pose, last command and
        failure step move to its new slot, in place. The step's rewards and contacts stay those
        of the slots the robots acted in; the observation after it is taken in the new ones.
        ``relabelled`` holds each row's order (identity where nothing changed), None if no row
        changed. The re-assigned rows are observed again (their noise and dropouts drawn from
        their generators as the row alone would draw them); the others keep the step's
        observation."""
        P, s = self._reassign_period, self.steps
        due = np.flatnonzero(s // P > (s - self.config.substeps) // P)
        self.relabelled = None
        keep = np.arange(self.n_agents)
        moved = []
        for b in due:
            order = reassigned_order(self.pose[b, :, :2], self.config)
            if np.array_equal(order, keep):
                continue
            if not moved:
                self.relabelled = np.tile(keep, (self.batch_size, 1))
            moved.append(b)
            self.relabelled[b] = order
            for state in (self.pose, self.command, self.fail_step, self.robots):
                state[b] = state[b][order]
        if not moved:
            return
        ready = self._ready_obs
        self._cache = self._ready_obs = None
        if ready is not None:  # the step's observation (and its noise draws) stands for the other rows
            obs = ready[1]
            obs[moved] = self.observe(np.asarray(moved, np.intp))
            self._cache = SenseRecord(self._compute_sense(None))
            self._ready_obs = (self._cache, obs)

    def step_arrays(self, a: np.ndarray):
        """:meth:`step` for an adapter that builds the action array itself: ``a`` must be a
        C-contiguous float64 (B, N, 2) array (anything else raises ``ValueError``; NaN and
        infinite values are refused as by :meth:`step`). Returns ``(table, flags, contacts,
        record)``: the arrays a :class:`StepResult` would hold and the step's
        :class:`~formation_env.core.plan.SenseRecord` (``record.dict()``: the sensing dict),
        without building a :class:`StepResult`."""
        if not (type(a) is np.ndarray and a.shape == self._action_shape and a.dtype is _F64
                and a.flags.c_contiguous):
            raise ValueError(f"step_arrays takes a C-contiguous float64 array of shape "
                             f"{self._action_shape}; use step() for other actions (it converts them).")
        return self._step(a)

    def _check_action(self, action) -> np.ndarray:
        a = action if type(action) is np.ndarray else np.asarray(action)
        if a.shape != self._action_shape:
            try:
                a = np.broadcast_to(a, self._action_shape)
            except ValueError:
                raise ValueError(f"action must have shape {self._action_shape} (B, N, 2), "
                                 f"got {a.shape}.") from None
        if a.dtype != _F64:  # another float width, ints, or float64 in the other byte order
            if a.dtype.kind not in "iuf":
                raise ValueError(f"action must hold real numbers, got dtype {a.dtype}.")
            a = a.astype(_F64)
        return a if a.flags.c_contiguous else np.ascontiguousarray(a)

    # ----------------------------------------------------------- sensing
    def sense(self) -> dict:
        """The sensing dict of the current state (:mod:`~formation_env.core.sensing`), cached."""
        if self._cache is None:
            self._cache = SenseRecord(self._compute_sense(None))
        return self._cache.dict()

    def sense_field(self, name: str) -> np.ndarray:
        """``sense()[name]`` without building the whole dict where the step left its sensing in
        buffers (one field read each step, as the benchmark's runner reads ``obstacle_dist``)."""
        if self._cache is None:
            self._cache = SenseRecord(self._compute_sense(None))
        return self._cache.get(name)

    def _compute_sense(self, ids) -> dict:
        """:meth:`sense` of the envs ``ids`` (an index array; None: all), not cached."""
        cfg = self.config
        if ids is None:
            pose, parts, part_mask, steps = self.pose, self.parts, self.part_mask, self.steps
            active = self.active_obstacles()
        else:
            pose, parts, part_mask = self.pose[ids], self.parts[ids], self.part_mask[ids]
            steps = self.steps[ids]
            active = self.appear_step[ids] <= steps[:, None]
        goal = self._goal_at(steps)
        k = cfg.neighbours
        fast = self._fast()
        near = self._near_all
        if k is None or self.graph:
            nbr, desired = self._nbr_all, self._desired_all
            if self.graph and k is not None:  # contacts among the k nearest
                near = (accel.kernels().nearest_neighbours(pose, k, self._coords)[0] if fast
                        else neighbour_indices(pose[..., :2], k))
        elif fast:
            nbr, desired = accel.kernels().nearest_neighbours(pose, k, self._coords)
        else:
            nbr = neighbour_indices(pose[..., :2], k)
            desired = cfg.formation.distances[np.arange(self.n_agents)[None, :, None], nbr]
        if not fast:
            return numpy_sense(pose, nbr, desired, self._others if k is None and not self.graph
                               else None, parts, part_mask, active, self._n_obstacles,
                               cfg.robot_radius, goal, near if self.graph else None)
        others, dist, nearest, d, ohits, hits, clearance, ferr = accel.kernels().sense(
            pose, nbr, desired, parts, part_mask, active, bool(self._n_obstacles),
            float(cfg.robot_radius), near, self._degree)
        return {"others": others, "dist": dist, "neighbours": nbr, "desired": desired,
                "formation_error": ferr, "nearest": nearest, "obstacle_dist": d,
                "obstacle_hits": ohits, "agent_hits": hits, "clearance": clearance, "goal": goal}

    # ------------------------------------------------------- observation
    def observe(self, env_ids=None) -> np.ndarray:
        """(B, N, D) float32 observations; see :class:`ObservationLayout`.

        ``env_ids`` (an index array) observes only those envs: (len(env_ids), N, D), the
        same rows as ``observe()[env_ids]`` (their sensing is computed afresh, not cached).
        With ``sensor_noise`` > 0 a step draws the noise of the observation that follows it
        (on both paths, right after the step's actuator noise), and the first ``observe()``
        after the step hands that observation out; any other call draws afresh, and a subset
        draws other noise than the full batch would.
        """
        cfg = self.config
        ready = self._ready_obs
        if ready is not None:
            self._ready_obs = None
            if env_ids is None and ready[0] is self._cache:
                return ready[1]  # computed by the step from this very state
        if env_ids is None:
            sense, pose, command, tsec = self.sense(), self.pose, self.command, self.time()
        else:
            ids = np.asarray(env_ids, dtype=np.intp).reshape(-1)
            sense = self._compute_sense(ids)
            pose, command, tsec = self.pose[ids], self.command[ids], self.steps[ids] * cfg.dt
        B = pose.shape[0]
        rng = self.rng if env_ids is None or not isinstance(self.rng, RowGenerators) else self.rng.subset(ids)
        if not self._fast():
            return self._observe_numpy(sense, pose, command, tsec, rng)
        sigma = float(cfg.sensor_noise)
        noise = self._sensor_draws(B, rng) if sigma > 0 else np.zeros(0)
        return accel.kernels().observe(
            np.empty((B, self.n_agents, self.obs_dim), np.float32), self._template, pose, command,
            sense["others"], sense["neighbours"], sense["desired"], sense["goal"], self.has_goal,
            tsec, sense["nearest"], sense["obstacle_dist"], cfg.obstacle_slots,
            float(cfg.sensing_range), self._bounds2, self.layout.kernel_starts, noise, sigma,
            self._dropout(B, rng), accel.kernels().nearby_of(pose, cfg.observe_nearby, self._coords,
                                                             self.plan.no_nearby))

    def _dropout(self, B: int, rng=None) -> np.ndarray:
        """(B, N, M) bool dropout draws of an observation (:func:`~.observation.dropout_mask`);
        (0, 0, 0) without dropout (nothing drawn)."""
        drop = dropout_mask(self.rng if rng is None else rng, self.config, self.layout, B)
        return np.zeros((0, 0, 0), np.bool_) if drop is None else drop

    def _sensor_draws(self, B: int, rng=None) -> np.ndarray:
        """The flat standard normals of B envs' sensor noise, field after field over the batch
        (as :func:`~.observation.numpy_observe` draws them); with :class:`RowGenerators` each
        row's in the order a batch-of-one world draws them."""
        rng = self.rng if rng is None else rng
        if not isinstance(rng, RowGenerators):
            return rng.standard_normal(self._noise_count(B))
        rows = [g.standard_normal(self._noise_count(1)) for g in rng.rows]
        parts, lo = [], 0
        for _, shape in noise_shapes(self.layout, 1):
            n = int(np.prod(shape))
            parts.extend(r[lo:lo + n] for r in rows)
            lo += n
        return np.concatenate(parts) if parts else np.zeros(0)

    def _observe_numpy(self, sense, pose, command, tsec, rng=None) -> np.ndarray:
        ctx = ObsContext(self.config, self.layout, pose, command, sense, tsec, self.has_goal,
                         self._n_obstacles)
        return numpy_observe(ctx, self._template, self._bounds, self.rng if rng is None else rng)

    def _noise_count(self, B: int) -> int:
        """How many standard normals the sensor noise of B envs' observations draws."""
        counts = self.__dict__.setdefault("_noise_counts", {})
        if B not in counts:
            counts[B] = sum(int(np.prod(s)) for _, s in noise_shapes(self.layout, B))
        return counts[B]

    def global_state(self) -> np.ndarray:
        """(B, 6N + 5) float32: x, y, cos θ, sin θ, v, ω of every robot; goal; cos/sin θ_ref; time."""
        cfg = self.config
        B = self.batch_size
        per = np.concatenate(
            [self.pose[..., :2], *sin_cos(self.pose[..., 2:3])[::-1], self.command], -1
        ).reshape(B, -1)
        th = np.zeros((B, 2))
        if cfg.theta_ref is not None:
            th[:] = sin_cos(cfg.theta_ref)[::-1]
        extra = np.concatenate([self.goal(), th, self.time()[:, None]], -1)
        return np.concatenate([per, extra], -1).astype(np.float32)

    # ------------------------------------------------------------ pickling
    def __getstate__(self):
        d = self.__dict__.copy()
        d["_cache"] = None
        d["_ready_obs"] = None
        return d
