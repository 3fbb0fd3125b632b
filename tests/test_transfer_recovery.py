"""transfer.py Step II: the patch recovery reproduces a linear increment field exactly at
every particle (boundary ones too) and its lumped projection is the area-weighted mean,
with the cells split over the ranks as the owned cells of a mesh are."""
import numpy as np
from mpi4py import MPI

from pfem_dolfinx.remesh import alpha_shape_triangles, triangle_areas
from pfem_dolfinx.transfer import patch_recovered_increments, smoothed_increments

H = 0.1


def cloud(nx=24, ny=9, seed=3):
    x, y = np.meshgrid(np.arange(nx + 1) * H, np.arange(ny + 1) * H)
    points = np.column_stack([x.ravel(), y.ravel()])
    return points + np.random.default_rng(seed).uniform(-0.15, 0.15, points.shape) * H


def linear_field(y):
    """Five components c_j + g_j . y (a plane per component)."""
    c = np.array([1.0, -2.0, 0.5, 3.0, 0.25])
    g = np.array([[0.3, -1.1], [2.0, 0.4], [-0.7, 0.9], [0.0, 1.5], [1.2, -0.3]])
    return c + y @ g.T


def owned_share(comm, cells):
    """Every rank owns a contiguous block of the cells (each cell on one rank)."""
    bounds = np.arange(comm.size + 1) * len(cells) // comm.size
    return slice(bounds[comm.rank], bounds[comm.rank + 1])


def test_linear_increments_are_recovered_exactly_and_lumped_is_the_weighted_mean():
    comm = MPI.COMM_WORLD
    x = cloud()
    n = len(x)
    cells = alpha_shape_triangles(x, H, 1.4).cells
    areas = triangle_areas(x, cells)
    increments = linear_field(x[cells].mean(axis=1))
    mine = owned_share(comm, cells)
    recovered, lumped = patch_recovered_increments(comm, cells[mine], increments[mine],
                                                   areas[mine], x, np.full(n, H), n)
    # a plane through the centroid values is the field itself: exact up to round-off
    assert np.abs(recovered - linear_field(x)).max() < 1e-12
    reference, _ = smoothed_increments(MPI.COMM_SELF, cells, increments, areas, n)
    assert np.abs(lumped - reference).max() < 1e-12
    # every rank holds the same result
    assert np.array_equal(comm.bcast(recovered, root=0), recovered)
    # the lumped projection of a plane is not exact at the boundary (one-sided mean):
    # the recovery is what fixes that
    assert np.abs(lumped - linear_field(x)).max() > 1e-3
