"""Particle insertion and removal: keep a body's cloud spacing near its nominal h.

A flowing PFEM body stretches its cloud where it shears (long thin cells fan out) and
crowds it where it is compressed. Oliver, Cante et al. (2007) and the PFEM codes of
Idelsohn and Onate add particles where the cells grow too large and remove those that
come too close. The rules here (h_e, h_ij: the mean nominal spacing of the particles
involved, in m like the coordinates; the thresholds are dimensionless):

* insertion: a particle at the midpoint of every interior edge of the body's cells
  (after the alpha shape) longer than ``max_edge * h_e``. The midpoint of an interior
  edge lies on both cells that share it, so it is inside the body (the boundary, the
  body's shape, is left to the alpha shape), and it halves the longest edge of a
  stretched cell (longest-edge bisection): the centroid of a long thin cell sits within
  its short height of the long edges and would make cells as thin again;
* removal: of two particles of the same body closer than ``min_distance * h_ij``, one
  goes, unless it is protected (supported, loaded or on the body's boundary: these carry
  the boundary conditions and the body's shape);
* coincidence (``coincident_particles``; on by default for every deformable body, also
  without a Refinement: ``Simulation(coincident_distance=0.05)``): of two particles of
  the same body closer than ``coincident_distance * h_ij``, one goes, boundary particles
  included; only supported and loaded ones are protected, and of two in the same supports
  and loads the older one is enough.

Both choose greedily (a maximal independent set of the "too close" graph, taken in a
fixed priority order: the older particle, the longer edge), so that no two particles of
the result are closer than the rule allows where a removable one can resolve it.

The state of an inserted particle is the P1 interpolant of the particle values over its
host cell at the midpoint, i.e. the mean of the edge's two particles: exact for any
field linear on the cell, and the mesh's P1 fields are unchanged by the split of the
host cells, so the momentum int rho v dA and the mass int rho dA of the split mesh are
those of the host mesh to round-off. Boolean tags (support and load membership) are
inherited when both ends have them: the inserted particle lies on the segment between
two constrained particles (a supported wall, a loaded boundary), where the boundary
condition of the segment holds.

The particles' masses m_I (pfem_dolfinx/mass.py) are extensive and are moved, not
interpolated, so that their sum is unchanged to round-off: an inserted particle takes
from each end of its edge the part of that end's tributary area the split gives it
(A_c / 6 of each cell c on the edge, mass_shares), and a removed particle's mass goes to
the nearest particle of its body that stays (mass_receivers). An interior particle's
removal leaves the union of the cells, hence the area, as it was; only the P1 velocity
over its cavity changes, by the difference between its own velocity and its neighbours'
interpolant (second order in h for a smooth flow, like the edge flips of any remesh).
Boundary particles, which carry the shape, are never removed by the min_distance rule;
only the coincidence rule removes them (its docstring: the area changes by at most
d l / 2 for a pair distance d).

Pure numpy / scipy; no DOLFINx here.
"""
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from pfem_dolfinx.keys import key_digits, lookup, pair_keys
from pfem_dolfinx.remesh.alpha_shape import triangle_areas

__all__ = ["AUTO_REFINEMENT", "Refinement", "close_pairs", "coincident_particles", "coincident_removals",
           "crowded_particles", "insertion_edges", "refinement_plan", "renumbered_cell_state",
           "interior_edges", "interpolate_on_edges", "long_edges", "mass_receivers",
           "mass_shares", "refined_arrays", "refined_masses",
           "remap_keys", "split_cells"]


@dataclass(frozen=True)
class Refinement:
    """Particle insertion and removal at every remesh (insertion.py), in units of the
    nominal spacing h.

    max_edge: a cell edge longer than max_edge h gets a particle at its midpoint. > sqrt 2
    (1.41, the diagonal of the square grid cell, which must not be split). Default 1.6:
    a grid cell's diagonal stretched by 13 %; the alpha shape (circumradius < alpha h)
    keeps edges up to 2 alpha h = 2.6 h at alpha 1.3.
    min_distance: of two particles closer than min_distance h one is removed. Must be
    < max_edge / 2 (the halves of a split edge are never removed again) and
    <= max_edge - 1 (the gap a removal leaves, at most (1 + min_distance) h, is not split
    again). Default 0.5.
    """

    max_edge: float = 1.6
    min_distance: float = 0.5

    def __post_init__(self):
        for name in ("max_edge", "min_distance"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.integer, np.floating)) or not np.isfinite(value):
                raise ValueError(f"Refinement: {name} must be a finite number, got {value!r}")
        if not self.max_edge > np.sqrt(2.0):
            raise ValueError(f"Refinement: max_edge must be > sqrt 2 = 1.414 spacings (a square "
                             f"grid's diagonal must not be split), got {self.max_edge}")
        if not 0.0 < self.min_distance < 0.5 * self.max_edge:
            raise ValueError(f"Refinement: min_distance must be in (0, max_edge / 2) = "
                             f"(0, {0.5 * self.max_edge:g}) spacings (the halves of a split edge "
                             f"must not be removed again), got {self.min_distance}")
        if self.min_distance > self.max_edge - 1.0 + 1e-12:
            raise ValueError(f"Refinement: min_distance must be <= max_edge - 1 = "
                             f"{self.max_edge - 1.0:g} spacings (the gap a removal leaves must not "
                             f"be split again), got {self.min_distance}")


# Simulation(refine="auto")'s rule for plastic bodies: insert only where the cloud has
# stretched well past a grid cell (the alpha test, circumradius < 1.3 h, drops a right
# triangle whose long edge exceeds 2.6 h), remove only where particles crowd beyond a
# halving of the spacing. The homogeneous upsetting of a square grid to 50 % (cells
# 2 h x 0.5 h, diagonal 2.06 h) needs neither and gets neither; with max_edge 1.6 every
# rectangle's diagonal was split at 40 %, the new centre points made flat boundary
# triangles (circumradius 1.31 h) that the alpha test dropped (area -5 %) and SNES
# failed; min_distance 0.5 would remove particles of a uniform 50 % compression.
AUTO_REFINEMENT = Refinement(max_edge=2.2, min_distance=0.35)


def interior_edges(cells):
    """(E, 2) sorted unique edges shared by two of the triangles (M, 3)."""
    edges = np.sort(np.concatenate([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]]), axis=1)
    edges, count = np.unique(edges, axis=0, return_counts=True)
    return edges[count == 2]


def long_edges(points, cells, h, max_edge):
    """Sorted unique interior edges (E, 2) of `cells` longer than
    max_edge * (h_a + h_b) / 2.

    Only interior edges: the midpoint of a boundary edge would be a new surface particle,
    with which the next alpha shape bridges the hollows of the free surface (the body
    gains area, and mass with it). points (N, 2) in m, cells (M, 3) indices into them,
    h (N,) nominal spacing (m), max_edge dimensionless."""
    cells = np.asarray(cells, np.int64).reshape(-1, 3)
    if len(cells) == 0:
        return np.zeros((0, 2), np.int64)
    edges = interior_edges(cells)
    length = np.linalg.norm(points[edges[:, 1]] - points[edges[:, 0]], axis=1)
    return edges[length > max_edge * 0.5 * (h[edges[:, 0]] + h[edges[:, 1]])]


def close_pairs(points, h, min_distance, comm=None):
    """(P, 2) index pairs i < j with |x_i - x_j| < min_distance * (h_i + h_j) / 2.

    comm (collective; every rank holds the same points): each rank searches one slab of
    the cloud across its longer side (cut at the quantiles of that coordinate, widened
    by the search radius) and keeps the pairs whose lower point lies in its own slab, so
    that every pair is found once; the pairs of all ranks, sorted, are returned on all."""
    points = np.asarray(points, np.float64)
    h = np.broadcast_to(np.asarray(h, np.float64), (len(points),))
    if len(points) < 2:
        return np.zeros((0, 2), np.int64)
    radius = min_distance * float(np.max(h))
    if comm is None or comm.size == 1:
        pairs = _pairs_within(points, radius)
    else:
        pairs = _slab_pairs(points, radius, comm)
    pairs = np.sort(pairs, axis=1)
    d = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
    return pairs[d < min_distance * 0.5 * (h[pairs[:, 0]] + h[pairs[:, 1]])]


def _pairs_within(points, radius):
    # unbalanced, no node shrinking: the same pairs, built in two thirds of the time
    # (benchmarks/results/implementation_notes.md; reuse.py builds its tree so too)
    tree = cKDTree(points, balanced_tree=False, compact_nodes=False)
    return tree.query_pairs(radius, output_type="ndarray").astype(np.int64).reshape(-1, 2)


def _slab_pairs(points, radius, comm):
    from ..gather import allgather_rows
    axis = int(np.argmax(np.ptp(points, axis=0)))
    x = points[:, axis]
    cuts = np.concatenate([[-np.inf], np.quantile(x, np.arange(1, comm.size) / comm.size),
                           [np.inf]])
    lo, hi = cuts[comm.rank], cuts[comm.rank + 1]
    local = np.flatnonzero((x >= lo - radius) & (x < hi + radius))
    pairs = local[_pairs_within(points[local], radius)]
    lower = np.minimum(x[pairs[:, 0]], x[pairs[:, 1]])
    pairs = allgather_rows(comm, pairs[(lower >= lo) & (lower < hi)])
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def _greedy_independent_set(n, pairs, rank, forced):
    """Mask of a maximal set of the n nodes no two of which form a pair, taken greedily
    in increasing `rank` (distinct integers), after the `forced` nodes (always in; their
    partners out). The parallel "local minimum" rounds give the same set as taking
    the nodes one by one in rank order (the lexicographically first maximal set)."""
    state = np.zeros(n, np.int8)         # 0 undecided, 1 in, -1 out
    state[forced] = 1
    for a, b in ((pairs[:, 0], pairs[:, 1]), (pairs[:, 1], pairs[:, 0])):
        state[b[(state[a] == 1) & (state[b] == 0)]] = -1
    big = np.iinfo(np.int64).max
    while True:
        open_ = pairs[(state[pairs[:, 0]] == 0) & (state[pairs[:, 1]] == 0)]
        best = np.full(n, big)
        np.minimum.at(best, open_[:, 0], rank[open_[:, 1]])
        np.minimum.at(best, open_[:, 1], rank[open_[:, 0]])
        take = (state == 0) & (rank < best)     # beats every undecided partner (or has none)
        if not take.any():
            return state == 1
        state[take] = 1
        for a, b in ((pairs[:, 0], pairs[:, 1]), (pairs[:, 1], pairs[:, 0])):
            state[b[take[a] & (state[b] == 0)]] = -1


def crowded_particles(points, h, min_distance, removable, pairs=None):
    """Indices (sorted) of the particles to remove so that no two particles are closer
    than min_distance * (h_i + h_j) / 2, where a removable particle can resolve it.

    points (N, 2) m, h (N,) m, removable (N,) bool (False: supported, loaded, boundary).
    The protected particles stay; of the removable, the lower index (the older particle)
    stays first. pairs: close_pairs(points, h, min_distance), if already known."""
    n = len(points)
    pairs = close_pairs(points, h, min_distance) if pairs is None else pairs
    if len(pairs) == 0:
        return np.zeros(0, np.int64)
    removable = np.asarray(removable, bool)
    kept = _greedy_independent_set(n, pairs, np.arange(n, dtype=np.int64), ~removable)
    return np.flatnonzero(~kept & removable)


def coincident_particles(points, h, coincident_distance, protected, pairs=None, tags=None):
    """Indices (sorted) of the particles to drop so that no two particles of one body are
    closer than coincident_distance * (h_i + h_j) / 2, boundary particles included.

    points (N, 2) m, h (N,) m (nominal spacings), coincident_distance dimensionless (in
    spacings), protected (N,) bool: supported or loaded particles, which carry boundary
    conditions; they stay, unless `tags` (N, k) bool (their support and load membership)
    are the same for both of a pair: then the older one carries the same conditions at
    the same place (to within the pair's distance) and the younger goes (two particles on
    the axis of an axisymmetric section, which the flow towards it squeezes together).
    Two protected ones with different tags both stay. pairs: close_pairs(points, h,
    coincident_distance), if already known (found over the ranks). Of two unprotected
    ones the lower index (the older particle) stays: crowded_particles' greedy order, so
    that the result is deterministic and no two survivors are that close unless
    protected.

    Why (docs/method.md, section 2.6): the alpha shape bounds a cell's circumradius
    (R < alpha h), not its shape. Two particles a distance d << h apart on a body's
    boundary give needle cells (one edge d, two of about h: circumradius about h / 2 to
    h, area about d h / 2), which pass the alpha test; their strains are those of the
    pair's relative motion over d, so their trial stresses are h / d times the body's,
    and Newton stalls on them (benchmarks/results/implementation_notes.md). A shape
    criterion in the alpha shape (drop cells of quality q < q_min, or with
    an edge shorter than a fraction of h) would not remove the cause: the pair stays and
    the next alpha shape meets it again; dropping the needles at the boundary opens a
    notch whose particles turn free or boundary, and inside the body it would punch
    holes (area and mass lost, a crack the body's own contact does not close). Any
    triangulation that meshes both particles of the pair has cells with edges of about d
    (or slivers), so the rule acts on the cloud: dropping one particle removes all of
    them at once.

    Conservation: an interior particle's removal leaves the union of the cells (area,
    and the mass rho A to the variation of rho) as it was (module docstring). A boundary
    particle j removed beside its partner i at distance d cuts the boundary path i-j-k
    to i-k: the area changes by the triangle (i, j, k), at most d l / 2 with l =
    |x_k - x_j| the next boundary edge (about h; < 2 alpha h): at d < 0.05 h, at most
    0.025 h l, a few percent of one cell, and the mass by rho times that.
    """
    protected = np.array(protected, bool)
    pairs = close_pairs(points, h, coincident_distance) if pairs is None else pairs
    if tags is not None and len(pairs):
        older, younger = np.sort(np.asarray(pairs, np.int64), axis=1).T
        tags = np.asarray(tags, bool).reshape(len(points), -1)
        twins = protected[older] & protected[younger] & (tags[older] == tags[younger]).all(1)
        protected[younger[twins]] = False
    return crowded_particles(points, h, coincident_distance, ~protected, pairs)


def insertion_edges(points, cells, h, max_edge, min_distance, removed=()):
    """Edges (E, 2) of `cells` whose midpoints get a new particle: the long edges
    (long_edges), less those whose midpoint would lie closer than
    min_distance * h to a particle kept (not in `removed`) or to the midpoint of a longer
    edge taken (the fan of thin cells at a point has many long edges whose midpoints
    crowd; the longest go first)."""
    edges = long_edges(points, cells, h, max_edge)
    if len(edges) == 0:
        return edges
    kept = np.ones(len(points), bool)
    kept[np.asarray(removed, np.int64)] = False
    old = np.flatnonzero(kept)
    mid = 0.5 * (points[edges[:, 0]] + points[edges[:, 1]])
    h_mid = 0.5 * (h[edges[:, 0]] + h[edges[:, 1]])
    length = np.linalg.norm(points[edges[:, 1]] - points[edges[:, 0]], axis=1)
    cloud = np.vstack([points[old], mid])
    spacing = np.concatenate([h[old], h_mid])
    pairs = close_pairs(cloud, spacing, min_distance)
    # rank: the kept particles are forced in; the midpoints by decreasing edge length
    rank = np.empty(len(cloud), np.int64)
    rank[:len(old)] = np.arange(len(old))
    order = np.lexsort((np.arange(len(edges)), -length))
    rank[len(old) + order] = len(old) + np.arange(len(edges))
    forced = np.zeros(len(cloud), bool)
    forced[:len(old)] = True
    taken = _greedy_independent_set(len(cloud), pairs, rank, forced)[len(old):]
    return edges[taken]


def interpolate_on_edges(values, edges):
    """Values at the midpoints of `edges` (E, 2): the P1 interpolant of the host cell,
    the mean of the two ends (floats); for booleans, both ends (the tag of the segment);
    for integers (a body index), the common value (the two ends must agree)."""
    a, b = values[edges[:, 0]], values[edges[:, 1]]
    if values.dtype == bool:
        return a & b
    if np.issubdtype(values.dtype, np.integer):
        if not np.array_equal(a, b):
            raise ValueError("an inserted particle's edge joins particles of different "
                             "integer tags (bodies)")
        return a.copy()
    return 0.5 * (a + b)


def refined_arrays(arrays, body, removed, edges):
    """Per-particle arrays after removing `removed` and inserting the midpoints of
    `edges` (both over the old indices; values from the old state).

    arrays: dict name -> (N, ...) array; body (N,) int, each body's particles contiguous
    and in increasing body order. Each body keeps its surviving particles in their old
    order followed by its inserted ones. Returns (new arrays, new body, old_to_new (N,)
    int64 with -1 for removed particles, new index of each edge's midpoint (E,))."""
    n = len(body)
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    kept = np.ones(n, bool)
    kept[np.asarray(removed, np.int64)] = False
    new_body = interpolate_on_edges(body, edges)
    # sort key: body, then old particles before inserted, then their order
    key_body = np.concatenate([body[kept], new_body])
    key_new = np.concatenate([np.zeros(kept.sum(), np.int8), np.ones(len(edges), np.int8)])
    order = np.lexsort((np.arange(len(key_body)), key_new, key_body))
    out = {name: np.concatenate([values[kept], interpolate_on_edges(values, edges)])[order]
           for name, values in arrays.items()}
    position = np.empty(len(order), np.int64)
    position[order] = np.arange(len(order))
    old_to_new = np.full(n, -1, np.int64)
    old_to_new[kept] = position[:kept.sum()]
    return out, key_body[order], old_to_new, position[kept.sum():]


def mass_shares(points, cells, edges) -> np.ndarray:
    """(E, 2) the fraction of the mass of each end of `edges` (E, 2) that the edge's
    midpoint takes: sum over the cells (M, 3) on the edge of A_c / 6 (the bisection of c
    leaves each end A_c / 6 of its A_c / 3), over the end's tributary area sum A_c / 3.
    A particle gives at most half of its mass, whatever number of its edges are split
    (the shares of an end are scaled down together). points (N, 2) m; ids into them."""
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    cells = np.asarray(cells, np.int64).reshape(-1, 3)
    if len(edges) == 0:
        return np.zeros((0, 2))
    n = np.int64(len(points))
    areas = triangle_areas(points, cells)
    tributary = np.bincount(cells.ravel(), weights=np.repeat(areas / 3.0, 3), minlength=n)
    keys = pair_keys(edges[:, 0], edges[:, 1], n)
    order = np.argsort(keys)
    pos, hit = lookup(keys[order], pair_keys(cells, np.roll(cells, -1, axis=1), n))
    on_edge = np.zeros(len(edges))
    np.add.at(on_edge, order[pos[hit]], np.repeat(areas / 6.0, 3).reshape(-1, 3)[hit])
    share = on_edge[:, None] / tributary[edges]
    given = np.bincount(edges.ravel(), weights=share.ravel(), minlength=n)
    scale = np.minimum(1.0, 0.5 / np.maximum(given, 1e-300))
    return share * scale[edges]


def mass_receivers(points, body, removed) -> np.ndarray:
    """(R,) for each particle of `removed` (R,) the nearest particle of the same body
    (body (N,)) that is not removed: the one that takes its mass."""
    removed = np.asarray(removed, np.int64)
    receivers = np.empty(len(removed), np.int64)
    gone = np.zeros(len(points), bool)
    gone[removed] = True
    for i in np.unique(body[removed]):
        stay = np.flatnonzero((body == i) & ~gone)
        if len(stay) == 0:
            raise ValueError(f"a refinement would remove every particle of body {i}")
        rows = np.flatnonzero(body[removed] == i)
        receivers[rows] = stay[cKDTree(points[stay]).query(points[removed[rows]])[1]]
    return receivers


def refined_masses(mass, edges, shares, removed, receivers, old_to_new, midpoints):
    """(N_new,) particle masses after a refinement, their sum unchanged to round-off:
    each midpoint takes shares (E, 2) of its edge's two ends' masses (mass_shares), then
    each removed particle's mass goes to its receiver (mass_receivers); old_to_new (N,)
    and midpoints (E,) as refined_arrays returns them. mass (N,) kg/m."""
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    m = np.asarray(mass, np.float64).copy()
    given = shares * m[edges]
    np.subtract.at(m, edges.ravel(), given.ravel())
    np.add.at(m, np.asarray(receivers, np.int64), m[np.asarray(removed, np.int64)])
    out = np.empty(len(midpoints) + int((old_to_new >= 0).sum()))
    kept = old_to_new >= 0
    out[old_to_new[kept]] = m[kept]
    out[midpoints] = given.sum(axis=1)
    return out


def split_cells(cells, edges, old_to_new, midpoints):
    """The two halves of every triangle with exactly one edge in `edges` (the cells
    bisected by an inserted midpoint), over the new particle ids.

    cells (M, 3), edges (E, 2) over old ids; old_to_new (N,) (-1: removed); midpoints
    (E,) new ids of the edges' midpoints. Returns (parent row (K,), children (K, 2, 3)),
    only for parents whose particles all survive. A triangle with two or three split
    edges is left out (its pieces are not two triangles)."""
    cells = np.asarray(cells, np.int64).reshape(-1, 3)
    n = np.int64(len(old_to_new))
    edge_keys = pair_keys(edges[:, 0], edges[:, 1], n)
    order = np.argsort(edge_keys)
    sorted_keys = edge_keys[order]
    a, b = cells, np.roll(cells, -1, axis=1)            # local edge j: cell[j] -> cell[j+1]
    pos, hit = lookup(sorted_keys, pair_keys(a, b, n))
    parent = np.flatnonzero((hit.sum(axis=1) == 1) & (old_to_new[cells] >= 0).all(axis=1))
    j = np.argmax(hit[parent], axis=1)
    rows = cells[parent]
    first = old_to_new[rows[np.arange(len(parent)), j]]
    second = old_to_new[rows[np.arange(len(parent)), (j + 1) % 3]]
    third = old_to_new[rows[np.arange(len(parent)), (j + 2) % 3]]
    mid = midpoints[order[pos[parent, j]]]
    children = np.stack([np.column_stack([first, mid, third]),
                         np.column_stack([mid, second, third])], axis=1)
    return parent, children


def remap_keys(keys, old_to_new, per_key, n_old, n_new):
    """Integer keys encoding `per_key` particle indices base n_old (k = (i n + j) n + l
    for per_key = 3: cells, interface faces) re-encoded base n_new through old_to_new.
    Returns (new keys, mask of the input keys whose particles all survive)."""
    mapped = old_to_new[key_digits(keys, n_old, per_key)]
    alive = (mapped >= 0).all(axis=1)
    new = np.zeros(int(alive.sum()), np.int64)
    for d in range(per_key):
        new = new * np.int64(n_new) + mapped[alive, d]
    return new, alive


def coincident_removals(p, deformable, distance, pairs=None):
    """(R,) sorted global ids of the particles of ParticleState p that the coincidence
    rule drops: of two of one deformable body (deformable: (bodies,) bool) closer than
    `distance` h, the younger unless it is supported or loaded and its partner is not in
    the same supports and loads (boundary ones included; coincident_particles). pairs:
    per body, its close pairs already found (close_pairs on all ranks), else searched
    here. Needs no triangulation."""
    protected = p.protected()
    removed = [np.zeros(0, np.int64)]
    if distance > 0.0:
        for i in np.flatnonzero(deformable):
            sl = p.body_slice(i)
            tags = np.column_stack([p.support_mask[sl], p.load_mask[sl]])
            removed.append(coincident_particles(p.x[sl], p.h[sl], distance, protected[sl],
                                                (pairs or {}).get(i), tags) + sl.start)
    return np.concatenate(removed)


def refinement_plan(p, shapes, deformable, rule, coincident):
    """(edges to split (E, 2), particles to remove (R,), global ids, and the mass
    shares (E, 2) the midpoints take from the edges' ends (mass_shares)) of the rule (a
    Refinement) on the cells of `shapes` (per body (Triangulation, offset)) of the
    deformable bodies, or None if there is nothing to do. The min_distance rule never
    removes supported, loaded, boundary and free (unmeshed) particles: they carry the
    boundary conditions and the shape of the body; the coincidence rule's removals
    (`coincident`, global ids) are added, and the min_distance rule acts on the
    particles they leave."""
    protected = p.protected()
    alive = np.ones(len(p.x), bool)
    alive[coincident] = False
    edges, removed, shares = [np.zeros((0, 2), np.int64)], [coincident], [np.zeros((0, 2))]
    for i, (tri, offset) in enumerate(shapes):
        if not deformable[i]:
            continue
        sl = p.body_slice(i)
        x, h = p.x[sl], p.h[sl]
        removable = ~protected[sl]
        removable[tri.boundary_particles] = False
        removable[tri.isolated] = False
        survivors = np.flatnonzero(alive[sl])
        gone = survivors[crowded_particles(x[survivors], h[survivors], rule.min_distance,
                                           removable[survivors])]
        gone = np.union1d(gone, np.flatnonzero(~alive[sl]))
        split = insertion_edges(x, tri.cells, h, rule.max_edge, rule.min_distance, gone)
        edges.append(split + sl.start)
        shares.append(mass_shares(x, tri.cells, split))
        removed.append(gone[alive[sl][gone]] + sl.start)
    edges, removed = np.concatenate(edges), np.sort(np.concatenate(removed))
    return (edges, removed, np.concatenate(shares)) if len(edges) or len(removed) else None


def renumbered_cell_state(cells, state, old_to_new, edges, midpoints):
    """An old mesh's body cells (M, 3) and their state (M, k) over the refined particles:
    the cells whose particles all survive, and the two halves of every cell bisected by
    one inserted midpoint, each with its parent's state (stress, eps_p and rho are
    constant on a cell: the halves take them exactly and keep its mass rho A).
    old_to_new, edges (old ids), midpoints (new ids) as in split_cells."""
    parent, children = split_cells(cells, edges, old_to_new, midpoints)
    renumbered = old_to_new[cells]
    alive = (renumbered >= 0).all(axis=1)
    return (np.concatenate([renumbered[alive], children.reshape(-1, 3)]),
            np.concatenate([state[alive], np.repeat(state[parent], 2, axis=0)]))
