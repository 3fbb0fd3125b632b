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


def _keys(cells):
    cells = np.sort(cells, axis=1)
    return set(map(tuple, cells.tolist()))


def test_particle_mesh_owns_each_rank0_cell_once_and_ghosts_its_facet_neighbours():
    """create_particle_mesh on the ranks of the run (1, 2 under mpiexec): the owned cells
    of all ranks are rank 0's cells, each once, in the parts coordinate bisection gives;
    a rank's ghosts are the cells of other ranks sharing a facet with its own; nodes sit
    at their particles. Only rank 0's arguments count (the others pass none)."""
    from mpi4py import MPI

    from pfem_dolfinx import mesh as pmesh
    comm = MPI.COMM_WORLD
    points, cells = _cloud(n=600, seed=3)
    args = (points, cells) if comm.rank == 0 else (np.zeros((0, 2)), None)
    m = pmesh.create_particle_mesh(comm, pmesh.ufl_domain(), *args)
    owned = m.cell_particles[:m.n_owned_cells]
    gathered = comm.allgather(owned)
    assert sum(map(len, gathered)) == len(cells)
    assert set().union(*map(_keys, gathered)) == _keys(cells)
    owner = coordinate_bisection(points[cells].mean(axis=1), comm.size)
    assert _keys(owned) == _keys(cells[owner == comm.rank])
    ghost_cell, ghost_rank = facet_ghosts(cells, owner, len(points), 8)
    assert _keys(m.cell_particles[m.n_owned_cells:]) == _keys(cells[ghost_cell[ghost_rank == comm.rank]])
    assert np.allclose(m.mesh.geometry.x[:, :2], points[m.node_particle], rtol=0, atol=1e-15)
