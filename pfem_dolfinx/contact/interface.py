"""Contact interface mesh between PFEM bodies: the "anticipating" interface (contact domain).

Computes the node-to-segment interface elements (P; Q1, Q2) between bodies from their
boundaries: the boundary particles of all bodies that can touch are triangulated together
(Delaunay, on positions shrunk inward by a mitre offset), and each triangle joining two
bodies gives the elements that pass the selection rules, numbered as in docs/method.md,
section 4.1 (shrink and coincident particles: section 4.2):

1. body pair allowed and bounding boxes within the anticipation distance;
2. contact alpha test S < contact_alpha * h_mean (S: half the longest edge, or R);
3. slave P against the boundary faces of the other body incident to the triangle;
4. outside both bodies: g >= -contact_alpha * h_mean and n . n_P < -0.1;
5. projection inside the face, -tol <= xi <= 1 + tol;
6. a slave in the blind wedge of a convex corner takes the face it is further outside of;
7. no penetration claimed through a face beside a convex corner the slave is not behind.

Input boundaries are edges (a, b) of global particle indices, oriented with the body on
the left, with outward unit normals. Gap g = n . (x_P - x_Q1) [length], projection
xi = t . (x_P - x_Q1) / L. Element e couples the dofs [2P, 2P+1, 2Q1, 2Q1+1, 2Q2, 2Q2+1]
(``InterfaceMesh.dofs``), the input of the contact law (law.py). Pure numpy / scipy; no
DOLFINx, no PETSc.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.spatial import Delaunay, QhullError, cKDTree

from ..keys import lookup, pair_keys
from ..remesh.alpha_shape import QHULL_OPTIONS, circumradii, edge_lengths_squared

__all__ = [
    "InterfaceMesh",
    "all_body_pairs",
    "anticipation_distance",
    "bounding_boxes_overlap",
    "boundary_nodal_normals",
    "interface_elements",
    "shrink_offsets",
]

# Default shrink of the triangulated boundary, as a fraction of the nodal spacing h.
DEFAULT_SHRINK_RATIO = 0.1
# Default tolerance on the projection parameter xi (dimensionless) for rule 5.
DEFAULT_PROJECTION_TOLERANCE = 1.0e-6
# Rule 4 (outside the slave body): n . n_P < -NORMAL_OPPOSITION (dimensionless).
NORMAL_OPPOSITION = 0.1
# Rule 7: a face's element is dropped when its slave is shallower behind the line of the
# face meeting it at a convex corner by more than CORNER_DEPTH_MARGIN * h (dimensionless).
# Penalty penetrations stay far below 0.1 h, so a penetrating slave's depths behind the
# two faces of a corner differ by less; a slave beside the other face differs by its
# distance from the corner along that face, of order h.
CORNER_DEPTH_MARGIN = 0.1
# Cap of the mitre length of the shrink at sharp corners, in units of the shrink distance.
MITER_LIMIT = 2.0
# Two particles closer than this fraction of their spacing are coincident.
DEFAULT_COINCIDENCE_TOLERANCE = 1.0e-9


@dataclass(frozen=True, eq=False)
class InterfaceMesh:
    """Node-to-segment interface elements (P; Q1, Q2) between bodies. E elements.

    All particle indices are global (rows of ``points``).

    Attributes:
        slave: (E,) int64, slave particle P.
        master_edge: (E, 2) int64, master face (Q1, Q2) of the other body, oriented with
            that body on the left, so its outward normal is n = (t_y, -t_x),
            t = (x_Q2 - x_Q1) / L.
        edge_index: (E,) int64, row of the ``boundary_edges`` input that is the master face.
        pair: (E, 2) int, body ids (body of P, body of Q1-Q2).
        gap: (E,) signed normal gap g = n . (x_P - x_Q1) [length]; negative = penetration.
        projection: (E, 2) weights (w1, w2) = (1 - xi, xi) of the projection
            x_P - g n = w1 x_Q1 + w2 x_Q2 of P on the line Q1-Q2 [dimensionless].
        length: (E,) L = |x_Q2 - x_Q1| [length].
        normal: (E, 2) outward unit normal n of the master face.
        body_pairs: (K, 2) body-id pairs that passed the bounding-box filter (the only
            pairs that got interface work).
        vertex_edge: (E,) int64, for an element of rule 6 (P in the blind wedge of a
            convex corner) the row of ``boundary_edges`` that arrives at the corner, else
            -1. None = no such element.
        vertex_edge_length: (E,) length of that edge [length] (0 where vertex_edge = -1).
    """

    slave: npt.NDArray[np.int64]
    master_edge: npt.NDArray[np.int64]
    edge_index: npt.NDArray[np.int64]
    pair: npt.NDArray[np.int64]
    gap: npt.NDArray[np.float64]
    projection: npt.NDArray[np.float64]
    length: npt.NDArray[np.float64]
    normal: npt.NDArray[np.float64]
    body_pairs: npt.NDArray[np.int64]
    vertex_edge: npt.NDArray[np.int64] | None = None
    vertex_edge_length: npt.NDArray[np.float64] | None = None

    def __len__(self) -> int:
        return int(self.slave.size)

    @property
    def nodes(self) -> npt.NDArray[np.int64]:
        """(E, 3) particles [P, Q1, Q2] of each element."""
        return np.column_stack([self.slave, self.master_edge])

    @property
    def dofs(self) -> npt.NDArray[np.int64]:
        """(E, 6) global dofs [2P, 2P+1, 2Q1, 2Q1+1, 2Q2, 2Q2+1] (particle i -> 2i, 2i+1),
        in the order of the element vectors of law.py."""
        nodes = self.nodes
        return np.stack([2 * nodes, 2 * nodes + 1], axis=2).reshape(-1, 6)

    def positions(self, points: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """(E, 6) coordinates [x_P, y_P, x_Q1, y_Q1, x_Q2, y_Q2] taken from ``points`` (N, 2)."""
        return np.asarray(points, dtype=np.float64)[self.nodes].reshape(-1, 6)

    def select(self, mask: npt.ArrayLike) -> InterfaceMesh:
        """The elements where ``mask`` (E,) is True (or the rows of an index array)."""
        return InterfaceMesh(
            slave=self.slave[mask],
            master_edge=self.master_edge[mask],
            edge_index=self.edge_index[mask],
            pair=self.pair[mask],
            gap=self.gap[mask],
            projection=self.projection[mask],
            length=self.length[mask],
            normal=self.normal[mask],
            body_pairs=self.body_pairs,
            vertex_edge=None if self.vertex_edge is None else self.vertex_edge[mask],
            vertex_edge_length=(None if self.vertex_edge_length is None
                                else self.vertex_edge_length[mask]),
        )

    def vertex_mask(self) -> npt.NDArray[np.bool_]:
        """(E,) bool, the elements of rule 6 (P faces a convex corner)."""
        return np.zeros(len(self), bool) if self.vertex_edge is None else self.vertex_edge >= 0


def all_body_pairs(body_id: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """(K, 2) all pairs (a, b), a < b, of the distinct body ids in ``body_id``."""
    bodies = np.unique(np.asarray(body_id))
    first, second = np.triu_indices(bodies.size, k=1)
    return np.column_stack([bodies[first], bodies[second]]).astype(np.int64)


def anticipation_distance(h: npt.ArrayLike, contact_alpha: float) -> float:
    """Largest distance between two vertices of a triangle passing the alpha test [length].

    A triangle inscribed in a circle of radius R has all vertex distances <= 2 R, and the
    test demands S < contact_alpha * h_mean <= contact_alpha * max(h), S >= half the
    longest edge for both size measures: so
    d_max = 2 * contact_alpha * max(h).
    """
    return 2.0 * float(contact_alpha) * float(np.max(h))


def bounding_boxes_overlap(
    points: npt.ArrayLike,
    body_id: npt.ArrayLike,
    boundary_particles: npt.ArrayLike,
    pairs: npt.ArrayLike,
    grow: float,
) -> npt.NDArray[np.bool_]:
    """Which body pairs can touch: their boundary bounding boxes are within ``grow``.

    The axis-aligned box of body b is [min x_i, max x_i] over its boundary particles i. A
    pair (a, b) is kept when the boxes, each grown by grow / 2 on every side, overlap:

        min_a - grow <= max_b   and   min_b - grow <= max_a     (both axes).

    Args:
        points: (N, 2) positions [length] of all particles.
        body_id: (N,) body of each particle.
        boundary_particles: global indices of the boundary particles of all bodies.
        pairs: (K, 2) body-id pairs to test. A body with no boundary particle never
            overlaps.
        grow: anticipation distance [length], >= 0 (see ``anticipation_distance``).

    Returns:
        (K,) bool, True where the pair can touch.
    """
    points = np.asarray(points, dtype=np.float64)
    body_id = np.asarray(body_id)
    boundary_particles = np.asarray(boundary_particles, dtype=np.int64).ravel()
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    bodies, local = np.unique(body_id[boundary_particles], return_inverse=True)
    lower = np.full((bodies.size, 2), np.inf)
    upper = np.full((bodies.size, 2), -np.inf)
    np.minimum.at(lower, local, points[boundary_particles])
    np.maximum.at(upper, local, points[boundary_particles])
    # Map body ids to box rows; a body without boundary particles gets no box.
    row, found = lookup(bodies, pairs)
    known = found.all(axis=1)
    if not known.any():
        return known
    a, b = row[:, 0], row[:, 1]
    close = (lower[a] - grow <= upper[b]) & (lower[b] - grow <= upper[a])
    return known & close.all(axis=1)


def boundary_nodal_normals(
    n_points: int, boundary_edges: npt.ArrayLike, edge_normals: npt.ArrayLike
) -> npt.NDArray[np.float64]:
    """(N, 2) outward unit nodal normals n_I = sum_e n_e / |sum_e n_e| over the boundary
    edges e incident to particle I; zero for interior particles and where the edge
    normals cancel (|sum| <= 1e-12)."""
    edges = np.asarray(boundary_edges, dtype=np.int64).reshape(-1, 2)
    weights = np.repeat(np.asarray(edge_normals, dtype=np.float64).reshape(-1, 2), 2, axis=0)
    summed = np.column_stack(
        [np.bincount(edges.ravel(), weights=weights[:, d], minlength=n_points) for d in range(2)]
    )
    norm = np.linalg.norm(summed, axis=1, keepdims=True)
    return np.divide(summed, norm, out=np.zeros_like(summed), where=norm > 1e-12)


def shrink_offsets(
    n_points: int,
    boundary_edges: npt.ArrayLike,
    edge_normals: npt.ArrayLike,
    distance: npt.ArrayLike,
    miter_limit: float = MITER_LIMIT,
) -> npt.NDArray[np.float64]:
    """(N, 2) inward mitre offsets that move every boundary edge parallel to itself by
    ``distance`` (scalar or (N,)) [length]: the offset polygon of the boundary.

    At a particle with incident edge normals n_e (k of them), s = sum_e n_e and the offset
    is -distance * (s / |s|) / cos(theta / 2), cos(theta / 2) = |s| / k (theta the angle
    between the two normals of a manifold vertex). The mitre length is capped at
    ``miter_limit * distance`` at sharp spikes; zero where the normals cancel and at
    interior particles. A plain shift along the nodal normal would pull convex corners in
    by only distance * cos(theta / 2) relative to the edges, so that a facing body's corner
    could poke through a shrunk face.
    """
    edges = np.asarray(boundary_edges, dtype=np.int64).reshape(-1, 2)
    weights = np.repeat(np.asarray(edge_normals, dtype=np.float64).reshape(-1, 2), 2, axis=0)
    summed = np.column_stack(
        [np.bincount(edges.ravel(), weights=weights[:, d], minlength=n_points) for d in range(2)]
    )
    count = np.bincount(edges.ravel(), minlength=n_points).astype(np.float64)
    norm = np.linalg.norm(summed, axis=1)
    cos_half = np.divide(norm, count, out=np.ones_like(norm), where=count > 0)
    scale = np.divide(
        np.broadcast_to(np.asarray(distance, dtype=np.float64), (n_points,)),
        norm * np.maximum(cos_half, 1.0 / miter_limit),
        out=np.zeros_like(norm),
        where=norm > 1e-12,
    )
    return -scale[:, None] * summed


def _delaunay(points: npt.NDArray[np.float64]):
    """(simplices (T, 3), coplanar (C, 2) [dropped point, nearest vertex]) of ``points``,
    local indices; empty when the points span no area."""
    empty = np.zeros((0, 3), np.int64), np.zeros((0, 2), np.int64)
    if points.shape[0] < 3:
        return empty
    # Delaunay is invariant under translation and uniform scaling: map to [-1, 1]^2.
    lower, upper = points.min(axis=0), points.max(axis=0)
    scale = 0.5 * (upper - lower).max()
    if not scale > 0.0:
        return empty
    try:
        delaunay = Delaunay((points - 0.5 * (lower + upper)) / scale, qhull_options=QHULL_OPTIONS)
    except QhullError:  # collinear boundary points: no triangle, hence no element
        return empty
    coplanar = delaunay.coplanar[:, [0, 2]] if delaunay.coplanar.size else empty[1]
    return delaunay.simplices.astype(np.int64), coplanar.astype(np.int64)


def _coincident_representatives(
    points: npt.NDArray[np.float64], tolerance: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Cluster points closer than their tolerance; return (representative (n,), pairs (M, 2)).

    representative[k] is the smallest index of the cluster of point k (clusters of
    chained pairs are closed by a few min-propagation sweeps, not by a loop over points).
    """
    radius = float(tolerance.max()) if tolerance.size else 0.0
    representative = np.arange(points.shape[0], dtype=np.int64)
    if points.shape[0] < 2 or radius <= 0.0:
        return representative, np.zeros((0, 2), np.int64)
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray").astype(np.int64)
    if pairs.size:
        distance = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
        pairs = pairs[distance <= np.minimum(tolerance[pairs[:, 0]], tolerance[pairs[:, 1]])]
    while pairs.size:
        lowest = np.minimum(representative[pairs[:, 0]], representative[pairs[:, 1]])
        updated = representative.copy()
        np.minimum.at(updated, pairs[:, 0], lowest)
        np.minimum.at(updated, pairs[:, 1], lowest)
        updated = updated[updated]  # pointer jumping
        if np.array_equal(updated, representative):
            break
        representative = updated
    return representative, pairs


def _incident_edges(
    boundary_edges: npt.NDArray[np.int64], particles: npt.NDArray[np.int64], n_points: int
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """All (query row, edge index) with edge incident to particles[row] (CSR expansion)."""
    ends = boundary_edges.ravel()
    edge_of_end = np.repeat(np.arange(boundary_edges.shape[0], dtype=np.int64), 2)
    order = np.argsort(ends, kind="stable")
    start = np.searchsorted(ends[order], np.arange(n_points + 1))
    count = start[particles + 1] - start[particles]
    row = np.repeat(np.arange(particles.size, dtype=np.int64), count)
    offset = np.arange(row.size) - np.repeat(np.cumsum(count) - count, count)
    return row, edge_of_end[order[start[particles][row] + offset]]


def interface_elements(
    points: npt.ArrayLike,
    body_id: npt.ArrayLike,
    boundary_edges: npt.ArrayLike,
    edge_normals: npt.ArrayLike,
    h: npt.ArrayLike,
    contact_alpha: float,
    pairs: npt.ArrayLike | None = None,
    *,
    shrink_ratio: float = DEFAULT_SHRINK_RATIO,
    projection_tolerance: float = DEFAULT_PROJECTION_TOLERANCE,
    coincidence_tolerance: float = DEFAULT_COINCIDENCE_TOLERANCE,
    size_measure: str = "half_longest_edge",
) -> InterfaceMesh:
    """Build the interface (contact domain) elements (P; Q1, Q2) between bodies.

    The selection rules 1-7, the shrink and the handling of coincident particles are
    those of docs/method.md, sections 4.1 and 4.2.

    Args:
        points: (N, 2) current positions [length] of all particles of all bodies.
        body_id: (N,) int body of each particle.
        boundary_edges: (B, 2) boundary edges of all bodies, global particle indices,
            oriented with the body interior on the left. An edge whose geometric normal
            (t_y, -t_x) disagrees with its ``edge_normals`` row is reversed, so that the
            master face orientation always matches its outward normal.
        edge_normals: (B, 2) outward unit normals of ``boundary_edges``.
        h: (N,) nominal particle spacing [length] (or a scalar).
        contact_alpha: alpha of the interface test S < contact_alpha * h_mean
            (dimensionless; Kratos contact domains use 1.4).
        pairs: (K, 2) body-id pairs allowed to interact; None = all pairs of distinct
            bodies. Only pairs whose boundary boxes are within
            ``anticipation_distance`` (+ the shrink) get interface work.
        shrink_ratio: inward shift of the triangulated boundary particles, a fraction of
            their h (dimensionless, >= 0).
        projection_tolerance: slack on the projection parameter xi in [0, 1].
        coincidence_tolerance: particles closer than this fraction of min(h_i, h_j) are
            coincident.
        size_measure: "half_longest_edge" (default) or "circumradius", the triangle size
            S of the alpha test (rule 2).

    Returns:
        The InterfaceMesh (possibly empty), elements sorted by (slave, master edge).
    """
    points = np.asarray(points, dtype=np.float64)
    n_points = points.shape[0]
    body_id = np.asarray(body_id).astype(np.int64)
    edges = np.asarray(boundary_edges, dtype=np.int64).reshape(-1, 2)
    edge_normals = np.asarray(edge_normals, dtype=np.float64).reshape(-1, 2)
    h = np.broadcast_to(np.asarray(h, dtype=np.float64), (n_points,))
    contact_alpha = float(contact_alpha)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f"points must have shape (N, 2), got {points.shape}")
    if body_id.shape != (n_points,):
        raise ValueError(f"body_id must have shape ({n_points},), got {body_id.shape}")
    if edge_normals.shape != edges.shape:
        raise ValueError(
            f"edge_normals {edge_normals.shape} must match boundary_edges {edges.shape}"
        )
    if not contact_alpha > 0.0:
        raise ValueError(f"contact_alpha must be > 0, got {contact_alpha}")
    if size_measure not in ("half_longest_edge", "circumradius"):
        raise ValueError(
            f"size_measure must be 'half_longest_edge' or 'circumradius', got {size_measure!r}"
        )
    if (body_id[edges[:, 0]] != body_id[edges[:, 1]]).any():
        raise ValueError("a boundary edge joins particles of two different bodies")

    # Orient every edge so that its geometric outward normal agrees with edge_normals.
    tangent = points[edges[:, 1]] - points[edges[:, 0]]
    reversed_edge = tangent[:, 1] * edge_normals[:, 0] - tangent[:, 0] * edge_normals[:, 1] < 0.0
    edges = np.where(reversed_edge[:, None], edges[:, ::-1], edges)

    boundary = np.unique(edges)
    nodal_normal = boundary_nodal_normals(n_points, edges, edge_normals)

    # Body pairs that can touch (rule 1, bounding boxes).
    body_pairs = all_body_pairs(body_id[boundary]) if pairs is None else np.asarray(pairs)
    body_pairs = np.sort(body_pairs.astype(np.int64).reshape(-1, 2), axis=1)
    body_pairs = body_pairs[body_pairs[:, 0] != body_pairs[:, 1]]
    grow = anticipation_distance(h[boundary], contact_alpha) if boundary.size else 0.0
    grow += 2.0 * MITER_LIMIT * shrink_ratio * (float(h[boundary].max()) if boundary.size else 0.0)
    body_pairs = body_pairs[bounding_boxes_overlap(points, body_id, boundary, body_pairs, grow)]
    body_pairs = np.unique(body_pairs, axis=0).reshape(-1, 2)
    empty = _empty_mesh(body_pairs)
    if body_pairs.size == 0:
        return empty

    bodies, body_local = np.unique(body_id, return_inverse=True)
    pair_rows = np.searchsorted(bodies, body_pairs)
    allowed_keys = np.unique(pair_keys(pair_rows[:, 0], pair_rows[:, 1], bodies.size))
    in_pairs = np.isin(body_local, pair_rows.ravel())
    candidates_particles = boundary[in_pairs[boundary]]

    def allowed(a, b):
        return lookup(allowed_keys, pair_keys(body_local[a], body_local[b], bodies.size))[1]

    # --- Delaunay route (on shrunk, deduplicated positions) ---
    offsets = shrink_offsets(n_points, edges, edge_normals, shrink_ratio * h)
    triangulated = points[candidates_particles] + offsets[candidates_particles]
    tolerance = coincidence_tolerance * h[candidates_particles]
    representative, _ = _coincident_representatives(triangulated, tolerance)
    unique_local = np.flatnonzero(representative == np.arange(representative.size))
    simplices, coplanar = _delaunay(triangulated[unique_local])
    triangles = candidates_particles[unique_local][simplices]  # global indices
    # Points merged away or dropped by Qhull: coincident with their representative.
    merged = np.flatnonzero(representative != np.arange(representative.size))
    dropped_pairs = np.concatenate(
        [
            np.column_stack([merged, representative[merged]]),
            unique_local[coplanar] if coplanar.size else np.zeros((0, 2), np.int64),
        ]
    )
    dropped_pairs = candidates_particles[dropped_pairs]

    slave_parts, edge_parts = [], []
    if triangles.size:
        h_mean = h[triangles].mean(axis=1)
        local_cells = unique_local[simplices]
        if size_measure == "circumradius":
            size = circumradii(triangulated, local_cells)
        else:
            size = 0.5 * np.sqrt(edge_lengths_squared(triangulated, local_cells).max(axis=1))
        bt = body_id[triangles]
        multi_body = (bt[:, 0] != bt[:, 1]) | (bt[:, 1] != bt[:, 2])
        triangles = triangles[multi_body & (size < contact_alpha * h_mean)]
        # Slave candidate vertex k against every boundary edge of the other body incident
        # to its other-body vertices in the triangle (rule 3): besides the edge
        # opposite P this offers the faces next to it, which the strip needs where the
        # Delaunay joins P to a face's end particle only (next to a corner of the facing
        # body the coarse face's own strip triangle is replaced by triangles through the
        # side particle, and that face got no element). Rules 4, 5 keep the right ones.
        for k in range(3):  # the vertices of every triangle, not a loop over elements
            for m in (1, 2):
                p, q = triangles[:, k], triangles[:, (k + m) % 3]
                other = body_id[p] != body_id[q]
                row, edge_index = _incident_edges(edges, q[other], n_points)
                slave_parts.append(p[other][row])
                edge_parts.append(edge_index)

    # --- KD-tree route: coincident particles of different bodies (true positions) ---
    _, coincident = _coincident_representatives(points[candidates_particles], tolerance)
    coincident = np.concatenate([candidates_particles[coincident], dropped_pairs])
    coincident = coincident[body_id[coincident[:, 0]] != body_id[coincident[:, 1]]]
    if coincident.size:
        # Both directions: slave j on the edges at i, slave i on the edges at j.
        slave_of = np.concatenate([coincident[:, 1], coincident[:, 0]])
        anchor = np.concatenate([coincident[:, 0], coincident[:, 1]])
        row, edge_index = _incident_edges(edges, anchor, n_points)
        slave_parts.append(slave_of[row])
        edge_parts.append(edge_index)

    if not slave_parts:
        return empty
    slave = np.concatenate(slave_parts).astype(np.int64)
    edge_index = np.concatenate(edge_parts).astype(np.int64)
    keep = allowed(slave, edges[edge_index, 0])
    slave, edge_index = slave[keep], edge_index[keep]
    # Merge duplicates (both routes, or Qhull's repeated faces); sorted by (slave, edge).
    unique_key = np.unique(slave * np.int64(edges.shape[0]) + edge_index)
    slave, edge_index = unique_key // edges.shape[0], unique_key % edges.shape[0]

    # --- Kinematics on the true positions and rules 4, 5, 6 ---
    kin = _kinematics(points, edges, slave, edge_index)
    # Rule 6: a slave in the blind wedge of a convex corner takes the face of the two
    # whose line it is further outside of (the larger gap: near a convex corner the
    # signed distance to the body is max(g1, g2) inside it).
    wedge, following = _in_convex_wedge(points, slave, edges, edge_index, kin, projection_tolerance)
    if wedge.any():     # P faces the corner: its normal opposes both faces (rule 4 twice)
        leaving = _kinematics(points, edges, slave[wedge], following[wedge])
        facing = ((np.einsum("ed,ed->e", leaving["normal"], nodal_normal[slave[wedge]])
                   < -NORMAL_OPPOSITION)
                  & (np.einsum("ed,ed->e", kin["normal"][wedge], nodal_normal[slave[wedge]])
                     < -NORMAL_OPPOSITION))
        wedge[wedge] = facing
        leaving = {key: value[facing] for key, value in leaving.items()}   # the narrowed wedge
    vertex_edge = np.where(wedge, edge_index, -1)
    vertex_length = np.where(wedge, kin["length"], 0.0)
    if wedge.any():
        switch = np.zeros_like(wedge)
        switch[wedge] = leaving["gap"] > kin["gap"][wedge]
        edge_index = np.where(switch, following, edge_index)
        for key, value in kin.items():
            value[switch] = leaving[key][switch[wedge]]
    q1, q2, xi, gap, normal = kin["q1"], kin["q2"], kin["xi"], kin["gap"], kin["normal"]
    h_element = (h[slave] + h[q1] + h[q2]) / 3.0
    keep = (
        (kin["length"] > 0.0)
        & (gap >= -contact_alpha * h_element)
        & (np.einsum("ed,ed->e", normal, nodal_normal[slave]) < -NORMAL_OPPOSITION)
        & (((xi >= -projection_tolerance) & (xi <= 1.0 + projection_tolerance)) | wedge)
    )
    # One element per (slave, face): a wedge element moved to the leaving face replaces a
    # regular one there (P within the projection tolerance of the corner on that face).
    candidates = np.flatnonzero(keep)
    key = slave[candidates] * np.int64(edges.shape[0]) + edge_index[candidates]
    order = np.lexsort((~wedge[candidates], key))
    first = np.ones(len(order), bool)          # (empty when no candidate survives)
    first[1:] = key[order][1:] != key[order][:-1]
    keep = np.sort(candidates[order[first]])
    # Rule 7: no penetration claimed through a face beside a convex corner the slave is
    # not behind.
    beside = _beside_convex_corner(points, edges, slave[keep], edge_index[keep],
                                   kin["t"][keep], gap[keep], CORNER_DEPTH_MARGIN * h_element[keep])
    keep = keep[~beside]
    return InterfaceMesh(
        slave=slave[keep],
        master_edge=np.column_stack([q1, q2])[keep],
        edge_index=edge_index[keep],
        pair=np.column_stack([body_id[slave], body_id[q1]])[keep],
        gap=gap[keep],
        projection=np.column_stack([1.0 - xi, xi])[keep],
        length=kin["length"][keep],
        normal=normal[keep],
        body_pairs=body_pairs,
        vertex_edge=vertex_edge[keep],
        vertex_edge_length=vertex_length[keep],
    )


def _kinematics(points, edges, slave, edge_index):
    """Gap, projection and frame of slaves on (oriented) boundary edges, as a dict of
    (E,) / (E, 2) arrays: q1, q2, length, t, normal, gap, xi (module docstring)."""
    q1, q2 = edges[edge_index, 0], edges[edge_index, 1]
    segment = points[q2] - points[q1]
    length = np.linalg.norm(segment, axis=1)
    valid = length > 0.0
    t = np.divide(segment, length[:, None], out=np.zeros_like(segment), where=valid[:, None])
    normal = np.column_stack([t[:, 1], -t[:, 0]])
    relative = points[slave] - points[q1]
    return dict(
        q1=q1, q2=q2, length=length, t=t, normal=normal,
        gap=np.einsum("ed,ed->e", normal, relative),
        xi=np.divide(np.einsum("ed,ed->e", t, relative), length, out=np.zeros_like(length),
                     where=valid),
    )


def _in_convex_wedge(points, slave, edges, edge_index, kin, projection_tolerance):
    """Rule 6: ((E,) bool, (E,) int) whether the slave of candidate e projects beyond the
    end Q2 of its segment (xi > 1 + tol) and before the start of the boundary edge leaving
    Q2 (xi < -tol there), which turns left at Q2 (a convex corner of the master body: the
    body is on the left of its edges); and that leaving edge (-1 where there is none).
    Such a slave faces the corner Q2 itself and has no segment to project on."""
    following = np.full(slave.shape, -1, np.int64)
    beyond = kin["xi"] > 1.0 + projection_tolerance
    if not beyond.any():
        return beyond, following
    starts = edges[:, 0]
    order = np.argsort(starts, kind="stable")
    position, found = lookup(starts[order], edges[edge_index, 1])
    following = np.where(found, order[position], -1)
    segment = points[edges[following, 1]] - points[edges[following, 0]]
    length = np.linalg.norm(segment, axis=1)
    found &= length > 0.0
    t_next = np.divide(segment, length[:, None], out=np.zeros_like(segment),
                       where=found[:, None])
    t = kin["t"]
    left_turn = t[:, 0] * t_next[:, 1] - t[:, 1] * t_next[:, 0] > 0.0
    along_next = np.einsum("ed,ed->e", t_next, points[slave] - points[edges[edge_index, 1]])
    before_next = along_next < -projection_tolerance * np.where(found, length, 0.0)
    return beyond & found & left_turn & before_next, following


def _beside_convex_corner(points, edges, slave, edge_index, tangent, gap, margin):
    """Rule 7: (E,) bool, the elements (P; Q1, Q2), their faces' unit tangents
    `tangent` (E, 2) (from _kinematics), with a negative gap g whose face meets another
    boundary edge at a convex corner (Q1 or Q2, a left turn) behind whose line P is
    shallower by more than `margin` (E,) (m): g' > g + margin, g' = n' . (x_P - x_Q).
    Near a convex corner the body is the intersection of the two faces' half-planes, so
    P's signed distance to it is max(g, g') > g: P is not that deep behind this face."""
    q1, q2 = edges[edge_index, 0], edges[edge_index, 1]
    beside = np.zeros(slave.shape, bool)
    for corner, ends, arriving in ((q1, edges[:, 1], True), (q2, edges[:, 0], False)):
        order = np.argsort(ends, kind="stable")
        position, found = lookup(ends[order], corner)
        neighbour = order[position]
        t_n = _unit(points[edges[neighbour, 1]] - points[edges[neighbour, 0]])
        first, second = (t_n, tangent) if arriving else (tangent, t_n)
        convex = first[:, 0] * second[:, 1] - first[:, 1] * second[:, 0] > 0.0
        normal = np.column_stack([t_n[:, 1], -t_n[:, 0]])
        g_n = np.einsum("ed,ed->e", normal, points[slave] - points[corner])
        beside |= found & (neighbour != edge_index) & convex & (gap < 0.0) & (g_n > gap + margin)
    return beside


def _unit(vectors):
    """Rows of `vectors` (E, 2) scaled to unit length (zero rows stay zero)."""
    length = np.linalg.norm(vectors, axis=1)
    return np.divide(vectors, length[:, None], out=np.zeros_like(vectors),
                     where=length[:, None] > 0.0)


def _empty_mesh(body_pairs: npt.NDArray[np.int64]) -> InterfaceMesh:
    none = np.zeros(0, np.int64)
    return InterfaceMesh(
        slave=none,
        master_edge=np.zeros((0, 2), np.int64),
        edge_index=none,
        pair=np.zeros((0, 2), np.int64),
        gap=np.zeros(0),
        projection=np.zeros((0, 2)),
        length=np.zeros(0),
        normal=np.zeros((0, 2)),
        body_pairs=np.asarray(body_pairs, np.int64).reshape(-1, 2),
    )
