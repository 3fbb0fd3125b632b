"""Keep another body's material points out of a deformable body's new cells.

The alpha shape (alpha_shape.py) guesses a body's domain from its particles alone: a
Delaunay triangle is taken in when its circumradius is below alpha h. Nothing in that
test knows of the other bodies, so a new triangle may span a concave stretch of this
body's surface that another body fills (e.g. a powder cell whose boundary edge is a
chord across the rounded edge of a die, with the die's particle inside it). Two bodies'
material cannot share a place, so such a triangle is not part of this body's domain.
Kept, it makes the enclosed particle a contact slave born penetrated, and the penalty
throws the body off in one step.

Rule (docs/method.md, section 2.5): a cell of a deformable body that was not in its
previous mesh is dropped when a particle P of a body it can touch (a boundary or free
particle of that body) lies inside it and the new mesh puts P deeper below the body's
surface than the previous one did (the previous cells at the current positions), by
more than ``ENCLOSED_DEPTH`` h_e:

    d_new(P) - d_old(P)  >  0.02 h_e,     d = min over the body's boundary edges e of
                                               dist(x_P, e) if P is inside, else 0,

h_e the mean nodal spacing of the cell (lengths in m). It is the increase that counts,
not the depth: a particle that has moved into the body is a contact slave already (its
penalty acts), and a re-triangulation of the cells around it leaves its depth as it
was. The margin only absorbs a new boundary edge passing just beyond a touching
particle: a born penetration d costs a penalty energy of about p d^2 / 2 per unit depth,
and 0.02 h keeps it below 2e-4 p h^2 (the cases measured are in
benchmarks/results/implementation_notes.md). With no previous mesh (the first step) the
rule is off: the bodies must be apart at t = 0 (checked). One pass is enough: a dropped
cell brings the body's surface nearer to the other enclosed points.
Pure numpy / scipy.
"""
import numpy as np
from scipy.spatial import cKDTree

from pfem_dolfinx.keys import cell_keys, lookup

__all__ = ["ENCLOSED_DEPTH", "cells_containing", "distance_to_edges", "enclosing_cells",
           "new_cells", "penetration_depths"]

# increase of a foreign particle's depth below the body's surface (in cell spacings h_e)
# beyond which the new cell that holds it is dropped (module docstring)
ENCLOSED_DEPTH = 0.02


def new_cells(cells, previous_cells, n_points):
    """(M,) mask of the rows of `cells` (M, 3) that are not in `previous_cells` (any
    vertex order; None: all are new)."""
    if previous_cells is None:
        return np.ones(len(cells), bool)
    return ~lookup(np.sort(cell_keys(previous_cells, n_points)), cell_keys(cells, n_points))[1]


def cells_containing(points, cells, queries, k=8):
    """(Q,) row of the cell (of `cells`, counter-clockwise, over `points`) holding each
    query point in its closed interior, -1 where none of the k cells with the nearest
    centroids does (a point inside a well-shaped cell of side h has that cell's centroid
    among its few nearest). Barycentric coordinates, vectorised."""
    if len(cells) == 0 or len(queries) == 0:
        return np.full(len(queries), -1, np.int64)
    k = min(k, len(cells))
    _, nearest = cKDTree(points[cells].mean(axis=1)).query(queries, k=k)
    nearest = nearest.reshape(len(queries), k)
    tri = points[cells[nearest]]                                   # (Q, k, 3, 2)
    d1, d2 = tri[..., 1, :] - tri[..., 0, :], tri[..., 2, :] - tri[..., 0, :]
    q = queries[:, None, :] - tri[..., 0, :]
    det = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
    l1 = (q[..., 0] * d2[..., 1] - q[..., 1] * d2[..., 0]) / det
    l2 = (d1[..., 0] * q[..., 1] - d1[..., 1] * q[..., 0]) / det
    inside = (l1 >= 0.0) & (l2 >= 0.0) & (l1 + l2 <= 1.0)
    hit = inside.any(axis=1)
    first = np.argmax(inside, axis=1)
    return np.where(hit, nearest[np.arange(len(queries)), first], -1)


def distance_to_edges(points, edges, queries, k=8):
    """(Q,) distance (length) of each query point to the nearest of the segments `edges`
    (B, 2) over `points`, searched among the k with the nearest midpoints (the segments
    of a body's surface are about h long: the nearest lies among its few neighbours)."""
    if len(edges) == 0 or len(queries) == 0:
        return np.full(len(queries), np.inf)
    k = min(k, len(edges))
    a, b = points[edges[:, 0]], points[edges[:, 1]]
    _, nearest = cKDTree(0.5 * (a + b)).query(queries, k=k)
    nearest = nearest.reshape(len(queries), k)
    a, d = a[nearest], (b - a)[nearest]                            # (Q, k, 2)
    t = np.clip(np.einsum("qkd,qkd->qk", queries[:, None, :] - a, d)
                / np.einsum("qkd,qkd->qk", d, d), 0.0, 1.0)
    foot = a + t[..., None] * d
    return np.linalg.norm(queries[:, None, :] - foot, axis=2).min(axis=1)


def penetration_depths(points, tri, queries, cells=None):
    """(Q,) depth (length) of each query point below the surface of the body meshed by
    `tri` (a Triangulation over `points`): the distance to its nearest boundary edge
    for a point inside one of `cells` (default: all of tri's), 0 outside."""
    cells = tri.cells if cells is None else cells
    depth = np.zeros(len(queries))
    inside = cells_containing(points, cells, queries) >= 0
    depth[inside] = distance_to_edges(points, tri.boundary_edges, queries[inside])
    return depth


def enclosing_cells(points, h, tri, new, foreign, previous=None, depth=ENCLOSED_DEPTH):
    """(M,) mask of the cells of `tri` (a Triangulation over `points`, nodal spacings h)
    to drop: the `new` ones (mask) holding a point of `foreign` (F, 2) more than
    depth h_e deeper below the body's surface than it was below the surface of the
    `previous` Triangulation (at the same positions; None: 0 deep), module docstring."""
    drop = np.zeros(len(tri.cells), bool)
    candidates = np.flatnonzero(new)
    if len(candidates) == 0 or len(foreign) == 0:
        return drop
    corners = points[tri.cells[candidates]].reshape(-1, 2)
    lower, upper = corners.min(axis=0), corners.max(axis=0)
    near = foreign[np.all((foreign >= lower) & (foreign <= upper), axis=1)]
    cell = cells_containing(points, tri.cells[candidates], near)
    held, cell = near[cell >= 0], candidates[cell[cell >= 0]]
    if len(held) == 0:
        return drop
    born = distance_to_edges(points, tri.boundary_edges, held)
    if previous is not None:
        born -= penetration_depths(points, previous, held)
    h_cell = h[tri.cells[cell]].mean(axis=1)
    drop[cell[born > depth * h_cell]] = True
    return drop
