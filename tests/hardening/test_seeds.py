"""Seeds: every entry point takes None or an integer >= 0 (numpy integers too) and names
``seed`` when it refuses one; a reset that raises leaves the generator as it was."""

from __future__ import annotations

import numpy as np
import pytest

from formation_env.core import FormationWorld
from formation_env.envs import FormationGymEnv, FormationParallelEnv
from formation_env.registration import make_config
from formation_env.vector import FormationGymVectorEnv, FormationVecEnv

BAD = [-1, 1.0, "5", True, np.float64(2.0)]
CFG = make_config("Tracking", max_cycles=20)


def _resets():
    par, gym, gvec = FormationParallelEnv(CFG), FormationGymEnv(CFG), FormationGymVectorEnv(CFG, 2)
    return {"ParallelEnv": lambda s, **kw: par.reset(seed=s, **kw),
            "GymEnv": lambda s, **kw: gym.reset(seed=s, **kw),
            "GymVectorEnv": lambda s, **kw: gvec.reset(seed=s, **kw),
            "FormationWorld": lambda s, **kw: FormationWorld(CFG, 1).reset(seed=s, **kw)}


@pytest.mark.parametrize("entry", list(_resets()))
@pytest.mark.parametrize("seed", BAD, ids=repr)
def test_a_bad_seed_is_refused_naming_seed(entry, seed):
    with pytest.raises(ValueError, match=r"seed must be None or an integer >= 0"):
        _resets()[entry](seed)


@pytest.mark.parametrize("entry", list(_resets()))
def test_numpy_integers_are_seeds_everywhere(entry):
    _resets()[entry](np.int64(5))
    _resets()[entry](np.uint32(5))


def test_the_vecenv_refuses_a_negative_seed_when_it_is_given():
    venv = FormationVecEnv(CFG, 2)
    with pytest.raises(ValueError, match="seed must be None or an integer >= 0"):
        venv.seed(-1)
    venv.reset()  # still usable


def test_the_world_constructor_refuses_a_bad_seed():
    with pytest.raises(ValueError, match="seed must be None"):
        FormationWorld(CFG, 1, seed=-3)


@pytest.mark.parametrize("make", [lambda: FormationParallelEnv(CFG), lambda: FormationGymEnv(CFG)],
                         ids=["ParallelEnv", "GymEnv"])
def test_a_reset_that_raises_does_not_reseed(make):
    env = make()
    env.reset(seed=1)
    world = env.world
    state = world.rng.bit_generator.state
    with pytest.raises(ValueError):
        env.reset(seed=5, options={"initial_poses": np.zeros((2, 3))})
    assert world.rng.bit_generator.state == state
    # and the next unseeded reset continues the old generator, as if nothing happened
    twin = make()
    twin.reset(seed=1)
    a, _ = env.reset()
    b, _ = twin.reset()
    first = next(iter(a)) if isinstance(a, dict) else None
    if first is None:
        np.testing.assert_array_equal(a, b)
    else:
        np.testing.assert_array_equal(a[first], b[first])


def test_a_sweep_of_billions_of_seeds_is_refused_at_once():
    from training.sweep import parse_seeds

    with pytest.raises(ValueError, match="more than 10000 runs"):
        parse_seeds("0-99999")
    with pytest.raises(ValueError, match="past the largest seed"):
        parse_seeds("0-99999999999")
    assert parse_seeds("0-2,9,1") == [0, 1, 2, 9]
