"""Checks on a scene's initial state: bodies may touch, their interiors may not overlap;
every rank holds the same scene; every boundary load acts on a boundary segment of a
deformable body; no particle component is both fixed and prescribed, or prescribed twice;
every body's first alpha shape has cells and holds its supported particles. The scene's
fingerprint (which also ties a checkpoint to its scene) is here."""
import dataclasses
import hashlib

import numpy as np
from scipy.spatial import cKDTree

from .clouds import nominal_spacing
from .keys import lookup, pair_keys
from .materials import is_rigid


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


def _digest(*parts) -> str:
    """sha256 (hex) of values: arrays by dtype, shape and bytes (a repr would elide the
    middle of a long one), tuples and lists item by item, anything else by its repr."""
    sha = hashlib.sha256()
    _update(sha, parts)
    return sha.hexdigest()


def _update(sha, part):
    if isinstance(part, np.ndarray):
        sha.update(f"array{part.dtype.str}{part.shape}".encode())
        sha.update(np.ascontiguousarray(part).tobytes())
    elif isinstance(part, (tuple, list)):
        sha.update(f"{type(part).__name__}{len(part)}(".encode())
        for item in part:
            _update(sha, item)
        sha.update(b")")
    else:
        sha.update(repr(part).encode())


def _parameters(material) -> tuple:
    """A material's type and parameters (exact float reprs), independent of its address."""
    if dataclasses.is_dataclass(material):
        values = dataclasses.astuple(material)
    else:
        values = sorted((k, repr(v)) for k, v in getattr(material, "__dict__", {}).items())
    return type(material).__qualname__, values


def scene_fingerprint(scene) -> dict[str, str]:
    """Digest per part of a scene: the body names in order, and per body its initial
    particles, its spacing, its material, its supports (particles, components, fixed or
    moving) and its loads (kind, selected particles). Prescribed velocities and load
    values are functions of time and not part of it."""
    parts = {"body names": _digest([b.name for b in scene.bodies])}
    for b in scene.bodies:
        parts[f"body {b.name!r}: particles"] = _digest(np.asarray(b.points, np.float64))
        parts[f"body {b.name!r}: spacing"] = _digest(np.asarray(b.spacing, np.float64))
        parts[f"body {b.name!r}: material"] = _digest(_parameters(b.material))
        parts[f"body {b.name!r}: supports"] = _digest(*[
            (np.asarray(s.particles, np.int64), tuple(s.components), s.velocity is None)
            for s in b.supports])
        parts[f"body {b.name!r}: loads"] = _digest(*[
            (load.kind, np.asarray(load.selected, bool)) for load in b.loads])
    return parts


def differing_parts(mine: dict, theirs: dict) -> list[str]:
    """Names of the parts of two fingerprints that differ (or that only one has)."""
    return [k for k in {**mine, **theirs} if mine.get(k) != theirs.get(k)]


def rank_fingerprint(scene, particles=None) -> dict[str, str]:
    """scene_fingerprint plus the gravity, the contact laws and, if given, every array of
    a ParticleState: what every rank must hold identically at the start of a run."""
    parts = scene_fingerprint(scene)
    parts["gravity"] = _digest(tuple(scene.gravity))
    parts["contact laws"] = _digest(scene.contact, sorted(scene.pair_contacts.items()))
    for name, value in (vars(particles) if particles is not None else {}).items():
        parts[f"particles: {name}"] = _digest(None if value is None else np.asarray(value))
    return parts


def check_identical_on_ranks(comm, scene, particles=None):
    """Collective: raise the same ValueError on every rank if any rank's scene (or initial
    particle state, if given) differs from rank 0's (rank_fingerprint), naming the parts
    and the ranks. Before any other collective: a scene that differs may make them differ."""
    prints = comm.allgather(rank_fingerprint(scene, particles))
    differ = {r: differing_parts(prints[0], p) for r, p in enumerate(prints) if p != prints[0]}
    if differ:
        ranks = sorted(differ)
        parts = sorted({k for r in ranks for k in differ[r]})
        raise ValueError(
            f"the scene differs between MPI ranks: rank(s) {ranks} differ from rank 0 in "
            f"{', '.join(parts)}; build it identically on every rank (seed random numbers, or "
            "make the cloud on rank 0 and broadcast it: pfem.on_rank0)")


def loads_off_the_boundary(scene, triangulations) -> list[tuple[str, int, str]]:
    """(body name, load index in body.loads, kind) of each boundary load whose selected
    particles hold no whole boundary edge of the body's alpha shape (such a load would
    act on nothing). triangulations: per body (Triangulation, offset), as for
    overlapping_bodies, of the bodies' initial particles."""
    found = []
    for body, (tri, _) in zip(scene.bodies, triangulations):
        edges = np.asarray(tri.boundary_edges, np.int64).reshape(-1, 2)
        for k, load in enumerate(body.loads):
            selected = np.asarray(load.selected, bool)
            if not (selected[edges[:, 0]] & selected[edges[:, 1]]).any():
                found.append((body.name, k, load.kind))
    return found


def check_loads_on_boundary(scene, triangulations):
    """Raise a ValueError naming the first load that touches no boundary segment."""
    found = loads_off_the_boundary(scene, triangulations)
    if found:
        name, k, kind = found[0]
        raise ValueError(
            f"body {name!r}: the {kind} (load {k} of the body) selects no boundary segment of "
            "the initial alpha shape (both particles of a boundary edge): it would act on "
            "nothing; select the particles along the loaded edge")



def check_boundary_conditions(scene):
    """Raise a ValueError naming the body if a particle component is both fixed (fix) and
    prescribed (prescribe), or prescribed by two prescribe calls (which motion would win
    is not defined), or if a rigid body carries a boundary load (it moves only as
    prescribed: the load would act on nothing). A pure check of replicated data."""
    for body in scene.bodies:
        if is_rigid(body.material) and body.loads:
            load = body.loads[0]
            raise ValueError(
                f"body {body.name!r} is rigid: its {load.kind} (load 0 of the body) would act on "
                "nothing (a rigid body moves only as prescribed); put the load on a deformable "
                "body")
        n = len(body.points)
        fixed, moving = np.zeros((n, 2), np.int64), np.zeros((n, 2), np.int64)
        for support in body.supports:
            counts = fixed if support.velocity is None else moving
            for c in support.components:
                counts[support.particles, c] += 1
        both = ((fixed > 0) & (moving > 0)).any(axis=1)
        if both.any():
            raise ValueError(
                f"body {body.name!r}: {int(both.sum())} particle(s) are both fixed (fix) and "
                "prescribed (prescribe(velocity=...)); a particle component takes one support: "
                "leave them out of one of the masks, e.g. fix(lambda x: (x[:, 1] < 1e-9) & "
                "~prescribed(x))")
        twice = (moving > 1).any(axis=1)
        if twice.any():
            raise ValueError(
                f"body {body.name!r}: {int(twice.sum())} particle(s) are prescribed by two "
                "prescribe(velocity=...) calls; a particle component takes one support: make "
                "the masks disjoint")


def _spacing_numbers(body, alpha=None) -> str:
    """The declared spacing, the cloud's median nearest-neighbour distance and (alpha
    given) the alpha test's radius, for a message."""
    h = float(np.median(body.spacing))
    declared = "spacing" if np.ndim(body.spacing) == 0 else "median spacing"
    text = (f"its declared {declared} h = {h:.4g} m, the particles' typical "
            f"(median) nearest-neighbour distance {nominal_spacing(body.points):.4g} m")
    if alpha is None:
        return text
    return f"{text}; a cell needs a circumradius below alpha h = {alpha:.4g} x {h:.4g} m"


def check_alpha_shapes(scene, triangulations, alpha):
    """Raise a ValueError naming the body if its first alpha shape (triangulations: per
    body (Triangulation, offset), the first Step I's) has no cell, or leaves one of its
    supported particles in no cell: such particles would fly free, their supports doing
    nothing; the message gives the declared spacing against the particles' distances."""
    for body, (tri, _) in zip(scene.bodies, triangulations):
        if len(tri.cells) == 0:
            raise ValueError(
                f"body {body.name!r}: its first alpha shape has no cell (every Delaunay "
                f"triangle fails the alpha test), so it would fall apart into free particles: "
                f"the spacing is too small for its particles ({_spacing_numbers(body, alpha)}); "
                "declare the spacing the cloud has (Body.from_points(..., spacing=None) takes "
                "the median nearest-neighbour distance)")
        supported = np.unique(np.concatenate(
            [np.asarray(s.particles, np.int64) for s in body.supports] or [np.zeros(0, int)]))
        lost = np.intersect1d(supported, tri.isolated)
        if lost.size:
            raise ValueError(
                f"body {body.name!r}: {lost.size} of its {supported.size} supported "
                f"particle(s) are in no cell of its first alpha shape (the first at "
                f"({body.points[lost[0], 0]:.6g}, {body.points[lost[0], 1]:.6g})), so they "
                "would fly free and "
                f"their supports do nothing: the spacing is too small for them "
                f"({_spacing_numbers(body, alpha)}); declare a larger spacing, or support "
                "particles of the body's mesh")


def check_refinement_keeps_the_cloud(scene, refined, min_distance, coincident_distance=0.0):
    """Raise a ValueError naming the body if particle removal (a Refinement with this
    min_distance, on the bodies `refined` (bodies,) bool) finds particles of its initial
    cloud closer than min_distance x their declared spacing: the cloud is denser than
    declared (a graded cloud declared with its coarsest spacing, say), and the first
    step would thin it out to the declared spacing without a word. Pairs closer than
    coincident_distance x the spacing are the coincidence rule's (removed, and logged)."""
    from .remesh.insertion import close_pairs
    for body, on in zip(scene.bodies, refined):
        if not on:
            continue
        h = np.broadcast_to(np.asarray(body.spacing, np.float64), (len(body.points),))
        pairs = close_pairs(body.points, h, min_distance)
        d = np.linalg.norm(body.points[pairs[:, 0]] - body.points[pairs[:, 1]], axis=1)
        ratio = d / (0.5 * (h[pairs[:, 0]] + h[pairs[:, 1]]))
        pairs, ratio = pairs[ratio >= coincident_distance], ratio[ratio >= coincident_distance]
        if len(pairs):
            raise ValueError(
                f"body {body.name!r}: {len(np.unique(pairs))} of its {len(h)} particles are "
                f"closer to a neighbour than the particle removal allows ({min_distance:g} x "
                f"the declared spacing; the closest pair at {ratio.min():.3g} x), so the "
                f"first step would remove particles of the initial cloud "
                f"({_spacing_numbers(body)}): declare the spacing "
                "the cloud has, per particle for a graded cloud (Body.from_points(..., "
                "spacing=array)), or switch the removal off (Simulation(refine=None))")
