"""Checks on a scene's initial state: bodies may touch, their interiors may not overlap."""
import numpy as np
from scipy.spatial import cKDTree


def particles_inside_cells(points, cells, queries, tolerance, k=12):
    """Mask of query points strictly inside some triangle (all barycentric coordinates
    > tolerance). Points on an edge or at a vertex (touching bodies) are not inside.

    Candidate cells are the k nearest by centroid (KD-tree), so the test is vectorised
    and O(Q log M); k = 12 covers the triangles around any point of a Delaunay mesh.
    """
    if len(cells) == 0 or len(queries) == 0:
        return np.zeros(len(queries), bool)
    centroids = points[cells].mean(axis=1)
    k = min(k, len(cells))
    _, nearest = cKDTree(centroids).query(queries, k=k)
    nearest = nearest.reshape(len(queries), k)
    p0, p1, p2 = (points[cells[nearest, i]] for i in range(3))     # (Q, k, 2)
    d1, d2, q = p1 - p0, p2 - p0, queries[:, None, :] - p0
    det = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
    l1 = (q[..., 0] * d2[..., 1] - q[..., 1] * d2[..., 0]) / det
    l2 = (d1[..., 0] * q[..., 1] - d1[..., 1] * q[..., 0]) / det
    l0 = 1.0 - l1 - l2
    inside = (l0 > tolerance) & (l1 > tolerance) & (l2 > tolerance)
    return inside.any(axis=1)


def overlapping_bodies(points, body, cells_by_body, names):
    """First (name_a, name_b, count) such that particles of b lie inside a, or None."""
    for a, cells in enumerate(cells_by_body):
        others = np.flatnonzero(body != a)
        inside = particles_inside_cells(points, cells, points[others], tolerance=1e-9)
        if inside.any():
            b = int(body[others[np.flatnonzero(inside)[0]]])
            return names[a], names[b], int(inside.sum())
    return None
