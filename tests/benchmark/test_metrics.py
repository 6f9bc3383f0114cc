"""Episode metrics against hand-computed cases."""

import math

import numpy as np
import pytest

from baselines import ZeroPolicy
from formation_env import make_config
from formation_env.benchmark import run_episode
from formation_env.core import metrics


class ConstantPolicy:
    def __init__(self, action):
        self.action = np.asarray(action, np.float32)

    def reset(self, seed=None):
        pass

    def act_batch(self, obs):
        return np.broadcast_to(self.action, obs.shape[:-1] + (2,)).copy()


def test_count_onsets_counts_each_run_once():
    a = np.array([False, True, True, False, True, True])
    assert metrics.count_onsets(a) == 2
    assert metrics.count_onsets(np.array([True, True, False])) == 1
    assert metrics.count_onsets(np.zeros((5, 3, 3), bool)) == 0
    two = np.zeros((4, 2), bool)
    two[1:3, 0] = True
    two[:, 1] = True
    assert metrics.count_onsets(two) == 2


def test_settling_time_hand_computed():
    e = np.array([0.5, 0.05, 0.2, 0.05, 0.01])
    assert metrics.settling_time(e, 0.1, 0.1) == pytest.approx(0.3)
    assert metrics.settling_time(np.array([0.0, 0.0]), 0.1, 0.1) == 0.0
    assert math.isnan(metrics.settling_time(np.array([0.0, 0.5]), 0.1, 0.1))
    with pytest.raises(ValueError, match="non-empty"):
        metrics.settling_time(np.array([]), 0.1, 0.1)


def test_path_length_of_a_square():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], float)[:, None, None, :]  # (T, B, N, 2)
    np.testing.assert_allclose(metrics.path_length(sq), [[4.0]])


def test_overlapping_pairs_counts_a_pair_once():
    p = np.array([[[0, 0], [0.15, 0], [5, 5]]], float)
    ov = metrics.overlapping_pairs(p, 0.1)
    assert ov.sum() == 1 and ov[0, 0, 1]


def _aggregation(**kw):
    return make_config("Aggregation", max_cycles=20, **kw)


def test_perfect_formation_scores_zero_error_and_succeeds():
    cfg = _aggregation()
    start = cfg.formation.placed((1.0, -2.0), 0.3)
    ep = run_episode(cfg, ZeroPolicy(cfg), seed=0, options={"initial_poses": start})
    m = ep.metrics
    for key in ("final_distance_error", "mean_distance_error", "final_shape_error", "mean_shape_error"):
        assert m[key] < 1e-12, key
    assert m["settling_time"] == 0.0
    assert m["success"] == 1.0
    assert m["agent_collisions"] == 0 and m["obstacle_collisions"] == 0
    assert m["path_length"] == 0.0 and m["control_effort"] == 0.0
    assert math.isnan(m["final_orientation_error"])  # no θ_ref in Aggregation
    assert math.isnan(m["final_tracking_error"])  # no goal
    assert math.isnan(m["min_clearance"])  # no obstacles
    assert m["duration"] == pytest.approx(20 * cfg.dt)
    assert ep.trajectory["pose"].shape == (21, 6, 3)


def test_two_overlapping_robots_count_one_collision():
    cfg = _aggregation()
    start = cfg.formation.placed((0.0, 0.0), 0.0)
    start[1] = start[0] + [0.1, 0.0]  # 0.1 m apart < 2 × 0.1 m robot radius, for all 20 steps
    ep = run_episode(cfg, ZeroPolicy(cfg), seed=0, options={"initial_poses": start})
    assert ep.metrics["agent_collisions"] == 1.0
    assert ep.metrics["success"] == 0.0
    assert ep.metrics["min_interagent_distance"] == pytest.approx(0.1)


def test_robot_on_an_obstacle_counts_one_obstacle_collision():
    cfg = make_config("ObstacleTracking", max_cycles=10)
    start = cfg.formation.placed((-5.0, 0.0), 0.0)
    ax, ay, bx, by, _ = cfg.obstacles[0].parts[1]
    start[3] = ((ax + bx) / 2, (ay + by) / 2)  # on the middle of the Π obstacle's bar
    ep = run_episode(cfg, ZeroPolicy(cfg), seed=0, options={"initial_poses": start})
    assert ep.metrics["obstacle_collisions"] == 1.0
    assert ep.metrics["min_clearance"] < cfg.robot_radius
    assert ep.metrics["success"] == 0.0


def test_constant_velocity_path_length_and_effort():
    cfg = _aggregation()  # material points, v_limit 0.6 m/s: action (0.5, 0) is vx = 0.3 m/s
    ep = run_episode(cfg, ConstantPolicy([0.5, 0.0]), seed=3)
    T, dt = 20, cfg.dt
    assert ep.metrics["path_length"] == pytest.approx(0.3 * T * dt)
    assert ep.metrics["control_effort"] == pytest.approx(cfg.n_agents * 0.3**2 * T * dt)
    # Translating the whole team changes no formation error.
    assert ep.metrics["final_shape_error"] == pytest.approx(ep.metrics["mean_shape_error"], rel=1e-9)


def test_return_is_the_sum_of_the_rewards():
    cfg = _aggregation()
    ep = run_episode(cfg, ZeroPolicy(cfg), seed=1)
    assert ep.metrics["return"] == pytest.approx(float(ep.trajectory["reward"].astype(float).sum()), rel=1e-5)
    assert ep.metrics["return"] < 0


def test_policy_with_wrong_action_shape_is_rejected():
    cfg = _aggregation()

    class Bad(ConstantPolicy):
        def act_batch(self, obs):
            return np.zeros((1, 3, 2))

    with pytest.raises(ValueError, match=r"expected \(1, 6, 2\)"):
        run_episode(cfg, Bad([0, 0]), seed=0, policy_name="bad")


def test_mirror_image_is_in_formation_only_without_theta_ref():
    cfg = _aggregation()
    mirror = cfg.formation.placed((0.0, 0.0), 0.0) * [1.0, -1.0]
    f = cfg.formation
    assert metrics.shape_error(mirror[None], f.coords)[0] > 0.5
    assert metrics.shape_error_up_to_reflection(mirror[None], f.coords)[0] < 1e-12
    ep = run_episode(cfg, ZeroPolicy(cfg), seed=0, options={"initial_poses": mirror})
    assert ep.metrics["success"] == 1.0 and ep.metrics["settling_time"] == 0.0
    assert ep.metrics["final_shape_error"] > 0.5  # still reported as the plain Procrustes error
    oriented = make_config("OrientedAggregation", max_cycles=20)
    ep = run_episode(oriented, ZeroPolicy(oriented), seed=0, options={"initial_poses": mirror})
    assert ep.metrics["success"] == 0.0
