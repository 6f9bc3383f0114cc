import math

import numpy as np
import pytest

from formation_env.core.formations import Formation, make_formation, paper_triangle

SPEC_D = np.array(
    [
        [0, 1, 2, math.sqrt(3), 2, 1],
        [1, 0, 1, 1, math.sqrt(3), 1],
        [2, 1, 0, 1, 2, math.sqrt(3)],
        [math.sqrt(3), 1, 1, 0, 1, 1],
        [2, math.sqrt(3), 2, 1, 0, 1],
        [1, 1, math.sqrt(3), 1, 1, 0],
    ]
)


def test_paper_triangle_matches_spec():
    f = paper_triangle()
    np.testing.assert_allclose(f.distances, SPEC_D, atol=1e-12)
    np.testing.assert_allclose(f.bearings[1:], [math.pi / 6, math.pi / 6, 0, -math.pi / 6, -math.pi / 6], atol=1e-12)


def test_from_distances_with_bearings_recovers_paper_coordinates():
    f = Formation.from_distances(SPEC_D, bearings=paper_triangle().bearings)
    np.testing.assert_allclose(f.coords, paper_triangle().coords, atol=1e-9)


def test_from_distances_without_bearings_keeps_distances():
    f = Formation.from_distances(SPEC_D)
    np.testing.assert_allclose(f.distances, SPEC_D, atol=1e-9)


def test_unrealisable_formation_raises():
    d = np.array([[0, 1, 5], [1, 0, 1], [5, 1, 0]], float)  # breaks the triangle inequality
    with pytest.raises(ValueError, match="not realisable"):
        Formation.from_distances(d)
    # Four points all 1 m apart only exist in 3-D.
    d = np.ones((4, 4)) - np.eye(4)
    with pytest.raises(ValueError, match="not realisable"):
        Formation.from_distances(d)


def test_inconsistent_matrices_raise():
    d = SPEC_D.copy()
    d[0, 1] = 1.5
    with pytest.raises(ValueError, match="symmetric"):
        Formation.from_distances(d)
    with pytest.raises(ValueError, match="N = 5"):
        Formation.from_distances(SPEC_D, n=5)
    with pytest.raises(ValueError, match="bearings"):
        Formation.from_distances(SPEC_D, bearings=np.zeros(6))
    with pytest.raises(ValueError, match="same desired position"):
        Formation(np.zeros((3, 2)))


@pytest.mark.parametrize("name", ["triangle", "line", "column", "wedge", "diamond", "circle", "grid"])
@pytest.mark.parametrize("n", [2, 3, 6, 24, 50])
def test_library_any_n(name, n):
    f = make_formation(name, n, spacing=1.0)
    assert f.n == n
    off = f.distances[~np.eye(n, dtype=bool)]
    assert off.min() > 0.5  # neighbours about one spacing apart, nobody on top of anyone
    np.testing.assert_allclose(f.coords[0], 0.0)


def test_placed_rotates_about_leader():
    f = paper_triangle()
    p = f.placed((1.0, 1.0), math.pi / 2)
    np.testing.assert_allclose(p[0], [1.0, 1.0])
    np.testing.assert_allclose(p[3], [1.0, 1.0 - math.sqrt(3)], atol=1e-12)
