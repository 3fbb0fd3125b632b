"""Free particles against rigid bodies: a kinematic stop at the surface.

A particle in no cell of its body's alpha shape (cut loose, flying free) has no dofs and
no interface element: the time loop moves it ballistically, x_{n+1} = x_n + dt v_n +
dt^2 g / 2, v_{n+1} = v_n + dt g. Nothing in that update knows the rigid bodies, so a free
particle flew through a rigid wall. Here a flight that ends inside a rigid body is cut
where it first crosses the body's boundary (the segment x_n -> x_{n+1} against the
boundary edges of the rigid body's alpha shape at the end of the step), and the particle
keeps the velocity's tangential part there: v <- v - min(v . n, 0) n, n the outward
normal of the crossed edge (a perfectly inelastic, frictionless impact, the kinematic
constraint of a rigid obstacle). A flight that starts inside already (no crossing) goes
to the nearest boundary point. The particle is put `clearance` (m) outside the surface
along n, so that it does not coincide with the rigid body's boundary particles.

Pure numpy; no DOLFINx.
"""
import numpy as np

from ..scene_checks import particles_inside_body

__all__ = ["stop_at_rigid_surfaces"]


def stop_at_rigid_surfaces(x_start, x_end, v, points, cells, boundary_edges,
                           boundary_particles, clearance):
    """Free flights x_start -> x_end (F, 2) (m) with end velocities v (F, 2) (m/s)
    against rigid bodies meshed by `cells` (M, 3) over `points` (N, 2) at the end of the
    step, boundary edges (B, 2) oriented with the body on the left. Returns (caught (F,)
    bool, x (C, 2), v (C, 2)) for the caught flights: stopped on the surface (module
    docstring), `clearance` (m) outside it."""
    x_start, x_end, v = (np.asarray(a, float).reshape(-1, 2) for a in (x_start, x_end, v))
    caught = particles_inside_body(points, cells, boundary_edges, boundary_particles, x_end)
    if not caught.any():
        return caught, np.zeros((0, 2)), np.zeros((0, 2))
    a, b = points[boundary_edges[:, 0]], points[boundary_edges[:, 1]]
    tangent = b - a
    length = np.linalg.norm(tangent, axis=1)
    normal = np.column_stack([tangent[:, 1], -tangent[:, 0]]) / np.maximum(length, 1e-300)[:, None]
    p, d = x_start[caught], x_end[caught] - x_start[caught]
    # crossing p + s d = a + r (b - a), 0 <= s, r <= 1, entering (d . n < 0)
    cross = d[:, None, 0] * tangent[None, :, 1] - d[:, None, 1] * tangent[None, :, 0]
    w = a[None] - p[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (w[..., 0] * tangent[None, :, 1] - w[..., 1] * tangent[None, :, 0]) / cross
        r = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / cross
    entering = np.einsum("fd,bd->fb", d, normal) < 0.0
    valid = entering & (s >= 0.0) & (s <= 1.0) & (r >= 0.0) & (r <= 1.0)
    s = np.where(valid, s, np.inf)
    edge = np.argmin(s, axis=1)
    first = s[np.arange(len(p)), edge]
    crossed = np.isfinite(first)
    surface = p + np.where(crossed, first, 0.0)[:, None] * d
    # no crossing (the flight started inside): the nearest point of the boundary
    if (~crossed).any():
        q = x_end[caught][~crossed]
        t = np.einsum("qbd,bd->qb", q[:, None] - a[None], tangent) / np.maximum(length**2, 1e-300)
        foot = a[None] + np.clip(t, 0.0, 1.0)[..., None] * tangent[None]
        nearest = np.argmin(np.linalg.norm(q[:, None] - foot, axis=2), axis=1)
        edge[~crossed] = nearest
        surface[~crossed] = foot[np.arange(len(q)), nearest]
    n = normal[edge]
    v_c = v[caught]
    v_c = v_c - np.minimum(np.einsum("fd,fd->f", v_c, n), 0.0)[:, None] * n
    return caught, surface + clearance * n, v_c
