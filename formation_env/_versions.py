"""The versions of the packages that made a result, saved next to configs and results."""

from __future__ import annotations

import platform
from importlib import metadata

_PACKAGES = ("formation-env", "numpy", "scipy", "gymnasium", "pettingzoo", "matplotlib", "numba",
             "torch", "stable-baselines3", "supersuit")


def package_versions() -> dict[str, str]:
    """``{"python": ..., "numpy": ..., ...}`` for the packages installed now (missing ones left out)."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out
