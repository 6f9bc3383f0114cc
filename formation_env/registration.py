"""Every variant registered as ``formation/<Name>-v0`` in Gymnasium's and PettingZoo's registries.

| registry | make | gives |
|---|---|---|
| Gymnasium | ``gymnasium.make(id)`` | :class:`~formation_env.envs.FormationGymEnv` (joint obs/action) |
| Gymnasium | ``gymnasium.make_vec(id, num_envs=B)`` | :class:`~formation_env.vector.FormationGymVectorEnv`: B copies of ``make(id)``, in every mode (``per_robot=True``: one sub-env per robot) |
| PettingZoo ≥ 1.27 | ``pettingzoo.make("parallel", id)`` | :class:`~formation_env.envs.FormationParallelEnv` |
| PettingZoo ≥ 1.27 | ``pettingzoo.make("aec", id)`` | the AEC view (:mod:`formation_env.formation_v0`) |

PettingZoo < 1.27 has no registry (no ``pettingzoo.register``): there the
ids are registered in Gymnasium only and the PettingZoo envs come from the
module convention, ``formation_env.formation_v0.parallel_env(variant=...)``.

:func:`register_variant` adds a user's own variant to all of them.
"""

from __future__ import annotations

import re
from collections.abc import Callable

from .variants import NAMESPACE, VARIANTS, VERSION, env_id, make_config, variant_name

ENV_IDS = [env_id(name) for name in VARIANTS]
"""Every registered id, in registration order (grows with :func:`register_variant`)."""

_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
RESERVED = ("paper", "all")  # the benchmark's selections of variants


def make_parallel(variant: str, render_mode: str | None = None, **overrides):
    """The PettingZoo ParallelEnv of a variant."""
    from .formation_v0 import parallel_env

    return parallel_env(variant, render_mode=render_mode, **overrides)


def make_aec(variant: str, render_mode: str | None = None, **overrides):
    """The PettingZoo AEC env of a variant (the ParallelEnv through ``parallel_to_aec``)."""
    from .formation_v0 import env

    return env(variant=variant, render_mode=render_mode, **overrides)


def make_gym(variant: str, render_mode: str | None = None, **overrides):
    """The centralised Gymnasium Env of a variant."""
    from .envs import FormationGymEnv

    return FormationGymEnv(make_config(variant, **overrides), render_mode=render_mode)


def make_gym_vector(variant: str, num_envs: int = 1, max_episode_steps: int | None = None,
                    per_robot: bool = False, **kwargs):
    """Gymnasium's ``vector_entry_point``: a :class:`FormationGymVectorEnv` of ``num_envs`` worlds.

    As Gymnasium's contract asks, its ``num_envs`` sub-envs are copies of what
    ``gymnasium.make(id)`` gives: the joint observation (N·D,), the joint action
    (2N,), the team reward, and terminations of shape (num_envs,), whatever the
    vectorization mode. ``per_robot=True`` gives the training layout instead:
    ``num_envs × N`` sub-envs, one per robot (rows as in
    :class:`~formation_env.vector.FormationVecEnv`). ``max_episode_steps``
    (which ``make_vec`` may pass) sets ``max_cycles``; ``seed``,
    ``base_policy``, ``autoreset_mode`` and ``render_mode`` go to the vector
    env, every other keyword overrides a config field.
    """
    from .vector import FormationGymVectorEnv

    if max_episode_steps is not None:
        kwargs["max_cycles"] = max_episode_steps
    return FormationGymVectorEnv(variant_name(variant), n_envs=num_envs, per_robot=per_robot,
                                 **kwargs)


def pettingzoo_has_registry() -> bool:
    """True when the installed PettingZoo has ``register``/``make`` (1.27 and later)."""
    import pettingzoo

    return all(hasattr(pettingzoo, a) for a in ("register", "parallel_registry", "aec_registry"))


def _register(name: str, replace: bool = False) -> None:
    """Register ``name`` under its id in every registry the installed libraries have."""
    import gymnasium

    eid = env_id(name)
    kwargs = {"variant": name}
    if replace:
        gymnasium.registry.pop(eid, None)
    if eid not in gymnasium.registry:
        gymnasium.register(eid, entry_point=make_gym, vector_entry_point=make_gym_vector,
                           kwargs=kwargs)
    if pettingzoo_has_registry():
        import pettingzoo

        for kind, registry, entry in (("parallel", pettingzoo.parallel_registry, make_parallel),
                                      ("aec", pettingzoo.aec_registry, make_aec)):
            if replace:
                registry.pop(eid, None)
            if eid not in registry:
                pettingzoo.register(kind, eid, entry_point=entry, kwargs=kwargs)
    if eid not in ENV_IDS:
        ENV_IDS.append(eid)


def register_all() -> None:
    """Register every variant in :data:`VARIANTS` (idempotent; ``import formation_env`` calls it)."""
    for name in VARIANTS:
        _register(name)


def register_variant(name: str, config_factory: Callable, *, replace: bool = False) -> str:
    """Add a variant of your own; returns its id ``formation/<name>-v0``.

    ``config_factory(**overrides)`` must return a
    :class:`~formation_env.core.FormationConfig` named ``name`` in which the
    overrides win, e.g. ``lambda **kw: make_config("Tracking", **{"max_cycles":
    3000, **kw}).replace(name="LongTracking")``; it is called here, with no
    arguments and with one override, to check that. ``paper`` and ``all`` are
    the benchmark's selections, not names. The variant is then
    in :data:`VARIANTS` (so the benchmark and the training recipes know it)
    and its id in Gymnasium's registry (``make`` and ``make_vec``) and, with
    PettingZoo ≥ 1.27, in PettingZoo's parallel and AEC registries;
    ``formation_v0.parallel_env(variant=name)`` works on every version.
    Registering the same factory again does nothing; another factory under a
    taken name raises ``ValueError`` unless ``replace=True``.
    """
    from .core import FormationConfig

    if isinstance(name, str) and name.lower() in RESERVED:
        raise ValueError(f"{name!r} selects variants in the benchmark (--variants {name.lower()}); choose "
                         "another name.")
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ValueError(
            f"Variant name must be letters, digits and '_' starting with a letter (it becomes the id "
            f"'{NAMESPACE}/<name>-v{VERSION}'), got {name!r}."
        )
    if not callable(config_factory):
        raise ValueError(
            f"config_factory must be a callable returning a FormationConfig, got {config_factory!r}."
        )
    known = VARIANTS.get(name)
    if known is not None and not replace:
        if known is config_factory:
            return env_id(name)
        raise ValueError(
            f"Variant {name!r} is already registered; choose another name or pass replace=True."
        )
    cfg = config_factory()
    if not isinstance(cfg, FormationConfig):
        raise ValueError(
            f"config_factory() must return a FormationConfig, got {type(cfg).__name__}."
        )
    if cfg.name != name:
        raise ValueError(f"config_factory() returned a config named {cfg.name!r}, not {name!r}; end it with "
                         f".replace(name={name!r}).")
    probe = cfg.max_cycles + 1
    try:
        changed = config_factory(max_cycles=probe)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"config_factory(max_cycles={probe}) failed ({exc}); the factory must take "
                         "**overrides and let them win, e.g. lambda **kw: make_config('Tracking', "
                         "**{'max_cycles': 3000, **kw}).replace(name=...).") from None
    if not isinstance(changed, FormationConfig) or changed.max_cycles != probe:
        raise ValueError(f"config_factory(max_cycles={probe}) did not apply the override; pass **overrides "
                         "through to make_config or .replace(**overrides).")
    VARIANTS[name] = config_factory
    _register(name, replace=known is not None)
    return env_id(name)
