"""Numerical edge cases: robots on top of each other, on an obstacle, zero gradients, far apart."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import formation_env
from baselines import PotentialFieldPolicy
from formation_env.core import StaticGoal, control, potentials


def _run(env, policy, options=None, seed=0):
    obs, _ = env.reset(seed=seed, options=options)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with np.errstate(all="raise"):
            while env.agents:
                act = policy.act(obs)
                assert all(np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1) for a in act.values())
                obs, rew, *_ = env.step(act)
                assert all(np.all(np.isfinite(o)) for o in obs.values())
                assert all(np.isfinite(r) for r in rew.values())
    return env


@pytest.mark.parametrize("variant", ["Aggregation", "OrientedAggregation", "Tracking",
                                     "OrientedObstacleTracking"])
def test_robots_exactly_on_top_of_each_other(variant):
    env = formation_env.make_parallel(variant, max_cycles=200)
    _run(env, PotentialFieldPolicy(env), {"initial_poses": np.zeros((6, 3))})
    if variant == "Aggregation":
        # Every gradient is zero (all pairs coincide): eq. 21 would divide by zero; the carts
        # stand still instead, and the robots stay put.
        assert np.all(env.world.pose[0, :, :2] == 0)


def test_robot_exactly_on_an_obstacle():
    cfg = formation_env.make_config("ObstacleTracking", max_cycles=200)
    tip = cfg.obstacles[0].parts[0][:2]
    poses = np.array([[tip[0], tip[1], 0.0]] + [[-5.0 - i, 0.0, 0.0] for i in range(5)])
    env = formation_env.make_parallel("ObstacleTracking", max_cycles=200)
    obs, _ = env.reset(seed=0, options={"initial_poses": poses})
    slot = env.world.layout.unpack(obs["robot_0"])["obstacles"][0]
    np.testing.assert_array_equal(slot, [0.0, 0.0, 1.0])  # the nearest point is the robot itself
    _run(env, PotentialFieldPolicy(env), {"initial_poses": poses})


def test_all_gradients_zero_stops_the_carts():
    theta, v = control.cart_velocity(np.zeros((2, 6, 2)), 0.6)
    assert np.all(v == 0) and np.all(np.isfinite(theta))
    # The orientation gradient on top of the leader is zero, not 1/0.
    g = potentials.orientation_gradient(np.zeros((1, 3, 2)), np.zeros(3), 1.0)
    assert np.all(g == 0)


def test_far_apart_robots_and_far_goal_do_not_overflow():
    # The cubic goal term at 10^6 m is 10^18 (float32 overflows at 3.4·10^38 only past
    # ~7·10^12 m); the baseline computes in float64 from the float32 observations.
    env = formation_env.make_parallel("Tracking", max_cycles=30, arena_half_size=1e7)
    env = _run(env, PotentialFieldPolicy(env), {"trajectory": StaticGoal((1e6, 1e6))})
    env = formation_env.make_parallel("Aggregation", max_cycles=30, arena_half_size=1e7,
                                      spawn_half_extent=1e6)
    _run(env, PotentialFieldPolicy(env))
    g = potentials.goal_gradient_from_offset(np.array([[1e12, 1e12]], np.float32).astype(float))
    assert np.all(np.isfinite(g))
