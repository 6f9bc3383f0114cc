"""Vectorized training envs over the batched core: one row per (env, robot).

:class:`FormationVecEnv` is a natively vectorized stable-baselines3 ``VecEnv``:
B worlds live in one :class:`~formation_env.core.FormationWorld` of batch B
and step in one numpy call. Each robot of each world is one row, so one
policy is shared by all robots (parameter sharing):

| quantity | shape | meaning |
|---|---|---|
| observations | (B·N, D) float32 | row ``b·N + i`` is robot i of world b (env-major) |
| actions | (B·N, 2) in [-1, 1] | the same rows |
| rewards | (B·N,) float32 | that robot's own reward (see the ParallelEnv's Rewards) |
| dones | (B·N,) bool | all N rows of a world end together |

It follows SB3's contract: a finished world is reset automatically, the
rows' infos then hold ``terminal_observation`` and ``TimeLimit.truncated``
(True when the episode hit ``max_cycles`` rather than terminating), seeds
given to :meth:`FormationVecEnv.seed` are applied at the next ``reset()``,
and it has a ``render_mode`` attribute, so ``VecNormalize`` and
``VecMonitor`` (per-row episode statistics) wrap it.

With ``base_policy=...`` (residual mode) the env adds that policy's action
to the learned one: the applied action is ``clip(base(obs) + a, -1, 1)``,
where ``base`` acts on the observation the learner saw. Any object with the
batch-policy interface of :class:`baselines._base.BatchPolicy` serves
(``act_batch(obs (B, N, D)) -> (B, N, 2)``, optionally ``reset()``), or a
class or factory called with the env's config. The paper's controller is
``base_policy=PotentialFieldPolicy`` (from :mod:`baselines`; or an instance
built with options), and then an all-zero learned action is exactly the
classical controller. The env does not import :mod:`baselines` itself.

:class:`FormationGymVectorEnv` is the same core behind Gymnasium's 1.x
``VectorEnv`` API (for libraries other than SB3), and
:func:`make_supersuit_vec_env` builds the SuperSuit path
(``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``) on the
ParallelEnv with its seeding fixed; see its docstring for what that path
still gets wrong.

stable-baselines3 is an optional dependency (the ``train`` extra): this
module imports without it; only constructing :class:`FormationVecEnv` needs it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from .core import FormationConfig, FormationWorld, relabel_policy
from .core.validation import check_seed

try:  # SB3 is the optional ``train`` extra.
    from stable_baselines3.common.vec_env import VecEnv as _SB3VecEnv
    from stable_baselines3.common.vec_env import VecEnvWrapper as _SB3VecEnvWrapper

    _HAVE_SB3 = True
except ImportError:  # pragma: no cover - exercised only without the extra
    _SB3VecEnv = object
    _SB3VecEnvWrapper = object
    _HAVE_SB3 = False


def _need_sb3(what: str) -> None:
    if not _HAVE_SB3:
        raise ImportError(
            f"{what} needs stable-baselines3; install the training extra: pip install 'formation-env[train]'."
        )


def resolve_config(config_or_variant, overrides: dict | None = None) -> FormationConfig:
    """A :class:`FormationConfig` from a config, a variant name or a registered id, with overrides."""
    overrides = dict(overrides or {})
    if isinstance(config_or_variant, FormationConfig):
        return config_or_variant.replace(**overrides) if overrides else config_or_variant
    if isinstance(config_or_variant, str):
        from .variants import make_config

        return make_config(config_or_variant, **overrides)
    raise ValueError(
        "Expected a FormationConfig, a variant name (e.g. 'OrientedAggregation') or an id "
        f"(e.g. 'formation/OrientedAggregation-v0'), got {type(config_or_variant).__name__}."
    )


def _check_n_envs(n_envs) -> int:
    if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
        raise ValueError(f"n_envs (the number of worlds) must be an integer >= 1, got {n_envs!r}.")
    return int(n_envs)


# The config fields a base policy models the robots with: built for other values it would
# act wrongly without failing (its observation shape is checked at every step anyway).
_BASE_POLICY_FIELDS = ("formation", "dynamics", "dt", "substeps", "v_limit", "omega_limit",
                       "obstacle_slots", "neighbours", "anchored")


def _check_base_policy(base_policy, config: FormationConfig):
    """The base policy (a factory is called with ``config``), checked to fit ``config``.

    ``ValueError`` unless it has the batch-policy interface and was built for
    the robot model of ``config`` (:data:`_BASE_POLICY_FIELDS`).
    """
    if base_policy is None:
        return None
    if isinstance(base_policy, type) or (callable(base_policy)
                                         and not hasattr(base_policy, "act_batch")):
        base_policy = base_policy(config)  # a class or factory: built for exactly this config
    if not callable(getattr(base_policy, "act_batch", None)):
        raise ValueError(
            "base_policy must have act_batch(obs (B, N, D)) -> actions (B, N, 2) (or be a factory "
            f"of such a policy), e.g. baselines.PotentialFieldPolicy, got {type(base_policy).__name__}."
        )
    own = getattr(base_policy, "config", None)
    if isinstance(own, FormationConfig) and own is not config:
        differ = [f for f in _BASE_POLICY_FIELDS if getattr(own, f) != getattr(config, f)]
        if differ:
            raise ValueError(
                f"base_policy was built for a config whose {', '.join(differ)} differ(s) from the "
                "env's; build it from the env's config, or pass the class (base_policy="
                "PotentialFieldPolicy) to have it built from it."
            )
    return base_policy


def _no_residual_flag(overrides: dict) -> None:
    if "residual" in overrides:
        raise ValueError(
            "residual=... is gone: pass the policy to add instead, base_policy=PotentialFieldPolicy "
            "(from baselines) for the paper's controller, or base_policy=None."
        )


class _BatchedRows:
    """What both vector envs share: the world, the row layout, the residual mode's base policy."""

    def __init__(self, config: FormationConfig, n_envs: int, seed: int | None, base_policy=None,
                 action_filter=None):
        self.config = config
        if action_filter is not None and not callable(getattr(action_filter, "filter", None)):
            raise ValueError("action_filter must have filter(obs (B, N, D), actions (B, N, 2)) -> actions, e.g. "
                             f"baselines.SafetyFilter, got {type(action_filter).__name__}.")
        self.action_filter = action_filter
        self.n_worlds = _check_n_envs(n_envs)
        self.n_agents = config.n_agents
        self.world = FormationWorld(config, self.n_worlds, seed=seed)
        self.n_rows = self.n_worlds * self.n_agents
        low, high = self.world.observation_bounds()
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.baseline = _check_base_policy(base_policy, config)
        self.residual = self.baseline is not None
        self.obs = np.zeros((self.n_worlds, self.n_agents, self.world.obs_dim), np.float32)

    def reset_all(self, seed: int | None, options: dict | None) -> np.ndarray:
        self.world.reset(options=options, seed=seed)
        if self.baseline is not None and callable(getattr(self.baseline, "reset", None)):
            self.baseline.reset()
        if self.action_filter is not None and callable(getattr(self.action_filter, "reset", None)):
            self.action_filter.reset()
        self.obs = self.world.observe()
        return self.obs

    def applied_action(self, actions) -> np.ndarray:
        """(B, N, 2) action the world applies for the policy's (B·N, 2) rows."""
        return np.clip(self._unclipped_action(actions), -1.0, 1.0)

    def _unclipped_action(self, actions) -> np.ndarray:
        """:meth:`applied_action` before the clip (``FormationWorld.step`` clips it the same way)."""
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"actions must be a numeric array of shape ({self.n_rows}, 2).") from exc
        if a.size != self.n_rows * 2:
            raise ValueError(
                f"actions must have shape ({self.n_rows}, 2) (B = {self.n_worlds} worlds x "
                f"N = {self.n_agents} robots, 2 each), got {a.shape}."
            )
        a = a.reshape(self.n_worlds, self.n_agents, 2)
        # x·0 is NaN exactly where x is NaN or ±inf. (np.isfinite, min and max run AVX-512
        # loops here after which the world's kernels ran ~12 % slower on the Xeon we measure on.)
        if np.isnan(np.add.reduce(a.reshape(-1) * 0.0)):
            raise ValueError("actions contain NaN or infinite values; actions must be finite.")
        if self.baseline is not None:
            # Called every step on every world, in order: the baseline's reference carts
            # advance here and re-initialise where the observation's time is 0.
            a = self.baseline.act_batch(self.obs) + a
        if self.action_filter is not None:  # the safety filter on what would be applied
            a = self.action_filter.filter(self.obs, np.clip(a, -1.0, 1.0))
        return a

    def step_worlds(self, actions):
        res = self.world.step(self._unclipped_action(actions))  # the world clips to [-1, 1]
        self.relabel()
        self.obs = self.world.observe()
        return res

    def relabel(self) -> None:
        """After a step: tell the base policy and the safety filter of a re-assignment of an
        unlabelled formation's slots (``world.relabelled``), so their per-robot state follows."""
        order = self.world.relabelled
        if order is not None:
            for policy in (self.baseline, self.action_filter):
                relabel_policy(policy, order)

    def rows(self, obs: np.ndarray) -> np.ndarray:
        """(B·N, D) observations to return from (B, N, D) ``obs`` (a fresh array every step).

        ``observe()`` allocates a new array on every call and nothing writes into
        it, so the rows are returned as a view of it; only with ``residual`` (whose
        baseline acts on ``self.obs`` at the next step) a copy is returned, so that
        a caller editing the returned array cannot change what the baseline sees.
        """
        rows = obs.reshape(self.n_rows, -1)
        return rows.copy() if self.residual else rows


class _RowInfo(dict):
    """An empty info dict reused for one row while its episode runs.

    Any write into it records the row in ``dirty``, and the env gives that row
    a new empty dict at its next step, so no key ever reaches a later step.
    Copies and pickles are plain dicts.
    """

    __slots__ = ("_row", "_dirty")

    def __init__(self, row: int, dirty: list):
        super().__init__()
        self._row = row
        self._dirty = dirty

    def __setitem__(self, key, value):
        self._dirty.append(self._row)
        super().__setitem__(key, value)

    def update(self, *args, **kwargs):
        self._dirty.append(self._row)
        super().update(*args, **kwargs)

    def setdefault(self, key, default=None):
        self._dirty.append(self._row)
        return super().setdefault(key, default)

    def __ior__(self, other):
        self._dirty.append(self._row)
        super().update(other)
        return self

    def __reduce__(self):
        return (dict, (dict(self),))


class FormationVecEnv(_SB3VecEnv):
    """SB3 ``VecEnv`` over B worlds of one variant, one row per robot (see module docs).

    ## Arguments
    | argument | meaning |
    |---|---|
    | config | a :class:`FormationConfig`, a variant name or a registered id |
    | n_envs | B, the number of worlds (rows = B·N) |
    | seed | seed of the world's generator at construction (``seed()`` reseeds at the next reset) |
    | base_policy | residual mode: a batch policy whose action is added to the learned one, or a class / factory ``f(config)`` building it, e.g. ``PotentialFieldPolicy``; None (default): the learned action alone |
    | action_filter | an object with ``filter(obs (B, N, D), actions (B, N, 2)) -> actions`` applied to every action before the world steps (after the base policy's), e.g. :class:`baselines.SafetyFilter`; None (default): none |
    | render_mode | None or ``"rgb_array"`` (draws world 0) |
    | ``**overrides`` | config fields, e.g. ``substeps=10, max_cycles=250`` |

    ## Infos
    Per row, empty while the episode runs; at the end of a world's episode
    its N rows get ``terminal_observation`` (D,), ``TimeLimit.truncated``
    (bool) and ``episode_metrics``:

    | key | meaning | unit |
    |---|---|---|
    | distance_error | the world's final distance error | m |
    | contact_steps | robot pairs touching plus robot-obstacle pairs touching, summed over the episode's steps (a contact lasting 5 steps counts 5; not collisions, which are contact onsets) | count |
    | left_arena | whether the episode ended because a robot left the arena | bool |

    ## What is fresh each step
    | returned | each step |
    |---|---|
    | observations, rewards, dones | new arrays: one kept from step t is not changed by step t + 1 |
    | the infos list | a new list |
    | a done row's info | a new dict |
    | a running row's info | the same empty dict as at that row's previous step (building B·N new dicts cost more than the wrapper's whole step); a write into it (a wrapper adding a key) is tracked and the row gets a new empty dict at its next step, so keys never carry over |

    ``set_options(options)`` applies ``options`` (the first row's, all worlds
    share them) at the next explicit ``reset()``; automatic resets use none.
    """

    def __init__(self, config, n_envs: int = 8, *, seed: int | None = None, base_policy=None,
                 render_mode: str | None = None, action_filter=None, **overrides):
        _need_sb3("FormationVecEnv")
        from .envs._common import check_render_mode

        _no_residual_flag(overrides)
        cfg = resolve_config(config, overrides)
        self.core = _BatchedRows(cfg, n_envs, seed, base_policy, action_filter)
        self.config = cfg
        self.render_mode = check_render_mode(render_mode)
        if self.render_mode == "human":
            raise ValueError("FormationVecEnv renders only render_mode='rgb_array' (or None).")
        self._renderer = None
        self._pending_seed: int | None = None
        self._actions = None
        self._contact_steps = np.zeros(self.core.n_worlds, np.int64)
        # All pairs: per robot, agent hits + 2 x obstacle hits summed over the episode (see
        # _count_contacts); None in the neighbour mode, which counts per step.
        self._hits = (np.zeros((self.core.n_worlds, self.core.n_agents), np.int64)
                      if cfg.neighbours is None else None)
        self._dirty: list[int] = []  # rows whose reused info dict was written into
        self._row_infos = [_RowInfo(r, self._dirty) for r in range(self.core.n_rows)]
        super().__init__(self.core.n_rows, self.core.single_observation_space,
                         self.core.single_action_space)

    # -------------------------------------------------------------- API
    @property
    def world(self) -> FormationWorld:
        return self.core.world

    @property
    def n_worlds(self) -> int:
        return self.core.n_worlds

    @property
    def near_starts(self) -> tuple[float, float] | None:
        """The world's :attr:`~formation_env.core.FormationWorld.near_starts` (a curriculum's
        starts in the formation; ``set_attr("near_starts", ...)`` through SB3's wrappers)."""
        return self.core.world.near_starts

    @near_starts.setter
    def near_starts(self, value) -> None:
        self.core.world.near_starts = value

    @property
    def residual(self) -> bool:
        """Whether a base policy's action is added (``base_policy`` was given)."""
        return self.core.residual

    @property
    def base_policy(self):
        """The residual mode's base policy, or None."""
        return self.core.baseline

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Store ``seed``; the next ``reset()`` restarts the world's generator from it.

        Unlike SB3's default, ``seed(None)`` draws nothing (no global RNG is used).
        """
        if seed is not None:
            self._pending_seed = check_seed(seed)
        return [self._pending_seed] * self.num_envs

    def reset(self):
        options = self._options[0] if self._options and self._options[0] else None
        obs = self.core.reset_all(self._pending_seed, options)
        self._pending_seed = None
        self._reset_seeds()
        self._reset_options()
        self._contact_steps[:] = 0
        if self._hits is not None:
            self._hits[:] = 0
        self.reset_infos = [{} for _ in range(self.num_envs)]
        if self._renderer is not None:
            self._renderer.reset(self.world)
        return self.core.rows(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        if self._actions is None:
            raise ValueError("step_wait() called without step_async(actions).")
        core, N = self.core, self.core.n_agents
        # core.step_worlds without its observe(): the observation is taken once, below (where
        # a world ended: the terminal observation of the whole batch from the step's cached
        # sensing, then only the reset worlds observed again). The same numbers as observing
        # the whole batch after the auto-reset; ~8 % faster at B = 1024 than observing right
        # after the step (see benchmarks/throughput.py).
        res = self.world.step(core._unclipped_action(self._actions))
        core.relabel()
        self._actions = None
        self._count_contacts(res.contacts[0], res.contacts[1])
        done = res.terminated | res.truncated
        rewards = res.rewards.reshape(-1).astype(np.float32)
        dones = np.repeat(done, N)
        if self._dirty:  # someone wrote into a reused dict: those rows get new empty ones
            for r in set(self._dirty):
                self._row_infos[r] = _RowInfo(r, self._dirty)
            self._dirty.clear()
        infos: list[dict[str, Any]] = self._row_infos.copy()
        obs = None
        if done.any():
            from .core import metrics

            obs = self.world.observe()  # the step's sensing is cached: no new sense pass
            ids = np.flatnonzero(done)
            d_err = metrics.distance_error(self.world.pose[ids, :, :2], self.config.formation.distances,
                                           self.config.formation.edges)
            for k, b in enumerate(ids):
                ep = {"distance_error": float(d_err[k]), "contact_steps": self._episode_contact_steps(b),
                      "left_arena": bool(res.left_arena[b])}
                trunc = bool(res.truncated[b] and not res.terminated[b])
                for i in range(N):
                    infos[b * N + i] = {"terminal_observation": obs[b, i].copy(),
                                        "TimeLimit.truncated": trunc, "episode_metrics": ep}
            self.world.reset(env_ids=ids)
            self._contact_steps[ids] = 0
            if self._hits is not None:
                self._hits[ids] = 0
            if self.config.sensor_noise == 0:
                # Only the reset worlds changed: observe just those (the rows observe()[ids]
                # would give) instead of sensing and observing the whole batch again. With
                # sensor noise the draws depend on the batch, so there the batch is observed.
                obs[ids] = self.world.observe(ids)
            else:
                obs = None
        if obs is None:
            obs = self.world.observe()
        core.obs = obs
        if self._renderer is not None:
            if done[0]:
                self._renderer.reset(self.world)
            else:
                self._renderer.record(self.world)
        return core.rows(obs), rewards, dones, infos

    def _count_contacts(self, agent_hits: np.ndarray, obstacle_hits: np.ndarray) -> None:
        """Add this step's contacts (robot pairs + robot-obstacle pairs touching) of each world.

        Per world and step that is ``agent_hits.sum(-1) // 2 + obstacle_hits.sum(-1)``.
        With all pairs observed, ``agent_hits`` counts every overlapping pair twice (the
        distance is symmetric bit for bit), so the episode's total is
        ``(Σ agent_hits + 2 Σ obstacle_hits) // 2`` over robots and steps: accumulated
        per robot here (elementwise adds) and reduced once per episode, because a sum
        over the short robot axis every step cost ~30 µs at B = 1024. In the neighbour
        mode the hits are not symmetric and the per-step form is used.
        """
        if self._hits is not None:
            self._hits += agent_hits
            if obstacle_hits.any():
                self._hits += obstacle_hits
                self._hits += obstacle_hits
            return
        self._contact_steps += agent_hits.sum(-1) // 2 + obstacle_hits.sum(-1)

    def _episode_contact_steps(self, b: int) -> int:
        """Contact-steps of world ``b`` since its episode began [count] (``contact_steps``)."""
        if self._hits is not None:
            return int(self._hits[b].sum() // 2)
        return int(self._contact_steps[b])

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def get_images(self) -> list[np.ndarray]:
        if self.render_mode != "rgb_array":
            return []
        if self._renderer is None:
            from .rendering import Renderer

            self._renderer = Renderer(self.config)
            self._renderer.reset(self.world)
        return [self._renderer.draw(self.world)]

    def render(self, mode: str | None = None):
        if (mode or self.render_mode) is None:
            import warnings

            warnings.warn("render() called with render_mode=None; pass render_mode='rgb_array'.",
                          stacklevel=2)
            return None
        imgs = self.get_images()
        return imgs[0] if imgs else None

    # One object serves every row: attributes are the env's own.
    def _rows(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return list(indices)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._rows(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        out = getattr(self, method_name)(*method_args, **method_kwargs)
        return [out] * len(self._rows(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._rows(indices))

    def __getstate__(self):
        d = self.__dict__.copy()
        d["_renderer"] = None
        d.pop("_row_infos", None)  # rebuilt on unpickling (tracking needs the _RowInfo type)
        d["_dirty"] = []
        return d

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._row_infos = [_RowInfo(r, self._dirty) for r in range(self.core.n_rows)]


# ---------------------------------------------------------------- Gymnasium
def _gym_vector_base():
    import gymnasium.vector

    return gymnasium.vector.VectorEnv


class FormationGymVectorEnv(_gym_vector_base()):
    """Gymnasium 1.x ``VectorEnv`` over B worlds.

    | ``per_robot`` | sub-envs | observation, action | reward, terminated, truncated |
    |---|---|---|---|
    | True (default here) | B·N, one per robot row (as :class:`FormationVecEnv`) | (B·N, D), (B·N, 2) | per robot, (B·N,) |
    | False (what ``gymnasium.make_vec(id)`` gives) | B copies of ``gymnasium.make(id)`` | (B, N·D), (B, 2N) | the team's, (B,) |

    ``base_policy`` (residual mode) is as in :class:`FormationVecEnv`.
    ``metadata["autoreset_mode"]`` declares the autoreset: ``NEXT_STEP``
    (Gymnasium's default: the step after a world ends resets it and returns
    its first observation with reward 0) or ``SAME_STEP`` (the world is
    reset in the step that ends it; ``infos["final_obs"]`` and
    ``infos["final_info"]`` hold the last observation, masked by
    ``infos["_final_obs"]``). ``reset(seed=s)`` restarts the world's
    generator from ``s``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25, "autoreset_mode": None}

    def __init__(self, config, n_envs: int = 8, *, seed: int | None = None, base_policy=None,
                 autoreset_mode: str | Any = "NextStep", render_mode: str | None = None,
                 per_robot: bool = True, **overrides):
        from gymnasium.vector import AutoresetMode
        from gymnasium.vector.utils import batch_space

        from .envs._common import check_render_mode

        names = {"nextstep": AutoresetMode.NEXT_STEP, "next_step": AutoresetMode.NEXT_STEP,
                 "samestep": AutoresetMode.SAME_STEP, "same_step": AutoresetMode.SAME_STEP}
        mode = autoreset_mode
        if not isinstance(mode, AutoresetMode):
            mode = names.get(str(autoreset_mode).lower())
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(
                "autoreset_mode must be AutoresetMode.NEXT_STEP / 'NextStep' or "
                f"AutoresetMode.SAME_STEP / 'SameStep', got {autoreset_mode!r}."
            )
        _no_residual_flag(overrides)
        cfg = resolve_config(config, overrides)
        self.config = cfg
        self.core = _BatchedRows(cfg, n_envs, seed, base_policy)
        self.render_mode = check_render_mode(render_mode)
        if self.render_mode == "human":
            raise ValueError("FormationGymVectorEnv renders only render_mode='rgb_array' (or None).")
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        if not isinstance(per_robot, bool):
            raise ValueError(f"per_robot must be True or False, got {per_robot!r}.")
        self.per_robot = per_robot
        if per_robot:
            self.num_envs = self.core.n_rows
            self.single_observation_space = self.core.single_observation_space
            self.single_action_space = self.core.single_action_space
        else:  # the spaces of FormationGymEnv
            N, one = cfg.n_agents, self.core.single_observation_space
            self.num_envs = self.core.n_worlds
            self.single_observation_space = spaces.Box(np.tile(one.low, N), np.tile(one.high, N),
                                                       dtype=np.float32)
            self.single_action_space = spaces.Box(-1.0, 1.0, (2 * N,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._autoreset = np.zeros(self.core.n_worlds, bool)
        self._renderer = None

    @property
    def world(self) -> FormationWorld:
        return self.core.world

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        seed = check_seed(seed)  # one seed for the whole batch
        obs = self.core.reset_all(seed, options)
        self._autoreset[:] = False
        return self._out(obs), {}

    def _out(self, obs: np.ndarray) -> np.ndarray:
        return self.core.rows(obs) if self.per_robot else obs.reshape(self.num_envs, -1).copy()

    def step(self, actions):
        from gymnasium.vector import AutoresetMode

        core, N = self.core, self.core.n_agents
        if not self.per_robot:
            shape = np.shape(actions)
            if shape != (self.num_envs, 2 * N):
                raise ValueError(f"actions must have shape ({self.num_envs}, {2 * N}) (one joint action "
                                 f"of N = {N} robots x 2 per world), got {shape}.")
        pending = self._autoreset.copy()
        res = core.step_worlds(actions)
        obs = core.obs
        rewards = res.rewards.astype(np.float64)
        term, trunc = res.terminated.copy(), res.truncated.copy()
        infos: dict[str, Any] = {}
        if np.any(pending):  # NEXT_STEP: these worlds ended last step; this step only resets them
            ids = np.flatnonzero(pending)
            self.world.reset(env_ids=ids)
            core.obs = obs = self.world.observe()
            rewards[ids] = 0.0
            term[ids] = False
            trunc[ids] = False
        done = term | trunc
        if self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP:
            if np.any(done):
                ids = np.flatnonzero(done)
                final = np.repeat(done, N) if self.per_robot else done.copy()
                final_obs = np.empty(self.num_envs, object)
                final_obs[:] = [None] * self.num_envs
                rows = obs.reshape(self.num_envs, -1)
                for r in np.flatnonzero(final):
                    final_obs[r] = rows[r].copy()
                infos = {"final_obs": final_obs, "_final_obs": final,
                         "final_info": {}, "_final_info": final}
                self.world.reset(env_ids=ids)
                core.obs = obs = self.world.observe()
            self._autoreset[:] = False
        else:
            self._autoreset = done
        if not self.per_robot:
            return self._out(obs), rewards.sum(-1), term, trunc, infos
        return (self.core.rows(obs), rewards.reshape(-1),
                np.repeat(term, N), np.repeat(trunc, N), infos)

    def render(self):
        if self.render_mode is None:
            return None
        if self._renderer is None:
            from .rendering import Renderer

            self._renderer = Renderer(self.config)
            self._renderer.reset(self.world)
        return self._renderer.draw(self.world)

    def close_extras(self, **kwargs) -> None:
        # getattr: Gymnasium's __del__ closes an env whose __init__ refused its arguments too.
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
            self._renderer = None


# ---------------------------------------------------------------- SuperSuit
class _SuperSuitSeeding(_SB3VecEnvWrapper):
    """Gives SuperSuit's SB3 wrapper the ``seed()`` SB3 calls (stored, applied at the next reset)."""

    def __init__(self, venv):
        self.render_mode = venv.render_mode
        super().__init__(venv)
        self._pending_seed: int | None = None

    def get_attr(self, attr_name: str, indices=None):
        if attr_name == "render_mode":
            return [self.render_mode] * self.num_envs
        return self.venv.get_attr(attr_name, indices)

    def seed(self, seed: int | None = None):
        if seed is not None:
            self._pending_seed = check_seed(seed)
        return [self._pending_seed] * self.num_envs

    def reset(self):
        seed, self._pending_seed = self._pending_seed, None
        # SuperSuit's own reset(seed=...) calls the missing seed(); go to its ConcatVecEnv.
        obs, infos = self.venv.venv.reset(seed=seed)
        self.venv.reset_infos = infos
        return obs

    def step_wait(self):
        return self.venv.step_wait()


def make_supersuit_vec_env(config, n_envs: int = 8, *, seed: int | None = 0, **overrides):
    """The SuperSuit path: ``concat_vec_envs_v1(pettingzoo_env_to_vec_env_v1(ParallelEnv), n_envs)``.

    Returns an SB3 ``VecEnv`` of n_envs·N rows in the same env-major order as
    :class:`FormationVecEnv`. What this helper fixes and what it cannot:

    | problem of the plain SuperSuit path | here |
    |---|---|
    | its ``ConcatVecEnv`` has no ``seed()``: ``PPO(..., seed=s)`` raises ``AttributeError`` | fixed: a wrapper stores the seed and passes it to the next reset (copy k gets s + k) |
    | the copies are pickled clones with identical generators: unseeded, all n_envs worlds play the same episodes | fixed by seeding the first reset with ``seed`` (default 0) |
    | truncation is merged into ``done`` without ``TimeLimit.truncated``: SB3 treats the time limit as a terminal state and does not bootstrap the value there | **not fixed** (the info is lost inside SuperSuit) |
    | one Python ``step()`` per world, dicts per agent: slower | inherent |

    Prefer :class:`FormationVecEnv` for training; this path exists because
    users try it and to measure the difference.
    """
    _need_sb3("make_supersuit_vec_env")
    import supersuit as ss

    from .envs import FormationParallelEnv

    par = FormationParallelEnv(resolve_config(config, overrides))
    vec = ss.pettingzoo_env_to_vec_env_v1(par)
    vec = ss.concat_vec_envs_v1(vec, _check_n_envs(n_envs), num_cpus=0, base_class="stable_baselines3")
    out = _SuperSuitSeeding(vec)
    out.seed(seed)
    return out
