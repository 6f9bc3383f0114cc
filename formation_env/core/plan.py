"""The step plan: how a :class:`~formation_env.core.FormationWorld` steps, chosen once per world.

| plan | when | a step is |
|---|---|---|
| one call | numba on, a compiled robot model, every active reward term known to the kernel | ``fused_step``: clip, ``substeps`` integrations, counters, neighbour search, sensing, rewards, and the next observation (no sensor noise) |
| two calls | as above, but an active reward term has no kernel (a term of your own) | ``fused_step`` without rewards, the numpy terms, ``finish`` (rewards + observation) |
| numpy | numba off, or a robot model / observation field without a kernel | each stage's numpy reference (``dynamics``, ``sensing``, ``rewards``, ``observation``) |

The compiled plans give the numpy plan's numbers bit for bit; random numbers are
drawn on numpy in the reference's order and handed to the kernels. The numba
switch (:mod:`~formation_env.core.accel`) picks between the compiled plan and numpy
at one place, :meth:`StepPlan.fast`. A step's arrays reach the caller as a :class:`StepResult`.
"""

from __future__ import annotations

import numpy as np

from . import accel
from .episodes import draw_normal
from .kernel_layout import SENSE, STEP_FLOATS, STEP_INTS
from .rewards import REWARD_TERMS, RewardContext, numpy_rewards, registered_term


class SenseRecord:
    """The sensing of one state (:mod:`~formation_env.core.sensing`'s dict), made on first use.

    A compiled step hands its sensing back as two flat buffers
    (:func:`sense_buffer`); the dict of views into them is built only when
    someone asks (``world.sense()``, ``StepResult.sense``), so a step whose caller
    reads only rewards, contacts and observations never pays for it.
    """

    __slots__ = ("_dict", "_src")

    def __init__(self, d: dict | None = None, src: tuple | None = None):
        self._dict, self._src = d, src

    def dict(self) -> dict:
        if self._dict is None:
            self._dict = sense_views(*self._src)[0]
        return self._dict

    def get(self, name: str) -> np.ndarray:
        """One entry of :meth:`dict`; a float quantity of a compiled step is read from its buffer
        without building the dict (what a caller reading one field each step needs)."""
        if self._dict is None:
            fbuf, _, _, (fields, starts, _, _) = self._src
            for k, (field, shape) in enumerate(fields):
                if field == name:
                    return fbuf[starts[k]:starts[k + 1]].reshape(shape)
        return self.dict()[name]


class StepResult:
    """What :meth:`FormationWorld.step` returns (arrays over the batch).

    | field | shape | meaning |
    |---|---|---|
    | rewards | (B, N) | weighted sum of the terms (``table[0]``) |
    | terms | dict of (B, N) | weighted reward terms (``rewards.REWARD_TERMS`` order; ``table[1:]``) |
    | table | (1 + T, B, N) | the sum, then the terms, in one array |
    | terminated | (B,) bool | collision (if configured) or an agent left the arena |
    | truncated | (B,) bool | max_cycles reached |
    | left_arena | (B,) bool | an agent left the arena |
    | flags | (3, B) bool | left_arena, terminated, truncated in one array |
    | contacts | (2, B, N) int | per robot this step: robots it overlaps, obstacles it touches (``sense``'s ``agent_hits``, ``obstacle_hits``) |
    | sense | dict | distances, nearest points, contacts (see :mod:`~formation_env.core.sensing`), made on first use |
    """

    __slots__ = ("table", "flags", "contacts", "_names", "_sense", "_terms")

    def __init__(self, table: np.ndarray, flags: np.ndarray, contacts: np.ndarray,
                 sense: SenseRecord, names):
        self.table, self.flags, self.contacts = table, flags, contacts
        self._names, self._sense, self._terms = names, sense, None

    @property
    def rewards(self) -> np.ndarray:
        return self.table[0]

    @property
    def terms(self) -> dict:
        if self._terms is None:
            self._terms = dict(zip(self._names, self.table[1:]))
        return self._terms

    @property
    def left_arena(self) -> np.ndarray:
        return self.flags[0]

    @property
    def terminated(self) -> np.ndarray:
        return self.flags[1]

    @property
    def truncated(self) -> np.ndarray:
        return self.flags[2]

    @property
    def sense(self) -> dict:
        return self._sense.dict()


def sense_buffer(B: int, N: int, M: int, O: int, computed: bool) -> tuple[tuple, np.ndarray]:
    """The layout of a compiled step's flat float64 sensing buffer for these sizes
    (:data:`~formation_env.core.kernel_layout.SENSE`, the one table that the kernel, which
    writes it, and :func:`sense_views`, which reads it, both use).

    Returns ``(names and shapes, starts)``: the quantities one after the other (C order),
    and ``starts`` (len + 1,) int64, where each begins and the buffer's length. The last,
    ``desired``, is there only when the step searched the neighbours (``computed``); the
    searched neighbours themselves go into the int64 buffer, (B, N, M).
    """
    return SENSE.buffer(B, N, M, O, computed)


def sense_views(fbuf, ibuf, hits, layout):
    """(sense dict, clipped action) read from a compiled step's buffers; ``layout`` =
    (:func:`sense_buffer`'s fields and starts, the world's slots ``nbr``/``desired``), the
    slots used unless the step searched the neighbours (``ibuf`` not empty)."""
    fields, starts, nbr, desired = layout
    d = {name: fbuf[starts[k]:starts[k + 1]].reshape(shape) for k, (name, shape) in enumerate(fields)}
    if ibuf.shape[0]:
        nbr = ibuf.reshape(fields[-1][1])
    else:
        d["desired"] = desired
    a = d.pop("action")
    d.update(neighbours=nbr, obstacle_hits=hits[1], agent_hits=hits[0])
    return d, a



def step_draws(world, a, noise_shape, sensor, dropout, none):
    """This step's random numbers on a compiled plan, as the numpy plan draws them: the
    actuator noise (``noise_shape``, or None), then the sensor noise (``sensor``) and the
    dropouts (``dropout``) of the observation that follows; ``none`` holds the three
    placeholders of the draws a variant does not make. The action ``a`` is checked first,
    so a refused step draws nothing (as on numpy's path)."""
    if not np.isfinite(a).all():
        raise StepPlan.non_finite()
    rng, B = world.rng, world.batch_size
    return (draw_normal(rng, noise_shape, 1 + world.model.noise_batch_axis)
            if noise_shape is not None else none[0],
            world._sensor_draws(B) if sensor else none[1],
            world._dropout(B) if dropout else none[2])

class StepPlan:
    """The constants and stages of one world's step (see the module docstring)."""

    def __init__(self, world):
        cfg, B, N = world.config, world.batch_size, world.n_agents
        self.terms = tuple(REWARD_TERMS)
        self.names = [t.name for t in self.terms]
        self.weights = np.array([getattr(cfg.rewards, t.name) for t in self.terms])
        active = [t.active(cfg) for t in self.terms]
        # Kernel codes: a built-in term the kernel computes, or −1 (numpy gives its weighted
        # value); an inactive term is zero by construction (−1 with a zero row).
        self.codes = np.array([t.kernel if a else -1 for t, a in zip(self.terms, active)], np.int64)
        self.numpy_terms = [(k, t) for k, (t, a) in enumerate(zip(self.terms, active))
                            if a and t.kernel < 0]
        self.pre = np.zeros((len(self.terms), B, N))
        self.alpha = np.ascontiguousarray(cfg.formation.bearings, dtype=float)
        self.compiled = world.model.kernel >= 0 and not world.layout.numpy_only
        self.one_call = not self.numpy_terms
        self.no_codes = np.zeros(0, np.int64)
        self.no_noise = np.zeros((0, 0, 0, 0))
        self.no_obs_noise = np.zeros(0)
        self.no_drop = np.zeros((0, 0, 0), np.bool_)
        self.no_ibuf = np.zeros(0, np.int64)  # no searched neighbours: nothing to write
        self.no_nearby = np.zeros((0, 0, 0), np.int64)  # no nearby field: nothing to read
        self.obs_tb = np.concatenate([world._template, world._bounds2])  # the kernel's obs_tb
        self.dropout = cfg.dropout > 0
        # Observed slots per robot: k in the neighbour mode, else the world's slot table.
        self.slots = (cfg.neighbours if cfg.neighbours is not None and not world.graph
                      else world._nbr_all.shape[2])
        self.fc = STEP_FLOATS.pack(
            float, v_limit=cfg.v_limit, omega_limit=cfg.omega_limit, dt=cfg.dt, offset=cfg.offset,
            robot_radius=cfg.robot_radius, sensing_range=cfg.sensing_range,
            actuator_noise=cfg.actuator_noise, sensor_noise=cfg.sensor_noise,
            theta_ref=0.0 if cfg.theta_ref is None else cfg.theta_ref)
        c = np.asarray(cfg.arena_center, float)
        self.arena = np.ascontiguousarray([c - cfg.arena_half_size, c + cfg.arena_half_size])
        self.substeps = cfg.substeps
        self.noise_shape = ((cfg.substeps,) + world.model.noise_shape(B, N)
                            if cfg.actuator_noise > 0 else None)
        self.sensor_noise = cfg.sensor_noise > 0
        self.call_codes = self.codes if self.one_call else self.no_codes
        self.update(world)

    def update(self, world) -> None:
        """Refresh what a reset may change: the goal table and whether obstacles exist."""
        cfg, goal = world.config, world._goal
        has_goal = goal is not None
        self.goal_given = has_goal and not goal.complete  # ic's goal_given
        B, N = world.batch_size, world.n_agents
        computed = cfg.neighbours is not None and not world.graph  # the step searches them
        fields, starts = sense_buffer(B, N, self.slots, world.parts.shape[1] if world.n_obstacles
                                      else 0, computed)
        self.ic = STEP_INTS.pack(
            substeps=cfg.substeps, model=world.model.kernel, obstacle_slots=cfg.obstacle_slots,
            neighbours=cfg.neighbours or 0, obstacles=int(bool(world.n_obstacles)),
            has_goal=int(has_goal), goal_given=int(self.goal_given), anchored=int(bool(cfg.anchored)),
            observe=1, terminate=int(cfg.terminate_on_collision), max_cycles=cfg.max_cycles,
            graph=int(world.graph), sense_ends=starts[1:len(SENSE.fields) + 1],
            nearby=cfg.observe_nearby, obs_at=world.layout.kernel_starts)
        self.i_goal_given = STEP_INTS.index("goal_given")
        self.goal_rows = goal.table if has_goal else np.zeros((1, 2))
        self.late = None  # ic's goal_given as last written by a step (None: as set here)
        # What a compiled step reads of the world besides its state, in the kernel's order.
        self.consts = (world._anchored, self.fc, self.ic, self.arena, world._nbr_all,
                       world._desired_all, world._coords, self.weights, self.pre, self.alpha,
                       self.obs_tb,
                       world._near_all, world._degree)
        # How a compiled step's sensing is read back (sense_views), and its output shapes.
        self.sense_layout = (fields, starts, world._nbr_all, world._desired_all)
        self.out_shapes = ((3, B), (1 + len(self.names), B, N), (2, B, N), int(starts[-1]),
                           B * N * self.slots if computed else 0,
                           (B, N, world._template.shape[1]))
        self.entry = None  # the compiled step's entry point, and the state arrays it is bound to
        self.bound = ()
        self.quick = None  # the one-call step with all of that bound (see _quick)

    def fast(self) -> bool:
        """Whether a call runs compiled: numba is on (``accel``) and this plan allows it."""
        return accel.numba_enabled() and self.compiled

    # ------------------------------------------------------------ stages
    @staticmethod
    def non_finite() -> ValueError:
        return ValueError("action holds NaN or infinite values; actions must be finite "
                          "(they are clipped to [-1, 1]).")

    def context(self, world, sense, a) -> RewardContext:
        return RewardContext(world.config, world.pose, world.command, a, sense, world.has_goal)

    def step(self, world, a: np.ndarray):
        """(table, flags, contacts, sense) of one step of ``world`` with the checked action
        ``a``: ``table`` (1 + T, B, N) the reward sum then the weighted terms; ``flags``
        (3, B) bool: left the arena, terminated, truncated; ``contacts`` (2, B, N) int:
        agent_hits, obstacle_hits; ``sense`` a :class:`SenseRecord` (also the world's cache)."""
        quick = self.quick
        if quick is not None and accel._enabled:  # (accel.numba_enabled()'s flag, without the call)
            out = quick(world, a)
            if out is not None:
                return out
        return self.step_compiled(world, a) if self.fast() else self.step_numpy(world, a)

    def step_numpy(self, world, a: np.ndarray):
        if not np.isfinite(a).all():
            raise self.non_finite()
        cfg, model, B, N = world.config, world.model, world.batch_size, world.n_agents
        a = np.clip(a, -1.0, 1.0)
        for _ in range(cfg.substeps):
            frozen = world._anchored[None, :] | world.failed()
            z = (draw_normal(world.rng, model.noise_shape(B, N), model.noise_batch_axis)
                 if cfg.actuator_noise > 0 else None)
            world.pose, world.command[...] = model.advance(world.pose, a, cfg, frozen, z)
            world.steps += 1
        world.cycles += 1
        world._cache = world._ready_obs = None
        lo, hi = self.arena
        outside = np.any((world.pose[..., :2] < lo) | (world.pose[..., :2] > hi), axis=(-1, -2))
        sense = world.sense()
        record = world._cache
        total, terms = numpy_rewards(self.context(world, sense, a), cfg.rewards)
        if cfg.sensor_noise > 0 or cfg.dropout > 0:  # the step draws its observation's noise
            # and dropouts (see observe())
            world._ready_obs = (record, world._observe_numpy(sense, world.pose, world.command,
                                                             world.time()))
        terminated = outside
        if cfg.terminate_on_collision:
            terminated = outside | np.any(sense["agent_hits"] + sense["obstacle_hits"] > 0, axis=-1)
        truncated = (world.cycles >= cfg.max_cycles) & ~terminated
        table = np.empty((1 + len(self.names),) + total.shape)
        table[0] = total
        for k, name in enumerate(self.names):
            table[1 + k] = terms[name]
        return (table, np.stack([outside, terminated, truncated]),
                np.stack([sense["agent_hits"], sense["obstacle_hits"]]), record)

    def step_compiled(self, world, a: np.ndarray):
        B = world.batch_size
        none = (self.no_noise, self.no_obs_noise, self.no_drop)
        noise, obs_noise, obs_drop = (
            step_draws(world, a, self.noise_shape, self.sensor_noise, self.dropout, none)
            if self.noise_shape is not None or self.sensor_noise or self.dropout else none)
        goal_rows = self.goal_rows
        if self.goal_given:  # a horizon longer than the goal table: past it, goals from numpy
            steps = world.steps
            late = (int(steps[0]) if B == 1 else int(steps.max())) + self.substeps >= len(goal_rows)
            if late is not self.late:
                self.ic[self.i_goal_given] = int(late)  # row b of the goals is env b's
                self.late = late
            if late:
                goal_rows = world._goal.at(steps + self.substeps)
        kern = accel.kernels()
        shapes = self.out_shapes
        # Fresh outputs each step (a StepResult stays valid after the next step).
        flags = np.empty(shapes[0], np.bool_)
        table = np.empty(shapes[1])
        contacts = np.empty(shapes[2], np.int64)
        fbuf = np.empty(shapes[3])
        ibuf = np.empty(shapes[4], np.int64) if shapes[4] else self.no_ibuf
        obs = np.empty(shapes[5], np.float32)
        pose, command, steps, cycles, fail_step, parts, part_mask, appear_step = state = (
            world.pose, world.command, world.steps, world.cycles, world.fail_step, world.parts,
            world.part_mask, world.appear_step)
        args = (pose, a, command, steps, cycles, fail_step, noise, goal_rows, parts, part_mask,
                appear_step, obs_noise, obs_drop, self.call_codes, flags, table, contacts, fbuf,
                ibuf, obs, *self.consts)
        bound = self.bound
        if bound and not self.late and pose is bound[0] and command is bound[1] \
                and steps is bound[2] and cycles is bound[3] and fail_step is bound[4] \
                and parts is bound[5] and part_mask is bound[6] and appear_step is bound[7]:
            ok = self.entry(*args)
        else:
            ok = self._bind(kern.fused_step, state, args, world)
        if not ok:
            raise self.non_finite()
        record = world._cache = SenseRecord(src=(fbuf, ibuf, contacts, self.sense_layout))
        if not self.one_call:
            lay = world.layout
            sense, a = sense_views(*record._src)
            record._dict = sense
            ctx = self.context(world, sense, a)
            pre = np.zeros_like(self.pre)
            for k, t in self.numpy_terms:
                pre[k] = self.weights[k] * registered_term(t, ctx)
            kern.finish(
                table, world.pose, world.command, world.steps, a, sense["goal"],
                sense["neighbours"], sense["desired"], sense["others"], sense["nearest"],
                sense["obstacle_dist"], contacts[1], contacts[0], sense["formation_error"],
                self.fc, self.ic, self.weights, self.codes, pre, self.alpha, world._template,
                world._bounds2, lay.kernel_starts, obs_noise, obs_drop, obs,
                kern.nearby_of(world.pose, world.config.observe_nearby, world._coords,
                               self.no_nearby))
        # observe() hands this out once, while the sensing it was computed from is the cache.
        world._ready_obs = (record, obs) if B else None
        return table, flags, contacts, record

    def _bind(self, kernel, state: tuple, args: tuple, world):
        """``kernel(*args)`` through numba's dispatcher, which checks every argument's type;
        then binds ``self.entry``, the compiled entry point of the types seen, to the
        world's ``state`` arrays.

        The dispatcher types all 33 arguments on each call, a fifth of a small step. The
        entry point skips that and trusts the types, so :meth:`step_compiled` calls it only
        while every argument keeps its type: the world's state arrays (made once and written
        in place; compared by identity with ``self.bound``), the plan's constants (a reset
        calls :meth:`update`, which unbinds), and the arrays this plan makes fresh each step
        with fixed dtypes and shapes. A goal row past the goal table (``late``) is a numpy
        array of another origin: those steps take the dispatcher.
        """
        ok = kernel(*args)
        if not self.late:
            cres = kernel.overloads.get(tuple(kernel.typeof_pyval(x) for x in args))
            self.entry, self.bound = (cres.entry_point, state) if cres is not None else (None, ())
            self.quick = self._quick(world) if cres is not None else None
        return ok

    def _quick(self, world):
        """:meth:`step_compiled` of the common case as one closure over everything it passes,
        or None when a step runs numpy reward terms or may outrun the goal table.

        It calls ``fused_state`` (or, when a step draws random numbers, ``fused_draws``)
        with the arrays that do not change between steps bound into one ``StepState``
        (8 or 11 arguments instead of ``fused_step``'s 33, about 1.5 µs of a 20 µs 6-robot
        ParallelEnv step) and saves the attribute reads and tuple building of
        :meth:`step_compiled` (about 1 µs). The draws are those of the numpy plan, in its
        order, after the action was found finite (a refused step draws nothing).
        ``quick(world, a)`` returns None (the caller then takes :meth:`step_compiled`,
        which binds again) when one of the world's state arrays is not the one bound: a
        reset, the numpy plan or a user replaced it, or it is another world.
        :meth:`update` drops it.
        """
        if not self.one_call or self.goal_given or not world.batch_size:
            return None
        kern, consts, layout, non_finite = accel.kernels(), self.consts, self.sense_layout, self.non_finite
        pose, command, steps, cycles, fail_step, parts, part_mask, appear_step = self.bound
        s_flags, s_table, s_contacts, s_fbuf, s_ibuf, s_obs = self.out_shapes
        no_ibuf = self.no_ibuf
        empty, bool_, int64, float32 = np.empty, np.bool_, np.int64, np.float32
        # The arrays fused_step takes besides the action and the outputs, as one StepState.
        state = kern.new_state(pose, command, steps, cycles, fail_step, self.no_noise,
                               self.goal_rows, parts, part_mask, appear_step, self.no_obs_noise,
                               self.no_drop, self.call_codes, *consts)
        outs = (empty(s_flags, bool_), empty(s_table), empty(s_contacts, int64), empty(s_fbuf),
                empty(s_ibuf, int64) if s_ibuf else no_ibuf, empty(s_obs, float32))
        noise_shape, sensor, dropout = self.noise_shape, self.sensor_noise, self.dropout
        none = (self.no_noise, self.no_obs_noise, self.no_drop)
        draws = noise_shape is not None or sensor or dropout
        kernel = kern.fused_draws if draws else kern.fused_state
        sample = (state, empty(pose.shape[:2] + (2,))) + (none if draws else ()) + outs
        entry = kernel.compile(tuple(kernel.typeof_pyval(x) for x in sample))

        def quick(w, a):  # the world comes as an argument: no world → plan → closure cycle
            if not (w.pose is pose and w.command is command and w.steps is steps
                    and w.cycles is cycles and w.fail_step is fail_step and w.parts is parts
                    and w.part_mask is part_mask and w.appear_step is appear_step):
                return None
            flags = empty(s_flags, bool_)
            table = empty(s_table)
            contacts = empty(s_contacts, int64)
            fbuf = empty(s_fbuf)
            ibuf = empty(s_ibuf, int64) if s_ibuf else no_ibuf
            obs = empty(s_obs, float32)
            if draws:
                ok = entry(state, a, *step_draws(w, a, noise_shape, sensor, dropout, none),
                           flags, table, contacts, fbuf, ibuf, obs)
            else:
                ok = entry(state, a, flags, table, contacts, fbuf, ibuf, obs)
            if not ok:
                raise non_finite()
            record = w._cache = SenseRecord(src=(fbuf, ibuf, contacts, layout))
            w._ready_obs = (record, obs)
            return table, flags, contacts, record

        return quick

    # ------------------------------------------------------------ pickling
    def __getstate__(self):
        # The term table holds functions: it is looked up again by name on unpickling.
        d = self.__dict__.copy()
        d["entry"], d["bound"], d["quick"] = None, (), None  # bound again by the first step
        d["terms"] = tuple(t.name for t in self.terms)
        d["numpy_terms"] = [(k, t.name) for k, t in self.numpy_terms]
        return d

    def __setstate__(self, d):
        by_name = {t.name: t for t in REWARD_TERMS}
        try:
            d["terms"] = tuple(by_name[n] for n in d["terms"])
            d["numpy_terms"] = [(k, by_name[n]) for k, n in d["numpy_terms"]]
        except KeyError as e:
            raise ValueError(f"Unpickling a world whose reward term {e} is not registered here; "
                             "register it (register_reward_term) before loading.") from None
        self.__dict__.update(d)
