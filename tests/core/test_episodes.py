"""Reset options hold for one episode, a failed reset changes nothing, options are validated."""

from __future__ import annotations

import numpy as np
import pytest

from formation_env.core import FormationWorld, Obstacle, StaticGoal, metrics
from formation_env.core.trajectories import GoalTable, Line
from formation_env.registration import make_config


def _snapshot(w: FormationWorld) -> dict:
    return {k: np.array(getattr(w, k), copy=True) for k in
            ("pose", "command", "steps", "cycles", "fail_step", "parts", "part_mask", "appear_step")}


def test_options_hold_for_one_episode_only():
    w = FormationWorld(make_config("ObstacleTracking"), 1, seed=0)
    w.reset()
    default = _snapshot(w)
    goal0 = w.goal().copy()
    w.reset(options={"obstacles": [], "trajectory": StaticGoal((9.0, 9.0))})
    assert w.n_obstacles == 0
    np.testing.assert_array_equal(w.goal()[0], (9.0, 9.0))
    w.rng = np.random.default_rng(0)
    w.reset()  # a plain reset: the variant's obstacle and goal again
    again = _snapshot(w)
    for k in ("parts", "part_mask", "appear_step"):
        np.testing.assert_array_equal(again[k], default[k], err_msg=k)
    np.testing.assert_array_equal(w.goal(), goal0)
    assert w.n_obstacles == 1


def test_partial_reset_with_other_obstacles_keeps_the_other_envs_rows():
    w = FormationWorld(make_config("ObstacleTracking"), 3, seed=0)
    w.reset()
    before = _snapshot(w)
    extra = [Obstacle.circle((1.0, 1.0), 0.3), Obstacle.circle((2.0, 1.0), 0.3)]
    w.reset(env_ids=[1], options={"obstacles": extra})
    assert w.parts.shape[1] == 2  # grown to fit env 1's two obstacles
    for b in (0, 2):
        np.testing.assert_array_equal(w.parts[b, :1, :before["parts"].shape[2]], before["parts"][b, :1])
        np.testing.assert_array_equal(w.appear_step[b, 1], np.iinfo(np.int64).max // 2)
    assert w.part_mask[1, :2].any(-1).all()
    # The other envs still sense exactly their old obstacle.
    d_new = w.sense()["obstacle_dist"]
    assert np.isinf(d_new[[0, 2], :, 1]).all()


def test_a_reset_that_raises_leaves_the_world_as_it_was():
    w = FormationWorld(make_config("Tracking"), 2, seed=0)
    w.reset()
    for _ in range(3):
        w.step(np.full((2, 6, 2), 0.2))
    before = _snapshot(w)
    for bad in ({"failure": (0, 1.0)}, {"failure": (1, np.nan)}, {"initial_poses": np.zeros((5, 3))},
                {"obstacles": Obstacle.circle((0, 0), 1.0)}, {"trajectory": "line"}):
        with pytest.raises(ValueError):
            w.reset(options=bad)
        after = _snapshot(w)
        for k in before:
            np.testing.assert_array_equal(after[k], before[k], err_msg=f"{bad}: {k}")


@pytest.mark.parametrize("failure, match", [
    ((1, np.nan), "finite"), ((1, np.inf), "finite"), ((1, 1e300), "within the episode"),
    (5, "follower index, time"), (("a", 1), "integer"), ((1.7, 1.0), "integer"),
    ((True, 1.0), "integer"), ((0, 1.0), "follower 1..5"), ((6, 1.0), "follower 1..5"),
])
def test_failure_option_is_validated(failure, match):
    w = FormationWorld(make_config("Tracking"), 1, seed=0)
    with pytest.raises(ValueError, match=match):
        w.reset(options={"failure": failure})


@pytest.mark.parametrize("options, match", [
    ("x", "must be a dict"), (5, "must be a dict"), ({"initial_pose": None}, "did you mean"),
    ({"obstacles": Obstacle.circle((0, 0), 1)}, "wrap the single obstacle"),
    ({"obstacles": 3}, "list of Obstacle"), ({"obstacles": [1]}, "Obstacle objects"),
    ({"initial_poses": {"x": 1}}, "array of shape"),
    ({"initial_poses": np.zeros((6, 3)) + 1j}, "real numbers"),
    ({"initial_poses": np.full((6, 3), 1e200)}, "within"),
])
def test_reset_options_are_validated(options, match):
    w = FormationWorld(make_config("ObstacleTracking"), 1, seed=0)
    with pytest.raises(ValueError, match=match):
        w.reset(options=options)


def test_numpy_integer_failure_agent_and_empty_env_ids_are_fine():
    w = FormationWorld(make_config("Tracking"), 2, seed=0)
    w.reset(options={"failure": (np.int64(2), np.float32(1.0))})
    assert (w.fail_step[:, 2] == 100).all()
    before = _snapshot(w)
    w.reset(env_ids=[])  # nothing to reset
    for k, v in _snapshot(w).items():
        np.testing.assert_array_equal(v, before[k])
    with pytest.raises(ValueError, match="env_ids"):
        w.reset(env_ids=[2])


def test_goal_memory_does_not_grow_with_the_horizon():
    cfg = make_config("Tracking", max_cycles=10**9)
    w = FormationWorld(cfg, 2, seed=0)
    assert w._goal.table.nbytes <= GoalTable.MAX_ROWS * 16
    w.reset()
    w.step(np.zeros((2, 6, 2)))
    # Past the table the goal is evaluated, the same numbers as a table would give.
    traj = cfg.trajectory
    k = np.array([GoalTable.MAX_ROWS + 5, 10**8])
    w.set_state(steps=k)
    np.testing.assert_array_equal(w.goal(), traj.position(k * cfg.dt))
    res = w.step(np.zeros((2, 6, 2)))
    np.testing.assert_array_equal(res.sense["goal"], traj.position((k + 1) * cfg.dt))
    assert w.goal_table.shape[0] <= 4096


def test_goal_table_rows_equal_the_long_horizon_evaluation():
    traj = Line(start=(0.0, 0.0), heading=0.3, speed=0.25)
    small = GoalTable(traj, 1000, 0.01)
    big = GoalTable(traj, 10**7, 0.01)
    k = np.arange(0, 1000, 7)
    np.testing.assert_array_equal(small.at(k), big.at(k))


def test_sensor_noise_leaves_an_absent_goal_at_zero():
    w = FormationWorld(make_config("Aggregation", sensor_noise=0.05), 2, seed=0)
    w.reset()
    w.step(np.zeros((2, 6, 2)))
    obs = w.observe()
    assert (obs[..., w.layout.slices["goal"]] == 0).all()
    assert (obs[..., w.layout.slices["position"]] != w.pose[..., :2].astype(np.float32)).any()


def test_near_starts_place_a_share_of_the_resets_in_the_formation():
    cfg = make_config("Tracking")
    world = FormationWorld(cfg, 64, seed=3)
    plain = FormationWorld(cfg, 64, seed=3)
    world.near_starts = (0.0, 0.5)
    world.reset()
    plain.reset()
    err = metrics.distance_error(world.pose[..., :2], cfg.formation.distances)
    formed = err < 1e-9
    assert 10 < formed.sum() < 54  # about half the rows, drawn from the world's generator
    lead = world.pose[formed, 0, :2] - np.asarray(cfg.spawn_center)
    assert (np.abs(lead) <= cfg.spawn_half_extent).all()
    again = FormationWorld(cfg, 64, seed=3)
    again.near_starts = (0.0, 0.5)
    again.reset()
    assert np.array_equal(again.pose, world.pose)  # the same seed, the same starts
    world.near_starts = (0.2, 1.0)  # every reset, perturbed
    world.reset()
    err = metrics.distance_error(world.pose[..., :2], cfg.formation.distances)
    assert (err > 1e-3).all() and np.median(err) < 0.5
    world.near_starts = None  # off: the variant's starts, the draws of a world that never had them
    off = FormationWorld(cfg, 64, seed=3)
    off.reset()
    assert np.array_equal(off.pose, plain.pose)


@pytest.mark.parametrize("value, match", [((-0.1, 0.5), "noise must be >= 0"), ((0.1, 0.0), "share must be > 0"),
                                          ((0.1, 1.5), r"share must be in \(0, 1\]"), (0.1, "must be \\(noise"),
                                          ((float("nan"), 0.5), "noise must be finite")])
def test_near_starts_are_validated(value, match):
    world = FormationWorld(make_config("Tracking"), 2, seed=0)
    with pytest.raises(ValueError, match=match):
        world.near_starts = value
    assert world.near_starts is None
