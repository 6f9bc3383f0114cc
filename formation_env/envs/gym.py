"""The centralised Gymnasium view of the formation task: joint observation, joint action, team reward."""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces

from ..core import FormationConfig
from ..core.validation import check_seed
from ._common import RenderMixin, check_action_array, make_single_world


class FormationGymEnv(RenderMixin, gymnasium.Env):
    """One controller for the whole fleet, over the same core as the ParallelEnv.

    ## Action Space
    ``Box(-1, 1, (2N,), float32)``: the agents' actions (see
    :class:`~formation_env.envs.parallel.FormationParallelEnv`) concatenated
    in agent order.

    ## Observation Space
    ``Box((N·D,), float32)``: the agents' observations concatenated in agent order.

    ## Rewards
    The team reward: the sum of the agents' rewards; the summed terms are in
    ``info["reward_terms"]``.

    ## Starting State, Episode End, Arguments
    As the ParallelEnv (``max_cycles`` truncates; the env does its own time limit).

    ## Infos
    ``reset`` gives ``{}``; ``step`` gives, for the team:

    | key | meaning | type, unit |
    |---|---|---|
    | reward_terms | each reward term summed over the agents | dict of float |
    | agent_contacts | robot pairs touching now (distance < 2·robot_radius): the ParallelEnv's per-robot ``agent_contacts`` summed, halved (in neighbour mode a pair counts where each sees the other) | int, count |
    | obstacle_contacts | (robot, obstacle) pairs touching now: the per-robot ``obstacle_contacts`` summed | int, count |
    | left_arena | a robot has left the arena | bool |

    Contacts are states ("touching now"), not collisions: the benchmark's
    ``agent_collisions`` / ``obstacle_collisions`` count contact onsets.

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 25}

    def __init__(
        self,
        config: FormationConfig | None = None,
        render_mode: str | None = None,
        max_cycles: int | None = None,
        **overrides,
    ):
        self.config, self.render_mode, self.world = make_single_world(
            config, render_mode, max_cycles, overrides
        )
        n = self.config.n_agents
        low, high = self.world.observation_bounds()
        self.observation_space = spaces.Box(np.tile(low, n), np.tile(high, n), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2 * n,), dtype=np.float32)
        self._done = True

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        seed = check_seed(seed)
        self.world.reset(options=options, seed=seed)  # (raises before anything changes)
        super().reset(seed=seed)
        self._done = False
        self._reset_renderer()
        return self.world.observe()[0].reshape(-1), {}

    def step(self, action):
        if self._done:
            raise ValueError("The episode is over; call reset() before step().")
        n = self.config.n_agents
        arr = check_action_array(action, (2 * n,)).reshape(1, n, 2)
        res = self.world.step(arr)
        obs = self.world.observe()[0].reshape(-1)
        self._record_frame()
        term, trunc = bool(res.terminated[0]), bool(res.truncated[0])
        self._done = term or trunc
        info = {
            "reward_terms": {k: float(v[0].sum()) for k, v in res.terms.items()},
            "agent_contacts": int(res.contacts[0, 0].sum()) // 2,
            "obstacle_contacts": int(res.contacts[1, 0].sum()),
            "left_arena": bool(res.left_arena[0]),
        }
        return obs, float(res.rewards[0].sum()), term, trunc, info
