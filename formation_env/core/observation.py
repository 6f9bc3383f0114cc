"""The observation, defined once: one table of fields gives the layout, bounds, template and docs.

:data:`OBSERVATION_FIELDS` lists each field of an agent's observation vector in
order. The table drives :class:`ObservationLayout` (slices, size, the
documentation table and the size formula), the declared bounds, the constant
template, the numpy reference :func:`numpy_observe` and the start indices the
compiled ``observe`` kernel writes at (``kernel``: its slot in ``kernel_layout.OBSERVE``).

| field of an entry | meaning |
|---|---|
| name | the field's key in :meth:`ObservationLayout.unpack` |
| size | (c, m, k): size c + m·M + k·K, M observed agents, K obstacle slots |
| per_nearby | l: a further l·L values, L nearby robots (``observe_nearby``) |
| meaning, unit | the documentation |
| bounds | ``bounds(cfg) -> (lo, hi)`` (scalars or arrays of the field's size) |
| const | ``const(cfg) -> (N, size)`` the value for the whole episode (template), or None |
| fill | numpy reference ``fill(ctx) -> (B, N, size)``, or None (template, or nothing to write) |
| noise | rank of the field's sensor-noise draw (``sensor_noise`` > 0), or None |
| kernel | the field's slot in ``kernel_layout.OBSERVE`` (the compiled kernel writes it), or -1 |
| present | ``present(layout)``: whether the field exists in this layout |
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ._math import sin_cos
from .dynamics import robot_model
from .kernel_layout import OBSERVE, SENSOR_NOISE

_K = OBSERVE.at  # the compiled observe's fields, by name
_Z = SENSOR_NOISE.at  # the order of the sensor noise's draws, by field


def _always(layout) -> bool:
    return True


@dataclass(frozen=True)
class ObsField:
    name: str
    size: tuple[int, int, int]
    meaning: Callable[[ObservationLayout], str]
    unit: str
    bounds: Callable
    const: Callable | None = None
    fill: Callable | None = None
    noise: int | None = None
    kernel: int = -1
    present: Callable[[ObservationLayout], bool] = _always
    per_nearby: int = 0


@dataclass(frozen=True)
class ObsContext:
    """What the fields are computed from (arrays over the observed envs)."""

    config: object
    layout: ObservationLayout
    pose: np.ndarray  # (B, N, 3)
    command: np.ndarray  # (B, N, 2)
    sense: dict
    tsec: np.ndarray  # (B,) [s]
    has_goal: bool
    n_obstacles: int

    @functools.cached_property
    def nearby_index(self) -> np.ndarray:
        """(B, N, L) each robot's L nearest others (:func:`~.sensing.neighbour_indices`),
        searched once for the fields that read them."""
        from .sensing import neighbour_indices

        return neighbour_indices(self.pose[..., :2], self.layout.nearby)


def relative_velocities(pose: np.ndarray, command: np.ndarray, index: np.ndarray) -> np.ndarray:
    """(B, N, M, 2) v_j − v_i of the robots ``index`` (broadcast to (B, N, M)) for unicycles,
    v = command v · (cos θ, sin θ) in the world frame [m/s]."""
    B = pose.shape[0]
    th = pose[..., 2]
    vel = command[..., :1] * np.stack(sin_cos(th)[::-1], -1)  # (B, N, 2)
    index = np.broadcast_to(index, (B,) + index.shape[1:])
    return np.take_along_axis(vel[:, None, :, :], index[..., None], 2) - vel[:, :, None, :]


def _who(lay: ObservationLayout) -> str:
    if lay.graph_slots is not None:
        return (f"each of the (up to) {lay.graph_slots} graph neighbours j, in increasing index "
                "order (fixed; a shorter row is padded with i itself, δ = 0, valid 0)")
    if lay.neighbours is None:
        return "every other agent j in index order"
    return f"each of the {lay.observed_agents} nearest other agents j, nearest first"


def _pos_bound(cfg) -> float:
    return cfg.arena_half_size + 2.0


def _command_bounds(cfg):
    return robot_model(cfg.dynamics).command_bounds(cfg)


def _obstacle_slots(ctx: ObsContext):
    cfg, sense = ctx.config, ctx.sense
    if not ctx.n_obstacles:
        return None
    B, N = ctx.pose.shape[:2]
    K = cfg.obstacle_slots
    pos = ctx.pose[..., :2]
    d = sense["obstacle_dist"]
    order = np.argsort(d, axis=-1, kind="stable")[..., :K]
    dk = np.take_along_axis(d, order, -1)
    pk = np.take_along_axis(sense["nearest"], order[..., None], -2) - pos[:, :, None, :]
    valid = dk < cfg.sensing_range
    m = order.shape[-1]
    slots = np.zeros((B, N, K, 3))
    slots[:, :, :m, :2] = np.where(valid[..., None], pk, 0.0)
    slots[:, :, :m, 2] = valid
    return slots.reshape(B, N, 3 * K)


def _obstacle_noise(value, z, sigma, ctx):
    B, N = ctx.pose.shape[:2]
    K = ctx.config.obstacle_slots
    if value is None:  # nothing observed: the draws are made (the same stream), not used
        return None
    slots = value.reshape(B, N, K, 3).copy()
    slots[..., :2] += sigma * z * slots[..., 2:3]
    return slots.reshape(B, N, 3 * K)


def _goal(ctx: ObsContext):
    if not ctx.has_goal:
        return None
    return ctx.sense["goal"][:, None, :] - ctx.pose[..., :2]


def _theta_ref(cfg):
    t = np.zeros((cfg.n_agents, 2))
    if cfg.theta_ref is not None:
        t[:] = sin_cos(cfg.theta_ref)[::-1]
    return t


def _desired_const(cfg):
    if not cfg.formation.complete:  # the graph's fixed slots
        return cfg.formation.neighbour_table()[1]
    if cfg.neighbours is not None:  # they change with the neighbours
        return None
    N = cfg.n_agents
    others = np.array([[j for j in range(N) if j != i] for i in range(N)], dtype=np.intp)
    return cfg.formation.distances[np.arange(N)[:, None], others]


def _is_leader(cfg):
    t = np.zeros((cfg.n_agents, 1))
    t[0] = 1.0
    return t


def _heading(ctx):
    th = ctx.pose[..., 2]
    return np.stack(sin_cos(th)[::-1], -1)


def _neighbour_mode(lay) -> bool:
    return lay.neighbours is not None or lay.graph_slots is not None


def _has_validity(lay) -> bool:
    return lay.validity


def _valid_const(cfg):
    """(N, M) 1 for a slot holding another agent, 0 for padding (before any dropout)."""
    if cfg.formation.complete:
        return np.ones((cfg.n_agents, ObservationLayout.from_config(cfg).observed_agents))
    deg = cfg.formation.neighbour_table()[2]
    m = ObservationLayout.from_config(cfg).observed_agents
    return (np.arange(m)[None, :] < deg[:, None]).astype(float)


def dropout_mask(rng, config, layout, B: int) -> np.ndarray | None:
    """(B, N, M) bool: the slots whose observation drops out now (``config.dropout`` = p > 0).

    One uniform draw per (env, agent, slot) from ``rng``, in C order: dropped where < p.
    None when p = 0 (nothing is drawn).
    """
    if config.dropout <= 0.0:
        return None
    return rng.random((B, layout.n_agents, layout.observed_agents)) < config.dropout


def _has_velocities(lay) -> bool:
    return lay.velocities


def _velocities(ctx: ObsContext):
    """(B, N, 2M) v_j − v_i for the observed slots (:func:`relative_velocities`) [m/s]."""
    rel = relative_velocities(ctx.pose, ctx.command, ctx.sense["neighbours"])
    return rel.reshape(ctx.pose.shape[:2] + (-1,))


def _has_nearby(lay) -> bool:
    return lay.nearby > 0


def _has_nearby_velocities(lay) -> bool:
    return lay.nearby > 0 and lay.velocities


def _nearby(ctx: ObsContext):
    """(B, N, 2L) p_j − p_i of the L nearest other robots, nearest first [m]."""
    pos = ctx.pose[..., :2]
    j = ctx.nearby_index
    rel = np.take_along_axis(pos[:, None, :, :], j[..., None], 2) - pos[:, :, None, :]
    return rel.reshape(ctx.pose.shape[:2] + (-1,))


def _nearby_velocities(ctx: ObsContext):
    """(B, N, 2L) v_j − v_i of the L nearest other robots (:func:`relative_velocities`) [m/s]."""
    rel = relative_velocities(ctx.pose, ctx.command, ctx.nearby_index)
    return rel.reshape(ctx.pose.shape[:2] + (-1,))


def _desired_fill(ctx):
    if ctx.config.neighbours is None or not ctx.config.formation.complete:
        return None  # all pairs or the graph: constant, in the template
    return ctx.sense["desired"]


#: The fields in order. Sensor noise is drawn field by field in ``noise`` order.
OBSERVATION_FIELDS: list[ObsField] = [
    ObsField("position", (2, 0, 0), lambda lay: "own x, y (world frame)", "m",
             lambda cfg: (np.asarray(cfg.arena_center, float) - _pos_bound(cfg),
                          np.asarray(cfg.arena_center, float) + _pos_bound(cfg)),
             fill=lambda ctx: ctx.pose[..., :2], noise=_Z.position, kernel=_K.position),
    ObsField("heading", (2, 0, 0), lambda lay: "own cos θ, sin θ", "1", lambda cfg: (-1.0, 1.0),
             fill=_heading, kernel=_K.heading),
    ObsField("command", (2, 0, 0),
             lambda lay: "last applied (v, ω) for unicycles, (vx, vy) for points", "m/s, rad/s",
             _command_bounds, fill=lambda ctx: ctx.command, kernel=_K.command),
    ObsField("others", (0, 2, 0), lambda lay: f"p_j − p_i for {_who(lay)}", "m",
             lambda cfg: (-2 * _pos_bound(cfg), 2 * _pos_bound(cfg)),
             fill=lambda ctx: ctx.sense["others"].reshape(ctx.pose.shape[:2] + (-1,)), noise=_Z.others,
             kernel=_K.others),
    ObsField("leader", (2, 0, 0), lambda lay: "p_leader − p_i (zero for the leader)", "m",
             lambda cfg: (-2 * _pos_bound(cfg), 2 * _pos_bound(cfg)),
             fill=lambda ctx: ctx.pose[:, :1, :2] - ctx.pose[..., :2], noise=_Z.leader, kernel=_K.leader),
    ObsField("desired_distances", (0, 1, 0), lambda lay: f"δ_ij for {_who(lay)}", "m",
             lambda cfg: (0.0, float(cfg.formation.distances.max())), const=_desired_const,
             fill=_desired_fill, kernel=_K.desired_distances),
    ObsField("neighbours", (0, 1, 0), lambda lay: "index j of each of those agents (as a float)",
             "1", lambda cfg: (0.0, float(cfg.n_agents - 1)),
             fill=lambda ctx: ctx.sense["neighbours"], kernel=_K.neighbours, present=_neighbour_mode),
    ObsField("valid", (0, 1, 0),
             lambda lay: "1 where that slot holds an observed agent, 0 for padding or a dropout "
                         "(then its others entry is (0, 0))", "1",
             lambda cfg: (0.0, 1.0), const=_valid_const, kernel=_K.valid, present=_has_validity),
    ObsField("velocities", (0, 2, 0),
             lambda lay: f"v_j − v_i for {_who(lay)}: world-frame velocities from the last applied "
                         "commands ((0, 0) for padding or a dropout)", "m/s",
             lambda cfg: (-2 * cfg.v_limit, 2 * cfg.v_limit), fill=_velocities, kernel=_K.velocities,
             present=_has_velocities),
    ObsField("nearby", (0, 0, 0),
             lambda lay: f"p_j − p_i for each of the {lay.nearby} nearest other robots, nearest "
                         "first (exact: no sensor noise or dropout)", "m",
             lambda cfg: (-2 * _pos_bound(cfg), 2 * _pos_bound(cfg)), fill=_nearby, kernel=_K.nearby,
             present=_has_nearby, per_nearby=2),
    ObsField("nearby_velocities", (0, 0, 0),
             lambda lay: "v_j − v_i for those nearby robots (as velocities)", "m/s",
             lambda cfg: (-2 * cfg.v_limit, 2 * cfg.v_limit), fill=_nearby_velocities, kernel=_K.nearby_velocities,
             present=_has_nearby_velocities, per_nearby=2),
    ObsField("bearing", (1, 0, 0), lambda lay: "α_i1, desired bearing to the leader (0 for the leader)",
             "rad", lambda cfg: (-np.pi, np.pi), const=lambda cfg: cfg.formation.bearings[:, None]),
    ObsField("theta_ref", (2, 0, 0), lambda lay: "cos θ_ref, sin θ_ref; (0, 0) when not controlled",
             "1", lambda cfg: (-1.0, 1.0), const=_theta_ref),
    ObsField("is_leader", (1, 0, 0), lambda lay: "1 for the leader, else 0", "1",
             lambda cfg: (0.0, 1.0), const=_is_leader),
    ObsField("obstacles", (0, 0, 3), lambda lay: "k nearest obstacle points within range: dx, dy, valid",
             "m, m, 1",
             lambda cfg: (np.tile([-(cfg.sensing_range + 1.0)] * 2 + [0.0], cfg.obstacle_slots),
                          np.tile([cfg.sensing_range + 1.0] * 2 + [1.0], cfg.obstacle_slots)),
             fill=_obstacle_slots, noise=_Z.obstacles, kernel=_K.obstacles),
    ObsField("goal", (2, 0, 0), lambda lay: "p_goal − p_i (zero when there is no goal)", "m",
             lambda cfg: (-2 * _pos_bound(cfg) - 1e3, 2 * _pos_bound(cfg) + 1e3), fill=_goal,
             noise=_Z.goal, kernel=_K.goal),
    ObsField("time", (1, 0, 0), lambda lay: "time since reset", "s",
             lambda cfg: (0.0, cfg.max_cycles * cfg.decision_dt + 1.0),
             fill=lambda ctx: ctx.tsec[:, None, None] * np.ones(ctx.pose.shape[:2] + (1,)),
             kernel=_K.time),
]
# How a field's noise is applied: value + σ·z unless a field says otherwise.
_NOISE_RULES = {"obstacles": _obstacle_noise}


@dataclass(frozen=True)
class ObservationLayout:
    """Where each quantity sits in an agent's observation vector (made from the field table).

    Each entry of :attr:`slices` is a ``slice``; :meth:`table` renders the
    documentation table. With ``neighbours = k`` (the config's neighbour-limited
    mode) ``others`` and ``desired_distances`` hold the k nearest other agents
    (nearest first) and a ``neighbours`` field gives their agent indices.

    With a formation graph (``graph_slots`` = M, the graph's largest degree) the
    slots hold each agent's graph neighbours in a fixed order (``neighbours`` gives
    them; padding: the agent itself, δ = 0), whatever ``neighbours`` is. ``validity``
    adds a ``valid`` flag per slot: 0 for padding and, with ``dropout`` > 0, for a slot
    whose observation dropped out this step (its ``others`` entry then reads (0, 0)).
    ``velocities`` (the config's ``observe_velocities``) adds the observed robots'
    velocities relative to the agent's, slot by slot. ``nearby`` = L > 0 (the config's
    ``observe_nearby``) adds the L nearest other robots' offsets (and, with ``velocities``,
    their relative velocities), whatever the slots hold.
    """

    n_agents: int
    obstacle_slots: int
    neighbours: int | None = None
    graph_slots: int | None = None
    validity: bool = False
    velocities: bool = False
    nearby: int = 0

    @classmethod
    def from_config(cls, config) -> ObservationLayout:
        """The layout of a :class:`FormationConfig` (the one the world and the baseline use)."""
        f = config.formation
        slots = None if f.complete else int(f.neighbour_table()[0].shape[1])
        return cls(config.n_agents, config.obstacle_slots, config.neighbours, slots,
                   slots is not None or config.dropout > 0, config.observe_velocities,
                   config.observe_nearby)

    @property
    def observed_agents(self) -> int:
        """How many other agents an agent observes: N − 1, k in neighbour mode, M with a graph."""
        if self.graph_slots is not None:
            return self.graph_slots
        return self.n_agents - 1 if self.neighbours is None else self.neighbours

    @functools.cached_property
    def entries(self) -> tuple[ObsField, ...]:
        return tuple(f for f in OBSERVATION_FIELDS if f.present(self))

    def field_size(self, f: ObsField) -> int:
        c, m, k = f.size
        return c + m * self.observed_agents + k * self.obstacle_slots + f.per_nearby * self.nearby

    @property
    def fields(self) -> list[tuple[str, int, str, str]]:
        """(name, size, meaning, unit) of each field, in order."""
        return [(f.name, self.field_size(f), f.meaning(self), f.unit) for f in self.entries]

    @functools.cached_property
    def slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for f in self.entries:
            n = self.field_size(f)
            out[f.name] = slice(start, start + n)
            start += n
        return out

    @functools.cached_property
    def size(self) -> int:
        return sum(self.field_size(f) for f in self.entries)

    def size_formula(self) -> str:
        """The size as a formula in M (observed agents) and K (obstacle slots)."""
        c = sum(f.size[0] for f in self.entries)
        m = sum(f.size[1] for f in self.entries)
        k = sum(f.size[2] for f in self.entries)
        near = sum(f.per_nearby for f in self.entries)
        who = "(N−1)" if self.neighbours is None else "k"
        if self.graph_slots is not None:
            who = "M"
        return f"{c} + {m}{who} + {k}K" + (f" + {near}L" if near else "")

    @functools.cached_property
    def kernel_starts(self) -> np.ndarray:
        """int64 start of each field the compiled kernel writes (``kernel_layout.OBSERVE``; −1: absent)."""
        starts = {f.name: self.slices[f.name].start for f in self.entries if f.kernel >= 0}
        return OBSERVE.pack(**{name: starts.get(name, -1) for name in OBSERVE.names})

    @functools.cached_property
    def numpy_only(self) -> tuple[ObsField, ...]:
        """Fields with a ``fill`` the kernel does not know (written by numpy after it)."""
        return tuple(f for f in self.entries if f.kernel < 0 and f.fill is not None)

    def unpack(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Split observations (..., D) into named views; multi-value fields get a trailing shape.

        ``others`` and ``velocities`` → (..., M, 2) (M = N−1, k or the graph's slots),
        ``nearby`` and ``nearby_velocities`` → (..., L, 2), ``obstacles`` → (..., K, 3),
        ``desired_distances``, ``neighbours`` and ``valid`` → (..., M), scalars → (...).
        """
        out = {}
        for name, s in self.slices.items():
            v = obs[..., s]
            if name in ("others", "velocities"):
                v = v.reshape(obs.shape[:-1] + (self.observed_agents, 2))
            elif name in ("nearby", "nearby_velocities"):
                v = v.reshape(obs.shape[:-1] + (self.nearby, 2))
            elif name == "obstacles":
                v = v.reshape(obs.shape[:-1] + (self.obstacle_slots, 3))
            elif s.stop - s.start == 1 and name not in ("desired_distances", "neighbours",
                                                         "valid"):
                v = v[..., 0]
            out[name] = v
        return out

    def __getstate__(self):  # the cached field entries hold functions: rebuilt on demand
        return {k: v for k, v in self.__dict__.items() if k in ("n_agents", "obstacle_slots",
                                                                "neighbours", "graph_slots",
                                                                "validity", "velocities",
                                                                "nearby")}

    def __setstate__(self, d):
        self.__dict__.update(d)

    def table(self) -> str:
        rows = ["| index | name | meaning | unit |", "|---|---|---|---|"]
        for (name, size, meaning, unit), sl in zip(self.fields, self.slices.values()):
            idx = f"{sl.start}" if size == 1 else f"{sl.start}-{sl.stop - 1}"
            rows.append(f"| {idx} | {name} | {meaning} | {unit} |")
        return "\n".join(rows)


def observation_bounds(config, layout: ObservationLayout) -> tuple[np.ndarray, np.ndarray]:
    """(D,) float32 low and high of one agent's observation; observations are clipped to them."""
    low = np.full(layout.size, -np.inf)
    high = np.full(layout.size, np.inf)
    for f in layout.entries:
        lo, hi = f.bounds(config)
        low[layout.slices[f.name]], high[layout.slices[f.name]] = lo, hi
    return low.astype(np.float32), high.astype(np.float32)


def observation_template(config, layout: ObservationLayout, bounds) -> np.ndarray:
    """(N, D) float32: the fields that do not change during an episode (the rest zero)."""
    t = np.zeros((config.n_agents, layout.size))
    for f in layout.entries:
        if f.const is not None:
            v = f.const(config)
            if v is not None:
                t[:, layout.slices[f.name]] = v
    low, high = bounds
    return np.clip(t, low, high).astype(np.float32)


def noise_shapes(layout: ObservationLayout, B: int) -> list[tuple[ObsField, tuple]]:
    """The noisy fields in draw order with the shape of the standard normals each draws.

    A field draws (B, N, size), except ``obstacles``: (B, N, K, 2), one per coordinate.
    """
    fields = sorted((f for f in layout.entries if f.noise is not None), key=lambda f: f.noise)
    N = layout.n_agents
    return [(f, (B, N, layout.obstacle_slots, 2) if f.name == "obstacles"
             else (B, N, layout.field_size(f))) for f in fields]


def numpy_observe(ctx: ObsContext, template, bounds, rng) -> np.ndarray:
    """The reference: (B, N, D) float32 observations, clipped to ``bounds``.

    Values are computed in float64 and written into one float32 buffer whose constant
    fields come from the template, then clipped in place (the same numbers as clipping
    in float64 and casting: rounding to float32 is monotone, the bounds are float32).
    With ``sensor_noise`` σ > 0 each noisy field draws its standard normals, in the
    table's ``noise`` order, whether or not it is observed (a stream that does not depend
    on what is in view). With ``dropout`` p > 0 the slots' dropout draws
    (:func:`dropout_mask`) follow the noise; a dropped slot's ``others`` entry is set to
    (0, 0) (after its noise) and its ``valid`` flag to 0.
    """
    lay, cfg = ctx.layout, ctx.config
    B, N = ctx.pose.shape[:2]
    obs = np.empty((B, N, lay.size), np.float32)
    obs[:] = template
    values = {f.name: f.fill(ctx) for f in lay.entries if f.fill is not None}
    sigma = cfg.sensor_noise
    if sigma > 0:
        for f, shape in noise_shapes(lay, B):
            z = rng.standard_normal(shape)
            rule = _NOISE_RULES.get(f.name)
            v = values.get(f.name)
            if rule is not None:
                values[f.name] = rule(v, z, sigma, ctx)
            elif v is not None:  # an absent quantity (no goal) stays zero; its draws are made
                values[f.name] = v + sigma * z
    drop = dropout_mask(rng, cfg, lay, B)
    if drop is not None:
        values["others"] = np.where(drop[..., None], 0.0,
                                    values["others"].reshape(B, N, -1, 2)).reshape(B, N, -1)
        values["valid"] = np.where(drop, 0.0, obs[..., lay.slices["valid"]])
        if "velocities" in values:
            values["velocities"] = np.where(drop[..., None], 0.0,
                                            values["velocities"].reshape(B, N, -1, 2)).reshape(B, N, -1)
    for name, v in values.items():
        if v is not None:
            obs[..., lay.slices[name]] = v
    low, high = bounds
    return np.clip(obs, low, high, out=obs)
