"""Integration lengths of the node-to-segment interface elements (2D), patch-test exact.

Each interface element e = (P; Q1, Q2) carries the normal traction t_N of its slave P over
a length W_e [m]: the force E_p (g_N / h_c) W_e acts on P and, with the projection weights
(1 - xi, xi), on Q1 and Q2 (law.py). The elements of both passes (the particles of body B
on the faces of A and those of A on the faces of B) sample the interface at the particles
of both faces: the *merged* point set. W_e is the tributary length of P in that merged
set, measured on its master segment:

    W_e = L (xi_next - xi_prev) / 2,   0 < xi <= 1,   else W_e = 0,

with L = |x_Q2 - x_Q1| and xi_prev (xi_next) the nearest point before (after) P on the
segment among its ends (xi = 0, 1) and the other slaves projecting on it.

Why this weight. Along a (straight) interface, the merged points y_k with their merged
tributaries w_k are the trapezoidal rule of the merged grid, whose cells carry both faces'
shape functions linearly: sum_k w_k N_i(y_k) = integral of N_i exactly, for every
particle i of either face. The force of a uniform traction p on particle i is

    p [ W_i (i as slave) + sum_{e: i is Q1 or Q2 of e} W_e N_i(xi_e) ] = p * integral N_i,

the consistent nodal force of p: a uniform pressure is transmitted exactly from any face
discretisation to any other (the contact patch test, tests/test_contact_patch.py),
which half-tributary weights of a two-pass scheme do not do for non-matching spacings
(benchmarks/results/implementation_notes.md).

Ties. A slave projecting on a segment end (coincident with the particle at that end)
must take the merged tributary of the coincident pair once, not twice: a slave at
xi = 0 takes nothing on that segment and a slave at xi = 1 takes the part before the end.
Seen from the other body the pair is traversed in the opposite direction, so the partner
takes the other side: the pair shares its tributary exactly. A slave whose projection
lies within ``tolerance * min(h_P, h_end)`` of a segment end is snapped to it (xi = 0 or
1): the two views of a (nearly) coincident pair project along different normals, and
their order must not be left to that (it may differ with the rank count, and the pair's
tributary would be counted twice). A slave
outside the segment (xi <= 0 or xi > 1, within the projection tolerance) takes nothing
there: its own segment carries it. A slave in the blind wedge of a convex corner Q2
(``InterfaceMesh.vertex_edge``) counts as sitting at the corner, the end xi = 1 of the
face arriving there (the tie rule again: its partner across the interface takes the
other side).

Pure numpy.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .interface import DEFAULT_PROJECTION_TOLERANCE, InterfaceMesh

__all__ = ["merged_tributary_lengths"]


def merged_tributary_lengths(
    mesh: InterfaceMesh,
    points: npt.ArrayLike,
    h: npt.ArrayLike,
    tolerance: float = DEFAULT_PROJECTION_TOLERANCE,
) -> npt.NDArray[np.float64]:
    """(E,) integration length W_e [m] of each interface element (module docstring).

    Args:
        mesh: the interface elements (interface.interface_elements) built at ``points``.
        points: (N, 2) particle positions [m] where ``mesh`` was built.
        h: (N,) nominal particle spacing [m] (or a scalar), for the tie test.
        tolerance: a slave whose projection is closer to a segment end than this fraction
            of min(h_P, h_end) sits at that end (a tie).
    """
    points = np.asarray(points, dtype=np.float64)
    h = np.broadcast_to(np.asarray(h, dtype=np.float64), (points.shape[0],))
    if len(mesh) == 0:
        return np.zeros(0)
    xi = mesh.projection[:, 1].copy()
    slave, q1, q2 = mesh.slave, mesh.master_edge[:, 0], mesh.master_edge[:, 1]
    # tangential offsets of P from the ends; symmetric tolerance (both views of a pair)
    along_length = xi * mesh.length
    xi[np.abs(along_length) <= tolerance * np.minimum(h[slave], h[q1])] = 0.0
    xi[np.abs(mesh.length - along_length) <= tolerance * np.minimum(h[slave], h[q2])] = 1.0
    # A slave facing a convex corner (rule 6, docs/method.md 4.1) sits at the corner, the end
    # xi = 1 of the face arriving there, whichever face carries its element.
    at_corner = mesh.vertex_mask()
    xi[at_corner] = 1.0
    edge = np.where(at_corner, mesh.vertex_edge if at_corner.any() else -1, mesh.edge_index)
    length = np.where(at_corner, mesh.vertex_edge_length if at_corner.any() else 0.0,
                      mesh.length)

    # Slaves of each master segment in order along it.
    order = np.lexsort((xi, edge))
    segment, along = edge[order], xi[order]
    same_as_previous = np.r_[False, segment[1:] == segment[:-1]]
    same_as_next = np.r_[segment[1:] == segment[:-1], False]
    # The segment ends are points of the merged set: clip the neighbours to [0, 1].
    previous = np.where(same_as_previous, np.r_[0.0, along[:-1]], 0.0).clip(min=0.0)
    following = np.where(same_as_next, np.r_[along[1:], 1.0], 1.0).clip(max=1.0)
    inside = (along > 0.0) & (along <= 1.0)
    width = np.where(inside, 0.5 * (following - previous), 0.0)
    tributary = np.empty_like(width)
    tributary[order] = width * length[order]
    return tributary
