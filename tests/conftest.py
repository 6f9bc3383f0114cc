import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OMP_NUM_THREADS", "1")

try:  # two torch threads make SB3 25-50x slower on 2 cores
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover - the train extra is optional
    pass


# Variants of hundreds of robots: the tests that run every variant run these only with
# `-m slow` (tests/core/test_formations.py and tests/core/test_metrics.py cover their graph mode
# in a few seconds).
LARGE_VARIANTS = ("LargeSwarm", "HugeSwarm", "UnlabelledLargeSwarm", "UnlabelledHugeSwarm")


def every_variant() -> list:
    """``sorted(VARIANTS)`` as pytest params, the large swarms marked slow."""
    import pytest

    from formation_env.variants import VARIANTS

    return [pytest.param(v, marks=pytest.mark.slow) if v in LARGE_VARIANTS else v
            for v in sorted(VARIANTS)]


def every_env_id() -> list:
    """The registered ids as pytest params, the large swarms marked slow (PettingZoo's api
    tests loop over every agent: about a minute for N = 1000)."""
    import pytest

    from formation_env import ENV_IDS
    from formation_env.variants import env_id

    large = {env_id(v) for v in LARGE_VARIANTS}
    return [pytest.param(e, marks=pytest.mark.slow) if e in large else e for e in ENV_IDS]


@pytest.fixture
def restore_switch():
    """Leaves the core's numpy / numba switch as the test found it."""
    from formation_env.core import accel

    before = accel.numba_enabled()
    yield
    accel.use_numba(before)


@pytest.fixture(autouse=True, scope="module")
def _restore_reward_terms():
    """A test module that registers reward terms (e.g. a recipe weighing the clearance terms)
    leaves the table as it found it, so later modules on the same worker see the built-in one."""
    from formation_env.core import rewards

    before = list(rewards.REWARD_TERMS)
    yield
    rewards.REWARD_TERMS[:] = before
