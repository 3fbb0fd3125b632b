"""Repair the previous alpha shape by edge flips (Lawson) instead of a new Delaunay.

Once a deforming body's cells start to flip (a bending beam: a few diagonals per step),
the reuse test (reuse.py) fails on a handful of shared edges and the full pipeline
re-runs Qhull on every particle of the body, the one serial stage of a parallel run
(0.7 s at 1e5 particles). Lawson's algorithm does the same job locally: flip every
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

Cost (1e5-particle grid, one core): 0.19-0.24 s when anything from 85 % to all of the
cells change (noise 0.2-2 % of the spacing, a shear of 5 %: 2 rounds each), against
0.63-0.82 s for Qhull and the alpha test, plus the hysteresis, of the same clouds.

Written here rather than taken from a library: scipy's Delaunay (Qhull) has no
incremental repair of a given triangulation, and the flips are a few vectorised numpy
operations on the cell arrays.
"""
import dataclasses

import numpy as np

from pfem_dolfinx.remesh.alpha_shape import Triangulation, triangle_areas
from pfem_dolfinx.remesh.reuse import CellTopology, delaunay_within, kept_alpha_shape

__all__ = ["MAX_FLIP_ROUNDS", "flipped_alpha_shape"]

# A round costs about a twentieth of a Qhull of the same particles (a new CellTopology);
# uniform shear up to 1.5 and noise up to 10 % of the spacing took 2-3 rounds.
MAX_FLIP_ROUNDS = 8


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


def _boundary_owners(cells, boundary_edges, n_points):
    """Row of `cells` holding each directed boundary edge a -> b."""
    local = np.arange(3)
    a, b = cells[:, local].ravel(), cells[:, (local + 1) % 3].ravel()
    directed = a * np.int64(n_points) + b
    order = np.argsort(directed)
    wanted = boundary_edges[:, 0] * np.int64(n_points) + boundary_edges[:, 1]
    return order[np.searchsorted(directed[order], wanted)] // 3


def flipped_alpha_shape(points, h, alpha, previous: Triangulation, angle_tolerance,
                        topology: CellTopology | None = None):
    """The previous alpha shape with its non-Delaunay shared edges flipped (module
    docstring), at the new positions `points`, or None when flips cannot give the alpha
    shape. Arguments as in reuse.kept_alpha_shape. The returned cells are a new array
    (previous.cells when no edge needed a flip); boundary edges, isolated and boundary
    particles are previous's."""
    points = np.asarray(points, dtype=np.float64)
    cells, n = previous.cells, len(points)
    if not np.isfinite(points).all() or (triangle_areas(points, cells, signed=True) <= 0.0).any():
        return None
    topo = topology if topology is not None else CellTopology.of(previous, n)
    tri = previous
    for _ in range(MAX_FLIP_ROUNDS):
        (p, q), (c, d) = topo.interior_edges.T, topo.opposite.T
        bad = np.flatnonzero(~delaunay_within(points, p, q, c, d, angle_tolerance))
        if not len(bad):
            break
        bad = bad[_independent(topo.interior_edges[bad], topo.edge_cells[bad], len(cells))]
        cells = _flip(points, cells, p[bad], q[bad], c[bad], d[bad], topo.edge_cells[bad])
        tri = dataclasses.replace(
            previous, cells=cells,
            boundary_edge_cells=_boundary_owners(cells, previous.boundary_edges, n))
        topo = CellTopology.of(tri, n)
    else:
        return None
    return kept_alpha_shape(points, h, alpha, tri, angle_tolerance, topo)
