import numpy as np
import pytest

from formation_env.core.trajectories import Circle, Lemniscate, Line, Sine, StaticGoal, Waypoints


def test_known_positions():
    np.testing.assert_allclose(StaticGoal((1, 2)).position(np.array([0.0, 5.0])), [[1, 2], [1, 2]])
    np.testing.assert_allclose(Line((0, 0), np.pi / 2, 0.5).position(4.0), [0, 2.0], atol=1e-12)
    s = Sine((0, 0), 0.0, 0.25, 2.0, 40.0)
    np.testing.assert_allclose(s.position(10.0), [2.5, 2.0], atol=1e-12)
    c = Circle((0, 0), 2.0, 0.5, 0.0)
    np.testing.assert_allclose(np.linalg.norm(c.position(np.linspace(0, 30, 7)), axis=-1), 2.0)
    lem = Lemniscate((1, 1), 3.0, 40.0)
    np.testing.assert_allclose(lem.position(0.0), [1, 1], atol=1e-12)


def test_waypoints_constant_speed_and_hold():
    w = Waypoints(((0, 0), (2, 0), (2, 2)), speed=1.0)
    np.testing.assert_allclose(w.position(np.array([1.0, 3.0, 10.0])), [[1, 0], [2, 1], [2, 2]])
    np.testing.assert_allclose(w.table(3, 0.5), [[0, 0], [0.5, 0], [1, 0]])


@pytest.mark.parametrize(
    "make",
    [
        lambda: Waypoints(()),
        lambda: Line(speed=0.0),
        lambda: Sine(period=-1.0),
        lambda: Circle(radius=np.inf),
        lambda: StaticGoal((np.nan, 0)),
    ],
)
def test_bad_trajectories_raise(make):
    with pytest.raises(ValueError):
        make()
