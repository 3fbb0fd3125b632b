"""Keep the previous alpha shape when the moved particles still have it (no new Delaunay).

Between element flips the particles move a little and the Delaunay + alpha-shape +
hysteresis pipeline (alpha_shape.py, hysteresis.py) returns the previous cells again, in
most steps of a deforming body (benchmarks/results/implementation_notes.md). Here that
outcome is recognised directly, at a fraction of the cost of a Delaunay triangulation of
all particles (docs/method.md, section 2.2). The previous cells C are kept at the new
positions when

  (i)   every cell is counter-clockwise, not a sliver and passes the alpha test
        R_e < alpha h_e (alpha_shape.py);
  (ii)  every edge shared by two cells is Delaunay within the flip tolerance: with c, d
        the vertices opposite edge p-q, angle(p c q) + angle(p d q) <= pi + tolerance
        (the criterion of hysteresis.py);
  (iii) no particle beyond a boundary edge a-b of a cell (a, b, c) lies in that cell's
        circumcircle, within the same tolerance (angle(a c b) + angle(a d b) <= pi + tol);
  (iv)  no Delaunay triangle outside C passes the alpha test.

(ii) and (iii) make C a Delaunay sub-complex (up to the tolerance): a particle d inside
the circumcircle of a cell is, walking from the cell towards d across locally Delaunay
edges, inside the circumcircle of every cell crossed, until the walk leaves C through a
boundary edge, which (iii) checks. A Delaunay triangle outside C has its three vertices
on the boundary of C or among the particles in no cell (a vertex inside C is surrounded
by cells), so (iv) is checked on the Delaunay triangulation of those particles only: its
triangles that pass the alpha test and are not cells of C are Delaunay triangles of all
particles only if their circumcircle is empty, which is tested. Any failed test, or a
doubt (a co-circular candidate), returns None: the caller then runs the full pipeline.
"""
import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from pfem_dolfinx.remesh.alpha_shape import (SLIVER_AREA_FACTOR, Triangulation,
                                             _delaunay_simplices, _outward_normals,
                                             circumradii, triangle_areas)
from pfem_dolfinx.keys import cell_keys, lookup, pair_keys

__all__ = ["CellTopology", "KeptShapeTest", "SplitBalance", "delaunay_within",
           "kept_alpha_shape", "kept_shape_test"]

# A point at distance < (1 - EMPTY_CIRCLE_MARGIN) R from a circumcentre is inside the
# circle; the margin keeps a triangle's own vertices (at R up to round-off) out.
EMPTY_CIRCLE_MARGIN = 1e-9


@dataclass(frozen=True, eq=False)
class CellTopology:
    """The adjacency of a cell set that the tests need, computed once per cell set (the
    parts only test (iv) needs on first use: repair.py's rounds of flips skip them)."""

    cells: np.ndarray             # (M, 3) the cells it belongs to (same object)
    n_points: int
    interior_edges: np.ndarray    # (E, 2) p, q of the edges shared by two cells
    opposite: np.ndarray          # (E, 2) c, d: the vertex of each of the two cells off p-q
    edge_cells: np.ndarray        # (E, 2) the two cells (rows of `cells`) of each such edge
    boundary_third: np.ndarray    # (B,) vertex of the owning cell off each boundary edge
    outside: np.ndarray           # particles on the boundary or in no cell

    @classmethod
    def of(cls, tri: Triangulation, n_points: int) -> "CellTopology":
        cells = tri.cells
        local = np.arange(3)
        a, b = cells[:, local].ravel(), cells[:, (local + 1) % 3].ravel()
        third = cells[:, (local + 2) % 3].ravel()
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        edge = pair_keys(a, b, n_points)
        order = np.argsort(edge)
        twin = np.flatnonzero(edge[order][1:] == edge[order][:-1])
        first, second = order[twin], order[twin + 1]
        boundary_slots = tri.boundary_edge_cells * 3 + _edge_slot(cells, tri)
        return cls(cells=cells, n_points=n_points,
                   interior_edges=np.column_stack([lo[first], hi[first]]),
                   opposite=np.column_stack([third[first], third[second]]),
                   edge_cells=np.column_stack([first // 3, second // 3]),
                   boundary_third=third[boundary_slots],
                   outside=np.union1d(tri.boundary_particles, tri.isolated))

    @cached_property
    def keys(self) -> np.ndarray:
        """Sorted cell keys."""
        return np.sort(cell_keys(self.cells, self.n_points))

    @cached_property
    def star_ptr(self) -> np.ndarray:
        """(N + 1,) CSR offsets of the cells around each particle."""
        counts = np.bincount(self.cells.ravel(), minlength=self.n_points)
        return np.concatenate([[0], np.cumsum(counts)])

    @cached_property
    def star(self) -> np.ndarray:
        """The cells around each particle, in star_ptr's order."""
        return np.argsort(self.cells.ravel()) // 3


def _edge_slot(cells, tri):
    """Local edge number k (edge k runs from vertex k to k+1) of each boundary edge."""
    owner = cells[tri.boundary_edge_cells]
    starts = tri.boundary_edges[:, 0]
    return np.argmax(owner == starts[:, None], axis=1)


def _circumcircles(points, cells):
    """Circumcentres (M, 2) and circumradii (M,) of non-degenerate triangles."""
    a, b, c = points[cells[:, 0]], points[cells[:, 1]], points[cells[:, 2]]
    u, v = b - a, c - a
    d = 2.0 * (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    uu, vv = (u * u).sum(axis=1), (v * v).sum(axis=1)
    offset = np.column_stack([v[:, 1] * uu - u[:, 1] * vv, u[:, 0] * vv - v[:, 0] * uu]) / d[:, None]
    return a + offset, np.linalg.norm(offset, axis=1)


def _cells_pass(points, h, alpha, cells):
    """(i): counter-clockwise, not slivers (A_e >= 1e-12 h_e^2), R_e < alpha h_e, with
    R = abc / (4 A) compared squared: a^2 b^2 c^2 < (4 A alpha h_e)^2."""
    h_cell = (h[cells[:, 0]] + h[cells[:, 1]] + h[cells[:, 2]]) / 3.0
    x, y = points[:, 0], points[:, 1]
    x0, x1, x2 = x[cells[:, 0]], x[cells[:, 1]], x[cells[:, 2]]
    y0, y1, y2 = y[cells[:, 0]], y[cells[:, 1]], y[cells[:, 2]]
    area = 0.5 * ((x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0))
    if not np.all(area >= SLIVER_AREA_FACTOR * h_cell**2):
        return False
    abc2 = (((x1 - x2)**2 + (y1 - y2)**2) * ((x2 - x0)**2 + (y2 - y0)**2)
            * ((x0 - x1)**2 + (y0 - y1)**2))
    return bool(np.all(abc2 < (4.0 * area * alpha * h_cell)**2))


def delaunay_within(points, p, q, c, d, tolerance):
    """angle(p c q) + angle(p d q) <= pi + tolerance (< pi / 2) of each row, c and d
    on either side of p-q. With u, v from an apex to p and q, sin and cos of the angle
    sum are S = (|u_c x v_c| u_d.v_d + u_c.v_c |u_d x v_d|) / n and
    C = (u_c.v_c u_d.v_d - |u_c x v_c| |u_d x v_d|) / n, n = |u_c||v_c||u_d||v_d|; the
    sum (in (0, 2 pi)) is <= pi where S >= 0, and within (pi, pi + tol] where S < 0,
    C < 0 and S >= -sin(tol). Returns the (E,) mask of the rows that are."""
    x, y = np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1])
    xp, yp, xq, yq = x[p], y[p], x[q], y[q]

    def cross_dot_norm2(apex):
        xa, ya = x[apex], y[apex]
        ux, uy, vx, vy = xp - xa, yp - ya, xq - xa, yq - ya
        return (np.abs(ux * vy - uy * vx), ux * vx + uy * vy,
                (ux * ux + uy * uy) * (vx * vx + vy * vy))
    (x_c, d_c, n_c), (x_d, d_d, n_d) = cross_dot_norm2(c), cross_dot_norm2(d)
    sine = x_c * d_d + d_c * x_d
    cosine = d_c * d_d - x_c * x_d
    return (sine >= 0.0) | ((cosine < 0.0) & (sine >= -np.sin(tolerance) * np.sqrt(n_c * n_d)))


def _delaunay_within(points, p, q, c, d, tolerance):
    return bool(np.all(delaunay_within(points, p, q, c, d, tolerance)))


def _boundary_cells_delaunay(points, tree, a, b, c, tolerance):
    """(iii): particles beyond a boundary edge a-b inside the circumcircle of its cell
    (a, b, c) must satisfy angle(a c b) + angle(a d b) <= pi + tolerance."""
    if len(a) == 0:
        return True
    centre, radius = _circumcircles(points, np.column_stack([a, b, c]))
    hits = tree.query_ball_point(centre, radius * (1.0 - EMPTY_CIRCLE_MARGIN))
    counts = np.fromiter(map(len, hits), np.int64, len(hits))
    if not counts.any():
        return True
    edge = np.repeat(np.arange(len(a)), counts)
    d = np.concatenate([np.asarray(h, np.int64) for h in hits if h])
    ea, eb, ec = a[edge], b[edge], c[edge]
    t, r = points[eb] - points[ea], points[d] - points[ea]
    beyond = (t[:, 0] * r[:, 1] - t[:, 1] * r[:, 0] <= 0.0) & (d != ea) & (d != eb) & (d != ec)
    if not beyond.any():
        return True
    return _delaunay_within(points, ea[beyond], eb[beyond], ec[beyond], d[beyond], tolerance)


def _no_new_cells(points, h, alpha, tree, topo):
    """(iv): no triangle outside C is Delaunay and passes the alpha test."""
    outside = topo.outside
    if len(outside) < 3:
        return True
    try:
        sub = outside[_delaunay_simplices(points[outside])]
    except ValueError:       # collinear boundary: let the full pipeline decide
        return False
    h_cell = h[sub].mean(axis=1)
    area = triangle_areas(points, sub)
    passes = (circumradii(points, sub) < alpha * h_cell) & (area >= SLIVER_AREA_FACTOR * h_cell**2)
    candidates = sub[passes]
    candidates = candidates[~lookup(topo.keys, cell_keys(candidates, len(points)))[1]]
    candidates = candidates[~_overlaps_cells(points, topo, candidates)]
    if not len(candidates):
        return True
    centre, radius = _circumcircles(points, candidates)
    inside = tree.query_ball_point(centre, radius * (1.0 - EMPTY_CIRCLE_MARGIN), return_length=True)
    return bool(np.all(inside > 0))      # each candidate has a particle in its circle


def _overlaps_cells(points, topo, triangles):
    """Mask: the centroid of the triangle lies in a cell of C around one of its vertices.
    Such a triangle is not outside C: with (ii) and (iii) passed it can only be the other
    diagonal of a co-circular quad, which the hysteresis would undo."""
    centroid = points[triangles].mean(axis=1)
    vertices = triangles.ravel()
    start = topo.star_ptr[vertices]
    count = topo.star_ptr[vertices + 1] - start
    owner = np.repeat(np.repeat(np.arange(len(triangles)), 3), count)
    offsets = np.repeat(start - np.cumsum(count) + count, count) + np.arange(count.sum())
    cells = topo.cells[topo.star[offsets]]
    p = centroid[owner]
    a, b, c = points[cells[:, 0]], points[cells[:, 1]], points[cells[:, 2]]
    cross = lambda u, v: u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    area = cross(b - a, c - a)
    tol = -1e-12 * area       # on an edge counts as inside (co-circular quads)
    inside = ((cross(b - p, c - p) >= tol) & (cross(c - p, a - p) >= tol)
              & (cross(a - p, b - p) >= tol))
    return np.bincount(owner, weights=inside, minlength=len(triangles)) > 0


@dataclass
class SplitBalance:
    """How the kept-shape test split over the ranks divides tests (i)-(iii): the last
    rank, which also runs (iv), takes `last_share` of their rows (None: 1 / size), the
    others equal parts of the rest. `update` adapts it to the times each rank spent, so
    that they finish together; the verdict does not depend on it (every row is tested
    on exactly one rank)."""
    last_share: float | None = None

    def bounds(self, size: int) -> np.ndarray:
        """(size + 1,) fractions of the rows at which the ranks' shares start."""
        last = 1.0 / size if self.last_share is None else self.last_share
        others = np.full(size - 1, (1.0 - last) / max(size - 1, 1))
        out = np.concatenate([[0.0], np.cumsum(others), [1.0]])
        out[-2] = 1.0 - last if size > 1 else 0.0
        return out

    def update(self, seconds: np.ndarray):
        """seconds (size,): each rank's time in its share (the last one's with (iv)).
        With t_r = a s_r on the others and a s_last + t_iv on the last, the shares that
        end together give the last rank (1 - (size - 1) t_iv / a) / size; the new share
        is the mean of that and the old one (the times are noisy)."""
        size = len(seconds)
        shares = np.diff(self.bounds(size))
        if size < 2 or shares[:-1].sum() <= 0.0:
            return
        rate = seconds[:-1].sum() / shares[:-1].sum()          # s per unit share
        if rate <= 0.0:
            return
        t_iv = max(seconds[-1] - rate * shares[-1], 0.0)
        target = float(np.clip((1.0 - (size - 1) * t_iv / rate) / size, 0.0, 1.0 / size))
        self.last_share = float(0.5 * (shares[-1] + target))


@dataclass(frozen=True, eq=False)
class KeptShapeTest:
    """Outcome of kept_shape_test. shape: the kept alpha shape, or None. bad_edges: when
    shape is None because of test (ii) alone (with collect: (i) passed on every cell,
    (iii) and (iv) too), the rows of the topology's interior_edges that failed (ii),
    sorted; else None. Edge flips (repair.py) then need to test only around those."""

    shape: Triangulation | None
    bad_edges: np.ndarray | None = None


def kept_alpha_shape(points, h, alpha, previous: Triangulation, angle_tolerance,
                     topology: CellTopology | None = None, comm=None,
                     balance: SplitBalance | None = None):
    """The previous alpha shape at the new positions `points` (a Triangulation with the
    same cells, boundary and isolated particles, and the boundary normals of `points`),
    or None when the cells may have changed (tests (i)-(iv) of the module docstring).

    points (N, 2) and h (N,) as in alpha_shape_triangles; angle_tolerance (rad) as in
    keep_previous_diagonals; topology: CellTopology.of(previous, N), if already known.
    comm: an MPI communicator whose ranks all hold the same points and previous shape
    (collective): each rank tests its share of the cells, shared edges and boundary
    edges, the last one also (iv), and the verdicts are combined (the same on all).
    balance: the shares (equal without it), updated from this call's times when every
    test ran to the end (the same on all ranks: the times are gathered).
    """
    return kept_shape_test(points, h, alpha, previous, angle_tolerance, topology, comm,
                           balance).shape


def kept_shape_test(points, h, alpha, previous: Triangulation, angle_tolerance,
                    topology: CellTopology | None = None, comm=None,
                    balance: SplitBalance | None = None, collect: bool = False
                    ) -> KeptShapeTest:
    """kept_alpha_shape's test with its outcome (KeptShapeTest; arguments as there).
    collect: when (ii) fails, run (iii) and (iv) still and list the edges that failed
    (ii) (gathered from all ranks of comm), instead of stopping at the first failure."""
    points = np.asarray(points, dtype=np.float64)
    h = np.broadcast_to(np.asarray(h, dtype=np.float64), (len(points),))
    rank, size = (0, 1) if comm is None else (comm.rank, comm.size)
    bounds = (balance or SplitBalance()).bounds(size)
    start = time.perf_counter()
    bad = _tests_pass(points, h, alpha, previous, angle_tolerance, topology, rank, bounds,
                      collect)
    if comm is not None and size > 1:
        outcomes, seconds = zip(*comm.allgather((bad, time.perf_counter() - start)))
        bad = None if any(b is None for b in outcomes) else np.concatenate(outcomes)
        if bad is not None and not len(bad) and balance is not None:
            balance.update(np.array(seconds))
    if bad is None or len(bad):
        return KeptShapeTest(None, bad)
    return KeptShapeTest(Triangulation(
        cells=previous.cells, boundary_edges=previous.boundary_edges,
        edge_normals=_outward_normals(points, previous.boundary_edges),
        boundary_edge_cells=previous.boundary_edge_cells,
        boundary_particles=previous.boundary_particles, isolated=previous.isolated))


def _tests_pass(points, h, alpha, previous, angle_tolerance, topology, rank, bounds,
                collect=False):
    """Tests (i)-(iii) on share `rank` (rows bounds[rank] ... bounds[rank + 1] of each,
    as fractions) of the cells, shared edges and boundary edges; (iv), on the last
    share's rank (it needs no split: the triangulation of the particles outside the
    cells is small). Returns the rows of the share's shared edges that fail (ii) (empty:
    all tests passed), or None when another test fails (or (ii) does, without collect)."""
    last = rank == len(bounds) - 2

    def rows_of(n):
        return int(n * bounds[rank]), (n if last else int(n * bounds[rank + 1]))

    def share(rows):
        lo, hi = rows_of(len(rows))
        return rows[lo:hi]
    if not np.isfinite(points).all() or not _cells_pass(points, h, alpha, share(previous.cells)):
        return None
    topo = topology if topology is not None else CellTopology.of(previous, len(points))
    p, q = share(topo.interior_edges).T
    c, d = share(topo.opposite).T
    within = delaunay_within(points, p, q, c, d, angle_tolerance)
    bad = rows_of(len(topo.interior_edges))[0] + np.flatnonzero(~within)
    if len(bad) and not collect:
        return None
    # an unbalanced tree without node shrinking: the same answers to the ball queries
    # (the tests use only counts, all and any of them), built in a third of the time
    # (benchmarks/results/implementation_notes.md)
    tree = cKDTree(points, balanced_tree=False, compact_nodes=False)
    a, b = share(previous.boundary_edges).T
    if not _boundary_cells_delaunay(points, tree, a, b, share(topo.boundary_third),
                                    angle_tolerance):
        return None
    if last and not _no_new_cells(points, h, alpha, tree, topo):
        return None
    return bad
