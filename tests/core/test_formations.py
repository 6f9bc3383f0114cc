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


# ------------------------------------------------------------- interaction graphs
def _hinge():
    """K4 on 0-3 (one edge more than it needs) and a triangle 3-4-5 on a shared vertex:
    2N − 3 = 9 edges, yet the triangle turns about agent 3."""
    k4 = [(i, j) for i in range(4) for j in range(i + 1, 4)]
    return k4 + [(3, 4), (4, 5), (3, 5)]


def test_formations_are_complete_unless_given_a_graph():
    f = paper_triangle()
    assert f.complete and f.edges is None
    assert len(f.graph_edges) == 15  # all pairs
    g = f.with_graph("delaunay")
    assert not g.complete and g != f and g == f.with_graph("delaunay")
    assert g.with_graph(None) == f


@pytest.mark.parametrize("graph, n", [("delaunay", 40), (4, 24), ("delaunay", 1000)])
def test_generated_graphs_are_rigid_and_sparse(graph, n):
    shape = "circle" if graph == 4 else "disc"
    f = make_formation(shape, n, spacing=1.0, graph=graph)
    assert 2 * n - 3 <= len(f.edges) < 3 * n  # rigid needs 2N − 3; a triangulation < 3N
    assert np.all(f.edges[:, 0] < f.edges[:, 1])
    if graph == "delaunay":  # a lattice triangulation: inside, every edge is one spacing long
        length = f.distances[f.edges[:, 0], f.edges[:, 1]]
        assert length.min() > 1 - 1e-9 and np.mean(np.abs(length - 1) < 1e-9) > 0.9


def test_an_edge_list_with_enough_edges_can_still_be_flexible():
    coords = np.random.default_rng(1).random((6, 2)) * 3
    with pytest.raises(ValueError, match=r"flexible: its rigidity matrix has rank 8 < 2N − 3 = 9"):
        Formation(coords, "hinge", _hinge())
    rigid = _hinge()[:-1] + [(2, 4), (1, 5)]  # brace the triangle to the K4 instead
    assert len(Formation(coords, "braced", rigid).edges) == 10


def test_graphs_with_too_few_edges_or_in_pieces_are_refused():
    coords = np.random.default_rng(2).random((6, 2)) * 3
    ring = [(i, (i + 1) % 6) for i in range(6)]
    with pytest.raises(ValueError, match="flexible: 6 edges, but a rigid graph on N = 6 agents "
                                         "needs at least 2N − 3 = 9"):
        Formation(coords, "ring", ring)
    two = [(0, 1), (1, 2), (0, 2), (3, 4), (4, 5), (3, 5)]
    with pytest.raises(ValueError, match="disconnected .2 parts; e.g. agent 3 is not linked"):
        Formation(coords, "two", two)
    with pytest.raises(ValueError, match=r"edge \(2, 9\) has an index out of range; agents are 0..5"):
        Formation(coords, "x", ring + [(2, 9)])
    with pytest.raises(ValueError, match=r"edge \(4, 4\) joins agent 4 to itself"):
        Formation(coords, "x", ring + [(4, 4)])
    with pytest.raises(ValueError, match="shape"):
        Formation(coords, "x", [0, 1, 2])
    with pytest.raises(ValueError, match="'delaunay', an int k"):
        paper_triangle().with_graph("voronoi")


def test_the_sparse_rigidity_check_finds_a_dangling_agent():
    # N = 160 takes the sparse path (eigenvalues of RᵀR): agent 80 keeps one edge, so it can
    # swing about its neighbour although the graph still has more than 2N − 3 edges.
    f = make_formation("disc", 160, graph="delaunay")
    at = np.flatnonzero((f.edges == 80).any(1))
    edges = np.delete(f.edges, at[1:], axis=0)
    assert len(edges) >= 2 * 160 - 3
    with pytest.raises(ValueError, match="flexible: its rigidity matrix has rank 316 < 2N − 3 = 317"):
        Formation(f.coords, "dangling", edges)


def test_the_neighbour_table_lists_each_agents_graph_neighbours_padded_with_itself():
    coords = np.random.default_rng(1).random((6, 2)) * 3
    f = Formation(coords, "braced", _hinge()[:-1] + [(2, 4), (1, 5)])
    nbr, desired, degree = f.neighbour_table()
    assert nbr.shape == (6, degree.max())
    for i in range(6):
        mine = sorted({int(b) for a, b in f.edges if a == i} | {int(a) for a, b in f.edges if b == i})
        assert nbr[i, : degree[i]].tolist() == mine
        assert (nbr[i, degree[i]:] == i).all() and (desired[i, degree[i]:] == 0).all()
        np.testing.assert_array_equal(desired[i, : degree[i]], f.distances[i, mine])
    assert degree.sum() == 2 * len(f.edges)
