import math

import numpy as np
import pytest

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


def test_the_distance_error_of_a_graph_is_over_its_edges():
    from formation_env.core import make_formation

    f = make_formation("disc", 20, graph="delaunay")
    p = f.coords[None].copy()
    assert metrics.distance_error(p, f.distances, f.edges)[0] == 0.0
    p[0, 5] += (0.3, 0.0)
    e = f.edges
    d = np.linalg.norm(p[0, e[:, 0]] - p[0, e[:, 1]], axis=-1) - f.distances[e[:, 0], e[:, 1]]
    assert metrics.distance_error(p, f.distances, e)[0] == pytest.approx(np.sqrt(np.mean(d * d)))
    assert metrics.distance_error(p, f.distances)[0] != pytest.approx(np.sqrt(np.mean(d * d)))


@pytest.mark.parametrize("numba_on", [False, True], ids=["k-d tree", "grid kernel"])
@pytest.mark.parametrize("case", ["walk", "piles", "sparse", "lattice"])
def test_the_large_n_pair_metrics_agree_with_all_pairs(numba_on, case, restore_switch):
    """From SPARSE_PAIRS_MIN_AGENTS robots on the episode metrics search each state's pairs
    (k-d trees on numpy, a grid kernel with numba): the same numbers as all pairs."""
    from formation_env.core import accel

    if numba_on and not accel.numba_available():
        pytest.skip("numba is not installed")
    accel.use_numba(numba_on)
    n = metrics.SPARSE_PAIRS_MIN_AGENTS + 7
    rng = np.random.default_rng(0)
    p = np.cumsum(rng.normal(0, 0.05, (6, n, 2)), 0) + rng.uniform(0, 4, (1, n, 2))
    if case == "piles":  # coincident robots, a pair at exactly 2r, touching pairs that persist
        p[2:, :20] = p[2:, :1]
        p[:, 30] = p[:, 31] + (0.2, 0.0)
    elif case == "sparse":  # most robots far apart, one close pair: the kernel's fallback
        p = rng.uniform(-500, 500, (4, n, 2))
        p[:, 1] = p[:, 0] + 0.05
        p[1, :, :] *= 3.0
    elif case == "lattice":  # evenly spaced: the closest pair as far apart as a cell is wide
        side = int(np.ceil(np.sqrt(n)))
        g = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n] * 0.3
        p = np.broadcast_to(g, (4, n, 2)).copy()
        p[1] *= 0.6  # the pairs of a row touch
        p[3, 5] = p[3, 6] + (0.0, 0.01)
    dense = metrics.count_onsets(metrics.overlapping_pairs(p, 0.1))
    assert metrics.contact_onsets(p, 0.1) == dense
    assert case == "sparse" or dense > 5
    d = metrics.pairwise_distances(p)
    d[:, np.arange(n), np.arange(n)] = np.inf
    np.testing.assert_allclose(metrics.min_interagent_distance(p), d.min(axis=(-1, -2)), rtol=1e-12)
    onsets, closest = metrics.contact_onsets_and_closest(p, 0.1)
    assert onsets == dense
    assert np.array_equal(closest, metrics.min_interagent_distance(p))


@pytest.mark.parametrize("n", [3, 6, 200])
def test_shape_fit_gives_the_numbers_of_the_separate_metrics(n):
    rng = np.random.default_rng(n)
    coords, p = rng.normal(size=(n, 2)), rng.normal(scale=3.0, size=(40, n, 2))
    heading, shape, fit = metrics.shape_fit(p, coords, mirror=True)
    assert np.array_equal(heading, metrics.formation_heading(p, coords))
    assert np.array_equal(shape, metrics.shape_error(p, coords))
    mirrored = coords * np.array([1.0, -1.0])
    assert np.array_equal(fit, np.minimum(metrics.shape_error(p, coords), metrics.shape_error(p, mirrored)))
    assert (fit < shape).any()  # the mirror image fits some states better
    assert np.array_equal(metrics.shape_fit(p, coords, mirror=False)[2], shape)
    orient = np.abs(metrics.wrap_angle(heading - 0.3))
    assert np.array_equal(orient, metrics.orientation_error(p, coords, 0.3))


@pytest.mark.parametrize("n", [3, 6, 24, 200])
def test_the_compiled_shape_fit_gives_numpys_numbers(n, restore_switch):
    """From 64 states on the fit centres the states and forms its residuals in compiled loops:
    heading, shape and fit error bit for bit as numpy's operations give them."""
    from formation_env.core import accel, make_formation

    if not accel.numba_available():
        pytest.skip("numba is not installed")
    coords = make_formation("disc", n).coords
    rng = np.random.default_rng(n)
    p = (coords[None] * rng.uniform(0.5, 2.0, (300, 1, 1)) + rng.normal(0, 0.3, (300, n, 2))
         + rng.uniform(-50, 50, (300, 1, 2)))
    p[:5] = coords  # formed: residuals at round-off level
    accel.use_numba(True)
    assert metrics._compiled(p)  # the states take the compiled path
    for mirror in (False, True):
        accel.use_numba(False)
        want = metrics.shape_fit(p, coords, mirror)
        accel.use_numba(True)
        got = metrics.shape_fit(p, coords, mirror)
        for a, b in zip(want, got):
            assert a.tobytes() == b.tobytes()
    assert got[1][:5].max() < 1e-12 and got[1][5:].min() > 1e-3
    batched = metrics.shape_fit(p, coords[None], True)  # a batch of one shape: numpy's broadcasting
    assert all(a.tobytes() == b.tobytes() for a, b in zip(batched, got))
