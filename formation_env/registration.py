"""Every variant registered under ``formation/<Name>-v0`` in PettingZoo's and Gymnasium's registries."""

from __future__ import annotations

from .variants import VARIANTS, VERSION

NAMESPACE = "formation"
ENV_IDS = [f"{NAMESPACE}/{name}-v{VERSION}" for name in VARIANTS]


def variant_name(env_id_or_name: str) -> str:
    """``"formation/Tracking-v0"`` or ``"Tracking"`` → ``"Tracking"`` (ValueError if unknown)."""
    name = env_id_or_name
    if name.startswith(NAMESPACE + "/"):
        name = name[len(NAMESPACE) + 1 :]
    if name.endswith(f"-v{VERSION}"):
        name = name[: -len(f"-v{VERSION}")]
    if name not in VARIANTS:
        raise ValueError(f"Unknown variant {env_id_or_name!r}; registered ids are {ENV_IDS}.")
    return name


def make_config(variant: str, **overrides):
    """The frozen config of a variant (name or id), with validated overrides."""
    return VARIANTS[variant_name(variant)](**overrides)


def make_parallel(variant: str, render_mode: str | None = None, **overrides):
    """The PettingZoo ParallelEnv of a variant."""
    from .envs import FormationParallelEnv

    return FormationParallelEnv(make_config(variant, **overrides), render_mode=render_mode)


def make_gym(variant: str, render_mode: str | None = None, **overrides):
    """The centralised Gymnasium Env of a variant."""
    from .envs import FormationGymEnv

    return FormationGymEnv(make_config(variant, **overrides), render_mode=render_mode)


def register_all() -> None:
    import gymnasium
    import pettingzoo

    for name in VARIANTS:
        env_id = f"{NAMESPACE}/{name}-v{VERSION}"
        if env_id not in pettingzoo.parallel_registry:
            pettingzoo.register("parallel", env_id, entry_point=make_parallel, kwargs={"variant": name})
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point=make_gym, kwargs={"variant": name})
