import math

import numpy as np

from formation_env.core import metrics, paper_triangle


def test_perfect_formation_scores_zero():
    f = paper_triangle()
    p = f.placed((3.0, -1.0), 0.8)[None]
    assert metrics.distance_error(p, f.distances)[0] < 1e-12
    assert metrics.shape_error(p, f.coords)[0] < 1e-12
    assert metrics.orientation_error(p, f.coords, 0.8)[0] < 1e-12
    assert metrics.bearing_error(p, f.bearings, 0.8)[0] < 1e-12
    np.testing.assert_allclose(metrics.formation_heading(p, f.coords), 0.8)


def test_rotated_formation_has_orientation_but_no_shape_error():
    f = paper_triangle()
    p = f.placed((0, 0), math.pi / 2)[None]
    assert metrics.shape_error(p, f.coords)[0] < 1e-12
    np.testing.assert_allclose(metrics.orientation_error(p, f.coords, 0.0), math.pi / 2)


def test_hand_computed_distance_error_and_tracking():
    d = np.array([[0, 1.0], [1.0, 0]])
    p = np.array([[[0, 0], [1.5, 0]]])
    np.testing.assert_allclose(metrics.distance_error(p, d), 0.5)
    np.testing.assert_allclose(metrics.tracking_error(p, np.array([[3.0, 4.0]])), 5.0)
    np.testing.assert_allclose(metrics.min_interagent_distance(p), 1.5)
    np.testing.assert_allclose(metrics.control_effort(np.array([[1.0, 2.0]]), np.array([[0.5, 0.0]])), 5.25)
