"""remesh/repair.py: flipping the previous cells' non-Delaunay edges gives the cells of the
full pipeline (Delaunay + alpha shape + hysteresis), or None where flips cannot."""
import numpy as np
import pytest

from pfem_dolfinx.remesh import alpha_shape_triangles, signed_areas
from pfem_dolfinx.remesh.repair import flip_repair, flipped_alpha_shape
from pfem_dolfinx.remesh.reuse import CellTopology, kept_alpha_shape, kept_shape_test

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


def adjacency_consistent(topo: CellTopology, tri) -> bool:
    """topo is the adjacency of tri's cells: the same edges, opposite vertices, cells and
    boundary thirds as CellTopology.of(tri) (each edge's two sides in either order), and
    tri's boundary edges are owned by cells holding them."""
    ref = CellTopology.of(tri, topo.n_points)
    n = topo.n_points

    def per_edge(t):
        order = np.argsort(t.interior_edges[:, 0] * n + t.interior_edges[:, 1])
        swap = (t.opposite[order, 0] > t.opposite[order, 1])[:, None]
        opposite = np.where(swap, t.opposite[order][:, ::-1], t.opposite[order])
        cells = np.where(swap, t.edge_cells[order][:, ::-1], t.edge_cells[order])
        return t.interior_edges[order], opposite, np.sort(tri.cells[cells], axis=2)
    same = all(np.array_equal(a, b) for a, b in zip(per_edge(topo), per_edge(ref)))
    same &= np.array_equal(topo.boundary_third, ref.boundary_third)
    owner = tri.cells[tri.boundary_edge_cells]
    held = np.zeros(len(owner), bool)
    for k in range(3):
        held |= (owner[:, k] == tri.boundary_edges[:, 0]) & (owner[:, (k + 1) % 3] == tri.boundary_edges[:, 1])
    return bool(same and held.all())


def test_flips_from_the_failed_edges_are_the_flips_of_all_edges():
    """Started from the edges the kept-shape test failed (collect=True), the local flips
    and the test of what they changed give the same cells, or the same None, as flips
    tested on every edge and the whole test after them, with the updated adjacency
    equal to a rebuilt one: on motions up to 25 % of the spacing, where flips go on for
    several rounds and touch the boundary."""
    points = grid(30, 8)
    previous = alpha_shape_triangles(points, H, ALPHA)
    topology = CellTopology.of(previous, len(points))
    rng = np.random.default_rng(7)
    repaired = 0
    for amplitude in np.repeat([0.05, 0.1, 0.15, 0.25], 10):
        moved = points + rng.normal(scale=amplitude * H, size=points.shape)
        test = kept_shape_test(moved, H, ALPHA, previous, TOLERANCE, topology, collect=True)
        if test.bad_edges is None:
            continue
        local = flip_repair(moved, H, ALPHA, previous, TOLERANCE, topology, test.bad_edges)
        everywhere = flip_repair(moved, H, ALPHA, previous, TOLERANCE, topology)
        assert (local is None) == (everywhere is None)
        if local is not None:
            repaired += 1
            assert np.array_equal(local.shape.cells, everywhere.shape.cells)
            assert np.array_equal(local.shape.boundary_edge_cells,
                                  everywhere.shape.boundary_edge_cells)
            assert same_cells(local.shape.cells, full_pipeline_cells(moved, previous), len(points))
            assert adjacency_consistent(local.topology, local.shape)
            assert local.topology.cells is local.shape.cells
    assert repaired >= 10, f"only {repaired} motions were repaired: the test tests little"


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
    (Remesher.kept_shapes), the second on rank 0 alone."""
    from mpi4py import MPI

    import pfem_dolfinx as pfem
    from conftest import cantilever_body
    from pfem_dolfinx.keys import cell_keys

    comm = MPI.COMM_WORLD
    runs = []
    for repair in (True, False):
        # without: no flips, and the kept shape tested on rank 0 alone
        shortcuts = pfem.RemeshShortcuts() if repair else \
            pfem.RemeshShortcuts(flip_repair=False, split_test=False)
        sim = pfem.Simulation(pfem.Scene([cantilever_body(0.05)], gravity=(0.0, -9.81)),
                              dt=0.01, remesh="always", progress=False, shortcuts=shortcuts,
                              comm=comm)
        keys, sources = [], []
        for _ in range(80):
            sources.append(sim.step().alpha_shapes["beam"])
            if comm.rank == 0:
                keys.append(np.sort(cell_keys(sim.current_cells(), len(sim.particles.x))))
            # the adjacency each rank keeps for the next step's test is the cells'
            previous, topology = sim.cell_topology("beam")
            assert adjacency_consistent(topology, previous)
        runs.append((keys, sim.particles.x.copy(), sources.count("flipped"),
                     sources.count("kept, split test")))
    (with_keys, with_x, flips, shared_keeps), (without_keys, without_x, _, _) = runs
    assert flips >= 1, "the run never repaired by flips: the test tests nothing"
    assert comm.size == 1 or shared_keeps >= 60, "the kept shape was not tested on all ranks"
    assert all(np.array_equal(a, b) for a, b in zip(with_keys, without_keys))
    assert np.abs(with_x - without_x).max() < 1e-12
