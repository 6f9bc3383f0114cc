"""The one layout of what the compiled kernels and their numpy callers exchange by position.

A compiled step takes its scalars packed in a few arrays (each array argument costs
about 60 ns to pass) and hands its sensing back in one flat buffer. Which slot of
which array holds what is written down once, here, as named tables; the packing side
(:mod:`~formation_env.core.plan`, :class:`~formation_env.core.ObservationLayout`,
``baselines.PotentialFieldPolicy``) fills them **by name** (:meth:`Slots.pack` refuses
a missing or unknown name), and the kernels (``_numba_kernels.py``,
``baselines/_numba_policy.py``) read them through the tables' index tuples
(``ic[I.substeps]``), so adding, removing or reordering a slot changes both sides at
once. ``tests/core/test_kernel_layout.py`` checks that no literal slot index remains
outside this module.

| table | array | who packs it | who reads it |
|---|---|---|---|
| :data:`STEP_FLOATS` | ``fc`` float64 | the step plan | ``fused_step``, ``advance``, ``finish`` |
| :data:`STEP_INTS` | ``ic`` int64 | the step plan | the same |
| :data:`SENSE` | ``fbuf`` float64 (a field per quantity, C order) | ``fused_step`` (writes) | :func:`~formation_env.core.plan.sense_views` |
| :data:`OBSERVE` | ``at`` int64: where each field the kernel writes starts in the observation (−1: absent) | ``ObservationLayout.kernel_starts`` | ``observe`` |
| :data:`SENSOR_NOISE` | the order of the sensor noise's standard normals | ``ObsField.noise`` | ``observe`` |
| :data:`REWARD_CODES` | ``codes`` int64: what each reward term is | the step plan (``RewardTerm.kernel``) | ``rewards_into`` |
| :data:`ROBOT_MODELS` | ``ic[I.model]`` | ``RobotModel.kernel`` | ``advance`` |
| :data:`POLICY_AT` | ``at`` int64 of the baseline kernels | ``PotentialFieldPolicy`` | ``baselines/_numba_policy.py`` |
| :data:`POLICY_PAR` | ``par`` float64 of the baseline kernels | ``PotentialFieldPolicy`` | the same |

numba freezes a module's global constants into the code it caches on disk and does
not notice when they change; :data:`DIGEST` is compiled into each kernel module
(``layout_digest()``), and :func:`check_compiled` throws away a module's cached code
when its digest is not this layout's.
"""

from __future__ import annotations

import hashlib
from collections import namedtuple

import numpy as np


class Slots:
    """A named table of slots in one packed array, in order.

    ``Slots("ic", "substeps", ("sense_ends", 8))``: each field is a name (one slot)
    or ``(name, width)``. ``at`` is a namedtuple of the fields' first slots
    (``at.sense_ends`` = 1), what kernels index with; ``size`` the array's length.
    """

    def __init__(self, table: str, *fields):
        names, widths = [], []
        for f in fields:
            name, width = (f, 1) if isinstance(f, str) else f
            if not name.isidentifier() or name in names or int(width) < 1:
                raise ValueError(f"{table}: bad or repeated slot {f!r}.")
            names.append(name)
            widths.append(int(width))
        starts = np.cumsum([0] + widths)
        self.table, self.names, self.widths = table, tuple(names), tuple(widths)
        self._names = frozenset(names)
        self.at = namedtuple(f"{table}_slots", names)(*(int(s) for s in starts[:-1]))
        self.size = int(starts[-1])

    def index(self, name: str) -> int:
        """The first slot of field ``name``."""
        try:
            return getattr(self.at, name)
        except AttributeError:
            raise ValueError(f"{self.table} has no slot {name!r}; its slots are {list(self.names)}.") from None

    def pack(self, dtype=np.int64, **values) -> np.ndarray:
        """The packed array of ``values``, one per field by name (a width-w field takes w values)."""
        if values.keys() != self._names:
            unknown = sorted(set(values) - self._names)
            missing = [n for n in self.names if n not in values]
            raise ValueError(f"{self.table}: unknown slots {unknown}, missing slots {missing}; "
                             f"its slots are {list(self.names)}.")
        flat = []
        for name, width in zip(self.names, self.widths):
            v = values[name]
            if width == 1 and isinstance(v, (int, float, np.number)):  # the common case, cheaply
                flat.append(v)
                continue
            v = np.ravel(np.asarray(v))
            if v.shape != (width,):
                raise ValueError(f"{self.table}: slot {name!r} takes {width} value(s), got {v.shape[0]}.")
            flat.extend(v.tolist())
        return np.array(flat, dtype)

    def unpack(self, packed) -> dict:
        """``{name: value}`` (a width-w field as an array of w) read from a packed array."""
        packed = np.asarray(packed)
        if packed.shape != (self.size,):
            raise ValueError(f"{self.table} holds {self.size} slots, got an array of shape {packed.shape}.")
        return {n: packed[self.index(n)] if w == 1 else packed[self.index(n):self.index(n) + w]
                for n, w in zip(self.names, self.widths)}

    def __repr__(self) -> str:
        return f"Slots({self.table!r}, {', '.join(f'{n}:{w}' for n, w in zip(self.names, self.widths))})"


class SenseLayout:
    """The flat float64 sensing buffer of a compiled step: the quantities one after the other.

    ``fields`` are ``(name, dims)`` with dims over B (envs), N (robots), M (observed
    slots), O (obstacles) and literal sizes; ``searched`` comes last, only when the step
    searched the neighbours (their indices go into the int64 buffer, (B, N, M)).
    """

    def __init__(self, fields: tuple, searched: tuple):
        self.fields, self.searched = tuple(fields), searched
        self.slots = Slots("sense", *(name for name, _ in self.fields))
        self.at = self.slots.at
        # (fields, 4) int64 dims padded with 1: −1 B, −2 N, −3 M, −4 O, else the size
        codes = {"B": -1, "N": -2, "M": -3, "O": -4}
        self.dims = np.array([[codes.get(d, None) or int(d) for d in dims] + [1] * (4 - len(dims))
                              for _, dims in self.fields], np.int64)

    def shapes(self, B: int, N: int, M: int, O: int, computed: bool) -> tuple:
        """The ``(name, shape)`` of each quantity for these sizes (``searched`` with ``computed``)."""
        size = {"B": B, "N": N, "M": M, "O": O}
        fields = self.fields + ((self.searched,) if computed else ())
        return tuple((name, tuple(size[d] if d in size else int(d) for d in dims)) for name, dims in fields)

    def buffer(self, B: int, N: int, M: int, O: int, computed: bool) -> tuple[tuple, np.ndarray]:
        """``(names and shapes, starts)``: ``starts`` (len + 1,) int64 where each begins, then the length."""
        fields = self.shapes(B, N, M, O, computed)
        starts = np.cumsum([0] + [int(np.prod(shape)) for _, shape in fields], dtype=np.int64)
        return fields, starts

    def __repr__(self) -> str:
        return f"SenseLayout({self.fields!r}, {self.searched!r})"


#: ``fc``: the float constants of a step.
STEP_FLOATS = Slots("fc", "v_limit", "omega_limit", "dt", "offset", "robot_radius", "sensing_range",
                    "actuator_noise", "sensor_noise", "theta_ref")

#: The sensing buffer ``fused_step`` writes and :func:`~formation_env.core.plan.sense_views` reads.
SENSE = SenseLayout(
    (("others", "BNM2"), ("dist", "BNM"), ("nearest", "BNO2"), ("obstacle_dist", "BNO"),
     ("clearance", "BN"), ("formation_error", "BN"), ("goal", "B2"), ("action", "BN2")),
    ("desired", "BNM"))

#: The observation fields the compiled ``observe`` writes (``at``: their starts, −1 absent).
OBSERVE = Slots("observe", "position", "heading", "command", "others", "leader", "desired_distances",
                "neighbours", "obstacles", "goal", "time", "valid", "velocities", "nearby",
                "nearby_velocities")

#: The order in which the observation's sensor noise is drawn (field after field over the batch),
#: which the compiled ``observe`` reads its standard normals in (``ObsField.noise``).
SENSOR_NOISE = Slots("noise", "position", "others", "leader", "goal", "obstacles")

#: ``ic``: the int constants of a step; ``sense_ends`` holds where each :data:`SENSE` field
#: ends in the buffer, ``obs_at`` the :data:`OBSERVE` starts (``fused_step``'s ``ic`` only).
STEP_INTS = Slots("ic", "substeps", "model", "obstacle_slots", "neighbours", "obstacles", "has_goal",
                  "goal_given", "anchored", "observe", "terminate", "max_cycles", "graph",
                  ("sense_ends", SENSE.slots.size), "nearby", ("obs_at", OBSERVE.size))

#: What a reward term is to ``rewards_into`` (``RewardTerm.kernel``; −1: computed on numpy).
REWARD_CODES = Slots("reward", "formation", "tracking", "collision", "effort", "orientation")

#: The compiled robot models (``RobotModel.kernel``; −1: numpy only).
ROBOT_MODELS = Slots("model", "unicycle", "holonomic")

#: The baseline kernels' indices: observation field starts (−1: absent), the observed slots M
#: and two modes: θ_ref (0 observed, 1 not controlled, 2 fixed at ``par.theta_fixed``) and
#: leader_uses_shape (−1 from the observed goal, 0 False, 1 True).
POLICY_AT = Slots("policy_at", "position", "others", "desired_distances", "neighbours", "bearing",
                  "obstacles", "goal", "time", "observed_agents", "is_leader", "theta_ref",
                  "theta_mode", "shape_mode", "valid")

#: The baseline kernels' scalars: gains, limits [m/s, rad/s], dt [s], the fixed θ_ref [rad]
#: and the config's θ_ref as cos, sin (float64), cos, sin (float32), θ_ref (NaN: unset).
POLICY_PAR = Slots("policy_par", "k_delta", "k_alpha", "k_g", "k_o_leader", "k_o_follower", "delta_io",
                   "k1", "k2", "k3", "v_max", "saturation_gain", "dt", "v_limit", "omega_limit",
                   "theta_fixed", ("theta_hints", 5))

TABLES = (STEP_FLOATS, STEP_INTS, SENSE, OBSERVE, SENSOR_NOISE, REWARD_CODES, ROBOT_MODELS, POLICY_AT,
          POLICY_PAR)

#: A number that changes with any table (compiled into each kernel module; see :func:`check_compiled`).
DIGEST = int(hashlib.sha256(repr(TABLES).encode()).hexdigest()[:15], 16)


def check_compiled(module) -> bool:
    """Make sure ``module``'s cached compiled code was built with this layout.

    ``module.layout_digest()`` (a compiled function returning :data:`DIGEST` as it was
    when compiled) is compared with :data:`DIGEST`; on a mismatch every kernel's disk
    cache in the module is dropped, so they compile again against the current tables.
    Returns whether the cache was current.
    """
    if module.layout_digest() == DIGEST:
        return True
    for obj in vars(module).values():  # numba dispatchers: recompile() drops the disk cache
        if hasattr(obj, "recompile") and hasattr(obj, "_cache"):
            obj.recompile()
    return False
