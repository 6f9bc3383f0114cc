import numpy as np
import pytest

from formation_env.core.dynamics import (
    holonomic_step,
    scale_holonomic_action,
    scale_unicycle_action,
    unicycle_step,
)


def test_straight_line_at_zero_turn_rate():
    pose = np.array([[[1.0, 2.0, 0.3]]])
    for _ in range(100):
        pose = unicycle_step(pose, np.array([[0.5]]), np.array([[0.0]]), 0.01)
    expected = np.array([1.0 + 0.5 * np.cos(0.3), 2.0 + 0.5 * np.sin(0.3), 0.3])
    np.testing.assert_allclose(pose[0, 0], expected, atol=1e-12)


@pytest.mark.parametrize("offset", [0.0, 0.2])
def test_constant_command_draws_circle_of_radius_v_over_omega(offset):
    v, w, dt = 0.6, 1.5, 0.01
    pose = np.zeros((1, 1, 3))
    points = []
    for _ in range(int(2 * np.pi / w / dt) + 5):
        pose = unicycle_step(pose, np.array([[v]]), np.array([[w]]), dt, offset)
        points.append(pose[0, 0, :2])
    # The axle starts at (−d, 0) heading +x, so it circles about (−d, v/ω) with radius v/ω,
    # and the point C, d ahead of it, about the same centre with radius sqrt((v/ω)² + d²).
    center = np.array([-offset, v / w])
    radius = np.hypot(v / w, offset)
    np.testing.assert_allclose(np.linalg.norm(np.array(points) - center, axis=1), radius, atol=1e-12)


def test_offset_point_velocity_matches_eq15():
    d, v, w, dt = 0.3, 0.4, 2.0, 1e-6
    pose = np.array([[[0.5, -0.2, 0.7]]])
    nxt = unicycle_step(pose, np.array([[v]]), np.array([[w]]), dt, d)
    vel = (nxt[0, 0, :2] - pose[0, 0, :2]) / dt
    th = 0.7
    expected = [v * np.cos(th) - d * w * np.sin(th), v * np.sin(th) + d * w * np.cos(th)]
    np.testing.assert_allclose(vel, expected, rtol=1e-5)


def test_batched_equals_single():
    rng = np.random.default_rng(0)
    pose = rng.normal(size=(4, 5, 3))
    v, w = rng.normal(size=(4, 5)), rng.normal(size=(4, 5)) * 3
    batched = unicycle_step(pose, v, w, 0.01, 0.1)
    for b in range(4):
        single = unicycle_step(pose[b : b + 1], v[b : b + 1], w[b : b + 1], 0.01, 0.1)
        np.testing.assert_array_equal(batched[b : b + 1], single)


def test_holonomic_and_action_scaling():
    pose = np.zeros((1, 2, 3))
    vel = scale_holonomic_action(np.array([[[1.0, 1.0], [0.5, 0.0]]]), 0.6)
    np.testing.assert_allclose(np.linalg.norm(vel[0, 0]), 0.6)
    np.testing.assert_allclose(vel[0, 1], [0.3, 0.0])
    out = holonomic_step(pose, vel, 0.5)
    np.testing.assert_allclose(out[0, 1, :2], [0.15, 0.0])
    v, w = scale_unicycle_action(np.array([2.0, -0.5]), 1.5, 10.0)
    assert v == 1.5 and w == -5.0
