"""Every public entry point rejects bad input with a message that says what is wrong."""

from __future__ import annotations

import numpy as np
import pytest

import formation_env
from baselines import PotentialFieldPolicy
from formation_env.core import (
    ControllerGains,
    Formation,
    FormationConfig,
    FormationWorld,
    Obstacle,
    RewardWeights,
    Waypoints,
)


@pytest.fixture
def env():
    e = formation_env.make_parallel("ObstacleTracking")
    e.reset(seed=0)
    return e


def zero(env):
    return {a: np.zeros(2, np.float32) for a in env.agents}


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros((2, 1)), r"shape \(2,\)"),
        (np.zeros(4), r"shape \(2,\)"),
        ("fast", "numeric"),
        ([None, 1.0], "NaN or infinite|numeric"),  # numpy turns None into NaN
        (np.array([np.inf, 0.0]), "NaN or infinite"),
        (np.array([0.0, np.nan]), "NaN or infinite"),
    ],
)
def test_parallel_env_rejects_bad_actions(env, bad, match):
    act = zero(env)
    act["robot_3"] = bad
    with pytest.raises(ValueError, match=match):
        env.step(act)


def test_parallel_env_rejects_non_dict_actions(env):
    with pytest.raises(ValueError, match="dict"):
        env.step(np.zeros((6, 2)))


def test_world_rejects_bad_construction():
    with pytest.raises(ValueError, match="batch_size"):
        FormationWorld(FormationConfig(), 0)
    with pytest.raises(ValueError, match="FormationConfig"):
        FormationWorld({"dt": 0.01})


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"dt": 0.0}, "dt must be > 0"),
        ({"dt": -0.01}, "dt must be > 0"),
        ({"dt": float("nan")}, "finite"),
        ({"substeps": 0}, "integer >= 1"),
        ({"max_cycles": 2.5}, "integer >= 1"),
        ({"v_limit": -1.0}, "v_limit must be > 0"),
        ({"dynamics": "bicycle"}, "unicycle"),
        ({"anchored": (7,)}, "outside"),
        ({"gains": {"k_g": -5.0}}, ">= 0"),
        ({"gains": {"k_alpha": float("inf")}}, "finite"),
        ({"gains": {"kg": 1.0}}, "Unknown ControllerGains key"),
        ({"rewards": {"collision": -1.0}}, ">= 0"),
        ({"sensing_range": 1.0}, "sensing_range"),
        ({"formation": np.zeros((6, 2))}, "Formation"),
        ({"obstacles": ("wall",)}, "Obstacle"),
        ({"max_cycle": 10}, "valid keys are"),
    ],
)
def test_config_rejects_bad_values(changes, match):
    with pytest.raises(ValueError, match=match):
        formation_env.make_config("ObstacleTracking", **changes)


def test_gain_and_weight_classes_reject_negative_values():
    with pytest.raises(ValueError, match="k_delta"):
        ControllerGains(k_delta=-1.0)
    with pytest.raises(ValueError, match="v_max must be > 0"):
        ControllerGains(v_max=0.0)
    with pytest.raises(ValueError, match="effort"):
        RewardWeights(effort=-0.1)


def test_formations_must_be_realisable_and_match_n():
    with pytest.raises(ValueError, match="not realisable"):
        Formation.from_distances(np.ones((4, 4)) - np.eye(4))
    with pytest.raises(ValueError, match="N = 6"):
        Formation.from_distances(np.array([[0, 1.0], [1.0, 0]]), n=6)
    env = formation_env.make_parallel("Tracking")
    with pytest.raises(ValueError, match=r"\(6, 3\)"):
        env.reset(seed=0, options={"initial_poses": np.zeros((4, 3))})
    with pytest.raises(ValueError, match="finite"):
        env.reset(seed=0, options={"initial_poses": np.full((6, 3), np.nan)})


def test_reset_options_are_checked(env):
    with pytest.raises(ValueError, match="did you mean 'obstacles'"):
        env.reset(seed=0, options={"obstacle": []})
    with pytest.raises(ValueError, match="Obstacle objects"):
        env.reset(seed=0, options={"obstacles": [((0, 0), (1, 1))]})
    with pytest.raises(ValueError, match="Trajectory"):
        env.reset(seed=0, options={"trajectory": [(0, 0), (1, 1)]})
    with pytest.raises(ValueError, match="at least one"):
        Waypoints(())
    with pytest.raises(ValueError, match="follower"):
        env.reset(seed=0, options={"failure": (0, 1.0)})


def test_degenerate_obstacles_are_rejected():
    with pytest.raises(ValueError, match="degenerate"):
        Obstacle.segment((1.0, 1.0), (1.0, 1.0))
    with pytest.raises(ValueError, match="zero area"):
        Obstacle.polygon([(0, 0), (1, 0), (2, 0)])
    with pytest.raises(ValueError, match="no parts"):
        Obstacle(())


def test_policy_rejects_bad_parameters_and_observations(env):
    with pytest.raises(ValueError, match="gradient_at"):
        PotentialFieldPolicy(env, gradient_at="wheels")
    with pytest.raises(ValueError, match="speed_mode"):
        PotentialFieldPolicy(env, speed_mode="fast")
    with pytest.raises(ValueError, match="saturation_gain"):
        PotentialFieldPolicy(env, speed_mode="saturate", saturation_gain=-1.0)
    with pytest.raises(ValueError, match="FormationConfig"):
        PotentialFieldPolicy(object())
    with pytest.raises(ValueError, match="Expected observations"):
        PotentialFieldPolicy(env).act_batch(np.zeros((6, 42)))


def test_render_mode_is_checked():
    with pytest.raises(ValueError, match="render_mode"):
        formation_env.make_parallel("Tracking", render_mode="window")
