"""Delaunay + alpha-shape meshing of particle clouds, and element quality checks.

Serial tests (every MPI rank runs them on its own). Clouds use spacing h = 0.1 and
alpha = 1.3, inside the usual range 1.1 - 1.5 for uniform clouds (docs/method.md,
section 2.1).
"""

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull

from pfem_dolfinx.remesh import (
    alpha_shape_triangles,
    circumradii,
    inverted_cells,
    min_quality,
    needs_remesh,
    signed_areas,
    triangle_areas,
)

# Degenerate (zero-area) Delaunay triangles must be handled without division warnings.
pytestmark = pytest.mark.filterwarnings("error")

H = 0.1
ALPHA = 1.3
# Sums of O(1000) areas of size ~h^2 / 2 carry round-off ~1e-16 relative: 1e-12 is safe
# and still far below any lost or extra triangle (h^2 / 2 = 5e-3).
AREA_TOL = 1e-12


def grid(nx: int, ny: int, spacing: float = H, origin=(0.0, 0.0)) -> np.ndarray:
    """(nx * ny, 2) points of a square lattice: every square has 4 co-circular vertices."""
    x, y = np.meshgrid(origin[0] + spacing * np.arange(nx), origin[1] + spacing * np.arange(ny))
    return np.column_stack([x.ravel(), y.ravel()])


def disk(n_rings: int, spacing: float = H) -> np.ndarray:
    """Centre plus rings of radius k h with round(2 pi k) equally spaced (co-circular) points."""
    counts = np.rint(2 * np.pi * np.arange(1, n_rings + 1)).astype(int)
    ring = np.repeat(np.arange(1, n_rings + 1), counts)
    position = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    theta = 2 * np.pi * position / np.repeat(counts, counts)
    rings = spacing * ring[:, None] * np.column_stack([np.cos(theta), np.sin(theta)])
    return np.vstack([np.zeros((1, 2)), rings])


def boundary_area(points: np.ndarray, edges: np.ndarray) -> float:
    """Green's theorem, A = 1/2 sum (x_a y_b - x_b y_a) over edges oriented with the body on
    the left: equals the mesh area only if every boundary edge is oriented correctly."""
    a, b = points[edges[:, 0]], points[edges[:, 1]]
    return 0.5 * np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1])


def boundary_degree(tri, n_points: int) -> np.ndarray:
    """Number of boundary edges at each boundary particle."""
    return np.bincount(tri.boundary_edges.ravel(), minlength=n_points)[tri.boundary_particles]


# ---------------------------------------------------------------------------------------
# Alpha shape
# ---------------------------------------------------------------------------------------


def test_square_grid_is_meshed_exactly():
    points = grid(51, 11)  # [0, 5] x [0, 1]
    tri = alpha_shape_triangles(points, H, ALPHA)

    # Right isosceles triangles of the grid have R = h / sqrt(2) < 1.3 h: all 2 per square.
    assert tri.cells.shape == (2 * 50 * 10, 3)
    assert triangle_areas(points, tri.cells).sum() == pytest.approx(5.0, abs=AREA_TOL)
    assert np.all(signed_areas(points, tri.cells) > 0.0)
    assert tri.cells.dtype == np.int64 and tri.boundary_edges.dtype == np.int64

    # The perimeter: 51 points on each long side, 11 - 2 more on each short side.
    assert tri.boundary_particles.size == 2 * 51 + 2 * 9 == 120
    assert tri.boundary_edges.shape == (120, 2)
    assert np.all(np.diff(tri.boundary_particles) > 0)  # sorted, unique
    assert tri.isolated.size == 0
    assert boundary_area(points, tri.boundary_edges) == pytest.approx(5.0, abs=AREA_TOL)

    on_bottom = np.all(points[tri.boundary_edges, 1] == 0.0, axis=1)
    assert on_bottom.sum() == 50
    np.testing.assert_allclose(tri.edge_normals[on_bottom], [[0.0, -1.0]] * 50, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(tri.edge_normals, axis=1), 1.0, rtol=1e-15)

    # Nodal normals: outward (0, -1) mid-edge, the bisector (-1, -1)/sqrt(2) at the corner.
    normal_at = dict(zip(tri.boundary_particles.tolist(), tri.nodal_normals))
    np.testing.assert_allclose(normal_at[0], [-np.sqrt(0.5), -np.sqrt(0.5)], rtol=1e-15)
    np.testing.assert_allclose(normal_at[25], [0.0, -1.0], atol=1e-15)


def test_mesh_is_invariant_under_a_large_offset():
    # The same grid 1e4 spacings away from the origin: Qhull works on rescaled coordinates,
    # so the triangulation does not degrade. Area round-off grows with |x| / h = 1e5.
    points = grid(51, 11, origin=(1.0e3, -3.0e2))
    tri = alpha_shape_triangles(points, H, ALPHA)
    assert tri.cells.shape == (1000, 3)
    assert tri.boundary_edges.shape == (120, 2)
    assert triangle_areas(points, tri.cells).sum() == pytest.approx(5.0, rel=1e-9)


def test_notch_is_not_bridged_but_huge_alpha_gives_convex_hull():
    # L-shape: [0, 2]^2 without the grid points with x > 1 and y > 1.
    points = grid(21, 21)
    points = points[(points[:, 0] < 1.0 + 1e-9) | (points[:, 1] < 1.0 + 1e-9)]

    tri = alpha_shape_triangles(points, H, ALPHA)
    # 4 - 1 = 3, plus the chamfer triangle (1, 1), (1.1, 1), (1, 1.1) at the re-entrant
    # corner: the only Delaunay triangle there, with R = h / sqrt(2). Any bridging
    # triangle across the notch would add at least another h^2 / 2.
    assert triangle_areas(points, tri.cells).sum() == pytest.approx(3.0 + H**2 / 2, abs=AREA_TOL)
    assert tri.isolated.size == 0

    hull = alpha_shape_triangles(points, H, 1e6)
    # Hull of the L: the square minus the triangle (1, 2), (2, 2), (2, 1): 4 - 1/2.
    hull_area = triangle_areas(points, hull.cells).sum()
    assert hull_area == pytest.approx(3.5, abs=AREA_TOL)
    assert hull_area == pytest.approx(ConvexHull(points).volume, abs=AREA_TOL)


def test_perturbed_grid_keeps_area_and_outward_normals():
    rng = np.random.default_rng(20240611)
    points = grid(51, 11)
    points += rng.uniform(-0.2 * H, 0.2 * H, size=points.shape)
    tri = alpha_shape_triangles(points, H, ALPHA)

    area = triangle_areas(points, tri.cells).sum()
    # The 120 boundary particles move normally by U(-0.02, 0.02): each changes the area by
    # ~h * 0.02 / sqrt(3), in total sqrt(120) * 1.2e-3 = 1.3e-2 = 0.25 % of 5 (one sigma).
    # 1 % is four sigma; a lost or bridging row of triangles costs >= 5 % (0.25 / 5).
    assert area == pytest.approx(5.0, rel=0.01)
    assert np.all(signed_areas(points, tri.cells) > 0.0)
    assert boundary_area(points, tri.boundary_edges) == pytest.approx(area, rel=1e-13)

    owner = tri.cells[tri.boundary_edge_cells]
    a, b = tri.boundary_edges.T
    assert np.all((owner == a[:, None]).any(axis=1) & (owner == b[:, None]).any(axis=1))
    midpoint = points[tri.boundary_edges].mean(axis=1)
    centroid = points[owner].mean(axis=1)
    assert np.all(np.einsum("bd,bd->b", tri.edge_normals, midpoint - centroid) > 0.0)


def test_disk_has_one_closed_boundary():
    n_rings = 10
    points = disk(n_rings)
    tri = alpha_shape_triangles(points, H, ALPHA)
    assert tri.isolated.size == 0

    # A closed manifold curve: two edges per vertex and a single connected component.
    assert np.all(boundary_degree(tri, len(points)) == 2)
    n = len(points)
    edges = tri.boundary_edges
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    _, component = connected_components(graph, directed=False)
    assert np.unique(component[tri.boundary_particles]).size == 1

    # It is the outer ring, so the mesh is the inscribed 63-gon of radius 1.
    outer = np.rint(2 * np.pi * n_rings).astype(int)
    np.testing.assert_array_equal(tri.boundary_particles, np.arange(n - outer, n))
    polygon = 0.5 * outer * np.sin(2 * np.pi / outer) * (n_rings * H) ** 2
    assert triangle_areas(points, tri.cells).sum() == pytest.approx(polygon, rel=1e-13)
    # Outward nodal normals of a circle are radial.
    radial = points[tri.boundary_particles] / (n_rings * H)
    np.testing.assert_allclose(tri.nodal_normals, radial, atol=1e-12)


def test_blocks_three_spacings_apart_stay_separate():
    left = grid(11, 11)  # [0, 1]^2
    right = grid(11, 11, origin=(1.0 + 3 * H, 0.0))
    points = np.vstack([left, right])
    # Any triangle spanning the gap 3h has a side >= 3h, so R >= 1.5 h > 1.3 h.
    tri = alpha_shape_triangles(points, H, ALPHA)

    in_left = tri.cells < len(left)
    assert np.all(in_left.all(axis=1) | (~in_left).all(axis=1))
    assert tri.cells.shape == (2 * 2 * 10 * 10, 3)
    assert triangle_areas(points, tri.cells).sum() == pytest.approx(2.0, abs=AREA_TOL)
    assert tri.boundary_edges.shape == (2 * 40, 2)
    assert np.all(boundary_degree(tri, len(points)) == 2)


def test_nodal_size_per_particle_and_isolated_particles():
    points = grid(11, 11)
    # A lone particle 5 h above the top edge: every triangle to it has R >= 2.5 h.
    points = np.vstack([points, [[0.5, 1.5]]])
    h = np.full(len(points), H)
    tri = alpha_shape_triangles(points, h, ALPHA)
    np.testing.assert_array_equal(tri.isolated, [len(points) - 1])
    assert triangle_areas(points, tri.cells).sum() == pytest.approx(1.0, abs=AREA_TOL)

    # Halving h on the top row: each top square has one triangle with two fine vertices,
    # h_e = (0.05 + 0.05 + 0.1) / 3 = 0.0667, and one with one, h_e = 0.0833; both have
    # R = h / sqrt(2) = 0.0707. alpha = 1.3 keeps both (0.087, 0.108 > R); alpha = 1.05
    # drops the first (0.070 < R): 10 triangles fewer.
    h[points[:, 1] > 1.0 - 1e-9] = 0.5 * H
    assert alpha_shape_triangles(points, h, ALPHA).cells.shape == (200, 3)
    assert alpha_shape_triangles(points, h, 1.05).cells.shape == (190, 3)


def test_degenerate_triangle_has_infinite_circumradius():
    points = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.0, 1.0]])
    radius = circumradii(points, np.array([[0, 1, 2], [0, 1, 3]]))
    assert radius[0] == np.inf
    assert radius[1] == pytest.approx(np.sqrt(2.0) / 2, rel=1e-15)


@pytest.mark.parametrize(
    ("points", "h", "alpha", "match"),
    [
        (np.zeros((2, 2)), H, ALPHA, "at least 3 points"),
        (np.zeros((4, 3)), H, ALPHA, r"\(N, 2\)"),
        (np.array([[0.0, 0.0], [1.0, 0.0], [np.nan, 1.0]]), H, ALPHA, "non-finite"),
        (np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 0.0]]), H, ALPHA,
         r"1 duplicate point.*indices 1 and 3"),
        (grid(3, 3), H, 1.0, "alpha must be > 1"),
        (grid(3, 3), H, np.nan, "alpha must be > 1"),
        (grid(3, 3), 0.0, ALPHA, "positive and finite"),
        (grid(3, 3), np.r_[np.full(8, H), np.inf], ALPHA, r"h\[8\] = inf"),
        (grid(3, 3), np.full(5, H), ALPHA, "one size per point"),
        (grid(5, 1), H, ALPHA, "collinear"),
    ],
)
def test_invalid_input_is_rejected(points, h, alpha, match):
    with pytest.raises(ValueError, match=match):
        alpha_shape_triangles(points, h, alpha)


def test_triangulation_arrays_are_read_only():
    tri = alpha_shape_triangles(grid(3, 3), H, ALPHA)
    with pytest.raises(ValueError, match="read-only"):
        tri.cells[0, 0] = 1


# ---------------------------------------------------------------------------------------
# Quality
# ---------------------------------------------------------------------------------------

EQUILATERAL = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, np.sqrt(3.0) / 2]])


def test_equilateral_quality_is_one_and_right_triangle_sqrt3_over_2():
    q = min_quality(EQUILATERAL, np.array([[0, 1, 2]]))
    assert q[0] == pytest.approx(1.0, rel=1e-15)
    right = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    # 4 sqrt(3) (1/2) / (1 + 1 + 2)
    assert min_quality(right, np.array([[0, 1, 2]]))[0] == pytest.approx(np.sqrt(3) / 2, rel=1e-15)


def test_flipped_triangle_is_inverted():
    cells = np.array([[0, 1, 2], [0, 2, 1]])  # second one clockwise
    np.testing.assert_array_equal(inverted_cells(EQUILATERAL, cells), [False, True])
    assert signed_areas(EQUILATERAL, cells) == pytest.approx([np.sqrt(3) / 4, -np.sqrt(3) / 4])
    assert min_quality(EQUILATERAL, cells)[1] == pytest.approx(-1.0, rel=1e-15)


def test_needs_remesh_reasons():
    points = grid(11, 11)
    cells = alpha_shape_triangles(points, H, ALPHA).cells
    flag, reason = needs_remesh(points, cells)
    assert not flag and "min q=0.866" in reason

    # Push an interior particle (index 60 = (0.5, 0.5)) across its neighbours: inversion.
    moved = points.copy()
    moved[60] += [0.15, 0.0]
    flag, reason = needs_remesh(moved, cells)
    assert flag and reason.startswith("inverted element")

    # Nearly onto a neighbour's edge: valid but flat triangles.
    moved = points.copy()
    moved[60] += [0.09, 0.0]
    flag, reason = needs_remesh(moved, cells)
    assert flag and reason.startswith("poor element quality min q=")
    assert not inverted_cells(moved, cells).any()

    with pytest.raises(ValueError, match="q_min"):
        needs_remesh(points, cells, q_min=1.5)


def test_triangle_hanging_by_a_vertex_is_dropped():
    """A triangle that shares only a vertex with the body (a stiffness-free hinge) is
    left out; its two other particles become isolated (they fly free)."""
    x, y = np.meshgrid(np.arange(3.0), np.arange(3.0))
    grid = np.column_stack([x.ravel(), y.ravel()])
    points = np.vstack([grid, [[3.0, 2.9], [2.9, 3.0]]])   # a sliver fan off corner (2, 2)
    tri = alpha_shape_triangles(points, 1.0, 1.3)
    assert len(tri.cells) == 8                     # the 2 x 2 squares only
    assert set(tri.isolated.tolist()) == {9, 10}
