"""Recursive coordinate bisection and shared-facet ghosts of the rank-0 cells."""
import numpy as np
import pytest
from scipy.spatial import Delaunay

from pfem_dolfinx.partition import coordinate_bisection, facet_ghosts, owner_and_ghost_lists


def _cloud(n=400, seed=1):
    rng = np.random.default_rng(seed)
    points = rng.random((n, 2)) * [3.0, 1.0]
    return points, Delaunay(points).simplices.astype(np.int64)


@pytest.mark.parametrize("nparts", [1, 2, 3, 5, 8])
def test_bisection_balances_parts(nparts):
    points, _ = _cloud()
    part = coordinate_bisection(points, nparts)
    sizes = np.bincount(part, minlength=nparts)
    assert len(sizes) == nparts
    assert sizes.max() - sizes.min() <= nparts.bit_length()   # one per level of rounding


def test_bisection_cuts_across_the_longer_side():
    """A 3 x 1 box in two: the cut is a vertical line at the median x."""
    points, _ = _cloud()
    part = coordinate_bisection(points, 2)
    assert points[part == 0, 0].max() <= points[part == 1, 0].min()


def _brute_force_ghosts(cells, owner):
    edges = {}
    for c, tri in enumerate(cells):
        for a, b in ((0, 1), (1, 2), (2, 0)):
            edges.setdefault(frozenset((tri[a], tri[b])), []).append(c)
    pairs = set()
    for sharing in edges.values():
        for c in sharing:
            pairs |= {(c, int(owner[d])) for d in sharing if owner[d] != owner[c]}
    return sorted(pairs)


@pytest.mark.parametrize("nparts", [2, 3, 4])
def test_ghosts_are_the_facet_neighbours_on_other_ranks(nparts):
    points, cells = _cloud()
    owner = coordinate_bisection(points[cells].mean(axis=1), nparts)
    cell, rank = facet_ghosts(cells, owner, len(points), 8)
    assert sorted(zip(cell.tolist(), rank.tolist())) == _brute_force_ghosts(cells, owner)


def test_ghosts_of_several_cells_on_one_facet():
    """Interface elements: three cells on the facet 0-1, each of a different owner."""
    cells = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    owner = np.array([0, 1, 2], np.int32)
    cell, rank = facet_ghosts(cells, owner, 5, 8)
    assert sorted(zip(cell.tolist(), rank.tolist())) == _brute_force_ghosts(cells, owner)
    assert len(cell) == 6


def test_adjacency_lists_owner_first():
    owner = np.array([1, 0, 0, 1], np.int32)
    data, offsets = owner_and_ghost_lists(owner, np.array([0, 2, 2]), np.array([0, 1, 2], np.int32))
    rows = [data[offsets[i]:offsets[i + 1]].tolist() for i in range(4)]
    assert rows == [[1, 0], [0], [0, 1, 2], [1]]
