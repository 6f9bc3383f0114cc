"""The policy interface shared by scripted and learned policies."""

from __future__ import annotations

import numpy as np

from formation_env.core import relabel_policy, reset_policy  # noqa: F401  (re-exported)


class BatchPolicy:
    """Base class: implement ``act_batch``; ``act`` adapts PettingZoo dicts.

    ``config`` (a :class:`~formation_env.core.FormationConfig`, an env, or
    None) tells the policy which task it acts in.
    """

    #: True when row b's actions depend only on row b's observations and on the policy's state
    #: for row b (no shared random draws), so the benchmark may run episodes as the rows of one
    #: batch (:mod:`formation_env.benchmark.batch`); otherwise it runs one copy per row.
    batch_rows = False

    def __init__(self, config=None):
        self.config = _as_config(config)

    def reset(self, seed: int | None = None) -> None:
        """Forget internal state before a new episode."""

    def relabel(self, order: np.ndarray) -> None:
        """The slots of an unlabelled formation were re-assigned (``reassign_every``): in row b
        slot i now holds the robot that held slot ``order[b, i]`` (``order`` (B, N) int, the
        identity in rows that kept their slots). Move any per-robot state along; the default
        keeps none."""

    def act_batch(self, obs: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def act(self, observations: dict) -> dict:
        """PettingZoo form: {agent: obs (D,)} → {agent: action (2,)}.

        Agents must be named ``robot_<i>``; the policy sees all N of them.
        """
        if not observations:
            return {}
        names = sorted(observations, key=lambda a: int(a.rsplit("_", 1)[1]))
        obs = np.stack([np.asarray(observations[a]) for a in names])[None]
        act = self.act_batch(obs)[0]
        return {a: act[i] for i, a in enumerate(names)}

    __call__ = act


def wrapper_config(policy, config, wrapper: str):
    """The config a policy wrapper (``wrapper``: its class name) acts in: ``config``, else the
    wrapped policy's; ValueError when there is none or ``policy`` has no ``act_batch``."""
    cfg = _as_config(config if config is not None else getattr(policy, "config", None))
    if cfg is None:
        raise ValueError(f"{wrapper} needs the variant's config (config=...) to read the observations.")
    if not hasattr(policy, "act_batch"):
        raise ValueError(f"{wrapper} wraps a policy with act_batch, got {type(policy).__name__}.")
    return cfg


def _as_config(config):
    if config is None:
        return None
    from formation_env.core import FormationConfig

    if isinstance(config, FormationConfig):
        return config
    for attr in ("config", "unwrapped"):
        inner = getattr(config, attr, None)
        if isinstance(inner, FormationConfig):
            return inner
        if inner is not None and isinstance(getattr(inner, "config", None), FormationConfig):
            return inner.config
    raise ValueError(
        f"Expected a FormationConfig or a formation env, got {type(config).__name__}."
    )
