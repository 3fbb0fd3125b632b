"""When ``remesh="auto"`` must rebuild the mesh because the alpha shape would change.

Between remeshes the particles move with the mesh of the last Delaunay + alpha shape.
That mesh stops being the alpha shape of the particles when (a) one of its cells fails
the alpha test (R_e >= alpha h_e: the surface would open there), or (b) two stretches of
free surface, or a free particle and a surface, come close enough for a new triangle
across the gap to pass the alpha test (the surface would close). Both are checked here
without triangulating: (a) on the current cells, (b) with a KD-tree of the surface
particles. Pure numpy/scipy; no DOLFINx.
"""
import math

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.spatial import cKDTree

from .alpha_shape import circumradii

__all__ = ["cells_failing_alpha", "non_delaunay_edges", "surface_would_close"]


def non_delaunay_edges(points: npt.ArrayLike, cells: npt.ArrayLike,
                       angle_tolerance: float = 0.0) -> npt.NDArray[np.bool_]:
    """Interior edges a fresh Delaunay would flip: for the edge a-b shared by triangles
    (a, b, p) and (b, a, q), the empty-circle condition angle(a p b) + angle(a q b) <= pi
    fails by more than angle_tolerance (radians; the remeshing hysteresis keeps a
    diagonal that is Delaunay within it). Returns one flag per interior edge."""
    points, cells = np.asarray(points, float), np.asarray(cells, np.int64)
    n = len(points)
    a, b = cells.ravel(), np.roll(cells, -1, axis=1).ravel()
    opposite = np.roll(cells, -2, axis=1).ravel()
    key = np.minimum(a, b) * n + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    key, a, b, opposite = key[order], a[order], b[order], opposite[order]
    twin = np.flatnonzero(key[1:] == key[:-1])
    p, q, i, j = opposite[twin], opposite[twin + 1], a[twin], b[twin]

    def angle(apex):
        u, v = points[i] - points[apex], points[j] - points[apex]
        return np.abs(np.arctan2(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0], (u * v).sum(axis=1)))

    return angle(p) + angle(q) > np.pi + angle_tolerance


def cells_failing_alpha(points: npt.ArrayLike, cells: npt.ArrayLike, h: npt.ArrayLike,
                        alpha: float) -> npt.NDArray[np.bool_]:
    """Cells that the alpha shape would now reject: R_e >= alpha h_e, h_e the mean
    spacing of the three vertices (m), R_e the circumradius (m)."""
    points, cells, h = np.asarray(points), np.asarray(cells, np.int64), np.asarray(h)
    return circumradii(points, cells) >= alpha * h[cells].mean(axis=1)


def surface_would_close(points: npt.ArrayLike, boundary_edges: npt.ArrayLike,
                        free: npt.ArrayLike, body: npt.ArrayLike, h: npt.ArrayLike,
                        alpha: float) -> bool:
    """Whether a triangle across a gap of one body's surface may now pass the alpha test.

    A triangle with a vertex P at distance d from the opposite edge has R >= d / 2, so
    it can pass R < alpha h only for d < 2 alpha h. Along one smooth stretch of surface,
    particles that close are at most ceil(2 alpha h_max / h_min) boundary edges apart;
    a pair of surface particles of one body closer than 2 alpha h (h the pair's mean
    spacing) but more than that many edges apart along the surface therefore faces
    another stretch of surface across a gap (a fold, a closing notch, a drop landing).
    Free particles (in no cell) have no edges: any surface particle or free particle of
    the same body within range counts. Conservative: it may ask for a remesh that
    changes nothing, never the other way round on a smooth surface.

    points: (N, 2) positions (m); boundary_edges: (B, 2) global particle indices;
    free: indices of particles in no cell; body: (N,) body index; h: (N,) spacing (m).
    """
    points, body, h = np.asarray(points), np.asarray(body), np.asarray(h, float)
    edges = np.asarray(boundary_edges, np.int64).reshape(-1, 2)
    free = np.asarray(free, np.int64).ravel()
    if _concave_corner_fills(points, edges, h, alpha):
        return True
    surface = np.unique(np.concatenate([edges.ravel(), free]))
    if len(surface) < 2:
        return False
    local = np.full(len(points), -1, np.int64)
    local[surface] = np.arange(len(surface))
    pairs = cKDTree(points[surface]).query_pairs(2.0 * alpha * h[surface].max(),
                                                 output_type="ndarray")
    if len(pairs) == 0:
        return False
    a, b = surface[pairs[:, 0]], surface[pairs[:, 1]]
    gap = points[b] - points[a]
    # each lies within 60 degrees of the other's outward normal: they face each other
    # across the outside, not through the body (a thin strip's two faces are close
    # too) nor along one surface (neighbours on a squeezed flat face). Free particles
    # have no normal and face every way.
    distance = np.linalg.norm(gap, axis=1)
    normal = _outward_nodal_normals(points, edges)
    size = np.linalg.norm(normal, axis=1)
    unit = np.divide(normal, size[:, None], out=np.zeros_like(normal), where=size[:, None] > 0)

    def faces(n, direction):
        cosine = np.einsum("ij,ij->i", direction, n) / np.maximum(distance, 1e-300)
        return (np.linalg.norm(n, axis=1) == 0.0) | (cosine > 0.5)

    facing = faces(unit[a], gap) & faces(unit[b], -gap)
    close = (body[a] == body[b]) & (distance < alpha * (h[a] + h[b])) & facing
    if not close.any():
        return False
    hops = max(2, math.ceil(2.0 * alpha * h[surface].max() / h[surface].min()))
    n = len(surface)
    adjacency = sp.coo_matrix((np.ones(2 * len(edges)),
                               (local[edges].ravel(), local[edges[:, ::-1]].ravel())),
                              shape=(n, n)).tocsr()
    reach = sp.identity(n, format="csr")
    step = (adjacency + reach).astype(bool).astype(np.int8)
    for _ in range(hops):          # hops (a few) sparse products over the surface only
        reach = (reach @ step).astype(bool).astype(np.int8)
    near_along_surface = np.asarray(reach[pairs[close, 0], pairs[close, 1]]).ravel() > 0
    return bool((~near_along_surface).any())


def _outward_nodal_normals(points, edges):
    """(N, 2) sum of the outward normals of the boundary edges at each particle (edges
    run with the body on their left, so the outward normal of a -> b is (dy, -dx))."""
    tangent = points[edges[:, 1]] - points[edges[:, 0]]
    normal = np.column_stack([tangent[:, 1], -tangent[:, 0]])
    out = np.zeros((len(points), 2))
    np.add.at(out, edges[:, 0], normal)
    np.add.at(out, edges[:, 1], normal)
    return out


def _concave_corner_fills(points, edges, h, alpha) -> bool:
    """Whether a triangle (A, P, B) of three consecutive surface particles now passes
    the alpha test at a concave turn of the surface (it lies outside the body, so a fresh
    alpha shape adds it: a grain front running onto a floor, a fold). Edges run with the
    body on their left, so a concave turn at P is a right turn, (P - A) x (B - P) < 0."""
    if len(edges) < 2:
        return False
    order = np.argsort(edges[:, 0], kind="stable")
    starts = edges[order, 0]
    pos = np.searchsorted(starts, edges[:, 1])
    has_next = pos < len(starts)
    has_next[has_next] = starts[pos[has_next]] == edges[has_next, 1]
    if not has_next.any():
        return False
    a, p = edges[has_next, 0], edges[has_next, 1]
    b = edges[order[pos[has_next]], 1]
    u, v = points[p] - points[a], points[b] - points[p]
    concave = (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]) < 0.0
    if not concave.any():
        return False
    triangles = np.column_stack([a, p, b])[concave]
    radius = circumradii(points, triangles)
    return bool((radius < alpha * h[triangles].mean(axis=1)).any())
