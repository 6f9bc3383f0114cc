"""The PettingZoo ParallelEnv of the formation task.

See :class:`FormationParallelEnv` for the manual.
"""

from __future__ import annotations

import functools
import operator

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ..core import FormationConfig, ObservationLayout
from ..core.rewards import reward_table
from ._common import RenderMixin, check_action_array, make_single_world


class FormationParallelEnv(RenderMixin, ParallelEnv):
    """A fleet of N robots forming a shape, following a goal and avoiding obstacles.

    ## Description
    The world of "Potential Field Based Formation Control in Trajectory
    Tracking and Obstacle Avoidance Tasks": N unicycle robots (or material
    points) in the plane; agent ``robot_0`` is the leader, which should follow
    a time-indexed goal p_g(t); the followers should hold the desired
    inter-agent distances δ_ij (and, if θ_ref is set, the formation's
    orientation) while keeping clear of obstacles. The maths lives in the
    batched core :class:`~formation_env.core.FormationWorld`; this class is a
    thin adapter over a batch of one.

    ## Action Space
    Per agent ``Box(-1, 1, (2,), float32)``, scaled by the actuator limits:

    | Num | Action (unicycle) | Action (material point) | Unit |
    |---|---|---|---|
    | 0 | forward speed v = a₀·v_limit | vx = a₀·v_limit | m/s |
    | 1 | turn rate ω = a₁·omega_limit | vy = a₁·v_limit (speed capped at v_limit) | rad/s, m/s |

    Values outside [-1, 1] are clipped; NaN or infinite values, a wrong shape,
    unknown or finished agents raise ``ValueError``. Actions are held for
    ``substeps`` integration steps of Δt.

    ## Observation Space
    Per agent a float32 ``Box`` of size ``{observation_size}`` (K = ``obstacle_slots``);
    all positions in the world frame. For N = 6, K = 4:

    {observation_table}

    Values are clipped to the declared bounds (positions to the arena plus
    2 m). This is everything the paper's controller needs: the scripted
    baseline acts from it alone. ``state()`` gives the global state (x, y,
    cos θ, sin θ, v, ω of every robot, goal, cos/sin θ_ref, time) for
    centralised critics.

    ## Rewards
    Per agent, each term ≤ 0, weighted by ``config.rewards`` and reported in
    ``infos[agent]["reward_terms"]`` (the terms of ``formation_env.core.rewards.REWARD_TERMS``):

    {reward_table}

    ## Starting State
    Positions uniform in the square ``spawn_center ± spawn_half_extent`` at
    least ``spawn_min_separation`` apart, headings uniform in
    ``spawn_heading_range``; appearing obstacles and follower failures are
    drawn too. All draws come from the env's own generator, seeded by
    ``reset(seed=...)``. ``reset(options=...)`` may set ``initial_poses``
    (N, 3), ``obstacles`` (list of Obstacle), ``trajectory`` and ``failure``
    ((agent, time [s]) or None).

    ## Episode End
    The team's episode ends for all agents at once: terminated when a robot
    leaves the arena or (if ``terminate_on_collision``) on a collision;
    truncated after ``max_cycles`` steps. Finished agents are removed from
    ``agents``.

    ## Infos
    ``reset`` gives an empty dict per agent (with ``reassign_every``: ``robot``); ``step`` gives, per agent:

    | key | meaning | type, unit |
    |---|---|---|
    | reward_terms | the weighted reward terms above | dict of float |
    | agent_contacts | other robots this robot touches now (distance < 2·robot_radius; in neighbour mode among its k nearest) | int, count |
    | obstacle_contacts | obstacles this robot touches now (distance < robot_radius) | int, count |
    | failed | this robot has failed (stopped) | bool |
    | left_arena | a robot of the team has left the arena | bool |
    | robot | with ``reassign_every`` only: which robot (its slot at reset) acted in this agent's slot (at reset: holds it); after a re-assignment the next step's infos name the new one (``world.robots`` holds it now) | int |

    Contacts are states ("touching now"), not collisions: the benchmark's
    ``agent_collisions`` / ``obstacle_collisions`` count contact onsets
    (apart, then touching).

    ## Arguments
    | argument | meaning |
    |---|---|
    | config | a :class:`FormationConfig` (a registered variant gives its own) |
    | render_mode | None, ``"rgb_array"`` or ``"human"`` |
    | max_cycles | steps before truncation (overrides the config) |
    | ``**overrides`` | any other config field, e.g. ``theta_ref=np.pi/2`` |

    ## Version History
    * v0: initial release.
    """

    metadata = {
        "name": "formation_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 25,
        "is_parallelizable": True,
    }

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
        self.possible_agents = [f"robot_{i}" for i in range(n)]
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._live = frozenset(self.possible_agents)  # the agents of a running episode
        self._action_shape = (1, n, 2)
        self._fast_paths()
        self.agents: list[str] = []
        low, high = self.world.observation_bounds()
        self._observation_space = spaces.Box(low, high, dtype=np.float32)
        self._action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.state_space = spaces.Box(-np.inf, np.inf, (self.world.state_dim,), dtype=np.float32)
        self._last_obs: np.ndarray | None = None

    def _fast_paths(self) -> None:
        """The step's generated helpers (rebuilt after unpickling, not pickled)."""
        self._relabels = self.world.config.reassign_every is not None  # the infos name each slot's robot
        # The agents' actions in order, as a tuple (np.array's ndmin=3 makes it (1, N, 2)).
        self._in_order = operator.itemgetter(*self.possible_agents)
        self._post = _post_step(tuple(self.world.plan.names), tuple(self.possible_agents))

    def __getstate__(self):
        d = super().__getstate__()
        del d["_in_order"], d["_post"]
        return d

    def __setstate__(self, d):
        self.__dict__.update(d)
        self._fast_paths()

    # PettingZoo asks for the same object every time.
    @functools.cache  # noqa: B019 - one entry per agent name
    def observation_space(self, agent: str) -> spaces.Box:
        self._check_agent_name(agent)
        return self._observation_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        self._check_agent_name(agent)
        return self._action_space

    def _check_agent_name(self, agent: str) -> None:
        if agent not in self._index:
            raise ValueError(
                f"Unknown agent {agent!r}; this env has agents {self.possible_agents}."
            )

    # ---------------------------------------------------------------- API
    def reset(self, seed: int | None = None, options: dict | None = None):
        self.agents = []  # a reset that raises leaves no live episode (the world is unchanged)
        self.world.reset(options=options, seed=seed)
        self.agents = list(self.possible_agents)
        obs = self.world.observe()[0]
        self._last_obs = obs
        self._reset_renderer()
        return (
            {a: obs[i] for i, a in enumerate(self.agents)},
            {a: {"robot": i} for i, a in enumerate(self.agents)} if self._relabels else {a: {} for a in self.agents},
        )

    def step(self, actions: dict):
        if not self.agents:
            raise ValueError("The episode is over (no live agents); call reset() before step().")
        if not isinstance(actions, dict):
            raise ValueError(
                f"actions must be a dict {{agent: action}} for agents {self.agents}, "
                f"got {type(actions).__name__}."
            )
        if len(actions) != len(self.agents) or actions.keys() != self._live:
            self._check_action_keys(actions)
        arr = self._action_array(actions)
        world = self.world
        try:  # refuses a wrong shape or NaN/inf and leaves the world unchanged
            table, flags, contacts, _ = world.step_arrays(arr)
        except ValueError:
            self._check_each_action(actions)  # names the agent whose action is bad
            raise
        obs = world.observe()[0]
        self._last_obs = obs
        if self.render_mode is not None:
            self._record_frame()
        # Every per-agent value comes from a few arrays converted once (``tolist``, of the
        # whole B = 1 array: no views), not from N·(terms + 4) numpy scalar conversions;
        # agents are always all N (they end together).
        (left,), (term,), (trunc,) = flags.tolist()
        fail, robots = world.fail_step, world.robots
        if self._relabels and world.relabelled is not None:  # the infos are of the slots as they acted
            order = world.relabelled[0]
            fail, robots = np.empty_like(fail), np.empty_like(robots)
            fail[0, order], robots[0, order] = world.fail_step[0], world.robots[0]
        out = self._post(obs, table.tolist(), contacts.tolist(), fail.tolist(),
                         world.steps.tolist()[0], left, term, trunc)
        if self._relabels:
            for info, robot in zip(out[4].values(), robots[0].tolist()):
                info["robot"] = robot
        if term or trunc:
            self.agents = []
        return out

    def _check_action_keys(self, actions: dict) -> None:
        unknown = [a for a in actions if a not in self._index]
        if unknown:
            raise ValueError(f"Unknown agent(s) {unknown} in actions; valid agents are {self.agents}.")
        finished = [a for a in actions if a not in self.agents]
        if finished:
            raise ValueError(f"Agent(s) {finished} are done and take no more actions.")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"Missing actions for agent(s) {missing}; give one (2,) action per live agent.")

    def _action_array(self, actions: dict) -> np.ndarray:
        """The actions in agent order as one float64 array (one conversion; per-agent checks
        only on error).

        Its shape and finiteness are checked by the world's ``step_arrays`` (which then
        changes nothing); on any error :meth:`_check_each_action` names the agent and what
        is wrong.
        """
        try:
            return np.array(self._in_order(actions), dtype=np.float64, ndmin=3)  # (1, N, 2)
        except (TypeError, ValueError):
            self._check_each_action(actions)
            raise

    def _check_each_action(self, actions: dict) -> None:
        for a in self.possible_agents:
            check_action_array(actions[a], (2,), f"action of {a}")

    def state(self) -> np.ndarray:
        return self.world.global_state()[0]


_UNROLL = 64  # up to this many agents the step's dicts are written out, agent by agent


@functools.lru_cache(maxsize=16)
def _post_step(names: tuple[str, ...], agents: tuple[str, ...]):
    """``(obs, cols, hits, fail_step, now, left, term, trunc) -> (observations, rewards,
    terminations, truncations, infos)``: the five dicts of a step, for these reward term
    names and agents, in one generated function (made once per pair, like a namedtuple).

    The arrays come as ``tolist()`` of the B = 1 world's: ``cols`` the step's reward table
    (1 + T, 1, N) (the sum, then the terms), ``hits`` its contacts (2, 1, N), ``fail_step``
    (1, N); ``obs`` is the (N, D) observation, whose rows become the agents' (D,) views.
    Each dict is one display with the names as literals (``{"robot_0": …, …}``; for more
    than ``_UNROLL`` agents, comprehensions over the agents), about twice as fast as
    ``dict(zip(…))`` and the loops: 6 robots take ~4.4 µs where the loops took ~6 µs.
    """
    T = len(names)
    src = ["def post(obs, cols, hits, fail_step, now, left, term, trunc):",
           f"    r, {''.join(f'c{k}, ' for k in range(T))}= [c[0] for c in cols]",
           "    h, o, f = hits[0][0], hits[1][0], fail_step[0]"]

    def info(i):
        terms = ", ".join(f"{n!r}: c{k}[{i}]" for k, n in enumerate(names))
        return (f"{{'reward_terms': {{{terms}}}, 'agent_contacts': h[{i}], "
                f"'obstacle_contacts': o[{i}], 'failed': f[{i}] <= now, 'left_arena': left}}")

    if len(agents) <= _UNROLL:
        def each(value):
            return "{" + ", ".join(f"{a!r}: {value(i)}" for i, a in enumerate(agents)) + "}"
    else:
        def each(value):
            return f"{{a: {value('i')} for i, a in enumerate(agents)}}"
    dicts = [each(lambda i: f"obs[{i}]"), each(lambda i: f"r[{i}]"), each(lambda i: "term"),
             each(lambda i: "trunc"), each(info)]
    src.append(f"    return ({', '.join(dicts)})")
    scope = {"agents": agents}
    exec("\n".join(src), scope)
    return scope["post"]


def _manual(doc: str) -> str:
    """The class docstring with the tables of the core (observation fields, reward terms) filled in."""
    layout = ObservationLayout(6, 4)
    return (doc.replace("{observation_size}", layout.size_formula())
            .replace("{observation_table}", "\n    ".join(layout.table().splitlines()))
            .replace("{reward_table}", "\n    ".join(reward_table().splitlines())))


FormationParallelEnv.__doc__ = _manual(FormationParallelEnv.__doc__)
