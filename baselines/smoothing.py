"""A first-order low-pass filter on any policy's commands: :class:`CommandSmoothing`.

    from baselines import CommandSmoothing
    policy = CommandSmoothing(inner, config, alpha=0.7)

Each robot's action becomes

    a = α · c / c_max + (1 − α) · a_inner

where c is the command the robot applies now, read from its own observation (the
``command`` field: v [m/s], ω [rad/s] for a unicycle, the velocity for a holonomic robot),
c_max the variant's limits (``v_limit``, ``omega_limit``), and a_inner the wrapped policy's
action, both in normalised units [-1, 1]. A command that flips sign at every decision is
damped (at 0.1 s decisions and α = 0.8 a flip every 0.3 s keeps about a fifth of its
amplitude), a steady one passes unchanged. The filter's state is the observed command, so it
holds none of its own: rows are separate episodes as the inner policy's are.

| α | effect |
|---|---|
| 0 | the inner policy's action as it is |
| 0 < α < 1 | the low-pass above (time constant −Δt / ln α: 0.45 s at α = 0.8, Δt = 0.1 s) |

A model trained through the filter (a recipe's ``smoothing``) records it in its sidecar, and
the benchmark acts through the same filter (before the safety filter, as in training).
"""

from __future__ import annotations

import math

import numpy as np

from formation_env.core import ObservationLayout, relabel_policy, reset_policy, robot_model

from ._base import BatchPolicy, wrapper_config


def check_alpha(alpha) -> float:
    """``alpha`` as a float in [0, 1), or ValueError saying so."""
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float, np.number)) or not math.isfinite(alpha) \
            or not 0.0 <= float(alpha) < 1.0:
        raise ValueError(f"smoothing alpha must be a number in [0, 1) (0: no smoothing), got {alpha!r}.")
    return float(alpha)


class CommandSmoothing(BatchPolicy):
    """``policy``'s actions low-passed against the robots' applied commands (see the module docs).
    ``filter(obs, actions)`` applies it to given actions (a training env's ``action_filter``)."""

    def __init__(self, policy, config=None, alpha: float = 0.5):
        cfg = wrapper_config(policy, config, "CommandSmoothing")
        super().__init__(cfg)
        self.policy, self.alpha = policy, check_alpha(alpha)
        self._slice = ObservationLayout.from_config(cfg).slices["command"]
        unicycle = robot_model(cfg.dynamics).control == "kanayama"
        self._limits = np.array([cfg.v_limit, cfg.omega_limit if unicycle else cfg.v_limit], float)
        self.batch_rows = bool(getattr(policy, "batch_rows", False))

    def reset(self, seed: int | None = None) -> None:
        reset_policy(self.policy, seed)

    def relabel(self, order: np.ndarray) -> None:
        relabel_policy(self.policy, order)

    def filter(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """(B, N, 2) ``actions`` smoothed against the commands observed in ``obs`` (B, N, D)."""
        now = np.clip(np.asarray(obs, dtype=np.float64)[..., self._slice] / self._limits, -1.0, 1.0)
        a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
        return self.alpha * now + (1.0 - self.alpha) * a

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return self.filter(obs, self.policy.act_batch(obs))
