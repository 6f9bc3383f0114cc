"""The reward terms, defined once: one table drives the numpy reference, the kernels, the infos and docs.

Each agent's reward is the weighted sum of the terms of :data:`REWARD_TERMS`, in table
order; every term is ≤ 0 and reported, weighted, in ``StepResult.terms`` (the
``reward_terms`` info of the adapters). :class:`RewardWeights` holds one weight per term.

| field of a term | meaning |
|---|---|
| name | key in ``terms``, ``infos[agent]["reward_terms"]`` and ``RewardWeights`` |
| value, unit, who | the documentation (the adapters' manuals and the README table are made from it) |
| weight | default weight |
| compute | numpy reference: ``compute(ctx) -> (B, N)`` unweighted term from a :class:`RewardContext` |
| kernel | index of the term in the compiled ``rewards`` kernel, or -1: computed by ``compute`` |
| active | ``active(config)``: False where the term is zero by construction (then not computed) |

A term of your own (numpy only, computed after the compiled step)::

    from formation_env.core import RewardTerm, register_reward_term
    register_reward_term(RewardTerm(
        "speed", "−|v|", "m/s", "all", weight=0.1,
        compute=lambda ctx: -abs(ctx.command[..., 0])))
    make_config("Tracking", rewards={"speed": 0.5})   # its weight, like any other
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ._math import atan2, wrap_angle
from .kernel_layout import REWARD_CODES
from .validation import MAX_WEIGHT, check_number

_R = REWARD_CODES.at


@dataclass(frozen=True)
class RewardContext:
    """What a term sees after the dynamics of a step (arrays over the batch).

    | field | shape | unit |
    |---|---|---|
    | config | the :class:`FormationConfig` | |
    | pose | (B, N, 3) | m, m, rad |
    | command | (B, N, 2) applied (v, ω) or (vx, vy) | m/s, rad/s |
    | action | (B, N, 2) the clipped action | 1 |
    | sense | the world's sensing dict (``FormationWorld.sense``) | |
    | has_goal | whether the leader has a goal | |
    """

    config: object
    pose: np.ndarray
    command: np.ndarray
    action: np.ndarray
    sense: dict
    has_goal: bool


def _formation(ctx: RewardContext) -> np.ndarray:
    s = ctx.sense
    f = ctx.config.formation
    if not f.complete:  # over agent i's graph edges (the padded slots add exactly 0)
        return -(np.abs(s["dist"] - s["desired"]).sum(-1) / f.neighbour_table()[2])
    return -np.abs(s["dist"] - s["desired"]).mean(-1)


def _orientation(ctx: RewardContext) -> np.ndarray:
    pos = ctx.pose[..., :2]
    d = pos[:, :1] - pos  # p_leader − p_i
    theta = atan2(d[..., 1], d[..., 0])
    e = wrap_angle((ctx.config.theta_ref + ctx.config.formation.bearings) - theta)
    out = -np.abs(e)
    out[:, 0] = 0.0
    return out


def _tracking(ctx: RewardContext) -> np.ndarray:
    out = np.zeros(ctx.pose.shape[:2])
    if ctx.has_goal:
        d = ctx.pose[:, 0, :2] - ctx.sense["goal"]
        out[:, 0] = -np.sqrt((d * d).sum(-1))
    return out


def _collision(ctx: RewardContext) -> np.ndarray:
    return -(ctx.sense["agent_hits"] + ctx.sense["obstacle_hits"]).astype(float)


def _effort(ctx: RewardContext) -> np.ndarray:
    return -(ctx.action * ctx.action).sum(-1)


def _always(config) -> bool:
    return True


@dataclass(frozen=True)
class RewardTerm:
    """One reward term (see the module docstring for the fields)."""

    name: str
    value: str
    unit: str
    who: str
    weight: float
    compute: Callable[[RewardContext], np.ndarray]
    kernel: int = -1
    active: Callable[[object], bool] = _always

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ValueError(f"RewardTerm.name must be an identifier, got {self.name!r}.")
        object.__setattr__(self, "name", str(self.name))  # a str subclass (np.str_) as plain str
        check_number("RewardTerm", "weight", self.weight, nonneg=True, upper=MAX_WEIGHT)
        if not callable(self.compute):
            raise ValueError(f"RewardTerm.compute must be callable, got {self.compute!r}.")


#: The built-in terms, in the order of the weighted sum. ``kernel`` is the code of a term
#: the compiled kernel computes itself (``kernel_layout.REWARD_CODES``, read by
#: ``_numba_kernels.rewards_into``).
REWARD_TERMS: list[RewardTerm] = [
    # formation: j over all others, or over agent i's graph neighbours (Formation.with_graph)
    RewardTerm("formation", "−mean_j abs(‖p_i − p_j‖ − δ_ij)", "m", "all", 1.0, _formation, _R.formation),
    RewardTerm("orientation", "−abs(e_i), e_i the bearing error", "rad",
               "followers, when θ_ref is set", 0.5, _orientation, _R.orientation,
               active=lambda cfg: cfg.theta_ref is not None),
    RewardTerm("tracking", "−‖p_leader − p_goal‖", "m", "leader, when there is a goal", 1.0,
               _tracking, _R.tracking),
    RewardTerm("collision", "−(robots overlapped + obstacles touched) now", "count", "all", 10.0,
               _collision, _R.collision),
    RewardTerm("effort", "−‖a‖² of the normalised action", "1", "all", 0.01, _effort, _R.effort),
]


def reward_names() -> tuple[str, ...]:
    return tuple(t.name for t in REWARD_TERMS)


BUILT_IN_TERMS = tuple(t.name for t in REWARD_TERMS)


def register_reward_term(term: RewardTerm) -> None:
    """Append a (numpy) term to the table; worlds built afterwards compute and report it.

    Its ``compute(ctx)`` gets read-only views of the step's state and must return finite
    values of shape (B, N); anything else raises a ``ValueError`` naming the term, and
    the world is left as it was before the step.
    """
    if not isinstance(term, RewardTerm):
        raise ValueError(f"register_reward_term takes a RewardTerm, got {type(term).__name__}.")
    if term.name.startswith("_") or hasattr(RewardWeights, term.name):
        raise ValueError(f"A reward term cannot be named {term.name!r}: it starts with '_' or is a name of "
                         "RewardWeights itself (e.g. replace); choose another identifier.")
    if term.name in reward_names():
        raise ValueError(f"A reward term named {term.name!r} exists already.")
    if term.kernel != -1:
        raise ValueError("A registered term is computed by its `compute` (kernel = -1).")
    REWARD_TERMS.append(term)


def unregister_reward_term(name: str) -> None:
    """Remove a registered term (worlds built afterwards no longer have it); built-in terms stay."""
    if name in BUILT_IN_TERMS:
        raise ValueError(f"{name!r} is a built-in reward term; set its weight to 0 instead.")
    for k, t in enumerate(REWARD_TERMS):
        if t.name == name:
            del REWARD_TERMS[k]
            return
    raise ValueError(f"No registered reward term {name!r}; the terms are {list(reward_names())}.")


def _read_only(x):
    if isinstance(x, np.ndarray):
        v = x.view()
        v.flags.writeable = False
        return v
    if isinstance(x, dict):
        return {k: _read_only(v) for k, v in x.items()}
    return x


def read_only_context(ctx: RewardContext) -> RewardContext:
    """``ctx`` with read-only views of its arrays (what a registered term sees)."""
    return RewardContext(ctx.config, _read_only(ctx.pose), _read_only(ctx.command), _read_only(ctx.action),
                         _read_only(ctx.sense), ctx.has_goal)


def registered_term(t: RewardTerm, ctx: RewardContext) -> np.ndarray:
    """A registered term's unweighted value, checked: finite, of shape (B, N) exactly."""
    want = ctx.pose.shape[:2]
    v = np.asarray(t.compute(read_only_context(ctx)), dtype=float)
    if v.shape != want:
        raise ValueError(f"Reward term {t.name!r} returned shape {v.shape}; it must return one value per "
                         f"env and robot, shape (B, N) = {want}.")
    if not np.isfinite(v).all():
        raise ValueError(f"Reward term {t.name!r} returned NaN or infinite values; a term must be finite.")
    return v


def reward_table() -> str:
    """The Markdown table of the terms (the adapters' manuals and the README carry it)."""
    rows = ["| term | value | who |", "|---|---|---|"]
    rows += [f"| {t.name} | {t.value} [{t.unit}] | {t.who} |" for t in REWARD_TERMS]
    return "\n".join(rows)


class RewardWeights:
    """Weights of the per-agent reward terms (each term is ≤ 0), one per entry of the table.

    ``RewardWeights(collision=20)`` overrides one default; attribute access
    (``w.collision``) and :meth:`replace` as for a frozen dataclass. Weights are
    numbers in [0, 1e6].
    """

    __slots__ = ("_values",)

    def __init__(self, **weights):
        names = reward_names()
        unknown = [k for k in weights if k not in names]
        if unknown:
            raise ValueError(f"Unknown RewardWeights key(s) {unknown}; valid keys are {list(names)}.")
        values = {}
        for k, v in weights.items():
            values[k] = check_number("RewardWeights", k, v, nonneg=True, upper=MAX_WEIGHT)
        object.__setattr__(self, "_values", values)

    def __getattr__(self, name: str) -> float:
        if name.startswith("_"):
            raise AttributeError(name)
        values = object.__getattribute__(self, "_values")
        if name in values:
            return values[name]
        for t in REWARD_TERMS:
            if t.name == name:
                return float(t.weight)
        raise AttributeError(f"RewardWeights has no term {name!r}; terms are {list(reward_names())}.")

    def __setattr__(self, name, value):
        raise AttributeError("RewardWeights is frozen; use .replace(...).")

    def as_dict(self) -> dict[str, float]:
        """Every term's weight (defaults included), in table order."""
        return {n: getattr(self, n) for n in reward_names()}

    def array(self) -> np.ndarray:
        """(T,) the weights in table order."""
        return np.array([getattr(self, n) for n in reward_names()], float)

    def replace(self, **changes) -> RewardWeights:
        return RewardWeights(**{**self._values, **changes})

    def __eq__(self, other):
        return isinstance(other, RewardWeights) and self.as_dict() == other.as_dict()

    def __hash__(self):
        return hash(tuple(self.as_dict().items()))

    def __repr__(self):
        return "RewardWeights(" + ", ".join(f"{k}={v!r}" for k, v in self.as_dict().items()) + ")"

    def __reduce__(self):
        return (_rebuild_weights, (dict(self._values),))

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


def _rebuild_weights(values: dict) -> RewardWeights:
    return RewardWeights(**values)


def numpy_rewards(ctx: RewardContext, weights: RewardWeights) -> tuple[np.ndarray, dict]:
    """The reference: weighted terms (dict of (B, N)) and their sum in table order."""
    terms = {}
    for t in REWARD_TERMS:
        if t.active(ctx.config):
            value = t.compute(ctx) if t.name in BUILT_IN_TERMS else registered_term(t, ctx)
            terms[t.name] = getattr(weights, t.name) * value
        else:
            terms[t.name] = getattr(weights, t.name) * np.zeros(ctx.pose.shape[:2])
    values = iter(terms.values())
    total = next(values).copy()
    for v in values:
        total += v
    return total, terms
