import numpy as np
import pytest

from formation_env.core.geometry import Obstacle, agent_collisions, nearest_points, pack_obstacles


def _nearest(p, obstacles):
    parts, mask = pack_obstacles([obstacles])
    return nearest_points(np.asarray(p, float)[None], parts, mask)


def test_nearest_point_on_segment_interior_and_end():
    seg = Obstacle.segment((0, 0), (2, 0))
    q, d = _nearest([[1.0, 1.5], [3.0, 0.0]], [seg])
    np.testing.assert_allclose(q[0, :, 0], [[1.0, 0.0], [2.0, 0.0]])
    np.testing.assert_allclose(d[0, :, 0], [1.5, 1.0])


def test_circle_distance_and_inside():
    c = Obstacle.circle((1, 1), 0.5)
    q, d = _nearest([[1.0, 3.0], [1.2, 1.0]], [c])
    np.testing.assert_allclose(q[0, 0, 0], [1.0, 1.5])
    np.testing.assert_allclose(d[0, :, 0], [1.5, -0.3])


def test_pi_shape_is_one_obstacle_with_one_nearest_point():
    pi = Obstacle.pi_shape(center=(0, 2), width=2.0, depth=1.0)
    assert len(pi.parts) == 3
    q, d = _nearest([[1.0, 0.0], [0.0, 3.0]], [pi])
    assert q.shape == (1, 2, 1, 2)
    np.testing.assert_allclose(q[0, 0, 0], [1.0, 1.0])  # the right leg's foot
    np.testing.assert_allclose(q[0, 1, 0], [0.0, 2.0])  # the bar
    np.testing.assert_allclose(d[0, :, 0], [1.0, 1.0])


def test_polygon_outline_and_padding():
    sq = Obstacle.polygon([(0, 0), (1, 0), (1, 1), (0, 1)])
    seg = Obstacle.segment((5, 5), (6, 5))
    parts, mask = pack_obstacles([[sq, seg], [seg]])
    assert parts.shape == (2, 2, 4, 5) and mask[1].sum() == 1
    q, d = nearest_points(np.array([[[0.5, -1.0]], [[0.5, -1.0]]]), parts, mask)
    np.testing.assert_allclose(d[0, 0], [1.0, np.hypot(4.5, 6.0)])
    assert d[1, 0, 1] == np.inf  # env 1 has one obstacle; the padding never counts


@pytest.mark.parametrize(
    "make",
    [
        lambda: Obstacle.segment((1, 1), (1, 1)),
        lambda: Obstacle.circle((0, 0), 0.0),
        lambda: Obstacle.circle((0, 0), -1.0),
        lambda: Obstacle.polygon([(0, 0), (1, 1), (2, 2)]),
        lambda: Obstacle.polygon([(0, 0), (1, 1)]),
        lambda: Obstacle.segment((0, np.nan), (1, 1)),
        lambda: Obstacle.pi_shape((0, 0), 0.0, 1.0),
    ],
)
def test_degenerate_obstacles_raise(make):
    with pytest.raises(ValueError):
        make()


def test_agent_collisions_count_pairs():
    p = np.array([[[0, 0], [0.15, 0], [3, 3]]], float)
    np.testing.assert_array_equal(agent_collisions(p, 0.1), [[1, 1, 0]])
