"""Policy specs and their loading: how the benchmark turns ``--policy X`` into a policy.

:func:`load_policy(spec, config) <load_policy>` builds a policy with the
interface of :class:`baselines._base.BatchPolicy` (``reset(seed=None)``,
``act_batch(obs (B, N, D)) -> (B, N, 2)``) for one variant's config:

| spec | policy |
|---|---|
| ``"baseline"`` | :class:`baselines.PotentialFieldPolicy` (the paper's controller) |
| ``"zero"`` | :class:`baselines.ZeroPolicy` |
| ``"random"`` | :class:`baselines.RandomPolicy`, re-seeded from the episode's seed |
| ``"path/to/model.zip"`` | a saved stable-baselines3 model, shared by all robots (see below) |
| ``"rllib:<dir>"`` | an RLlib checkpoint (:mod:`formation_env.integrations.rllib_checkpoint`) |
| ``"benchmarl:<dir>"`` | a BenchMARL actor exported by ``--export <dir>`` (:mod:`formation_env.integrations.benchmarl_actor`; weights only, scored at the settings it records) |
| ``"zoo:<Variant>/<entry>/<seed>"`` | a model of the shipped zoo (:mod:`formation_env.zoo`); the benchmark expands ``zoo:<Variant>/<entry>`` into every seed |
| ``"package.module:callable"`` | ``callable(config)`` → an object with ``reset`` and ``act_batch`` |
| a name added with :func:`register_policy` | ``factory(config)`` |
| (Python API) an object with ``act_batch`` | itself |
| (Python API) a callable | ``callable(config)`` |

**Stable-baselines3 models** are shared policies acting per robot: the
model's observation space must be ``Box`` of shape ``(D,)``, one robot's
observation of the variant, and its action space ``Box`` of shape ``(2,)``;
the ``(B, N, D)`` observations are flattened to ``(B·N, D)``, passed to
``predict(deterministic=True)`` and reshaped back. A model whose spaces do
not match the variant raises ``ValueError`` naming the mismatch. Loading is
safe by default (weights only, nothing unpickled; ``trust_pickle=True`` for
SB3's full load) and the optional ``<model>.json`` sidecar (residual mode,
the network's ``policy_kwargs``) is described in :mod:`.sb3`.

**``module:callable`` runs code**: it imports that module and calls the
callable, like any Python import; use it only for code you trust.
"""

from __future__ import annotations

import importlib
import os
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..core import FormationConfig, relabel_policy, reset_policy
from .sb3 import SB3Policy, load_sb3_model

BUILTIN = ("baseline", "zero", "random")
_REGISTRY: dict[str, Callable] = {}
# ``"<prefix>:<rest>"`` specs of plug-ins (imported by name, on use): a module with
# ``load(rest, config)`` → policy and, for model files, ``model_path(rest)``, ``expand(spec)`` (one
# spec → the specs of its rows), ``label(spec)`` and ``settings(rest)`` (the settings it records, when
# they are not in an SB3 sidecar next to ``model_path``).
PREFIX_MODULES = {"rllib": "formation_env.integrations.rllib_checkpoint", "zoo": "formation_env.zoo",
                  "benchmarl": "formation_env.integrations.benchmarl_actor"}


def _plugin(spec):
    """The plug-in module of a ``"<prefix>:<rest>"`` spec, or None."""
    if not isinstance(spec, str) or ":" not in spec:
        return None
    prefix = spec.partition(":")[0]
    return importlib.import_module(PREFIX_MODULES[prefix]) if prefix in PREFIX_MODULES else None


def expand_spec(spec) -> list:
    """The specs a spec stands for: a plug-in's ``expand`` (``zoo:<Variant>/<entry>`` → its seeds), else [spec]."""
    mod = _plugin(spec)
    return list(mod.expand(spec)) if mod is not None and hasattr(mod, "expand") else [spec]


def register_policy(name: str, factory: Callable) -> None:
    """Make ``name`` a policy spec: ``factory(config)`` returns the policy (for plug-ins)."""
    if not isinstance(name, str) or not name or ":" in name or name in BUILTIN:
        raise ValueError(f"Policy name {name!r} must be a non-empty string without ':' "
                         f"and not one of {BUILTIN}.")
    if not callable(factory):
        raise ValueError(f"factory for {name!r} must be callable, got {type(factory).__name__}.")
    _REGISTRY[name] = factory


def policy_label(spec) -> str:
    """A short name for tables and file names: the spec, the model file's stem, or the class name.

    Only letters, digits and ``. _ : + # = -`` are kept (others become ``_``) and
    leading dots and underscores are dropped, so a label never names a path outside the output folder.
    """
    mod = _plugin(spec)
    if mod is not None and hasattr(mod, "label"):
        label = mod.label(spec)
    elif isinstance(spec, str):
        label = Path(spec).stem if spec.endswith(".zip") or "/" in spec or os.sep in spec else spec
    else:
        label = getattr(spec, "name", None) or getattr(spec, "__name__", None) or type(spec).__name__
    label = re.sub(r"[^A-Za-z0-9._:+#=-]", "_", str(label)).lstrip("._")
    return label or "policy"


def load_policy(spec, config: FormationConfig, seed: int | None = None, trust_pickle: bool = False):
    """The policy of ``spec`` (see the module table) for ``config``.

    ``seed`` seeds a stochastic policy (``"random"``); others ignore it.
    ``trust_pickle`` lets a ``.zip`` model be loaded by SB3's full (pickle) load.
    Raises ``ValueError`` for an unknown spec, a missing file, an import
    error or a model whose spaces do not match the variant.
    """
    if not isinstance(config, FormationConfig):
        raise ValueError(f"config must be a FormationConfig, got {type(config).__name__}.")
    if not isinstance(spec, str):
        if hasattr(spec, "act_batch"):
            return spec
        if callable(spec):
            return _check_policy(spec(config), getattr(spec, "__name__", "callable"))
        raise ValueError(
            f"A policy must be a spec string or an object with act_batch(obs), got {type(spec).__name__}."
        )
    from baselines import PotentialFieldPolicy, RandomPolicy, ZeroPolicy

    if spec == "baseline":
        return PotentialFieldPolicy(config)
    if spec == "zero":
        return ZeroPolicy(config)
    if spec == "random":
        return RandomPolicy(config, seed=seed)
    if spec in _REGISTRY:
        return _check_policy(_REGISTRY[spec](config), spec)
    if spec.endswith(".zip") or os.path.isfile(spec):
        return load_sb3_policy(spec, config, trust_pickle=trust_pickle)
    mod = _plugin(spec)
    if mod is not None:
        return _check_policy(mod.load(spec.partition(":")[2], config), spec)
    if ":" in spec:
        return _load_callable(spec, config)
    raise ValueError(
        f"Unknown policy {spec!r}; use one of {list(BUILTIN) + sorted(_REGISTRY)}, the path of a "
        "saved stable-baselines3 model (.zip) or 'package.module:callable'."
    )


def model_file(spec) -> Path | None:
    """The model zip a spec names (a ``.zip`` path, or a ``zoo:`` entry), None for other specs."""
    if not isinstance(spec, str):
        return None
    mod = _plugin(spec)
    if mod is not None:
        return mod.model_path(spec.partition(":")[2]) if hasattr(mod, "model_path") else None
    if spec.endswith(".zip") or (os.path.isfile(spec) and spec not in BUILTIN and spec not in _REGISTRY):
        return Path(spec)
    return None


def recorded_settings(spec) -> dict | None:
    """The env settings a model records (its sidecar's ``settings``); None for a policy without.

    A Python policy object can carry them as a ``settings`` dict attribute; a plug-in, by its
    ``settings(rest)``.
    """
    mod = _plugin(spec)
    if mod is not None and hasattr(mod, "settings"):
        return mod.settings(spec.partition(":")[2])
    path = model_file(spec)
    if path is not None:
        if not path.is_file():
            return None  # load_policy names the missing file
        from .sb3 import read_sidecar

        return read_sidecar(path).get("settings")
    st = getattr(spec, "settings", None) if not isinstance(spec, str) else None
    return st if isinstance(st, dict) else None


def _check_policy(policy, spec: str):
    if not hasattr(policy, "act_batch"):
        raise ValueError(
            f"Policy {spec!r} returned {type(policy).__name__}, which has no act_batch(obs) method; "
            "return an object with reset() and act_batch(obs (B, N, D)) -> (B, N, 2)."
        )
    return policy


def _load_callable(spec: str, config: FormationConfig):
    module_name, _, attr = spec.partition(":")
    if not module_name.strip() or not attr.strip():
        raise ValueError(f"Policy {spec!r} must be 'package.module:callable' (both parts non-empty).")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"Policy {spec!r}: cannot import module {module_name!r} ({exc}).") from exc
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"Policy {spec!r}: module {module_name!r} has no attribute {attr!r}.")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ValueError(f"Policy {spec!r}: {attr!r} is not callable.")
    try:
        made = obj(config)
    except TypeError as exc:  # not a factory of one config argument (e.g. os:getcwd)
        raise ValueError(f"Policy {spec!r}: calling {attr}(config) failed ({exc}); a policy spec names "
                         "a class or factory that takes the env's FormationConfig.") from None
    return _check_policy(made, spec)



# ----------------------------------------------------------------- SB3
class ResidualPolicy:
    """``clip(base(obs) + scale · residual(obs), -1, 1)``: a learned correction of the baseline."""

    def __init__(self, residual, base, scale: float = 1.0, name: str = "residual"):
        if isinstance(scale, bool) or not isinstance(scale, (int, float, np.number)) or not np.isfinite(scale):
            raise ValueError(f"residual_scale must be a finite number, got {scale!r}.")
        self.residual, self.base, self.scale, self.name = residual, base, float(scale), name
        # Rows are separate episodes (formation_env.benchmark.batch) when both parts act per row.
        self.batch_rows = bool(getattr(base, "batch_rows", False) and getattr(residual, "batch_rows", False))

    def reset(self, seed: int | None = None) -> None:
        reset_policy(self.base, seed)
        reset_policy(self.residual, seed)

    def relabel(self, order) -> None:
        relabel_policy(self.base, order)
        relabel_policy(self.residual, order)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        a = self.base.act_batch(obs) + self.scale * self.residual.act_batch(obs)
        return np.clip(a, -1.0, 1.0).astype(np.float32)


def load_sb3_policy(path: str | Path, config: FormationConfig, trust_pickle: bool = False):
    """A saved SB3 model (plus its optional sidecar, see :mod:`.sb3`) as a policy.

    Safe by default: only the weights are read (no unpickling); ``trust_pickle``
    uses SB3's full load, which runs the pickles in the file.
    """
    model, side = load_sb3_model(path, config, trust_pickle=trust_pickle)
    name = Path(path).stem
    base = None
    if side.get("residual", False):
        from baselines import PotentialFieldPolicy

        try:
            base = PotentialFieldPolicy(config, **dict(side.get("baseline") or {}))
        except TypeError as exc:
            raise ValueError(f"Sidecar of {path}: bad 'baseline' arguments ({exc}).") from exc
    safety = None
    if side.get("safety") is not None:
        from ..core.safety import parse_params

        safety = parse_params(dict(side["safety"]))
    return acting_policy(SB3Policy(model, config, name), config, base, float(side.get("residual_scale", 1.0)),
                         float(side.get("smoothing", 0.0)), safety, name)


def acting_policy(learned, config: FormationConfig, base=None, residual_scale: float = 1.0,
                  smoothing: float = 0.0, safety: dict | None = None, name: str = "residual"):
    """A learned policy as it was trained to act, in the order the training env applies the parts:
    added to ``base`` (a residual, × ``residual_scale``), then low-passed against the applied
    commands (``smoothing`` α > 0, :class:`baselines.CommandSmoothing`), then through the CBF
    safety filter (``safety``: :class:`baselines.SafetyFilter`'s parameters). The benchmark's
    loader and the training evaluations both build it here."""
    policy = learned
    if base is not None:
        policy = ResidualPolicy(policy, base, residual_scale, name)
    if smoothing:
        from baselines import CommandSmoothing

        policy = CommandSmoothing(policy, config, smoothing)
    if safety is not None:
        from baselines import SafetyFilter

        policy = SafetyFilter(policy, config, **safety)
    return policy
