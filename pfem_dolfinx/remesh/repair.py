"""Repair the previous alpha shape by edge flips (Lawson) instead of a new Delaunay.

Once a deforming body's cells start to flip (a bending beam: a few diagonals per step),
the reuse test (reuse.py) fails on a handful of shared edges and the full pipeline
re-runs Qhull on every particle of the body, the one serial stage of a parallel run.
Lawson's algorithm does the same job locally (docs/method.md, section 2.3): flip every
shared edge p-q whose opposite angles sum to more than pi + tolerance (the Delaunay
criterion of hysteresis.py and reuse.py (ii)) into the other diagonal c-d of its quad,
and repeat until no edge needs it. Each flip lowers the triangulation lifted to the
paraboloid z = |x|^2, so the rounds end; a flipped edge has angle sum < pi - tolerance
and never flips back. Edges within the tolerance are kept, as the hysteresis keeps them.

The flips only touch shared edges, so the boundary, the isolated particles and every
vertex's membership are unchanged; the result is accepted only if it passes the whole
reuse test (i)-(iv) of reuse.py (alpha test, Delaunay within tolerance, no particle in a
boundary cell's circle, no new alpha triangle), which makes it a Delaunay sub-complex
with the alpha shape's boundary, i.e. what the full pipeline computes (up to the
choice of diagonal of quads co-circular within the tolerance). Otherwise - an inverted
cell, more than MAX_FLIP_ROUNDS rounds of flips, a boundary that changes - it returns
None and the caller runs the full pipeline.

The tests are local: a round of flips tests only the edges it may have changed, the
edges of the cells flipped and the bad edges left for later (the others kept their two
cells and passed before); the first round starts from the edges the kept-shape test
found failing (reuse.kept_shape_test with collect), and after the flips only the
changed cells, the boundary edges whose cell changed and, when a flip touches the
boundary, test (iv) are tested again (the rest passed that test). The adjacency of the
new cells (reuse.CellTopology, rebuilt after each round, as the next step's test needs
it) is returned with them. Its cost against Qhull's is in
benchmarks/results/implementation_notes.md.

Written here rather than taken from a library: scipy's Delaunay (Qhull) has no
incremental repair of a given triangulation, and the flips are a few vectorised numpy
operations on the cell arrays.
"""
import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from pfem_dolfinx.keys import pair_keys

from pfem_dolfinx.remesh.alpha_shape import (Triangulation, _outward_normals,
                                             boundary_edge_owners, triangle_areas)
from pfem_dolfinx.remesh.reuse import (CellTopology, _boundary_cells_delaunay, _cells_pass,
                                       _no_new_cells, delaunay_within, kept_alpha_shape)

__all__ = ["MAX_FLIP_ROUNDS", "FlipRepair", "flip_repair", "flipped_alpha_shape"]

# A round costs about a twentieth of a Qhull of the same particles (a new CellTopology);
# the deformations tried took 2-3 rounds (benchmarks/results/implementation_notes.md).
MAX_FLIP_ROUNDS = 8


@dataclass(frozen=True, eq=False)
class FlipRepair:
    """The repaired alpha shape and the adjacency of its cells (topology.cells is
    shape.cells)."""

    shape: Triangulation
    topology: CellTopology


def _independent(edges, edge_cells, n_cells):
    """Mask of the edges to flip together: each is the lowest-numbered candidate edge of
    both its cells, so no cell takes part in two flips of one round."""
    lowest = np.full(n_cells, len(edges), np.int64)
    ids = np.arange(len(edges))
    np.minimum.at(lowest, edge_cells[:, 0], ids)
    np.minimum.at(lowest, edge_cells[:, 1], ids)
    return (lowest[edge_cells[:, 0]] == ids) & (lowest[edge_cells[:, 1]] == ids)


def _flip(points, cells, p, q, c, d, edge_cells):
    """Replace the cells (p, q, c) and (q, p, d) of each row by (c, d, p) and (d, c, q),
    counter-clockwise. The quad is strictly convex (c and d each lie inside the other
    triangle's circumcircle), so both new cells have positive area."""
    cells = cells.copy()
    first, second = np.column_stack([c, d, p]), np.column_stack([d, c, q])
    for new in (first, second):
        clockwise = triangle_areas(points, new, signed=True) < 0.0
        new[clockwise] = new[clockwise][:, [0, 2, 1]]
    cells[edge_cells[:, 0]] = first
    cells[edge_cells[:, 1]] = second
    return cells


def flipped_alpha_shape(points, h, alpha, previous: Triangulation, angle_tolerance,
                        topology: CellTopology | None = None, bad_edges=None):
    """The previous alpha shape with its non-Delaunay shared edges flipped (module
    docstring), at the new positions `points`, or None when flips cannot give the alpha
    shape. Arguments as in flip_repair. The returned cells are a new array
    (previous.cells when no edge needed a flip); boundary edges, isolated and boundary
    particles are previous's."""
    repair = flip_repair(points, h, alpha, previous, angle_tolerance, topology, bad_edges)
    return None if repair is None else repair.shape


def flip_repair(points, h, alpha, previous: Triangulation, angle_tolerance,
                topology: CellTopology | None = None, bad_edges=None) -> FlipRepair | None:
    """flipped_alpha_shape with the adjacency of the repaired cells (FlipRepair), or
    None. Arguments as in reuse.kept_alpha_shape; bad_edges: the KeptShapeTest.bad_edges
    of the test of `previous` at `points` with `topology` (collect=True), if known: the
    flips then start from them, and only what they change is tested again."""
    points = np.asarray(points, dtype=np.float64)
    h = np.broadcast_to(np.asarray(h, dtype=np.float64), (len(points),))
    n = len(points)
    if not np.isfinite(points).all():
        return None
    # (with bad_edges, test (i) passed: no cell is inverted)
    if bad_edges is None and (triangle_areas(points, previous.cells, signed=True) <= 0.0).any():
        return None
    first = topo = topology if topology is not None else CellTopology.of(previous, n)
    tri, cells = previous, previous.cells
    # sorted rows of topo.interior_edges, which CellTopology.of sorts by key: the lowest
    # row is the lowest key, whatever subset is tested (_independent)
    candidates = np.arange(len(topo.interior_edges)) if bad_edges is None else np.asarray(bad_edges)
    changed = []
    for _ in range(MAX_FLIP_ROUNDS):
        (p, q), (c, d) = topo.interior_edges[candidates].T, topo.opposite[candidates].T
        bad = candidates[~delaunay_within(points, p, q, c, d, angle_tolerance)]
        if not len(bad):
            break
        flip = _independent(topo.interior_edges[bad], topo.edge_cells[bad], len(cells))
        rows = topo.edge_cells[bad[flip]]
        changed.append(rows.ravel())
        (p, q), (c, d) = topo.interior_edges[bad[flip]].T, topo.opposite[bad[flip]].T
        cells = _flip(points, cells, p, q, c, d, rows)
        left = pair_keys(*topo.interior_edges[bad[~flip]].T, n)      # still to test
        tri = dataclasses.replace(previous, cells=cells, boundary_edge_cells=boundary_edge_owners(
            cells, previous.boundary_edges, n))
        topo = CellTopology.of(tri, n)
        near = np.flatnonzero(np.isin(topo.edge_cells, rows).any(axis=1))
        candidates = np.union1d(near, np.searchsorted(pair_keys(*topo.interior_edges.T, n), left))
    else:
        return None
    if not changed:      # nothing to flip (with bad_edges: a stale list; test it all)
        kept = kept_alpha_shape(points, h, alpha, previous, angle_tolerance, topo)
        return None if kept is None else FlipRepair(kept, topo)
    if bad_edges is None:
        kept = kept_alpha_shape(points, h, alpha, tri, angle_tolerance, topo)
        return None if kept is None else FlipRepair(kept, topo)
    if not _changes_pass(points, h, alpha, tri, angle_tolerance, topo, first,
                         np.unique(np.concatenate(changed))):
        return None
    return FlipRepair(dataclasses.replace(
        tri, edge_normals=_outward_normals(points, tri.boundary_edges)), topo)


def _changes_pass(points, h, alpha, tri, angle_tolerance, topo, before, changed):
    """Tests (i), (iii) and (iv) of reuse.py where flips changed what the kept-shape test
    had passed: (i) on the changed cells, (iii) on the boundary edges whose cell's third
    vertex changed, (iv) if a flipped cell has a vertex on the boundary (only then can a
    candidate triangle of (iv), all of whose vertices are outside the cells' interior,
    meet a changed cell). (ii) holds: the last round found no bad edge."""
    if not _cells_pass(points, h, alpha, tri.cells[changed]):
        return False
    tree = cKDTree(points, balanced_tree=False, compact_nodes=False)
    moved = np.flatnonzero(topo.boundary_third != before.boundary_third)
    a, b = tri.boundary_edges[moved].T
    if not _boundary_cells_delaunay(points, tree, a, b, topo.boundary_third[moved],
                                    angle_tolerance):
        return False
    on_boundary = np.isin(tri.cells[changed].ravel(), topo.outside).any()
    return not on_boundary or _no_new_cells(points, h, alpha, tree, topo)
