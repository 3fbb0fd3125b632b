"""Checks on a scene's initial state: bodies may touch, their interiors may not overlap."""
import numpy as np
from scipy.spatial import cKDTree

from .keys import lookup, pair_keys


def particles_inside_body(points, cells, boundary_edges, boundary_particles, queries,
                          tolerance=1e-9, k=12):
    """Mask of query points in the interior of a triangulated body (cells over `points`).

    A point inside a triangle, on an interior edge, or at an interior vertex is inside;
    one on a boundary edge or at a boundary vertex only touches the body. Candidate cells
    are the k nearest by centroid (KD-tree): vectorised, O(Q log M).
    """
    if len(cells) == 0 or len(queries) == 0:
        return np.zeros(len(queries), bool)
    n = len(points)
    k = min(k, len(cells))
    _, nearest = cKDTree(points[cells].mean(axis=1)).query(queries, k=k)
    tri = cells[nearest.reshape(len(queries), k)]                    # (Q, k, 3)
    p0, p1, p2 = (points[tri[..., i]] for i in range(3))
    d1, d2, q = p1 - p0, p2 - p0, queries[:, None, :] - p0
    det = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
    l1 = (q[..., 0] * d2[..., 1] - q[..., 1] * d2[..., 0]) / det
    l2 = (d1[..., 0] * q[..., 1] - d1[..., 1] * q[..., 0]) / det
    lam = np.stack([1.0 - l1 - l2, l1, l2], axis=-1)                 # (Q, k, 3)
    closed = (lam > -tolerance).all(axis=-1)
    zero = np.abs(lam) <= tolerance
    nzero = zero.sum(axis=-1)
    boundary_keys = np.sort(pair_keys(boundary_edges[:, 0], boundary_edges[:, 1], n))
    # one zero coordinate: the point is on the edge opposite that vertex
    i = np.argmax(zero, axis=-1)
    ea = np.take_along_axis(tri, ((i + 1) % 3)[..., None], axis=-1)[..., 0]
    eb = np.take_along_axis(tri, ((i + 2) % 3)[..., None], axis=-1)[..., 0]
    on_boundary_edge = lookup(boundary_keys, pair_keys(ea, eb, n))[1]
    # two zero coordinates: the point is at the vertex with the non-zero one
    j = np.argmax(~zero, axis=-1)
    vertex = np.take_along_axis(tri, j[..., None], axis=-1)[..., 0]
    at_boundary_vertex = np.isin(vertex, boundary_particles)
    inside = closed & ((nzero == 0) | ((nzero == 1) & ~on_boundary_edge)
                       | ((nzero == 2) & ~at_boundary_vertex))
    return inside.any(axis=1)


def overlapping_bodies(points, body, triangulations, names):
    """First (name_a, name_b, count) such that particles of b lie inside a, or None.
    triangulations: per body (Triangulation, offset of its particles in `points`)."""
    for a, (tri, offset) in enumerate(triangulations):
        others = np.flatnonzero(body != a)
        inside = particles_inside_body(points, tri.cells + offset, tri.boundary_edges + offset,
                                       tri.boundary_particles + offset, points[others])
        if inside.any():
            b = int(body[others[np.flatnonzero(inside)[0]]])
            return names[a], names[b], int(inside.sum())
    return None
