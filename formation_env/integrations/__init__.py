"""Adapters to the MARL libraries and to Ray (optional extras; nothing here is imported by default).

| module | library (extra) | what it gives |
|---|---|---|
| :mod:`.rllib` | ``ray[rllib]`` (``formation-env[rllib]``) | env creators under every id, shared / per-role PPO configs, checkpoints as benchmark policies |
| :mod:`.ray_hook` | ``ray`` | every Ray worker of a job whose driver imported ``formation_env`` imports it too |
| :mod:`.torchrl_env` | ``torchrl`` | ``FormationTorchEnv``: B worlds as one batched TorchRL ``EnvBase`` (agent group ``robot``, the global state) |
| :mod:`.benchmarl` | ``benchmarl`` | a BenchMARL ``Task`` for the registered variants (on the batched env), MAPPO / IPPO runs, the actor's export |
| :mod:`.benchmarl_actor` | ``torch`` only | an exported BenchMARL actor as a benchmark policy (``benchmarl:<dir>``) |

Each module imports its library on first use and raises ``ImportError`` naming the extra to
install when it is missing (:func:`require`).
"""

from __future__ import annotations

import importlib


def require(module: str, extra: str):
    """``import module`` or an ``ImportError`` saying ``pip install 'formation-env[extra]'``."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ImportError(
            f"{module} is not installed; install the optional extra: pip install 'formation-env[{extra}]'."
        ) from exc
