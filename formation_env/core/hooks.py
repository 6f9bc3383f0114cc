"""The optional methods of a policy, called where a policy may or may not have them.

| function | calls |
|---|---|
| :func:`reset_policy` | ``policy.reset(seed=seed)``, or ``policy.reset()`` for a reset without a seed argument; nothing without ``reset`` |
| :func:`relabel_policy` | ``policy.relabel(order)`` after an unlabelled formation's slots were re-assigned; nothing without ``relabel`` |

The baselines, the vector envs and the benchmark all call a policy's hooks
through these two, so a policy written against one of them works in all.
"""

from __future__ import annotations

import inspect

import numpy as np


def reset_policy(policy, seed: int | None) -> None:
    """``policy.reset(seed=seed)``, or ``policy.reset()`` for a reset without a seed argument (by
    its signature: a ``TypeError`` raised inside a seeded reset is not taken for a missing
    argument); nothing for a policy without ``reset``."""
    reset = getattr(policy, "reset", None)
    if reset is None:
        return
    try:
        params = inspect.signature(reset).parameters
    except (TypeError, ValueError):  # builtins without a signature
        params = {}
    if "seed" in params or any(p.kind == p.VAR_KEYWORD for p in params.values()):
        reset(seed=seed)
    else:
        reset()


def relabel_policy(policy, order: np.ndarray) -> None:
    """``policy.relabel(order)`` (``baselines.BatchPolicy.relabel``: in row b slot i now holds the
    robot that held slot ``order[b, i]``) for a policy that has it."""
    relabel = getattr(policy, "relabel", None)
    if relabel is not None:
        relabel(order)
