"""Optional numba acceleration of the world's per-step maths.

The pure-numpy code in :mod:`formation_env.core.world` is the reference.
When numba (the ``fast`` extra: ``pip install 'formation-env[fast]'``) is
importable, :class:`~formation_env.core.FormationWorld` runs compiled kernels
instead (the whole step in one call; see the world's step plan) that compute
the same quantities in the same order, so results are bit-identical to the
numpy path (the tests in ``tests/core/test_accel.py`` step every variant on
both paths and compare them with exact equality).

| how to choose | effect |
|---|---|
| default | numba if it imports, else numpy |
| ``FORMATION_ENV_NUMBA=0`` (environment, read at import) | numpy |
| :func:`use_numba(False)` / ``use_numba(True)`` | switch at run time (True raises if numba is missing) |
| :func:`numba_enabled` | which path is in use now |

The kernels are compiled on first use and cached on disk (``cache=True``),
so only the first run after an install pays the compile time (~10-20 s).
Random numbers (actuator and sensor noise) are drawn on numpy, in the
reference's order, and handed to the kernels, so the generator's draws are the
same on both paths.
"""

from __future__ import annotations

import importlib.util
import os

_ENV_VAR = "FORMATION_ENV_NUMBA"


def numba_available() -> bool:
    """Whether numba can be imported (without importing it)."""
    return importlib.util.find_spec("numba") is not None


def _from_env() -> bool:
    value = os.environ.get(_ENV_VAR, "").strip().lower()
    if value in ("0", "false", "no", "off"):
        return False
    return numba_available()


_enabled = _from_env()
_kernels = None


def numba_enabled() -> bool:
    """Whether the world uses the numba kernels now."""
    return _enabled


def use_numba(enabled: bool) -> bool:
    """Switch the numba kernels on or off for every world; returns the previous setting.

    ``use_numba(True)`` raises ``ValueError`` when numba is not installed.
    """
    global _enabled
    if not isinstance(enabled, bool):
        raise ValueError(f"use_numba takes True or False, got {enabled!r}.")
    if enabled and not numba_available():
        raise ValueError(
            "numba is not installed; install the fast extra (pip install 'formation-env[fast]') "
            "or keep the numpy path (use_numba(False))."
        )
    previous, _enabled = _enabled, enabled
    return previous


def kernels():
    """The compiled kernels module (imports numba on first call)."""
    global _kernels
    if _kernels is None:
        from . import _numba_kernels
        from .kernel_layout import check_compiled

        check_compiled(_numba_kernels)  # a disk cache of another layout is compiled again
        _kernels = _numba_kernels
    return _kernels
