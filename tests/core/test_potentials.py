import numpy as np
import pytest

from formation_env.core import paper_triangle, potentials


def _fd_grad(f, p, eps=1e-6):
    g = np.zeros_like(p)
    for idx in np.ndindex(p.shape[1:]):
        dp = np.zeros_like(p)
        dp[(slice(None),) + idx] = eps
        g[(slice(None),) + idx] = (f(p + dp) - f(p - dp)) / (2 * eps)
    return g


@pytest.fixture
def positions():
    return np.random.default_rng(3).uniform(-2, 2, (3, 6, 2))


def test_shape_gradient_matches_finite_differences(positions):
    D = paper_triangle().distances
    g = potentials.shape_gradient(positions, D)
    fd = _fd_grad(lambda p: potentials.shape_potential(p, D), positions)
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6)


def test_orientation_gradient_matches_finite_differences(positions):
    f = paper_triangle()
    theta = 0.7
    g = potentials.orientation_gradient(positions, f.bearings, theta)
    fd = _fd_grad(lambda p: potentials.orientation_potential(p, f.bearings, theta), positions)
    # The leader's row of J_α's gradient is not part of any robot's potential.
    np.testing.assert_allclose(g[:, 1:], fd[:, 1:], rtol=1e-5, atol=1e-6)
    assert np.all(g[:, 0] == 0)


def test_orientation_gradient_zero_on_top_of_leader():
    to_leader = np.zeros((1, 2))
    g = potentials.orientation_gradient_from_offsets(to_leader, np.array([0.5]), 0.0)
    assert np.all(np.isfinite(g)) and np.all(g == 0)


def test_obstacle_gradient_matches_finite_differences():
    rng = np.random.default_rng(1)
    p = rng.uniform(-1, 1, (4, 2))
    obst = rng.uniform(-1.5, 1.5, (4, 3, 2))
    valid = np.array([True, True, False])

    def pot(pp):
        return potentials.obstacle_potential_from_offsets(obst - pp[:, None], valid, 2.2)

    g = potentials.obstacle_gradient_from_offsets(obst - p[:, None], valid, 2.2)
    eps = 1e-6
    for k in range(2):
        dp = np.zeros_like(p)
        dp[:, k] = eps
        np.testing.assert_allclose(g[:, k], (pot(p + dp) - pot(p - dp)) / (2 * eps), rtol=1e-5, atol=1e-7)


def test_obstacle_out_of_range_has_no_effect():
    g = potentials.obstacle_gradient_from_offsets(np.array([[3.0, 0.0]]), np.array([True]), 2.2)
    assert np.all(g == 0)
    # Just inside the range it pushes away from the obstacle.
    g = potentials.obstacle_gradient_from_offsets(np.array([[1.0, 0.0]]), np.array([True]), 2.2)
    # The obstacle is at +x; the motion −∇J points away from it, along −x.
    assert -g[0] < 0 and g[1] == 0


def test_goal_gradient_matches_finite_differences():
    p = np.array([[0.3, -0.4]])
    goal = np.array([[1.0, 2.0]])
    g = potentials.goal_gradient_from_offset(goal - p)
    eps = 1e-6
    for k in range(2):
        dp = np.zeros_like(p)
        dp[:, k] = eps
        fd = (potentials.goal_potential_from_offset(goal - p - dp)
              - potentials.goal_potential_from_offset(goal - p + dp)) / (2 * eps)
        np.testing.assert_allclose(g[:, k], fd, rtol=1e-6)


def test_batched_equals_single(positions):
    D = paper_triangle().distances
    g = potentials.shape_gradient(positions, D)
    for b in range(len(positions)):
        np.testing.assert_array_equal(g[b : b + 1], potentials.shape_gradient(positions[b : b + 1], D))


def test_shape_gradient_zero_at_desired_formation():
    f = paper_triangle()
    p = f.placed((1.0, 2.0), 0.4)[None]
    np.testing.assert_allclose(potentials.shape_gradient(p, f.distances), 0, atol=1e-12)
    np.testing.assert_allclose(
        potentials.orientation_gradient(p, f.bearings, 0.4), 0, atol=1e-12
    )
