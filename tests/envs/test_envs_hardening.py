"""The adapters on the round-2 reliability cases: huge actions, failed resets, generated manuals."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pettingzoo
import pytest

import formation_env  # noqa: F401  (registers the ids)
from formation_env.core import ObservationLayout
from formation_env.core.rewards import reward_table


@pytest.mark.parametrize("variant", ["Tracking", "OrientedAggregation", "NoisyTracking"])
def test_huge_finite_actions_are_clipped_without_a_warning_in_every_adapter(variant):
    env = pettingzoo.make("parallel", f"formation/{variant}-v0")
    env.reset(seed=0)
    genv = gymnasium.make(f"formation/{variant}-v0")
    genv.reset(seed=0)
    with warnings.catch_warnings(), np.errstate(all="raise"):
        warnings.simplefilter("error")
        obs, rew, *_ = env.step({a: np.full(2, 1e308) for a in env.agents})
        gobs, grew, *_ = genv.step(np.full(genv.action_space.shape, 1e308))
    assert all(np.isfinite(r) for r in rew.values()) and np.isfinite(grew)


def test_a_bad_action_names_its_agent_and_leaves_the_env_unchanged():
    env = pettingzoo.make("parallel", "formation/Tracking-v0")
    env.reset(seed=0)
    before = env.unwrapped.world.pose.copy()
    acts = {a: np.zeros(2) for a in env.agents}
    acts["robot_3"] = np.array([np.nan, 0.0])
    with pytest.raises(ValueError, match="robot_3"):
        env.step(acts)
    np.testing.assert_array_equal(env.unwrapped.world.pose, before)
    env.step({a: np.zeros(2) for a in env.agents})  # the episode goes on


def test_a_reset_that_raises_leaves_no_live_episode():
    env = pettingzoo.make("parallel", "formation/Tracking-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="follower"):
        env.reset(options={"failure": (0, 1.0)})
    assert env.agents == []
    with pytest.raises(ValueError, match="reset"):
        env.step({})
    env.reset(seed=0)
    assert len(env.agents) == 6


def test_the_manual_carries_the_core_tables():
    doc = pettingzoo.make("parallel", "formation/Tracking-v0").unwrapped.__doc__
    flat = " ".join(doc.split())
    assert " ".join(ObservationLayout(6, 4).table().split()) in flat
    assert " ".join(reward_table().split()) in flat
    assert ObservationLayout(6, 4).size_formula() in doc
