"""Clearance reward terms: a penalty that starts *before* contact, for safety-aware recipes.

The reward table's ``collision`` term counts contacts now (robots overlapped,
obstacles touched): it is zero until the moment of contact, so it teaches
nothing about coming close. The terms here are hinges on the distance
margin left, zero when a robot keeps ``margin`` beyond contact:

| term | value (per robot, per decision) | unit | zero when |
|---|---|---|---|
| ``clearance`` | −max(0, r + m − c_i) / m, c_i the distance from robot i's centre to the nearest obstacle | 1 (−1 at contact) | c_i ≥ r + m (no obstacles: always) |
| ``agent_clearance`` | −Σ_j max(0, 2r + m − d_ij) / m over the robots i observes (not a formation graph's padded slots) | 1 (−1 per robot in contact) | every d_ij ≥ 2r + m |
| ``agent_proximity`` | ``agent_clearance`` with the wider margin :data:`PROXIMITY_MARGIN` (an earlier, gentler warning) | 1 (−1 per robot in contact) | every d_ij ≥ 2r + 0.4 m |
| ``agent_approach`` | −Σ_j max(0, 2r + m − d⁻_ij) / m over the robots i observes: d⁻_ij the smallest distance between i and j in the next τ = :data:`APPROACH_HORIZON` if both kept their velocities (the current one for robots moving apart; unicycles: v along the heading) | 1 (−1 per robot in contact) | no observed robot is or comes within 2r + m in the next τ |

r is ``config.robot_radius`` [m], m = ``margin`` [m] (default
:data:`CLEARANCE_MARGIN`; ``agent_proximity`` always uses :data:`PROXIMITY_MARGIN`, so it is
zero well before the paper's smallest desired distance, 1 m). All default to weight 0 and are computed only for
a config that weighs them (``active``), so registering them changes no
existing reward.

They are plain :class:`~formation_env.core.RewardTerm`\\ s, computed in numpy after
the compiled step. :func:`register_clearance_terms` appends them to the reward
table (idempotent); afterwards a recipe can weigh them like any term::

    env_overrides: {rewards: {collision: 50.0, clearance: 2.0, agent_clearance: 2.0}}

The table lives in ``formation_env.core.rewards``; a recipe whose
``env_overrides`` or ``eval_overrides`` weighs one of these terms registers
them when it builds its config (:meth:`training.recipe.Recipe.train_config`),
so ``formation-train`` needs no extra step. Other code calls
:func:`register_clearance_terms` first.
"""

from __future__ import annotations

import numpy as np

from formation_env.core import REWARD_TERMS, RewardTerm, register_reward_term
from formation_env.core.observation import relative_velocities

CLEARANCE_TERMS = ("clearance", "agent_clearance", "agent_proximity", "agent_approach")
CLEARANCE_MARGIN = 0.2  # [m] distance beyond contact from which the penalty starts (2 robot radii)
PROXIMITY_MARGIN = 0.4  # [m] agent_proximity's margin: zero from 0.6 m between centres (r = 0.1 m)
APPROACH_HORIZON = 1.0  # [s] agent_approach looks this far ahead


def _check_margin(margin) -> float:
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not np.isfinite(margin) \
            or margin <= 0:
        raise ValueError(f"margin must be a finite distance > 0 [m], got {margin!r}.")
    return float(margin)


def obstacle_clearance(clearance: np.ndarray, robot_radius: float, margin: float) -> np.ndarray:
    """(B, N) −max(0, r + m − c) / m for nearest-obstacle distances ``c`` (B, N) [m] (inf: none)."""
    gap = (robot_radius + margin) - np.asarray(clearance, float)
    return -np.maximum(gap, 0.0) / margin


def agent_clearance(dist: np.ndarray, robot_radius: float, margin: float, observed=None) -> np.ndarray:
    """(B, N) −Σ_j max(0, 2r + m − d_ij) / m for distances ``dist`` (B, N, M) to the observed robots [m].

    ``observed`` (broadcast to ``dist``'s shape; None: all) leaves out the slots that hold no
    other robot: a formation graph pads a shorter row with robot i itself (d = 0, δ = 0),
    which would otherwise count as a contact in every step.
    """
    gap = np.maximum((2.0 * robot_radius + margin) - np.asarray(dist, float), 0.0)
    if observed is not None:
        gap = np.where(observed, gap, 0.0)
    return -gap.sum(-1) / margin


def agent_approach(rel: np.ndarray, vel: np.ndarray, robot_radius: float, margin: float,
                   horizon: float = APPROACH_HORIZON, observed=None) -> np.ndarray:
    """(B, N) −Σ_j max(0, 2r + m − d⁻) / m, d⁻ the smallest distance in the next ``horizon``.

    ``rel`` (B, N, M, 2) p_j − p_i [m] and ``vel`` (B, N, M, 2) v_j − v_i [m/s] of the observed
    robots. At constant velocities the distance is smallest at t* = −(p · v) / ‖v‖²; clipped
    to [0, τ] it gives d⁻ = ‖p + t v‖: the current distance for robots moving apart (or at
    rest relative to each other), so the term is :func:`agent_clearance` plus the warning of
    an approach, and continuous in p and v. ``observed`` as in :func:`agent_clearance`.
    """
    rel, vel = np.asarray(rel, float), np.asarray(vel, float)
    vv = np.einsum("...k,...k->...", vel, vel)
    pv = np.einsum("...k,...k->...", rel, vel)
    t = np.clip(-pv / np.where(vv > 0.0, vv, 1.0), 0.0, horizon)
    closest = np.linalg.norm(rel + t[..., None] * vel, axis=-1)
    gap = np.maximum((2.0 * robot_radius + margin) - closest, 0.0)
    if observed is not None:
        gap = np.where(observed, gap, 0.0)
    return -gap.sum(-1) / margin


def _approach_active(cfg) -> bool:
    """Whether ``agent_approach`` is weighed; refused (when the world is built) for other robots."""
    if cfg.rewards.agent_approach <= 0:
        return False
    if cfg.dynamics != "unicycle":
        raise ValueError(f"reward term agent_approach is implemented for unicycles only, got dynamics "
                         f"{cfg.dynamics!r}; set rewards.agent_approach=0.")
    return True


def _approach(ctx, m: float) -> np.ndarray:
    cfg, sense = ctx.config, ctx.sense
    rel_v = relative_velocities(ctx.pose, ctx.command, sense["neighbours"])
    return agent_approach(sense["others"], rel_v, cfg.robot_radius, m, observed=sense["desired"] > 0)


def _agent_term(name: str, m: float) -> RewardTerm:
    return RewardTerm(name, f"−Σ_j max(0, 2r + {m:g} m − d_ij) / {m:g} m", "1", "all",
                      0.0, lambda ctx: agent_clearance(ctx.sense["dist"], ctx.config.robot_radius, m,
                                                       ctx.sense["desired"] > 0),  # δ_ij = 0: padding
                      active=lambda cfg: getattr(cfg.rewards, name) > 0)


def clearance_terms(margin: float = CLEARANCE_MARGIN) -> tuple[RewardTerm, ...]:
    """The :class:`RewardTerm`\\ s of the module table, the first two for ``margin`` [m] (weights 0)."""
    m = _check_margin(margin)
    return (
        RewardTerm("clearance", f"−max(0, r + {m:g} m − nearest obstacle distance) / {m:g} m", "1", "all",
                   0.0, lambda ctx: obstacle_clearance(ctx.sense["clearance"], ctx.config.robot_radius, m),
                   active=lambda cfg: cfg.rewards.clearance > 0),
        _agent_term("agent_clearance", m),
        _agent_term("agent_proximity", PROXIMITY_MARGIN),
        RewardTerm("agent_approach", f"−Σ_j max(0, 2r + {m:g} m − d⁻_ij) / {m:g} m, d⁻_ij the smallest "
                   f"distance in the next {APPROACH_HORIZON:g} s at constant velocities", "1", "all", 0.0,
                   lambda ctx: _approach(ctx, m), active=_approach_active),
    )


def register_clearance_terms(margin: float = CLEARANCE_MARGIN) -> tuple[RewardTerm, ...]:
    """Append the clearance terms to the reward table (those not there yet); returns the table's ones.

    Registering again with another ``margin`` than the registered terms' raises
    ``ValueError`` (the table holds one definition per name).
    """
    m = _check_margin(margin)
    have = {t.name: t for t in REWARD_TERMS}
    out = []
    for term in clearance_terms(m):
        if term.name in have:
            if have[term.name].value != term.value:
                raise ValueError(f"Reward term {term.name!r} is registered already as "
                                 f"{have[term.name].value!r}; it cannot change to {term.value!r} in this process.")
            out.append(have[term.name])
        else:
            register_reward_term(term)
            out.append(term)
    return tuple(out)
