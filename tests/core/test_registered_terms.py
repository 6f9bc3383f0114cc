"""A registered reward term is user code: checked names, checked values, read-only inputs,
and a step it breaks leaves the world as it was; terms can be removed again."""

import numpy as np
import pytest

from formation_env.core import (
    FormationWorld,
    RewardTerm,
    accel,
    register_reward_term,
    unregister_reward_term,
)
from formation_env.registration import make_config


@pytest.fixture(params=[False, True], ids=["numpy", "numba"])
def path(request, restore_switch):
    if request.param and not accel.numba_available():
        pytest.skip("numba is not installed")
    accel.use_numba(request.param)
    return request.param


def _term(name, compute):
    register_reward_term(RewardTerm(name, "test", "1", "all", 1.0, compute))
    return name


@pytest.fixture
def cleanup():
    names = []
    yield names
    for n in names:
        try:
            unregister_reward_term(n)
        except ValueError:
            pass


@pytest.mark.parametrize("name", ["replace", "_speed", "__init__"])
def test_names_that_clash_with_the_weights_object_are_refused(name):
    with pytest.raises(ValueError, match="cannot be named"):
        register_reward_term(RewardTerm(name, "x", "1", "all", 1.0, lambda ctx: 0))


def test_unregister_removes_a_term_and_refuses_built_ins(cleanup):
    cleanup.append(_term("bonus", lambda ctx: np.zeros(ctx.pose.shape[:2])))
    assert "bonus" in FormationWorld(make_config("Tracking"), 1).plan.names
    unregister_reward_term("bonus")
    assert "bonus" not in FormationWorld(make_config("Tracking"), 1).plan.names
    with pytest.raises(ValueError, match="built-in"):
        unregister_reward_term("collision")
    with pytest.raises(ValueError, match="No registered reward term"):
        unregister_reward_term("bonus")


BAD_TERMS = {
    "nan": (lambda ctx: np.full(ctx.pose.shape[:2], np.nan), "NaN or infinite"),
    "per_robot_only": (lambda ctx: np.zeros(ctx.pose.shape[1]), r"shape \(6,\).*\(B, N\) = \(2, 6\)"),
    "writes_state": (lambda ctx: ctx.pose.__setitem__((Ellipsis, 0), 99.0), "read-only"),
    "raises": (lambda ctx: 1 / 0, "division by zero"),
}


@pytest.mark.parametrize("case", list(BAD_TERMS))
def test_a_bad_term_raises_naming_it_and_the_world_is_as_before(case, path, cleanup):
    bad, match = BAD_TERMS[case]

    def compute(ctx):  # well-behaved on the first step, broken on the second
        return bad(ctx) if ctx.action.max() > 0.4 else np.zeros(ctx.pose.shape[:2])

    cleanup.append(_term(f"bad_{case}", compute))
    world = FormationWorld(make_config("NoisyTracking"), 2, seed=0)  # it draws noise each step
    world.reset()
    world.step(np.zeros((2, 6, 2)))
    before = (world.pose.copy(), world.command.copy(), world.steps.copy(), world.cycles.copy(),
              world.rng.bit_generator.state)
    with pytest.raises((ValueError, ZeroDivisionError), match=match):
        world.step(np.full((2, 6, 2), 0.5))
    assert np.array_equal(world.pose, before[0]) and np.array_equal(world.command, before[1])
    assert np.array_equal(world.steps, before[2]) and np.array_equal(world.cycles, before[3])
    assert world.rng.bit_generator.state == before[4]
    # and it goes on as a world that never saw the refused step
    twin = FormationWorld(make_config("NoisyTracking"), 2, seed=0)
    twin.reset()
    twin.step(np.zeros((2, 6, 2)))
    world.step(np.zeros((2, 6, 2)))
    twin.step(np.zeros((2, 6, 2)))
    np.testing.assert_array_equal(world.pose, twin.pose)
    np.testing.assert_array_equal(world.observe(), twin.observe())
