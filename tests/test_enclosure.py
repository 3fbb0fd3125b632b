"""A deformable body's new cells must not take in another body's particle (remesh/enclosure.py).

Serial tests (every MPI rank runs them on its own). Lengths in spacings (h = 1). The
geometry is the die filling's: a powder cell whose boundary edge is a chord 2.56 h long
(circumradius 1.295 h, just below alpha h = 1.3 h) with a die particle 0.19 h inside it.
"""
import numpy as np
import pytest

from pfem_dolfinx.remesh import alpha_shape_triangles
from pfem_dolfinx.remesh.alpha_shape import triangulation_of
from pfem_dolfinx.remesh.enclosure import (ENCLOSED_DEPTH, cells_containing,
                                           distance_to_edges, enclosing_cells, new_cells)
from pfem_dolfinx.scene_checks import particles_inside_body

pytestmark = pytest.mark.filterwarnings("error")

ALPHA = 1.3
# Q1, Q2 (the chord's ends), T above the chord's middle, U: the cell Q2-U-T next to it;
# V: the apex of another cell over the same chord (test_penetrated_by_motion_is_kept)
BODY = np.array([[0.0, 0.0], [2.56, 0.0], [1.28, 1.1], [3.84, 1.1], [1.0, 1.2]])
CHORD_CELL = [0, 1, 2]
OLD_CELL = [1, 3, 2]


def shapes():
    """(new alpha shape of Q1, Q2, T, U, previous shape without the chord's cell)."""
    tri = alpha_shape_triangles(BODY[:4], 1.0, ALPHA)
    assert {tuple(sorted(c)) for c in tri.cells.tolist()} == {(0, 1, 2), (1, 2, 3)}
    previous = triangulation_of(BODY[:4], np.array([OLD_CELL]))
    return tri, previous


def chord_cell_row(tri):
    return int(np.flatnonzero((np.sort(tri.cells, axis=1) == CHORD_CELL).all(axis=1))[0])


def test_new_cell_over_another_bodys_particle_is_dropped():
    """The die particle 0.19 h under the chord was outside the previous mesh: born
    0.19 h deep, more than 0.02 h: the chord's cell goes, and with it the enclosure."""
    tri, previous = shapes()
    new = new_cells(tri.cells, previous.cells, 4)
    assert new.sum() == 1 and new[chord_cell_row(tri)]
    foreign = np.array([[1.28, 0.19]])
    drop = enclosing_cells(BODY[:4], np.ones(4), tri, new, foreign, previous)
    assert drop.tolist() == [i == chord_cell_row(tri) for i in range(len(tri.cells))]
    kept = triangulation_of(BODY[:4], tri.cells[~drop])
    points = np.vstack([BODY[:4], foreign])
    assert not particles_inside_body(points, kept.cells, kept.boundary_edges,
                                     kept.boundary_particles, foreign)[0]


def test_touching_particle_and_old_cells_are_kept():
    """A particle within the margin (0.01 h < 0.02 h under the chord, the order of a
    penalty contact's penetration) and a deep one in an old cell (the contact's business)
    leave the mesh alone."""
    tri, previous = shapes()
    new = new_cells(tri.cells, previous.cells, 4)
    shallow = np.array([[1.28, 0.5 * ENCLOSED_DEPTH]])
    assert not enclosing_cells(BODY[:4], np.ones(4), tri, new, shallow, previous).any()
    in_old_cell = np.array([[2.56, 0.6]])          # inside Q2-U-T, 0.45 h deep
    assert cells_containing(BODY[:4], tri.cells, in_old_cell)[0] >= 0
    assert not enclosing_cells(BODY[:4], np.ones(4), tri, new, in_old_cell, previous).any()


def test_penetrated_by_motion_is_kept():
    """A particle that was 0.19 h deep in the previous mesh (a cell over the same chord
    with another apex, V) is as deep in the new one: the increase is 0, nothing goes."""
    tri, _ = shapes()
    cells = tri.cells
    previous = triangulation_of(BODY, np.array([[0, 1, 4], OLD_CELL]))
    new = new_cells(cells, previous.cells, 5)
    assert new[chord_cell_row(tri)]
    foreign = np.array([[1.28, 0.19]])
    drop = enclosing_cells(BODY, np.ones(5), tri, new, foreign, previous)
    assert not drop.any()
    # without the previous mesh the same particle counts as born 0.19 h deep
    assert enclosing_cells(BODY, np.ones(5), tri, new, foreign).sum() == 1


def test_point_location_and_edge_distance_match_brute_force():
    """cells_containing and distance_to_edges (k nearest by centroid / midpoint) against
    every cell and every edge, on a jittered grid's alpha shape and random queries."""
    rng = np.random.default_rng(3)
    x, y = np.meshgrid(np.arange(12.0), np.arange(8.0))
    points = np.column_stack([x.ravel(), y.ravel()]) + rng.uniform(-0.2, 0.2, (96, 2))
    tri = alpha_shape_triangles(points, 1.0, ALPHA)
    queries = rng.uniform([-1.0, -1.0], [12.0, 8.0], (400, 2))
    a, b, c = (points[tri.cells[:, i]] for i in range(3))

    def side(p, q, r):
        return (q[None, :, 0] - p[None, :, 0]) * (r[:, None, 1] - p[None, :, 1]) - \
               (q[None, :, 1] - p[None, :, 1]) * (r[:, None, 0] - p[None, :, 0])
    inside = (side(a, b, queries) >= 0) & (side(b, c, queries) >= 0) & (side(c, a, queries) >= 0)
    found = cells_containing(points, tri.cells, queries)
    assert np.array_equal(found >= 0, inside.any(axis=1))
    hit = found >= 0
    assert inside[np.flatnonzero(hit), found[hit]].all()

    e0, e1 = points[tri.boundary_edges[:, 0]], points[tri.boundary_edges[:, 1]]
    d = e1 - e0
    t = np.clip(np.einsum("qed,ed->qe", queries[:, None] - e0[None], d) / (d * d).sum(1), 0, 1)
    brute = np.linalg.norm(queries[:, None] - (e0[None] + t[..., None] * d[None]), axis=2).min(1)
    near = brute < 2.0      # the rule asks for points inside the body, near its surface
    assert np.allclose(distance_to_edges(points, tri.boundary_edges, queries)[near],
                       brute[near], rtol=0, atol=1e-12)
