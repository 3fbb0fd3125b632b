"""remesh/repair.py: flipping the previous cells' non-Delaunay edges gives the cells of the
full pipeline (Delaunay + alpha shape + hysteresis), or None where flips cannot."""
import numpy as np
import pytest

from pfem_dolfinx.remesh import alpha_shape_triangles, signed_areas
from pfem_dolfinx.remesh.repair import flipped_alpha_shape
from pfem_dolfinx.remesh.reuse import kept_alpha_shape

from test_remesh_reuse import ALPHA, TOLERANCE, H, full_pipeline_cells, grid, same_cells


@pytest.mark.parametrize("shear", [0.1, 0.4, 0.8])
def test_a_sheared_grid_flips_to_the_full_pipeline_cells(shear):
    """A uniform shear s turns the squares into parallelograms: one family of diagonals
    stops being Delaunay (for s > tan(TOLERANCE) roughly) and every one of them flips."""
    points = grid(30, 8)
    previous = alpha_shape_triangles(points, H, ALPHA)
    sheared = points + np.column_stack([shear * points[:, 1], np.zeros(len(points))])
    assert kept_alpha_shape(sheared, H, ALPHA, previous, TOLERANCE) is None
    flipped = flipped_alpha_shape(sheared, H, ALPHA, previous, TOLERANCE)
    assert flipped is not None
    n = len(points)
    assert same_cells(flipped.cells, full_pipeline_cells(sheared, previous), n)
    assert not same_cells(flipped.cells, previous.cells, n)
    assert (signed_areas(sheared, flipped.cells) > 0.0).all()
    # flips leave the boundary alone: the same directed edges, owned by cells holding them
    assert np.array_equal(flipped.boundary_edges, previous.boundary_edges)
    owner = flipped.cells[flipped.boundary_edge_cells]
    edges = flipped.boundary_edges
    for k in range(3):
        holds = (owner[:, k] == edges[:, 0]) & (owner[:, (k + 1) % 3] == edges[:, 1])
        owner_ok = holds if k == 0 else owner_ok | holds
    assert owner_ok.all()


def test_random_motions_agree_with_the_full_pipeline():
    """Where flips give an alpha shape it is the full pipeline's; they give one in most
    motions up to 10 % of the spacing (what a step does) and none when particles jump
    by 30 %, where the boundary itself changes."""
    points = grid(30, 8)
    previous = alpha_shape_triangles(points, H, ALPHA)
    rng = np.random.default_rng(4)
    found = {}
    for amplitude in np.repeat([0.01, 0.05, 0.1, 0.3], 6):
        moved = points + rng.normal(scale=amplitude * H, size=points.shape)
        flipped = flipped_alpha_shape(moved, H, ALPHA, previous, TOLERANCE)
        found[amplitude] = found.get(amplitude, 0) + (flipped is not None)
        if flipped is not None:
            assert same_cells(flipped.cells, full_pipeline_cells(moved, previous), len(points))
    assert found[0.01] == 6 and found[0.05] >= 4 and found[0.3] == 0


def test_unchanged_cells_come_back_unflipped():
    points = grid(10, 4)
    previous = alpha_shape_triangles(points, H, ALPHA)
    flipped = flipped_alpha_shape(points, H, ALPHA, previous, TOLERANCE)
    assert flipped is not None and flipped.cells is previous.cells


def test_an_inverted_cell_or_a_new_boundary_is_left_to_the_full_pipeline():
    points = grid(10, 4)
    previous = alpha_shape_triangles(points, H, ALPHA)
    inverted = points.copy()
    inverted[12] += np.array([1.5 * H, 1.5 * H])   # an interior particle jumps past a neighbour
    assert flipped_alpha_shape(inverted, H, ALPHA, previous, TOLERANCE) is None
    # a loose particle coming close to the top row makes new alpha triangles
    loose = np.vstack([points, [[0.55, 0.4 + 3 * H]]])
    previous = alpha_shape_triangles(loose, H, ALPHA)
    loose[-1, 1] = 0.4 + 0.6 * H
    assert flipped_alpha_shape(loose, H, ALPHA, previous, TOLERANCE) is None
    assert not same_cells(full_pipeline_cells(loose, previous), previous.cells, len(loose))


def test_the_bending_cantilever_remeshes_to_the_same_cells_with_and_without_flips():
    """In a run, the cells the flips give are the full pipeline's at every step: the
    cantilever (spacing 0.05, 2121 particles) under gravity for 80 steps, whose bending
    flips diagonals (twice), with the repair and with Qhull instead (measured at 25632
    particles too: the same cells in all 40 steps, positions equal to 9e-16 m). On more
    than one rank the first run also tests the kept shape on all ranks, each its share
    (Simulation._kept_shapes), the second on rank 0 alone."""
    from mpi4py import MPI

    import pfem_dolfinx as pfem
    from conftest import cantilever_body
    from pfem_dolfinx.transfer import cell_keys

    comm = MPI.COMM_WORLD
    runs = []
    for repair in (True, False):
        sim = pfem.Simulation(pfem.Scene([cantilever_body(0.05)], gravity=(0.0, -9.81)),
                              dt=0.01, remesh="always", progress=False, comm=comm)
        flips, shared_keeps = [0], [0]
        if repair:
            kept_shapes = sim._kept_shapes

            def counted_keeps():
                out = kept_shapes()
                shared_keeps[0] += sum(tri is not None for tri in out.values())
                return out
            sim._kept_shapes = counted_keeps
            original = sim._flipped_triangulation

            def counted(*args):
                tri = original(*args)
                flips[0] += tri is not None and tri.cells is not sim._triangulation[0][0].cells
                return tri
            sim._flipped_triangulation = counted
        else:
            sim._flipped_triangulation = lambda *args: None
            sim._kept_shapes = lambda: {}
        keys = []
        for _ in range(80):
            sim.step()
            if comm.rank == 0:
                keys.append(np.sort(cell_keys(sim.current_cells(), len(sim.particles.x))))
        runs.append((keys, sim.particles.x.copy(), comm.bcast(flips[0], root=0), shared_keeps[0]))
    (with_keys, with_x, flips, shared_keeps), (without_keys, without_x, _, _) = runs
    assert flips >= 1, "the run never repaired by flips: the test tests nothing"
    assert comm.size == 1 or shared_keeps >= 60, "the kept shape was not tested on all ranks"
    assert all(np.array_equal(a, b) for a, b in zip(with_keys, without_keys))
    assert np.abs(with_x - without_x).max() < 1e-12
