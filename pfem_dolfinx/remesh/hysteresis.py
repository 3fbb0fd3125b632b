"""Keep the previous diagonal of nearly co-circular quadrilaterals (remeshing hysteresis).

Four particles on (or near) a circle have two Delaunay triangulations. A structured or
slightly deformed cloud is full of such quads, so a fresh Delaunay of particles that
barely moved flips diagonals back and forth at random, and every flipped pair of
triangles must take its history from the particles (Step II smoothing) although nothing
happened to the material. Here a flip is undone when the previous diagonal is still
Delaunay to within `angle_tolerance`: for the previous diagonal c-d with opposite
vertices p, q, the Delaunay condition is angle(c p d) + angle(c q d) <= pi; we accept
<= pi + angle_tolerance. Only interior edges are touched, so the alpha shape (its
boundary) is unchanged.
"""
import numpy as np

from pfem_dolfinx.keys import cell_keys, lookup


def _angle_at(points, apex, a, b):
    """Angle a-apex-b (radians), vectorised."""
    u, v = points[a] - points[apex], points[b] - points[apex]
    cross = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    return np.abs(np.arctan2(cross, (u * v).sum(axis=1)))


def keep_previous_diagonals(points, cells, previous_cells, angle_tolerance=1e-3):
    """cells with the flips relative to previous_cells undone where the previous diagonal
    is Delaunay within angle_tolerance (radians). All arrays over the same particle
    indices; cells (M, 3) counter-clockwise; returns (M, 3) counter-clockwise."""
    if previous_cells is None or len(previous_cells) == 0 or len(cells) == 0:
        return cells
    n = len(points)
    previous_keys = np.sort(cell_keys(previous_cells, n))

    def known(c):
        return lookup(previous_keys, cell_keys(c, n))[1]

    changed = np.flatnonzero(~known(cells))
    if len(changed) < 2:
        return cells
    # interior edges shared by two changed cells: candidate flipped quads
    local = np.arange(3)
    a, b = cells[changed][:, local], cells[changed][:, (local + 1) % 3]
    owner = np.repeat(changed, 3)
    lo, hi = np.minimum(a, b).ravel(), np.maximum(a, b).ravel()
    edge = lo.astype(np.int64) * n + hi
    order = np.argsort(edge, kind="stable")
    edge, owner, lo, hi = edge[order], owner[order], lo[order], hi[order]
    twin = np.flatnonzero(edge[1:] == edge[:-1])
    t1, t2 = owner[twin], owner[twin + 1]
    p, q = lo[twin], hi[twin]                          # the new diagonal p-q
    third = lambda t: cells[t].sum(axis=1) - p - q     # the vertex of t off the diagonal
    c, d = third(t1), third(t2)                        # the previous diagonal c-d
    # the previous triangles must both have existed
    was = known(np.column_stack([c, d, p])) & known(np.column_stack([c, d, q]))
    nearly_delaunay = _angle_at(points, p, c, d) + _angle_at(points, q, c, d) <= np.pi + angle_tolerance
    flip = was & nearly_delaunay
    # a cell may take part in one flip only
    cells_in = np.concatenate([t1[flip], t2[flip]])
    unique, counts = np.unique(cells_in, return_counts=True)
    clash = np.isin(t1, unique[counts > 1]) | np.isin(t2, unique[counts > 1])
    flip &= ~clash
    out = cells.copy()
    out[t1[flip]] = np.column_stack([c[flip], d[flip], p[flip]])
    out[t2[flip]] = np.column_stack([c[flip], d[flip], q[flip]])
    # restore counter-clockwise order
    x = points
    e1, e2 = x[out[:, 1]] - x[out[:, 0]], x[out[:, 2]] - x[out[:, 0]]
    cw = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0
    out[cw] = out[cw][:, [0, 2, 1]]
    return out
