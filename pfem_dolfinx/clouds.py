"""Initial particle clouds: the material points (and first-mesh nodes) of PFEM bodies.

Every function here is pure: it takes geometry in model length units (the unit of the
coordinates, e.g. metres) and returns a new C-contiguous ``float64`` array of shape
``(N, 2)`` of particle positions in the same unit. Nothing here imports DOLFINx.

Builders
    * :func:`rectangle_cloud` -- structured grid, pure numpy.
    * :func:`disk_cloud`, :func:`polygon_cloud` -- nodes of a gmsh triangulation with a
      uniform target edge length ``spacing`` (gmsh's Frontal-Delaunay algorithm,
      ``Mesh.Algorithm = 6``: of MeshAdapt, Delaunay, Frontal-Delaunay, Frontal-Delaunay
      for quads and Packing of parallelograms it gave the most uniform nodes -- on the
      unit disk at spacing 0.05, edge-length coefficient of variation 4.8 % against
      10-22 %, median nearest-neighbour distance 0.98 x spacing).
    * :func:`gmsh_cloud` -- nodes of the 2D elements of an existing gmsh model or
      ``.msh`` file.
    * :func:`nominal_spacing` -- median nearest-neighbour distance of any cloud.

Determinism
    The gmsh builders return the same array, bit for bit, on every call with the same
    arguments (with the same gmsh version): every gmsh option that influences the mesh
    is set explicitly for the call (one meshing thread, fixed random seed and factor,
    fixed algorithm and sizes), so neither the user's option files nor options the
    caller set beforehand change the result. Points are returned in ascending gmsh node
    tag order (in practice: geometric vertices, then boundary nodes, then interior
    nodes).

gmsh state
    gmsh is initialised only if it is not initialised yet (and then finalised again
    before returning); the builders work in a uniquely named temporary model, which is
    removed afterwards, and the caller's current model and every option changed are
    restored, also when an error is raised. Terminal output is switched off
    (``General.Terminal = 0``) for the call.

Parallel use
    gmsh is a process-global, non-thread-safe library and must not be called
    concurrently: under MPI, call these functions on rank 0 only and broadcast the
    result, e.g. ``points = comm.bcast(disk_cloud(...) if comm.rank == 0 else None,
    root=0)``. Calls from several threads of one process are serialised by a module
    lock, which does not protect against other gmsh users in the same process.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import threading
from collections.abc import Iterator, Mapping
from types import ModuleType

import numpy as np
from scipy.spatial import cKDTree

__all__ = [
    "rectangle_cloud",
    "disk_cloud",
    "polygon_cloud",
    "gmsh_cloud",
    "nominal_spacing",
]

#: gmsh meshing algorithm for the disk and polygon clouds: 6 = Frontal-Delaunay.
GMSH_FRONTAL_DELAUNAY = 6

_GMSH_LOCK = threading.RLock()
_SCRATCH_MODEL_COUNTER = itertools.count()


# --------------------------------------------------------------------------------------
# Argument validation
# --------------------------------------------------------------------------------------
def _finite_point(value, name: str) -> np.ndarray:
    """Return ``value`` as a finite float64 array of shape (2,), or raise ValueError."""
    try:
        point = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be two numbers (x, y), got {value!r}") from exc
    if point.shape != (2,):
        raise ValueError(f"{name} must be two numbers (x, y), got shape {point.shape}")
    if not np.all(np.isfinite(point)):
        raise ValueError(f"{name} must be finite (no nan or inf), got {point.tolist()}")
    return point


def _positive_finite(value, name: str) -> float:
    """Return ``value`` as a finite float > 0, or raise ValueError."""
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number, got {value!r}") from exc
    if not np.isfinite(number):
        raise ValueError(f"{name} must be finite (no nan or inf), got {number}")
    if number <= 0.0:
        raise ValueError(f"{name} must be > 0, got {number}")
    return number


def _finite_cloud(points, name: str = "points") -> np.ndarray:
    """Return ``points`` as a finite float64 array of shape (N, 2), or raise ValueError."""
    try:
        cloud = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an (N, 2) array of coordinates") from exc
    if cloud.ndim != 2 or cloud.shape[1] != 2:
        raise ValueError(f"{name} must be an (N, 2) array of coordinates, got shape {cloud.shape}")
    if not np.all(np.isfinite(cloud)):
        raise ValueError(f"{name} must be finite (no nan or inf)")
    return cloud


# --------------------------------------------------------------------------------------
# Structured rectangle
# --------------------------------------------------------------------------------------
def rectangle_cloud(corner, size, spacing: float) -> np.ndarray:
    """Structured grid of particles filling the rectangle ``[x0, x0+Lx] x [y0, y0+Ly]``.

    Parameters
    ----------
    corner : (x0, y0)
        Lower-left corner [length].
    size : (Lx, Ly)
        Side lengths [length], both > 0.
    spacing : float
        Target distance between neighbouring particles [length], > 0 and not larger
        than the shorter side. The grid has ``nx = round(Lx / spacing)`` intervals along
        x and ``ny = round(Ly / spacing)`` along y (halves rounded up), so the actual
        spacings ``Lx / nx`` and ``Ly / ny`` fit the sides exactly and may differ
        slightly from ``spacing`` and from each other.

    Returns
    -------
    numpy.ndarray, float64, shape ((nx + 1) * (ny + 1), 2)
        Particle positions [length], corners and sides included (the outermost
        coordinates are exactly ``x0``, ``x0 + Lx``, ``y0``, ``y0 + Ly``). Ordered with
        x fastest, then y: the point of column ``i`` (0..nx) and row ``j`` (0..ny) is
        row ``j * (nx + 1) + i`` of the array.

    Raises
    ------
    ValueError
        For non-finite input, a side length <= 0, spacing <= 0 or a spacing larger
        than the shorter side.

    Examples
    --------
    >>> rectangle_cloud((0.0, 0.0), (5.0, 1.0), 0.1).shape
    (561, 2)
    """
    x0, y0 = _finite_point(corner, "corner")
    size = _finite_point(size, "size")
    if np.any(size <= 0.0):
        raise ValueError(f"size (Lx, Ly) must have both side lengths > 0, got {size.tolist()}")
    spacing = _positive_finite(spacing, "spacing")
    shorter_side = float(size.min())
    if spacing > shorter_side:
        raise ValueError(
            f"spacing {spacing} is larger than the rectangle (shorter side {shorter_side}): "
            f"use a spacing <= {shorter_side} so each side gets at least one interval"
        )
    length_x, length_y = size
    intervals_x = max(1, int(np.floor(length_x / spacing + 0.5)))
    intervals_y = max(1, int(np.floor(length_y / spacing + 0.5)))
    x_coordinates = np.linspace(x0, x0 + length_x, intervals_x + 1)
    y_coordinates = np.linspace(y0, y0 + length_y, intervals_y + 1)
    grid_x, grid_y = np.meshgrid(x_coordinates, y_coordinates, indexing="xy")  # (ny+1, nx+1)
    return np.ascontiguousarray(np.column_stack((grid_x.ravel(), grid_y.ravel())))


# --------------------------------------------------------------------------------------
# gmsh session handling
# --------------------------------------------------------------------------------------
def _meshing_options(spacing: float) -> dict[str, float]:
    """Every gmsh option that influences a uniform 2D first-order triangulation."""
    return {
        "General.Terminal": 0,
        "General.NumThreads": 1,
        "Mesh.MaxNumThreads2D": 1,
        "Mesh.Algorithm": GMSH_FRONTAL_DELAUNAY,
        "Mesh.AlgorithmSwitchOnFailure": 1,
        "Mesh.MeshSizeMin": spacing,
        "Mesh.MeshSizeMax": spacing,
        "Mesh.MeshSizeFactor": 1,
        "Mesh.MeshSizeFromPoints": 0,
        "Mesh.MeshSizeFromCurvature": 0,
        "Mesh.MeshSizeFromParametricPoints": 0,
        "Mesh.MeshSizeExtendFromBoundary": 1,
        "Mesh.MinimumCirclePoints": 7,
        "Mesh.MinimumCurvePoints": 3,
        "Mesh.LcIntegrationPrecision": 1e-9,
        "Mesh.ElementOrder": 1,
        "Mesh.RecombineAll": 0,
        "Mesh.SubdivisionAlgorithm": 0,
        "Mesh.Smoothing": 1,
        "Mesh.RandomFactor": 1e-9,
        "Mesh.RandomSeed": 1,
        "Mesh.MeshOnlyVisible": 0,
        "Mesh.MeshOnlyEmpty": 0,
    }


@contextlib.contextmanager
def _gmsh_scratch_model(options: Mapping[str, float]) -> Iterator[str]:
    """Run the ``with`` body in a fresh, uniquely named gmsh model with ``options`` set.

    Initialises gmsh if needed; on exit (also on error) removes the scratch model,
    makes the caller's model current again, restores the previous option values and
    finalises gmsh if it was initialised here. Yields the scratch model's name.
    """
    import gmsh  # here, not at module level: runs without gmsh clouds skip its import
    with _GMSH_LOCK:
        initialised_here = not gmsh.isInitialized()
        if initialised_here:
            # No option files: results must not depend on ~/.gmsh-options. No SIGINT
            # handler: it cannot be installed outside the main thread.
            gmsh.initialize(readConfigFiles=False, interruptible=False)
        previous_options: dict[str, float] = {}
        previous_model = gmsh.model.getCurrent()
        scratch_model = f"pfem_dolfinx.clouds.scratch-{os.getpid()}-{next(_SCRATCH_MODEL_COUNTER)}"
        scratch_model_added = False
        try:
            for option_name, value in options.items():
                previous_options[option_name] = gmsh.option.getNumber(option_name)
                gmsh.option.setNumber(option_name, value)
            gmsh.model.add(scratch_model)  # also makes it current
            scratch_model_added = True
            yield scratch_model
        finally:
            try:
                if scratch_model_added and scratch_model in gmsh.model.list():
                    gmsh.model.setCurrent(scratch_model)
                    gmsh.model.remove()
                if previous_model in gmsh.model.list():
                    gmsh.model.setCurrent(previous_model)
                for option_name, value in previous_options.items():
                    gmsh.option.setNumber(option_name, value)
            finally:
                if initialised_here:
                    gmsh.finalize()


def _nodes_of_current_model_2d_elements(source: str) -> np.ndarray:
    """Positions (N, 2) of the nodes used by 2D elements of the current gmsh model.

    Sorted by ascending node tag. ``source`` names the model in error messages.
    """
    import gmsh  # here, not at module level: runs without gmsh clouds skip its import
    _, _, element_node_tags = gmsh.model.mesh.getElements(dim=2)
    if len(element_node_tags) == 0 or sum(len(tags) for tags in element_node_tags) == 0:
        raise ValueError(
            f"{source} has no 2D elements (triangles or quadrangles): "
            "mesh it in 2D first, e.g. gmsh.model.mesh.generate(2)"
        )
    used_tags = np.unique(np.concatenate([np.asarray(tags) for tags in element_node_tags]))
    all_tags, all_coordinates, _ = gmsh.model.mesh.getNodes()
    all_tags = np.asarray(all_tags)
    all_coordinates = np.asarray(all_coordinates, dtype=np.float64).reshape(-1, 3)
    tag_order = np.argsort(all_tags, kind="stable")
    sorted_tags = all_tags[tag_order]
    positions_in_sorted = np.searchsorted(sorted_tags, used_tags)
    if np.any(positions_in_sorted >= sorted_tags.size) or np.any(
        sorted_tags[np.minimum(positions_in_sorted, sorted_tags.size - 1)] != used_tags
    ):
        raise ValueError(f"{source} has 2D elements referring to nodes that do not exist")
    coordinates = all_coordinates[tag_order[positions_in_sorted]]
    extent = float(np.ptp(coordinates[:, :2], axis=0).max())
    largest_z = float(np.abs(coordinates[:, 2]).max())
    if largest_z > 1e-9 * max(extent, np.finfo(np.float64).tiny):
        raise ValueError(
            f"{source} is not planar in z = 0 (largest |z| of a 2D-element node is "
            f"{largest_z:g}): a 2D particle cloud needs a mesh in the x-y plane"
        )
    return np.ascontiguousarray(coordinates[:, :2])


def _mesh_scratch_surface(description: str) -> np.ndarray:
    """Synchronise and mesh the scratch model's geometry in 2D; return its 2D nodes."""
    import gmsh  # here, not at module level: runs without gmsh clouds skip its import
    gmsh.model.geo.synchronize()
    try:
        gmsh.model.mesh.generate(2)
    except Exception as exc:  # gmsh raises a bare Exception carrying its last error
        raise RuntimeError(f"gmsh failed to mesh {description}: {exc}") from exc
    return _nodes_of_current_model_2d_elements(description)


# --------------------------------------------------------------------------------------
# Disk and polygon (gmsh)
# --------------------------------------------------------------------------------------
def disk_cloud(center, radius: float, spacing: float) -> np.ndarray:
    """Particles at the nodes of a uniform gmsh triangulation of a disk.

    Parameters
    ----------
    center : (xc, yc)
        Centre of the disk [length].
    radius : float
        Radius [length], > 0.
    spacing : float
        Target edge length of the triangulation = particle spacing [length], > 0 and
        not larger than ``radius`` (so the circle has at least about 6 segments).
        Frontal-Delaunay, constant size: the median nearest-neighbour distance is
        0.96-0.99 x spacing (unit disk, spacing 0.1 to 0.02).

    Returns
    -------
    numpy.ndarray, float64, shape (N, 2)
        Node positions [length] in ascending gmsh node tag order: the four points
        ``center + radius * (1, 0), (0, 1), (-1, 0), (0, -1)`` first, then the other
        nodes on the circle, then the interior nodes. All lie within ``radius`` of
        ``center`` (up to rounding). N is roughly
        ``(2 pi / sqrt(3)) * (radius / spacing)**2``. Deterministic.

    Raises
    ------
    ValueError
        For a non-finite centre, radius <= 0, spacing <= 0 or spacing > radius.
    RuntimeError
        If gmsh fails to mesh the disk.
    """
    import gmsh  # here, not at module level: runs without gmsh clouds skip its import
    center = _finite_point(center, "center")
    radius = _positive_finite(radius, "radius")
    spacing = _positive_finite(spacing, "spacing")
    if spacing > radius:
        raise ValueError(
            f"spacing {spacing} is larger than the disk radius {radius}: "
            f"use a spacing <= {radius} (a coarser cloud does not resolve the circle)"
        )
    center_x, center_y = (float(c) for c in center)
    description = f"the disk of centre ({center_x}, {center_y}) and radius {radius}"
    with _gmsh_scratch_model(_meshing_options(spacing)):
        geo = gmsh.model.geo
        centre_point = geo.addPoint(center_x, center_y, 0.0)
        circle_points = [
            geo.addPoint(center_x + radius, center_y, 0.0),
            geo.addPoint(center_x, center_y + radius, 0.0),
            geo.addPoint(center_x - radius, center_y, 0.0),
            geo.addPoint(center_x, center_y - radius, 0.0),
        ]
        quarter_arcs = [
            geo.addCircleArc(circle_points[k], centre_point, circle_points[(k + 1) % 4])
            for k in range(4)
        ]
        geo.addPlaneSurface([geo.addCurveLoop(quarter_arcs)])
        # The centre point is only the arcs' construction point: it gets a mesh node
        # but belongs to no triangle, so the 2D-element filter leaves it out.
        return _mesh_scratch_surface(description)


def _first_self_intersection(vertices: np.ndarray) -> tuple[int, int] | None:
    """Indices (i, j) of two non-adjacent edges of the closed polygon that touch, or None.

    Edge k joins vertex k to vertex (k + 1) % K. Vectorised over blocks of edges;
    orientation tests use a tolerance relative to the polygon size.
    """
    vertex_count = len(vertices)
    edge_starts = vertices
    edge_ends = np.roll(vertices, -1, axis=0)
    scale = float(np.ptp(vertices, axis=0).max())
    tolerance = 1e-12 * scale * scale

    def orientation(a, b, c):
        return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (
            c[..., 0] - a[..., 0]
        )

    def within_box(a, b, c):  # c in the bounding box of segment ab (for collinear c)
        slack = 1e-12 * scale
        return (
            (np.minimum(a[..., 0], b[..., 0]) - slack <= c[..., 0])
            & (c[..., 0] <= np.maximum(a[..., 0], b[..., 0]) + slack)
            & (np.minimum(a[..., 1], b[..., 1]) - slack <= c[..., 1])
            & (c[..., 1] <= np.maximum(a[..., 1], b[..., 1]) + slack)
        )

    edge_index = np.arange(vertex_count)
    block = 256
    for first in range(0, vertex_count, block):
        rows = edge_index[first : first + block]
        p1 = edge_starts[rows][:, None, :]
        p2 = edge_ends[rows][:, None, :]
        q1 = edge_starts[None, :, :]
        q2 = edge_ends[None, :, :]
        d1 = orientation(q1, q2, p1)
        d2 = orientation(q1, q2, p2)
        d3 = orientation(p1, p2, q1)
        d4 = orientation(p1, p2, q2)
        proper = (
            (((d1 > tolerance) & (d2 < -tolerance)) | ((d1 < -tolerance) & (d2 > tolerance)))
            & (((d3 > tolerance) & (d4 < -tolerance)) | ((d3 < -tolerance) & (d4 > tolerance)))
        )
        touching = (
            ((np.abs(d1) <= tolerance) & within_box(q1, q2, p1))
            | ((np.abs(d2) <= tolerance) & within_box(q1, q2, p2))
            | ((np.abs(d3) <= tolerance) & within_box(p1, p2, q1))
            | ((np.abs(d4) <= tolerance) & within_box(p1, p2, q2))
        )
        i = rows[:, None]
        j = edge_index[None, :]
        non_adjacent = (j > i + 1) & ~((i == 0) & (j == vertex_count - 1))
        hits = np.argwhere((proper | touching) & non_adjacent)
        if hits.size:
            return int(rows[hits[0, 0]]), int(hits[0, 1])
    return None


def _validated_polygon(vertices) -> np.ndarray:
    """Vertices as a (K, 2) float64 array of a simple polygon with nonzero area."""
    polygon = _finite_cloud(vertices, "vertices")
    if len(polygon) >= 2 and np.array_equal(polygon[0], polygon[-1]):
        polygon = polygon[:-1]  # accept an explicitly closed vertex list
    if len(polygon) < 3:
        raise ValueError(f"a polygon needs at least 3 distinct vertices, got {len(polygon)}")
    scale = float(np.ptp(polygon, axis=0).max())
    edges = np.roll(polygon, -1, axis=0) - polygon
    edge_lengths = np.hypot(edges[:, 0], edges[:, 1])
    if np.any(edge_lengths <= 1e-12 * scale):
        k = int(np.argmax(edge_lengths <= 1e-12 * scale))
        raise ValueError(
            f"vertices {k} and {(k + 1) % len(polygon)} coincide (zero-length edge): "
            "remove the duplicate vertex"
        )
    next_edges = np.roll(edges, -1, axis=0)
    turn = edges[:, 0] * next_edges[:, 1] - edges[:, 1] * next_edges[:, 0]
    backtracks = (np.abs(turn) <= 1e-12 * edge_lengths * np.roll(edge_lengths, -1)) & (
        np.sum(edges * next_edges, axis=1) < 0.0
    )
    if np.any(backtracks):
        k = (int(np.argmax(backtracks)) + 1) % len(polygon)
        raise ValueError(
            f"the polygon folds back on itself at vertex {k} (self-intersecting): "
            "remove the spike"
        )
    crossing = _first_self_intersection(polygon)
    if crossing is not None:
        i, j = crossing
        raise ValueError(
            f"the polygon is self-intersecting: edge {i} (vertices {i}-{(i + 1) % len(polygon)}) "
            f"meets edge {j} (vertices {j}-{(j + 1) % len(polygon)}); give the vertices "
            "in boundary order of a simple polygon"
        )
    next_vertices = np.roll(polygon, -1, axis=0)
    signed_area = 0.5 * float(
        np.sum(polygon[:, 0] * next_vertices[:, 1] - next_vertices[:, 0] * polygon[:, 1])
    )
    if abs(signed_area) <= 1e-12 * scale * scale:
        raise ValueError("the polygon has zero area (its vertices are collinear)")
    return polygon


def polygon_cloud(vertices, spacing: float) -> np.ndarray:
    """Particles at the nodes of a uniform gmsh triangulation of a simple polygon.

    Parameters
    ----------
    vertices : array_like, shape (K, 2)
        Polygon vertices [length] in boundary order, K >= 3, either orientation; a
        repeated first vertex at the end is accepted and dropped. The polygon must be
        simple (no self-intersection, no zero-length edges, nonzero area).
    spacing : float
        Target edge length of the triangulation = particle spacing [length], > 0 and
        not larger than the polygon (largest side of its bounding box). Frontal-Delaunay,
        constant size.

    Returns
    -------
    numpy.ndarray, float64, shape (N, 2)
        Node positions [length] in ascending gmsh node tag order: the K vertices first,
        exactly as given and in the given order, then the other boundary nodes, then
        the interior nodes. Deterministic.

    Raises
    ------
    ValueError
        For fewer than 3 vertices, non-finite input, a degenerate or self-intersecting
        polygon, spacing <= 0 or a spacing larger than the polygon.
    RuntimeError
        If gmsh fails to mesh the polygon.
    """
    import gmsh  # here, not at module level: runs without gmsh clouds skip its import
    polygon = _validated_polygon(vertices)
    spacing = _positive_finite(spacing, "spacing")
    polygon_size = float(np.ptp(polygon, axis=0).max())
    if spacing > polygon_size:
        raise ValueError(
            f"spacing {spacing} is larger than the polygon (bounding box side {polygon_size}): "
            f"use a spacing <= {polygon_size}"
        )
    description = f"the polygon with {len(polygon)} vertices"
    with _gmsh_scratch_model(_meshing_options(spacing)):
        geo = gmsh.model.geo
        corner_points = [geo.addPoint(float(x), float(y), 0.0) for x, y in polygon]
        sides = [
            geo.addLine(corner_points[k], corner_points[(k + 1) % len(corner_points)])
            for k in range(len(corner_points))
        ]
        geo.addPlaneSurface([geo.addCurveLoop(sides)])
        return _mesh_scratch_surface(description)


# --------------------------------------------------------------------------------------
# Existing gmsh models and .msh files
# --------------------------------------------------------------------------------------
def gmsh_cloud(model_or_msh_file: ModuleType | str | os.PathLike | None = None) -> np.ndarray:
    """Particles at the nodes of the 2D elements of an existing gmsh mesh.

    Parameters
    ----------
    model_or_msh_file : ``gmsh.model``, None, str or os.PathLike
        ``gmsh.model`` (the module) or None: the current model of the running gmsh
        session, which must already be meshed; it is only read, never modified.
        A path: a ``.msh`` file (any MSH version gmsh reads), read into a temporary
        model that is removed afterwards.

    Returns
    -------
    numpy.ndarray, float64, shape (N, 2)
        Positions [length, the mesh's unit] of every node used by at least one 2D
        element (triangle or quadrangle, any order), each once, in ascending node tag
        order. Nodes used only by points, lines or volumes are left out.

    Raises
    ------
    ValueError
        If the file does not exist or is not a ``.msh`` file, if gmsh cannot read it,
        if gmsh is not initialised (for the current-model form), if the mesh has no 2D
        elements, or if its 2D-element nodes do not lie in the plane z = 0.
    TypeError
        For any other kind of argument.
    """
    import gmsh  # here, not at module level: runs without gmsh clouds skip its import
    if model_or_msh_file is None or model_or_msh_file is gmsh.model:
        with _GMSH_LOCK:
            if not gmsh.isInitialized():
                raise ValueError(
                    "gmsh is not initialised, so there is no current gmsh model: call "
                    "gmsh.initialize() and build and mesh a model, or pass a .msh file path"
                )
            current_model = gmsh.model.getCurrent()
            return _nodes_of_current_model_2d_elements(f"the current gmsh model {current_model!r}")
    if not isinstance(model_or_msh_file, (str, os.PathLike)):
        raise TypeError(
            "gmsh_cloud expects gmsh.model, None or a .msh file path, got "
            f"{type(model_or_msh_file).__name__}"
        )
    msh_file = os.fspath(model_or_msh_file)
    if not os.path.isfile(msh_file):
        raise ValueError(f"mesh file {msh_file!r} does not exist (or is not a file)")
    if not msh_file.lower().endswith(".msh"):
        # Only mesh files: merging a .geo or other script could change global options.
        raise ValueError(f"mesh file {msh_file!r} must be a gmsh .msh file")
    with _gmsh_scratch_model({"General.Terminal": 0}):
        try:
            gmsh.merge(msh_file)
        except Exception as exc:  # gmsh raises a bare Exception carrying its last error
            raise ValueError(f"gmsh could not read mesh file {msh_file!r}: {exc}") from exc
        return _nodes_of_current_model_2d_elements(f"mesh file {msh_file!r}")


# --------------------------------------------------------------------------------------
# Spacing of an arbitrary cloud
# --------------------------------------------------------------------------------------
def nominal_spacing(points) -> float:
    """Median nearest-neighbour distance of a particle cloud [length].

    The robust "h" of a cloud, used e.g. by ``Body.from_points(..., spacing=None)``:
    for the structured :func:`rectangle_cloud` it is the smaller grid spacing; for the
    gmsh clouds it is 0.93-1.0 x the requested spacing.

    Parameters
    ----------
    points : array_like, shape (N, 2)
        Particle positions [length], N >= 2, finite.

    Returns
    -------
    float
        Median over the particles of the distance to the closest other particle, > 0.

    Raises
    ------
    ValueError
        For fewer than 2 points, non-finite coordinates, or when at least half the
        particles coincide with another one (median distance 0).
    """
    cloud = _finite_cloud(points)
    if len(cloud) < 2:
        raise ValueError(f"the nominal spacing needs at least 2 points, got {len(cloud)}")
    distances, _ = cKDTree(cloud).query(cloud, k=2)
    spacing = float(np.median(distances[:, 1]))
    if spacing <= 0.0:
        raise ValueError(
            "at least half of the points coincide with another point (median "
            "nearest-neighbour distance 0): remove duplicate points"
        )
    return spacing
