"""remesh/reuse.py: the previous alpha shape is kept exactly when the full pipeline
(Delaunay + alpha shape + hysteresis) would give it again, and never otherwise."""
import numpy as np

from pfem_dolfinx.remesh import alpha_shape_triangles
from pfem_dolfinx.remesh.hysteresis import keep_previous_diagonals
from pfem_dolfinx.remesh.reuse import CellTopology, SplitBalance, kept_alpha_shape
from pfem_dolfinx.keys import cell_keys

H, ALPHA, TOLERANCE = 0.1, 1.3, 0.05


def grid(nx=20, ny=6):
    x, y = np.meshgrid(np.arange(nx + 1) * H, np.arange(ny + 1) * H)
    return np.column_stack([x.ravel(), y.ravel()])


def full_pipeline_cells(points, previous):
    """What Remesher.triangulate computes without the reuse shortcut."""
    tri = alpha_shape_triangles(points, H, ALPHA)
    return keep_previous_diagonals(points, tri.cells, previous.cells, TOLERANCE)


def same_cells(a, b, n):
    return np.array_equal(np.sort(cell_keys(a, n)), np.sort(cell_keys(b, n)))


def test_small_motion_keeps_the_cells_and_agrees_with_the_full_pipeline():
    points = grid()
    previous = alpha_shape_triangles(points, H, ALPHA)
    rng = np.random.default_rng(1)
    moved = points + rng.normal(scale=0.005 * H, size=points.shape)
    kept = kept_alpha_shape(moved, H, ALPHA, previous, TOLERANCE)
    assert kept is not None and kept.cells is previous.cells
    assert same_cells(full_pipeline_cells(moved, previous), previous.cells, len(points))
    # the boundary normals are those of the moved particles
    tangent = moved[kept.boundary_edges[:, 1]] - moved[kept.boundary_edges[:, 0]]
    assert np.allclose((kept.edge_normals * tangent).sum(axis=1), 0.0, atol=1e-12)


def test_decisions_match_the_full_pipeline_over_random_motions():
    """Where the shortcut keeps the cells the full pipeline returns the same cells; it
    may decline where the full pipeline would also have kept them (it never did here)."""
    points = grid()
    previous = alpha_shape_triangles(points, H, ALPHA)
    topology = CellTopology.of(previous, len(points))
    rng = np.random.default_rng(2)
    kept_count = 0
    for amplitude in np.repeat([0.002, 0.02, 0.05, 0.1, 0.2], 8):
        moved = points + rng.normal(scale=amplitude * H, size=points.shape)
        kept = kept_alpha_shape(moved, H, ALPHA, previous, TOLERANCE, topology)
        full_same = same_cells(full_pipeline_cells(moved, previous), previous.cells, len(points))
        if kept is not None:
            kept_count += 1
            assert full_same, f"kept cells the full pipeline changes (amplitude {amplitude})"
        else:
            assert not full_same, f"declined cells the full pipeline keeps (amplitude {amplitude})"
    assert 8 <= kept_count < 40     # both outcomes occur


def test_a_particle_approaching_the_boundary_makes_new_cells():
    """A loose particle 0.6 h above the top row gets Delaunay triangles that pass the
    alpha test: the previous cells are not the alpha shape any more."""
    body = grid()
    loose = np.array([[1.05, 0.6 + 3 * H]])
    points = np.vstack([body, loose])
    previous = alpha_shape_triangles(points, H, ALPHA)
    assert len(previous.isolated) == 1
    points[-1, 1] = 0.6 + 0.6 * H
    assert kept_alpha_shape(points, H, ALPHA, previous, TOLERANCE) is None
    assert not same_cells(full_pipeline_cells(points, previous), previous.cells, len(points))


def test_a_flip_beyond_the_tolerance_or_a_stretched_cell_is_not_kept():
    points = grid()
    previous = alpha_shape_triangles(points, H, ALPHA)
    sheared = points.copy()
    sheared[:, 0] += 0.4 * points[:, 1]           # diagonals of one family stop being Delaunay
    assert kept_alpha_shape(sheared, H, ALPHA, previous, TOLERANCE) is None
    stretched = points * np.array([1.0, 2.5])     # R = sqrt(1 + 2.5^2) h / 2 = 1.35 h > 1.3 h
    assert kept_alpha_shape(stretched, H, ALPHA, previous, TOLERANCE) is None


def test_the_test_split_over_ranks_gives_the_serial_verdict():
    """comm: each rank tests its share of the cells and edges (and the last one (iv));
    the combined verdict must be the serial one, for kept and declined clouds alike
    (on 1 rank the split is the whole)."""
    from mpi4py import MPI
    comm = MPI.COMM_WORLD
    points = grid()
    previous = alpha_shape_triangles(points, H, ALPHA)
    rng = np.random.default_rng(3)
    verdicts = []
    adapted = SplitBalance()
    for amplitude in np.repeat([0.002, 0.05, 0.2], 4):
        moved = comm.bcast(points + rng.normal(scale=amplitude * H, size=points.shape))
        serial = kept_alpha_shape(moved, H, ALPHA, previous, TOLERANCE)
        # equal shares, the last rank's share adapted from the times, and the extremes
        for balance in (None, adapted, SplitBalance(0.0), SplitBalance(1.0 / comm.size)):
            split = kept_alpha_shape(moved, H, ALPHA, previous, TOLERANCE, comm=comm,
                                     balance=balance)
            assert (serial is None) == (split is None), f"amplitude {amplitude}, {balance}"
            if split is not None:
                assert split.cells is previous.cells
                assert np.array_equal(split.edge_normals, serial.edge_normals)
        verdicts.append(serial is None)
    assert any(verdicts) and not all(verdicts)      # both outcomes occur
    if comm.size > 1:     # the kept clouds adapted it, the same on every rank
        assert adapted.last_share is not None
        assert comm.allgather(adapted.last_share) == [adapted.last_share] * comm.size


def test_split_balance_shares_and_update():
    """The shares partition [0, 1]; with (iv) as costly as a third of (i)-(iii) the
    update moves the last rank's share to where the ranks finish together."""
    assert np.allclose(SplitBalance().bounds(1), [0.0, 1.0])
    assert np.allclose(SplitBalance().bounds(2), [0.0, 0.5, 1.0])
    assert np.allclose(SplitBalance(0.1).bounds(3), [0.0, 0.45, 0.9, 1.0])
    balance = SplitBalance()
    for _ in range(30):      # two ranks, (i)-(iii) 1 s in all, (iv) 1/3 s
        s = np.diff(balance.bounds(2))
        balance.update(np.array([s[0], s[1] + 1.0 / 3.0]))
    s = np.diff(balance.bounds(2))
    assert abs(s[0] - (s[1] + 1.0 / 3.0)) < 1e-6        # they finish together
    assert abs(balance.last_share - 1.0 / 3.0) < 1e-6
