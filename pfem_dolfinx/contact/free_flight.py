"""Free particles against rigid bodies: a kinematic stop at the surface.

A particle in no cell of its body's alpha shape (cut loose, flying free) has no dofs and
no interface element: the time loop moves it ballistically, x_{n+1} = x_n + dt v_n +
dt^2 g / 2, v_{n+1} = v_n + dt g. Nothing in that update knows the rigid bodies. Here a
flight is cut where its straight path x_n -> x_{n+1} first enters a rigid body: the
first boundary edge of the rigid bodies' alpha shapes at the end of the step that the
segment crosses from outside (against the edge's outward normal), whether the flight
ends inside the body or beyond it (a fast particle crossing a thin wall in one step).
The particle keeps the velocity's tangential part there: v <- v - min(v . n, 0) n, n the
outward normal of the crossed edge (a perfectly inelastic, frictionless impact, the
kinematic constraint of a rigid obstacle). A flight that ends inside without entering
(it started inside already) goes to the nearest boundary point. The particle is put
`clearance` (m) outside the surface along n, so that it does not coincide with the rigid
body's boundary particles.

The crossing test runs on the (flight, edge) pairs whose bounding circles meet (a
KD-tree of the edges' midpoints): O((F + B) log B) for F flights among B edges.

Pure numpy / scipy; no DOLFINx.
"""
import numpy as np
from scipy.spatial import cKDTree

from ..scene_checks import particles_inside_body

__all__ = ["first_entries", "stop_at_rigid_surfaces"]

# a crossing within this fraction of an edge beyond its ends still counts (corners)
EDGE_END_TOLERANCE = 1e-12


def _edge_geometry(points, boundary_edges):
    """(start a (B, 2), tangent b - a, length, outward unit normal) of the edges, oriented
    with the body on the left."""
    a = points[boundary_edges[:, 0]]
    tangent = points[boundary_edges[:, 1]] - a
    length = np.linalg.norm(tangent, axis=1)
    normal = np.column_stack([tangent[:, 1], -tangent[:, 0]]) / np.maximum(length, 1e-300)[:, None]
    return a, tangent, length, normal


def first_entries(p, d, a, tangent, length, normal):
    """For flights p -> p + d (F, 2) against edges a -> a + tangent (B, 2) with outward
    normals: (s (F,), edge (F,)), s in [0, 1] the path parameter of the first crossing
    entering an edge from outside (d . n < 0), inf and -1 where the flight enters none.
    Candidates are the pairs whose bounding circles (about each segment's midpoint)
    meet."""
    s_first = np.full(len(p), np.inf)
    edge_first = np.full(len(p), -1, np.int64)
    if len(p) == 0 or len(a) == 0:
        return s_first, edge_first
    tree = cKDTree(a + 0.5 * tangent)
    reach = 0.5 * np.linalg.norm(d, axis=1) + 0.5 * length.max()
    candidates = tree.query_ball_point(p + 0.5 * d, reach * (1.0 + 1e-9) + 1e-300)
    counts = np.fromiter(map(len, candidates), np.int64, len(p))
    if not counts.any():
        return s_first, edge_first
    f = np.repeat(np.arange(len(p)), counts)
    e = np.concatenate([np.asarray(c, np.int64) for c in candidates if len(c)])
    df, te = d[f], tangent[e]
    # p + s d = a + r (b - a)
    cross = df[:, 0] * te[:, 1] - df[:, 1] * te[:, 0]
    w = a[e] - p[f]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (w[:, 0] * te[:, 1] - w[:, 1] * te[:, 0]) / cross
        r = (w[:, 0] * df[:, 1] - w[:, 1] * df[:, 0]) / cross
    entering = np.einsum("kd,kd->k", df, normal[e]) < 0.0
    tol = EDGE_END_TOLERANCE
    valid = entering & (s >= 0.0) & (s <= 1.0) & (r >= -tol) & (r <= 1.0 + tol)
    if not valid.any():
        return s_first, edge_first
    f, e, s = f[valid], e[valid], s[valid]
    order = np.lexsort((e, s, f))              # per flight, the smallest s first
    f, e, s = f[order], e[order], s[order]
    first = np.flatnonzero(np.r_[True, f[1:] != f[:-1]])
    s_first[f[first]] = s[first]
    edge_first[f[first]] = e[first]
    return s_first, edge_first


def stop_at_rigid_surfaces(x_start, x_end, v, points, cells, boundary_edges,
                           boundary_particles, clearance):
    """Free flights x_start -> x_end (F, 2) (m) with end velocities v (F, 2) (m/s)
    against rigid bodies meshed by `cells` (M, 3) over `points` (N, 2) at the end of the
    step, boundary edges (B, 2) oriented with the body on the left. Returns (caught (F,)
    bool, x (C, 2), v (C, 2)) for the caught flights, those that enter a rigid body on
    their way or end inside one: stopped on the surface (module docstring), `clearance`
    (m) outside it."""
    x_start, x_end, v = (np.asarray(a, float).reshape(-1, 2) for a in (x_start, x_end, v))
    boundary_edges = np.asarray(boundary_edges, np.int64).reshape(-1, 2)
    a, tangent, length, normal = _edge_geometry(points, boundary_edges)
    s, edge = first_entries(x_start, x_end - x_start, a, tangent, length, normal)
    crossed = np.isfinite(s)
    inside = np.zeros(len(x_end), bool)
    if (~crossed).any():
        inside[~crossed] = particles_inside_body(points, cells, boundary_edges,
                                                 boundary_particles, x_end[~crossed])
    caught = crossed | inside
    if not caught.any():
        return caught, np.zeros((0, 2)), np.zeros((0, 2))
    surface = x_start + np.where(crossed, s, 0.0)[:, None] * (x_end - x_start)
    # no entry (the flight started inside): the nearest point of the boundary
    if inside.any():
        q = x_end[inside]
        t = np.einsum("qbd,bd->qb", q[:, None] - a[None], tangent) / np.maximum(length**2, 1e-300)
        foot = a[None] + np.clip(t, 0.0, 1.0)[..., None] * tangent[None]
        nearest = np.argmin(np.linalg.norm(q[:, None] - foot, axis=2), axis=1)
        edge[inside] = nearest
        surface[inside] = foot[np.arange(len(q)), nearest]
    n = normal[edge[caught]]
    v_c = v[caught]
    v_c = v_c - np.minimum(np.einsum("fd,fd->f", v_c, n), 0.0)[:, None] * n
    return caught, surface[caught] + clearance * n, v_c
