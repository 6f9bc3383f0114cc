"""Training recipes: one YAML file per (algorithm, variant) with every setting of a run.

A recipe is a frozen :class:`Recipe`; :func:`load_recipe` reads it from YAML
(unknown keys are an error) and :meth:`Recipe.replace` applies command-line
overrides. The recipe used is saved as ``config.yaml`` next to the run.

| key | meaning | default |
|---|---|---|
| variant | registered variant name or id | (required) |
| algo | ``ppo`` or ``sac`` | ppo |
| total_timesteps | env-steps (rows: one robot's decision is one step) | 200000 |
| n_envs | worlds stepped together (rows = n_envs · N) | 16 |
| env_overrides | config overrides for training, e.g. ``{substeps: 10, max_cycles: 250}`` | {} |
| eval_overrides | config overrides for evaluation; ``null`` = the variant's standard split settings | null |
| residual | learn a correction added to the paper's controller (learned part starts at 0) | false |
| baseline | keyword arguments of the paper's controller :class:`~baselines.PotentialFieldPolicy` (e.g. ``{shape_term: displacement, speed_mode: local}``, the swarm options): the residual's base policy in training, evaluation and the model's sidecar (so the benchmark rebuilds the same base), the reference the evaluations compare with and the behaviour-cloning teacher | {} (the paper's) |
| residual_scale | residual only: the learned action in [-1, 1] is multiplied by this before it is added, so it can only nudge the baseline by ± this (normalised units) | 1.0 |
| effort_cost | extra per-robot reward −c · (v² + ω²) · Δt_decision on the applied command in physical units (summed over an episode: −c · the benchmark's ``control_effort``); a pair [c_v, c_ω] weighs the two components separately | 0.0 |
| command_change_cost | extra per-robot reward −c · ((v_t − v_{t−1})² + (ω_t − ω_{t−1})²) · Δt_decision on the change of the applied command between decisions, in physical units (the first decision of an episode counts from rest); a pair [c_v, c_ω] weighs the two components separately. It charges the chatter (a turn rate that flips sign from one decision to the next) and not a steady turn | 0.0 |
| residual_cost | residual only: extra per-robot reward −r · ‖a‖² of the learned action a ∈ [-1, 1]² before the scale, so the residual moves its base only where that pays | 0.0 |
| exit_penalty | extra reward −P for every robot of a world on the decision one of them leaves the arena (that ends the episode): with every reward term a cost, leaving would otherwise end the costs early and pay | 0.0 |
| team_reward | a share α in [0, 1]: each robot's reward becomes (1 − α) · its own + α · the mean over its world's robots, so the followers are paid for the leader's tracking too (:mod:`training.shaping`) | 0.0 |
| safety | the CBF safety filter's parameters (``{}``: its defaults; see :mod:`formation_env.core.safety`, e.g. ``{gamma: 5.0}``): every action the training env applies passes through the filter, and the model's sidecar records it, so the evaluations and the benchmark act through the same filter; null: none | null |
| smoothing | α in [0, 1): every action the training env applies is first low-passed against the robot's applied command, α · c / c_max + (1 − α) · a (:class:`baselines.CommandSmoothing`; before the safety filter), and the model's sidecar records it, so the evaluations and the benchmark act through the same filter; 0: none | 0.0 |
| init_from | a trained model whose network weights start this run (fine-tuning): ``zoo:<Variant>/<entry>/<seed>`` or a ``model.zip`` path (``{seed}`` in it: the run's seed, e.g. ``zoo:Tracking/ppo_scratch_team/seed{seed}`` starts each seed from that seed), read as tensors only, its log std too (so a residual starts from that model's correction instead of 0); the recipe must build the same network (``net_arch``, ``extractor``, ``extractor_hidden``) | null |
| near_starts | a curriculum of starts in the formation: ``{noise: σ [m], share: p, until: f}``: for the first fraction f of ``total_timesteps``, a share p of the training env's resets place the robots in the desired shape (turned by θ_ref or at random, the leader anywhere in the spawn square) with N(0, σ²) on each position; then every reset as the variant's; evaluations always start as the variant's (:attr:`formation_env.core.FormationWorld.near_starts`) | null |
| bc_steps | decisions of baseline rollout for a behaviour-cloning warm start (0 = none) | 0 |
| bc_epochs, bc_lr, bc_batch_size | the warm start's fit | 10, 1e-3, 1024 |
| critic | ``shared``: actor and critic read the robot's observation (IPPO); ``central``: the critic also reads the world's state and the robot's index (MAPPO, :mod:`training.mappo`; the saved policy acts from observations alone) | shared |
| net_arch | hidden layer sizes of actor and critic | [64, 64] |
| extractor | ``null`` (the flat observation) or ``formation``: robot-centric deep-sets features, the same weights for any N (:mod:`formation_env.benchmark.extractors`) | null |
| extractor_hidden | width of the extractor's per-robot and per-obstacle networks | 32 |
| learning_rate | Adam step size | 3e-4 |
| seed | seeds torch, the env and the eval | 0 |
| torch_threads | ``torch.set_num_threads`` (1 on a shared CPU) | 1 |
| normalize_reward | ``VecNormalize(norm_obs=False)``: reward scaling only, so a saved model needs no statistics | true |
| gamma | discount | 0.99 |
| log_std_init | initial log std of PPO's Gaussian / SAC's | -0.5 |
| algo_kwargs | other keyword arguments of the SB3 algorithm (n_steps, batch_size, ...) | {} |
| eval_freq | env-steps between evaluations (0 = never) | 50000 |
| eval_episodes | episodes of the variant's evaluation split per evaluation | 5 |
| best_metric | metric kept minimal for ``best_model.zip`` | final_distance_error |
| best_tiebreak | a second metric, kept minimal among the evaluations with the same ``best_metric`` (e.g. ``final_distance_error`` when ``best_metric`` is a contact count that is often 0); null: the first of them is kept | null |
| best_constraints | {metric: ratio}: an evaluation can become ``best_model.zip`` only if each metric ≤ ratio · the baseline's on the same episodes (``success``: ≥ ratio · the baseline's, e.g. ``{success: 1.0, obstacle_collisions: 1.0}`` keeps only evaluations that succeed as often as the baseline and touch no more obstacles) | {} |
| checkpoint_freq | env-steps between checkpoints (0 = never) | 50000 |
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from .persist import atomic_write_text

ALGOS = ("ppo", "sac")
CRITICS = ("shared", "central")
MAX_SEED = 2**32 - 1  # numpy's and SB3's set_random_seed limit
# The metrics an evaluation reports (training.evaluate); best_metric and best_constraints name them.
REPORTED = ("final_distance_error", "mean_distance_error", "final_orientation_error",
            "final_tracking_error", "mean_tracking_error", "agent_collisions", "obstacle_collisions", "control_effort",
            "success", "return")
# The reported metrics where higher is better: a best_constraints ratio is a floor for them.
FLOORS = ("success",)
# Keyword arguments the trainer sets itself, or that are recipe keys of their own.
TOP_LEVEL = {"learning_rate": "learning_rate", "gamma": "gamma", "seed": "seed", "policy_kwargs": "net_arch / log_std_init",
             "policy": None, "env": None, "device": None, "verbose": None, "tensorboard_log": None,
             "_init_setup_model": None}
# Keyword arguments that take Python objects (classes, noise processes): not settable from YAML.
OBJECT_KWARGS = ("rollout_buffer_class", "rollout_buffer_kwargs", "replay_buffer_class", "replay_buffer_kwargs",
                 "action_noise")


def _register_named_terms(overrides: dict) -> None:
    """Register the clearance terms of :mod:`training.safety` when ``overrides`` weighs one of them."""
    from .safety import CLEARANCE_TERMS, register_clearance_terms

    rewards = overrides.get("rewards") if isinstance(overrides, dict) else None
    if isinstance(rewards, dict) and any(name in rewards for name in CLEARANCE_TERMS):
        register_clearance_terms()


def _integer(name: str, v, low: int, high: int | None = None) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v < low or (high is not None and v > high):
        rng = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ValueError(f"recipe {name} must be an integer {rng}, got {v!r}.")


def _number(name: str, v, what: str, ok) -> None:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not ok(v):
        raise ValueError(f"recipe {name} must be a finite number {what}, got {v!r}"
                         + (" (a quoted string; write the number without quotes)." if isinstance(v, str) else "."))


# algo_kwargs value rules: (check, description); other valid keyword arguments are passed as given.
_KWARG_RULES = {
    "n_steps": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "batch_size": (lambda v: _is_int(v) and v >= 2, "an integer >= 2"),
    "n_epochs": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "buffer_size": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "learning_starts": (lambda v: _is_int(v) and v >= 0, "an integer >= 0"),
    "gradient_steps": (lambda v: _is_int(v) and (v >= 1 or v == -1), "an integer >= 1 (or -1)"),
    "train_freq": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "target_update_interval": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "sde_sample_freq": (lambda v: _is_int(v) and v >= -1, "an integer >= -1"),
    "gae_lambda": (lambda v: _is_num(v) and 0 <= v <= 1, "a number in [0, 1]"),
    "clip_range": (lambda v: _is_num(v) and v > 0, "a number > 0"),
    "clip_range_vf": (lambda v: v is None or (_is_num(v) and v > 0), "null or a number > 0"),
    "vf_coef": (lambda v: _is_num(v) and v >= 0, "a number >= 0"),
    "max_grad_norm": (lambda v: _is_num(v) and v > 0, "a number > 0"),
    "target_kl": (lambda v: v is None or (_is_num(v) and v > 0), "null or a number > 0"),
    "tau": (lambda v: _is_num(v) and 0 < v <= 1, "a number in (0, 1]"),
    "ent_coef": (lambda v: (_is_num(v) and v >= 0) or (isinstance(v, str) and v.startswith("auto")),
                 "a number >= 0 (or 'auto' for SAC)"),
    "target_entropy": (lambda v: _is_num(v) or v == "auto", "a number or 'auto'"),
    "normalize_advantage": (lambda v: isinstance(v, bool), "true or false"),
    "use_sde": (lambda v: isinstance(v, bool), "true or false"),
    "use_sde_at_warmup": (lambda v: isinstance(v, bool), "true or false"),
    "optimize_memory_usage": (lambda v: isinstance(v, bool), "true or false"),
    "stats_window_size": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
}


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def algo_keywords(algo: str) -> list[str]:
    """The keyword arguments the SB3 class of ``algo`` accepts (read from its signature)."""
    import inspect

    import stable_baselines3 as sb3

    cls = getattr(sb3, algo.upper())
    return [n for n, p in inspect.signature(cls.__init__).parameters.items()
            if n != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]


def check_algo_kwargs(algo: str, kwargs: dict) -> None:
    """ValueError for an unknown key (with a did-you-mean), a key set elsewhere, or a bad value."""
    import difflib

    valid = [k for k in algo_keywords(algo) if k not in TOP_LEVEL and k not in OBJECT_KWARGS]
    for key, value in kwargs.items():
        if key in OBJECT_KWARGS:
            raise ValueError(f"recipe algo_kwargs {key!r} takes a Python object and cannot be set in a recipe.")
        if key in TOP_LEVEL:
            where = TOP_LEVEL[key]
            raise ValueError(f"recipe algo_kwargs must not set {key!r}: "
                             + (f"it is the recipe key {where!r}; set it there." if where
                                else "the trainer sets it."))
        if key not in valid:
            close = difflib.get_close_matches(str(key), valid, n=1, cutoff=0.6)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise ValueError(f"recipe algo_kwargs has unknown key {key!r} for {algo.upper()}.{hint} "
                             f"Valid keys: {sorted(valid)}.")
        if key == "ent_coef" and algo == "ppo" and not (_is_num(value) and value >= 0):
            raise ValueError(f"recipe algo_kwargs ent_coef must be a number >= 0 for PPO, got {value!r}.")
        if key in _KWARG_RULES:
            ok, what = _KWARG_RULES[key]
            if not ok(value):
                raise ValueError(f"recipe algo_kwargs {key} must be {what}, got {value!r}.")


def near_starts_params(value) -> dict:
    """A recipe's ``near_starts`` checked: ``{noise, share, until}`` with noise ≥ 0 [m], share and
    until in (0, 1] (:func:`formation_env.core.episodes.check_near_starts`); ``ValueError``
    naming the bad key otherwise."""
    from formation_env.core.episodes import check_near_starts
    from formation_env.core.validation import check_number

    keys = ("noise", "share", "until")
    if not isinstance(value, dict) or set(value) != set(keys):
        raise ValueError(f"recipe near_starts must be a mapping with exactly the keys {list(keys)} "
                         f"(e.g. {{noise: 0.1, share: 0.5, until: 0.3}}) or null, got {value!r}.")
    noise, share = check_near_starts((value["noise"], value["share"]))
    until = check_number("recipe near_starts", "until", value["until"], positive=True)
    if until > 1.0:
        raise ValueError(f"recipe near_starts until must be a fraction of total_timesteps in (0, 1], "
                         f"got {value['until']!r}.")
    return {"noise": noise, "share": share, "until": float(until)}


def safety_params(safety) -> dict:
    """A recipe's ``safety`` mapping checked (:func:`formation_env.core.safety.parse_params`): every
    CBF parameter named, each valid (all of them returned)."""
    from formation_env.core.safety import parse_params

    if not isinstance(safety, dict):
        raise ValueError(f"recipe safety must be a mapping of the CBF filter's parameters ({{}} for its "
                         f"defaults) or null, got {safety!r}.")
    try:
        return parse_params(safety)
    except ValueError as exc:
        raise ValueError(f"recipe {exc}") from None


class FilterChain:
    """Action filters applied one after the other (``filter(obs, actions)`` each); reset and
    relabelled together: a training env's ``action_filter`` when a recipe has more than one."""

    def __init__(self, *filters):
        self.filters = filters

    def filter(self, obs, actions):
        for f in self.filters:
            actions = f.filter(obs, actions)
        return actions

    def reset(self, seed=None) -> None:
        from formation_env.core import reset_policy

        for f in self.filters:
            reset_policy(f, seed)

    def relabel(self, order) -> None:
        from formation_env.core import relabel_policy

        for f in self.filters:
            relabel_policy(f, order)


@dataclass(frozen=True)
class Recipe:
    """All settings of one training run (see the module table)."""

    variant: str
    algo: str = "ppo"
    total_timesteps: int = 200_000
    n_envs: int = 16
    env_overrides: dict = field(default_factory=dict)
    eval_overrides: dict | None = None
    residual: bool = False
    baseline: dict = field(default_factory=dict)
    residual_scale: float = 1.0
    effort_cost: float | tuple[float, float] = 0.0
    command_change_cost: float | tuple[float, float] = 0.0
    residual_cost: float = 0.0
    exit_penalty: float = 0.0
    team_reward: float = 0.0
    safety: dict | None = None
    smoothing: float = 0.0
    init_from: str | None = None
    near_starts: dict | None = None
    bc_steps: int = 0
    bc_epochs: int = 10
    bc_lr: float = 1e-3
    bc_batch_size: int = 1024
    critic: str = "shared"
    net_arch: tuple[int, ...] = (64, 64)
    extractor: str | None = None
    extractor_hidden: int = 32
    learning_rate: float = 3e-4
    seed: int = 0
    torch_threads: int = 1
    normalize_reward: bool = True
    gamma: float = 0.99
    log_std_init: float = -0.5
    algo_kwargs: dict = field(default_factory=dict)
    eval_freq: int = 50_000
    eval_episodes: int = 5
    best_metric: str = "final_distance_error"
    best_tiebreak: str | None = None
    best_constraints: dict = field(default_factory=dict)
    checkpoint_freq: int = 50_000

    def __post_init__(self) -> None:
        from formation_env.registration import variant_name

        if not isinstance(self.variant, str):
            raise ValueError(f"recipe variant must be a variant name or id (a string), got {self.variant!r}.")
        object.__setattr__(self, "variant", variant_name(self.variant))
        if self.algo not in ALGOS:
            raise ValueError(f"recipe algo must be one of {ALGOS}, got {self.algo!r}.")
        for name in ("residual", "normalize_reward"):
            v = getattr(self, name)
            if not isinstance(v, bool):
                raise ValueError(f"recipe {name} must be true or false (a YAML boolean, unquoted), got {v!r}.")
        for name in ("total_timesteps", "n_envs", "torch_threads", "eval_episodes", "bc_epochs",
                     "bc_batch_size"):
            _integer(name, getattr(self, name), 1)
        for name in ("bc_steps", "eval_freq", "checkpoint_freq"):
            _integer(name, getattr(self, name), 0)
        _integer("seed", self.seed, 0, MAX_SEED)
        for name in ("learning_rate", "bc_lr"):
            _number(name, getattr(self, name), "> 0", lambda v: v > 0)
        _number("gamma", self.gamma, "in (0, 1]", lambda v: 0.0 < v <= 1.0)
        _number("log_std_init", self.log_std_init, "in [-20, 2]", lambda v: -20.0 <= v <= 2.0)
        pairs = []
        for name in ("effort_cost", "command_change_cost"):
            costs = getattr(self, name)
            if isinstance(costs, (list, tuple)):
                if len(costs) != 2:
                    raise ValueError(f"recipe {name} must be a number or a pair [c_v, c_omega], got {costs!r}.")
                object.__setattr__(self, name, tuple(costs))
            pairs += [(name, c) for c in (costs if isinstance(costs, (list, tuple)) else [costs])]
        for name, v in [("residual_scale", self.residual_scale), ("residual_cost", self.residual_cost),
                        ("exit_penalty", self.exit_penalty)] + pairs:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"recipe {name} must be a finite number >= 0 (or for effort_cost and "
                                 f"command_change_cost a pair of them), got {v!r}.")
        _number("team_reward", self.team_reward, "in [0, 1]", lambda v: 0.0 <= v <= 1.0)
        _number("smoothing", self.smoothing, "in [0, 1) (0: none)", lambda v: 0.0 <= v < 1.0)
        if not self.residual_scale > 0:
            raise ValueError(f"recipe residual_scale must be > 0, got {self.residual_scale!r}.")
        if self.residual_cost and not self.residual:
            raise ValueError("recipe residual_cost only applies to residual policies; set residual: true "
                             "or remove residual_cost.")
        if self.residual_scale != 1.0 and not self.residual:
            raise ValueError("recipe residual_scale only applies to residual policies; set residual: true "
                             "or remove residual_scale.")
        if not isinstance(self.net_arch, (list, tuple)):
            raise ValueError(f"recipe net_arch must be a list of layer sizes (e.g. [64, 64]), got {self.net_arch!r}.")
        arch = tuple(self.net_arch)
        if not arch or any(isinstance(h, bool) or not isinstance(h, int) or not 1 <= h <= 1_000_000 for h in arch):
            raise ValueError(f"recipe net_arch must be a list of layer sizes between 1 and 10^6, got "
                             f"{self.net_arch!r}.")
        object.__setattr__(self, "net_arch", arch)
        if self.extractor is not None:
            from formation_env.benchmark.extractors import EXTRACTORS

            if self.extractor not in EXTRACTORS:
                raise ValueError(f"recipe extractor must be null or one of {sorted(EXTRACTORS)}, got "
                                 f"{self.extractor!r}.")
        _integer("extractor_hidden", self.extractor_hidden, 1, 4096)
        if self.critic not in CRITICS:
            raise ValueError(f"recipe critic must be one of {CRITICS}, got {self.critic!r}.")
        if self.critic == "central":
            for bad, why in ((self.algo != "ppo", "algo: ppo"), (self.bc_steps != 0, "bc_steps: 0")):
                if bad:
                    raise ValueError(f"recipe critic: central (MAPPO) needs {why}.")
        for name in ("env_overrides", "algo_kwargs", "best_constraints", "baseline"):
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"recipe {name} must be a mapping, got {getattr(self, name)!r}.")
        if self.safety is not None:
            object.__setattr__(self, "safety", safety_params(self.safety))
        if self.eval_overrides is not None and not isinstance(self.eval_overrides, dict):
            raise ValueError(f"recipe eval_overrides must be a mapping or null, got {self.eval_overrides!r}.")
        check_algo_kwargs(self.algo, self.algo_kwargs)
        if self.init_from is not None:
            if not isinstance(self.init_from, str) or not self.init_from.strip():
                raise ValueError(f"recipe init_from must be zoo:<Variant>/<entry>/<seed> or a model.zip path, "
                                 f"got {self.init_from!r}.")
            for bad, why in ((self.bc_steps != 0, "bc_steps: 0 (the weights come from init_from)"),
                             (self.critic != "shared", "critic: shared (a saved model holds no central critic)")):
                if bad:
                    raise ValueError(f"recipe init_from needs {why}.")
        if self.near_starts is not None:
            object.__setattr__(self, "near_starts", near_starts_params(self.near_starts))
        if self.residual and self.bc_steps:
            raise ValueError("residual and bc_steps exclude each other: a residual policy already "
                             "starts at the baseline; set bc_steps: 0.")
        if self.best_metric not in REPORTED:
            raise ValueError(f"recipe best_metric must be one of {list(REPORTED)}, got {self.best_metric!r}.")
        if self.best_tiebreak is not None and (self.best_tiebreak not in REPORTED
                                               or self.best_tiebreak == self.best_metric):
            raise ValueError(f"recipe best_tiebreak must be null or one of {list(REPORTED)} other than "
                             f"best_metric ({self.best_metric!r}), got {self.best_tiebreak!r}.")
        for m, ratio in self.best_constraints.items():
            if m not in REPORTED:
                raise ValueError(f"recipe best_constraints key {m!r} must be one of {list(REPORTED)}.")
            if isinstance(ratio, bool) or not isinstance(ratio, (int, float)) or not ratio > 0 \
                    or not math.isfinite(ratio):
                raise ValueError(f"recipe best_constraints[{m!r}] must be a ratio > 0 to the baseline's "
                                 f"value (e.g. 1.0), got {ratio!r}.")
        # The overrides must make a valid config (fails early with the config's own message).
        self.train_config()
        self.eval_config()
        self.baseline_policy(self.train_config())  # bad baseline kwargs fail here, not mid-run

    def safety_filter(self, config):
        """The recipe's CBF filter (:class:`baselines.SafetyFilter` acting on given actions) for ``config``, or None."""
        if self.safety is None:
            return None
        from baselines import SafetyFilter, ZeroPolicy

        return SafetyFilter(ZeroPolicy(config), config, **self.safety)

    def action_filter(self, config):
        """What the training env applies to every action for ``config``: the smoothing
        (:class:`baselines.CommandSmoothing`), then the safety filter; None without either."""
        safety = self.safety_filter(config)
        if not self.smoothing:
            return safety
        from baselines import CommandSmoothing, ZeroPolicy

        smooth = CommandSmoothing(ZeroPolicy(config), config, self.smoothing)
        return smooth if safety is None else FilterChain(smooth, safety)

    def baseline_policy(self, config):
        """The recipe's baseline (:class:`~baselines.PotentialFieldPolicy` with ``baseline``'s kwargs) for ``config``."""
        from baselines import PotentialFieldPolicy

        try:
            return PotentialFieldPolicy(config, **self.baseline)
        except (TypeError, ValueError) as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ValueError(f"recipe baseline {self.baseline!r} is not valid PotentialFieldPolicy keyword "
                             f"arguments: {first.removeprefix('PotentialFieldPolicy.__init__() ')}") from None

    # ----------------------------------------------------------- configs
    def policy_kwargs(self) -> dict:
        """The network's ``policy_kwargs`` as plain JSON (the sidecar's; :meth:`sb3_policy_kwargs` resolves them)."""
        pk = {"net_arch": list(self.net_arch), "log_std_init": float(self.log_std_init)}
        if self.extractor is not None:
            from formation_env.benchmark.extractors import extractor_kwargs

            pk["features_extractor_class"] = self.extractor
            pk["features_extractor_kwargs"] = extractor_kwargs(self.train_config(), self.extractor_hidden)
        return pk

    def sb3_policy_kwargs(self) -> dict:
        """:meth:`policy_kwargs` with the extractor's name resolved to its class (for SB3)."""
        pk = self.policy_kwargs()
        if "features_extractor_class" in pk:
            from formation_env.benchmark.extractors import extractor_class

            pk["features_extractor_class"] = extractor_class(pk["features_extractor_class"])
        return pk

    def train_config(self):
        from formation_env import make_config

        _register_named_terms(self.env_overrides)
        return make_config(self.variant, **self.env_overrides)

    def eval_config(self):
        from formation_env import make_config

        _register_named_terms(self.eval_overrides or {})
        return make_config(self.variant, **(self.eval_overrides or {}))

    def replace(self, **changes) -> Recipe:
        valid = [f.name for f in dataclasses.fields(self)]
        unknown = [k for k in changes if k not in valid]
        if unknown:
            raise ValueError(f"Unknown recipe key(s) {unknown}; valid keys are {valid}.")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["net_arch"] = list(self.net_arch)
        d["baseline"] = dict(self.baseline)
        for name in ("effort_cost", "command_change_cost"):
            if isinstance(getattr(self, name), tuple):
                d[name] = list(getattr(self, name))
        return d


def recipe_from_dict(data: dict) -> Recipe:
    if not isinstance(data, dict):
        raise ValueError(f"A recipe must be a mapping of keys to values, got {type(data).__name__}.")
    valid = [f.name for f in dataclasses.fields(Recipe)]
    unknown = [k for k in data if k not in valid]
    if unknown:
        raise ValueError(f"Unknown recipe key(s) {unknown}; valid keys are {valid}.")
    if "variant" not in data:
        raise ValueError("A recipe needs a 'variant' (e.g. variant: OrientedAggregation).")
    return Recipe(**data)


def load_recipe(path: str | Path) -> Recipe:
    """Read a YAML recipe (see the module table)."""
    import yaml

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"Recipe file {str(p)!r} does not exist; see training/configs/ for examples.")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ValueError(f"Recipe {str(p)!r} is not valid YAML{where}: {problem}.") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"Recipe {str(p)!r} is not a text file ({exc.reason}).") from None
    return recipe_from_dict(data or {})


def save_recipe(recipe: Recipe, path: str | Path) -> None:
    import yaml

    atomic_write_text(path, yaml.safe_dump(recipe.to_dict(), sort_keys=False))


def parse_override(text: str) -> tuple[str, object]:
    """``"key=value"`` (value parsed as YAML) → (key, value), for ``--set``."""
    import yaml

    if "=" not in text:
        raise ValueError(f"--set expects key=value (e.g. learning_rate=1e-4), got {text!r}.")
    key, value = text.split("=", 1)
    try:
        parsed = yaml.safe_load(value)
    except yaml.YAMLError as exc:
        raise ValueError(f"--set {key.strip()}: {value!r} is not a YAML value "
                         f"({getattr(exc, 'problem', None) or exc}).") from None
    if isinstance(parsed, str):  # YAML 1.1 reads "1e-4" (no dot) as a string; it is meant as a number
        try:
            parsed = float(parsed)
        except ValueError:
            pass
    return key.strip(), parsed
