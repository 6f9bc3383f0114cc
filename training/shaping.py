"""Training-only wrappers of :class:`~formation_env.vector.FormationVecEnv`: residual scale, effort cost, exit penalty, team reward.

:class:`ResidualShaping` sits directly on the native VecEnv:

| option | effect on a step |
|---|---|
| ``residual_scale`` s | the policy's action a ∈ [-1, 1] reaches the env as s · a, so a residual policy moves the baseline's normalised action by at most ± s |
| ``residual_cost`` r | each robot's reward gets −r · ‖a‖² of the policy's own action a ∈ [-1, 1]² (before the scale): a residual pays for moving its base, so it moves it only where that earns more |
| ``exit_penalty`` P | every robot of a world gets −P on the decision one of its robots leaves the arena (the step that ends that episode; read from the row's ``episode_metrics`` info) |
| ``effort_cost`` c | each robot's reward gets −c · (v² + ω²) · Δt on the (v, ω) the world applied in physical units [m/s, rad/s] (holonomic: vx² + vy²); over an episode the sum is −c · the benchmark's ``control_effort``. A pair (c_v, c_ω) charges −(c_v · v² + c_ω · ω²) · Δt |
| ``command_change_cost`` c | each robot's reward gets −c · (Δv² + Δω²) · Δt on the change of the applied command since the previous decision (the first decision of an episode: since rest, the command a reset leaves), or with a pair −(c_v · Δv² + c_ω · Δω²) · Δt: a turn rate flipping sign between decisions pays, a steady turn does not |

The world's own effort term penalises the *normalised* action (ω / ω_max
counts as much as v / v_max), while the benchmark measures physical units,
where a turn rate of a few rad/s dominates; ``effort_cost`` aligns the
reward with the metric. On the step that ends a world's episode the world
has already been reset when the wrapper reads its command, so that one
decision's effort is not charged (1 of ``max_cycles``).

``team_reward`` α comes last: each robot's reward becomes (1 − α) · its own + α · the mean over
its world's robots, every term above included (the world's total is kept). At α = 1 every robot
is paid for the leader's tracking and every robot's formation error; at 0 (the default) each for
its own terms.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper


def _cost_pair(name: str, cost) -> np.ndarray:
    """``cost`` (a number, or a pair (c_v, c_ω)) as the pair, checked."""
    costs = np.broadcast_to(np.asarray(cost, dtype=float), (2,)).copy() \
        if np.ndim(cost) == 0 or np.shape(cost) == (2,) else None
    if costs is None or not (np.all(np.isfinite(costs)) and np.all(costs >= 0)):
        raise ValueError(f"{name} must be a finite number >= 0 or a pair of them, got {cost!r}.")
    return costs


class ResidualShaping(VecEnvWrapper):
    """Scale the policy's action, charge its effort or the residual's size, penalise an exit, share
    the reward within each world (see module docs)."""

    def __init__(self, venv, residual_scale: float = 1.0, effort_cost=0.0, residual_cost: float = 0.0,
                 exit_penalty: float = 0.0, team_reward: float = 0.0, command_change_cost=0.0):
        super().__init__(venv)
        if not (np.isfinite(team_reward) and 0.0 <= team_reward <= 1.0):
            raise ValueError(f"team_reward must be a share in [0, 1], got {team_reward!r}.")
        self.team_reward = float(team_reward)
        self.n_agents = int(venv.config.n_agents)  # rows are world-major: (B · N,)
        if not (np.isfinite(exit_penalty) and exit_penalty >= 0):
            raise ValueError(f"exit_penalty must be a finite number >= 0, got {exit_penalty!r}.")
        self.exit_penalty = float(exit_penalty)
        if not (np.isfinite(residual_cost) and residual_cost >= 0):
            raise ValueError(f"residual_cost must be a finite number >= 0, got {residual_cost!r}.")
        self.residual_cost = float(residual_cost)
        self._cost_of_action = None
        if not (np.isfinite(residual_scale) and residual_scale > 0):
            raise ValueError(f"residual_scale must be a finite number > 0, got {residual_scale!r}.")
        self.residual_scale = float(residual_scale)
        self.effort_cost = _cost_pair("effort_cost", effort_cost)  # (c_v, c_ω)
        self.command_change_cost = _cost_pair("command_change_cost", command_change_cost)
        self._before = None  # the applied command before this decision (B, N, 2), set by step_async
        self.decision_dt = float(venv.config.decision_dt)

    def reset(self):
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
        if self.residual_cost:
            self._cost_of_action = self.residual_cost * np.square(a).reshape(len(a), -1).sum(-1)
        if np.any(self.command_change_cost):
            self._before = self.venv.world.command.copy()
        self.venv.step_async(self.residual_scale * a)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        if np.any(self.effort_cost):
            cmd = self.venv.world.command  # (B, N, 2) physical units
            cost = (np.square(cmd) @ self.effort_cost).reshape(-1) * self.decision_dt  # per robot row
            rewards = (rewards - cost).astype(np.float32)
        if np.any(self.command_change_cost):
            change = np.square(self.venv.world.command - self._before) @ self.command_change_cost
            change = change.reshape(-1) * self.decision_dt
            change[dones] = 0.0  # those rows were reset: their command is the next episode's
            rewards = (rewards - change).astype(np.float32)
        if self.residual_cost:
            rewards = (rewards - self._cost_of_action).astype(np.float32)
        if self.exit_penalty and dones.any():
            left = [i for i in np.flatnonzero(dones) if infos[i].get("episode_metrics", {}).get("left_arena")]
            if left:
                rewards = rewards.astype(np.float32, copy=True)
                rewards[left] -= np.float32(self.exit_penalty)
        if self.team_reward:
            r = rewards.reshape(-1, self.n_agents).astype(np.float64)
            r = (1.0 - self.team_reward) * r + self.team_reward * r.mean(axis=1, keepdims=True)
            rewards = r.reshape(-1).astype(np.float32)
        return obs, rewards, dones, infos
