"""Delaunay triangulation of a particle cloud filtered by the alpha-shape test (PFEM step 1).

Every time step the PFEM rebuilds the mesh from the particles alone
(docs/method.md, section 2.1): a Delaunay triangulation of the current
positions, of which a triangle e is kept when its circumradius is small compared with the
local particle spacing,

    R_e < alpha * h_e,        h_e = (h_a + h_b + h_c) / 3,

with h the nodal size (the characteristic particle spacing, a length in the units of the
coordinates) and alpha a dimensionless parameter (1.1 - 1.5 for uniform clouds in the
chapter; Kratos uses 2.4 for a generic domain and 1.4 for contact domains). Triangles of
near-zero area, A_e < 1e-12 * h_e**2, are slivers and are rejected as in Kratos'
``MesherUtilities::AlphaShape``.

The edges of exactly one kept triangle form the body boundary: it is the free surface and
the candidate contact surface. Pure numpy / scipy; no DOLFINx here.
"""

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt
from scipy.spatial import Delaunay, QhullError

__all__ = [
    "boundary_edge_owners",
    "QHULL_OPTIONS",
    "SLIVER_AREA_FACTOR",
    "Triangulation",
    "alpha_shape_triangles",
    "circumradii",
    "edge_lengths_squared",
    "triangle_areas",
    "triangulation_of",
]

# Qhull options for the Delaunay step (scipy always adds Qt; it is listed to be explicit).
#   Qt   triangulated output: the 4 co-circular vertices of a grid square form one
#        non-simplicial Delaunay facet; Qt splits it into two proper triangles.
#   Qbb  scale the paraboloid coordinate |x|^2 to [0, max |x_i|]: better conditioning of
#        the lifted hull.
#   Qc   keep the "coplanar" points that Qhull drops (nearly coincident points) in
#        Delaunay.coplanar instead of forgetting them; they end up in ``isolated``.
#   Qz   add a point at infinity: Qhull's remedy for co-circular input (grid squares,
#        rings of a disk) and for collinear boundary rows, which are otherwise a source
#        of precision errors.
#   Q12  do not abort on a "wide" merged facet or duplicated ridge, which nearly
#        degenerate clouds can produce.
# Not QJ: joggling the input turns every collinear boundary row into a fan of zero-area
# slivers (105 of them on a 51 x 11 grid) and makes the mesh depend on random jitter.
QHULL_OPTIONS = "Qt Qbb Qc Qz Q12"

# Kratos MesherUtilities::AlphaShape: a triangle with A < 1e-12 h^2 is a sliver.
SLIVER_AREA_FACTOR = 1.0e-12


def _cross(u: npt.NDArray[np.floating], v: npt.NDArray[np.floating]) -> npt.NDArray[np.floating]:
    """z-component of u x v for stacks of 2D vectors (np.cross on 2D input is deprecated)."""
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def triangle_areas(
    points: npt.ArrayLike, cells: npt.ArrayLike, signed: bool = False
) -> npt.NDArray[np.float64]:
    """Areas of triangles, A = 1/2 (x_b - x_a) x (x_c - x_a)  [length^2].

    Args:
        points: (N, 2) coordinates.
        cells: (M, 3) vertex indices.
        signed: if True keep the sign: positive for counter-clockwise vertex order,
            negative for clockwise (an inverted element), zero for degenerate.

    Returns:
        (M,) areas.
    """
    x = np.asarray(points, dtype=np.float64)[np.asarray(cells, dtype=np.int64)]
    area = 0.5 * _cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    return area if signed else np.abs(area)



def cell_measures(points: npt.ArrayLike, cells: npt.ArrayLike,
                  axisymmetric: bool = False) -> npt.NDArray[np.float64]:
    """(M,) measure of each triangle: its area (m^2 per m of thickness), or, axisymmetric
    (x the radius), the volume of the ring it sweeps about the axis, 2 pi r_c A (m^3),
    r_c the centroid's radius (exact for a triangle, Pappus)."""
    areas = triangle_areas(points, cells)
    if not axisymmetric:
        return areas
    points, cells = np.asarray(points), np.asarray(cells)
    return 2.0 * np.pi * points[cells, 0].mean(axis=1) * areas

def edge_lengths_squared(points: npt.ArrayLike, cells: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Squared lengths of the edges opposite vertices 0, 1, 2 of each triangle [length^2].

    Returns:
        (M, 3) array; column k is |x_{k+2} - x_{k+1}|^2 (indices mod 3).
    """
    x = np.asarray(points, dtype=np.float64)[np.asarray(cells, dtype=np.int64)]
    edges = np.roll(x, -2, axis=1) - np.roll(x, -1, axis=1)
    return np.einsum("mkd,mkd->mk", edges, edges)


def circumradii(points: npt.ArrayLike, cells: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Circumradii of triangles, R = a b c / (4 A)  [length].

    A zero-area (collinear) triangle has no circumcircle: R = inf, returned without a
    division warning so that ``R < alpha * h`` simply rejects it.

    Returns:
        (M,) circumradii, inf for degenerate triangles.
    """
    area = triangle_areas(points, cells)
    abc = np.sqrt(np.prod(edge_lengths_squared(points, cells), axis=1))
    # A tiny positive area may overflow the quotient: inf is then the right answer.
    with np.errstate(over="ignore"):
        return np.divide(abc, 4.0 * area, out=np.full_like(area, np.inf), where=area > 0.0)


@dataclass(frozen=True, eq=False)
class Triangulation:
    """Alpha-shape mesh of a particle cloud. All indices refer to the input points.

    Attributes:
        cells: (M, 3) int64 vertex indices, every triangle counter-clockwise (A > 0).
        boundary_edges: (B, 2) int64, edges of exactly one kept triangle, oriented a -> b
            with the body on the left (counter-clockwise around the body, clockwise
            around holes).
        edge_normals: (B, 2) outward unit normals of ``boundary_edges``.
        boundary_edge_cells: (B,) int64, row of ``cells`` owning each boundary edge (the
            "master element" of a contact face).
        boundary_particles: sorted unique int64 indices of the vertices of boundary edges.
        isolated: sorted int64 indices of points in no kept triangle (free particles:
            detached drops, or points Qhull dropped as nearly coincident).
    """

    cells: npt.NDArray[np.int64]
    boundary_edges: npt.NDArray[np.int64]
    edge_normals: npt.NDArray[np.float64]
    boundary_edge_cells: npt.NDArray[np.int64]
    boundary_particles: npt.NDArray[np.int64]
    isolated: npt.NDArray[np.int64]

    def __post_init__(self):
        # Frozen means frozen: a caller mutating the arrays would corrupt cached_property
        # values such as nodal_normals.
        for value in vars(self).values():
            value.flags.writeable = False

    @cached_property
    def nodal_normals(self) -> npt.NDArray[np.float64]:
        """Unit outward normals at ``boundary_particles``: n_I = sum_e n_e / |sum_e n_e|.

        The sum runs over the boundary edges e adjacent to particle I (two on a manifold
        boundary, four where two bodies touch at a vertex). Where the edge normals cancel
        (a vertex shared by two opposite faces) the sum is zero and so is the result,
        since no direction is preferred.

        Returns:
            (len(boundary_particles), 2) array, row k belongs to boundary_particles[k].
        """
        local = np.searchsorted(self.boundary_particles, self.boundary_edges)
        n_bp = self.boundary_particles.size
        weights = np.repeat(self.edge_normals, 2, axis=0)  # one copy per edge end
        summed = np.column_stack(
            [np.bincount(local.ravel(), weights=weights[:, d], minlength=n_bp) for d in range(2)]
        )
        norm = np.linalg.norm(summed, axis=1, keepdims=True)
        # Sums of unit vectors are O(1): exact cancellation leaves round-off ~1e-16.
        normals = np.divide(summed, norm, out=np.zeros_like(summed), where=norm > 1e-12)
        normals.flags.writeable = False  # cached: shared by every caller
        return normals


def _validate_points(points: npt.ArrayLike) -> npt.NDArray[np.float64]:
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(
            f"points must be an (N, 2) array of 2D coordinates, got shape {points.shape}; "
            "pass one row (x, y) per particle"
        )
    if points.shape[0] < 3:
        raise ValueError(
            f"at least 3 points are needed for a triangulation, got {points.shape[0]}; "
            "check that the particle cloud is not empty or mostly removed"
        )
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise ValueError(
            f"{bad.sum()} point(s) have non-finite (NaN or inf) coordinates, first at "
            f"index {np.flatnonzero(bad)[0]}; the particle update has diverged or a "
            "particle was never initialised"
        )
    # Lexicographic sort puts equal rows next to each other: O(N log N), no loops.
    order = np.lexsort((points[:, 1], points[:, 0]))
    same_as_next = (np.diff(points[order], axis=0) == 0.0).all(axis=1)
    if same_as_next.any():
        first = np.flatnonzero(same_as_next)[0]
        i, j = sorted(order[first : first + 2])
        raise ValueError(
            f"{same_as_next.sum()} duplicate point(s) (identical coordinates), e.g. indices "
            f"{i} and {j} at {points[i].tolist()}; Delaunay cannot triangulate coincident "
            "points: merge or remove the duplicates first"
        )
    return points


def _validate_sizes(h: npt.ArrayLike, n_points: int) -> npt.NDArray[np.float64]:
    h = np.asarray(h, dtype=np.float64)
    if h.ndim == 0:
        h = np.full(n_points, h)
    if h.shape != (n_points,):
        raise ValueError(
            f"h must be a scalar or have shape ({n_points},) (one size per point), "
            f"got shape {h.shape}"
        )
    bad = ~(np.isfinite(h) & (h > 0.0))
    if bad.any():
        first = np.flatnonzero(bad)[0]
        raise ValueError(
            f"the nodal size h must be positive and finite: {bad.sum()} value(s) are not, "
            f"first h[{first}] = {h[first]}; use the mean particle spacing (a length > 0)"
        )
    return h


def _delaunay_simplices(points: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
    """Delaunay triangles of ``points`` with the Qhull options of QHULL_OPTIONS."""
    # Delaunay is invariant under translation and uniform scaling; mapping the cloud to
    # [-1, 1]^2 spares Qhull the round-off of large offsets (coordinates ~1e3, spacing
    # ~1e-3) without changing the triangulation.
    lower, upper = points.min(axis=0), points.max(axis=0)
    scaled = (points - 0.5 * (lower + upper)) / (0.5 * (upper - lower).max())
    try:
        delaunay = Delaunay(scaled, qhull_options=QHULL_OPTIONS)
    except QhullError as error:
        raise ValueError(
            "Delaunay triangulation failed: the points are (nearly) collinear, so they "
            "span no 2D area; a PFEM body needs particles spread over a region. "
            f"Qhull said: {str(error).strip().splitlines()[0]}"
        ) from error
    return delaunay.simplices.astype(np.int64)


def _boundary_edges(cells: npt.NDArray[np.int64], n_points: int):
    """Edges of exactly one triangle, keeping the triangle's counter-clockwise direction.

    Returns:
        (edges (B, 2), owner (B,)) with owner the row of ``cells`` of each edge.
    """
    # Edge k of cell m runs from vertex k to vertex k+1: row 3 m + k below.
    directed = np.stack([cells, np.roll(cells, -1, axis=1)], axis=2).reshape(-1, 2)
    # An undirected edge key lo * N + hi fits int64 for N < 3e9 points.
    key = directed.min(axis=1) * np.int64(n_points) + directed.max(axis=1)
    _, inverse, count = np.unique(key, return_inverse=True, return_counts=True)
    on_boundary = np.flatnonzero(count[inverse] == 1)
    return directed[on_boundary], on_boundary // 3


def boundary_edge_owners(cells, boundary_edges, n_points: int) -> npt.NDArray[np.int64]:
    """(B,) row of `cells` holding each directed boundary edge a -> b (as its edge
    k -> k + 1: cells counter-clockwise), e.g. after rows changed content (flips)."""
    local = np.arange(3)
    a, b = cells[:, local].ravel(), cells[:, (local + 1) % 3].ravel()
    directed = a * np.int64(n_points) + b
    order = np.argsort(directed)
    wanted = boundary_edges[:, 0] * np.int64(n_points) + boundary_edges[:, 1]
    return order[np.searchsorted(directed[order], wanted)] // 3


def _outward_normals(points: npt.NDArray[np.float64], edges: npt.NDArray[np.int64]):
    """Unit normals n = (t_y, -t_x) / |t|, t = x_b - x_a: the right of a -> b, i.e. outward
    when the body lies on the left."""
    tangent = points[edges[:, 1]] - points[edges[:, 0]]
    normal = np.column_stack([tangent[:, 1], -tangent[:, 0]])
    return normal / np.linalg.norm(normal, axis=1, keepdims=True)


def alpha_shape_triangles(points: npt.ArrayLike, h: npt.ArrayLike, alpha: float) -> Triangulation:
    """Alpha-shape mesh of a 2D particle cloud (PFEM step 1).

    Keeps the Delaunay triangles e with

        R_e < alpha * h_e   and   A_e >= 1e-12 * h_e**2,   h_e = mean(h_a, h_b, h_c),

    R_e the circumradius and A_e the area. Degenerate triangles (R = inf) are rejected.

    Args:
        points: (N, 2) particle coordinates [length]; N >= 3, finite, no duplicates.
        h: nodal size (characteristic particle spacing) [length], scalar or (N,), > 0.
        alpha: dimensionless alpha parameter, > 1 (1.1 - 1.5 for uniform clouds; a very
            large value or ``inf`` returns the whole Delaunay mesh, i.e. the convex hull).

    Returns:
        The Triangulation: counter-clockwise cells, oriented boundary edges with outward
        normals, boundary particles and isolated particles.

    Raises:
        ValueError: invalid points, sizes or alpha, or collinear points.
    """
    points = _validate_points(points)
    n_points = points.shape[0]
    h = _validate_sizes(h, n_points)
    alpha = float(alpha)
    if not alpha > 1.0:  # also catches NaN
        raise ValueError(
            f"alpha must be > 1, got {alpha}: the triangles of a slightly irregular cloud "
            "of spacing h have R up to about h, so alpha <= 1 punches holes in the body; "
            "use 1.1 - 1.5 for uniform clouds (PFEM chapter), 1.4 - 2.4 as in Kratos"
        )

    cells = _delaunay_simplices(points)
    h_cell = h[cells].mean(axis=1)
    signed_area = triangle_areas(points, cells, signed=True)
    keep = (circumradii(points, cells) < alpha * h_cell) & (
        np.abs(signed_area) >= SLIVER_AREA_FACTOR * h_cell**2
    )
    cells, clockwise = cells[keep], signed_area[keep] < 0.0
    # scipy (1.18) happens to return counter-clockwise simplices, but does not document
    # it; the contract of Triangulation.cells is kept here: swap two vertices if not.
    cells[clockwise] = cells[clockwise][:, [0, 2, 1]]
    return triangulation_of(points, cells)


def triangulation_of(points: npt.NDArray[np.float64], cells: npt.NDArray[np.int64]) -> Triangulation:
    """The Triangulation of kept counter-clockwise `cells` (M, 3) over `points` (N, 2):
    boundary edges and their normals, boundary and isolated particles, after dropping
    the triangles all three of whose edges are boundary edges (below)."""
    n_points = len(points)
    edges, owner = _boundary_edges(cells, n_points)
    # A triangle whose three edges are all boundary edges shares at most vertices with
    # the rest: a hinge with no stiffness against rotating about them (a near-singular
    # tangent). Drop it, unless it is the whole body; its particles fly free until they
    # meet the body again.
    lonely = np.bincount(owner, minlength=len(cells)) == 3
    if lonely.any() and not lonely.all():
        cells = cells[~lonely]
        edges, owner = _boundary_edges(cells, n_points)
    in_mesh = np.zeros(n_points, dtype=bool)
    in_mesh[cells.ravel()] = True
    return Triangulation(
        cells=cells,
        boundary_edges=edges,
        edge_normals=_outward_normals(points, edges),
        boundary_edge_cells=owner,
        boundary_particles=np.unique(edges),
        isolated=np.flatnonzero(~in_mesh).astype(np.int64),
    )
