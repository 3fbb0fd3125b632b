"""Serial facts about the initial particle clouds (pfem_dolfinx.clouds).

No MPI communication: under ``mpiexec -n 2`` every rank runs these independently, so
files go to pytest's per-process ``tmp_path`` only.
"""

import gmsh
import numpy as np
import pytest
from matplotlib.path import Path
from scipy.spatial import ConvexHull

from pfem_dolfinx.clouds import (
    disk_cloud,
    gmsh_cloud,
    nominal_spacing,
    polygon_cloud,
    rectangle_cloud,
)

L_SHAPE = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]])


def distance_to_polygon_boundary(points, vertices):
    """Distance (N,) from each point to the closed polyline through ``vertices``."""
    starts = vertices[None, :, :]
    edges = (np.roll(vertices, -1, axis=0) - vertices)[None, :, :]
    offsets = points[:, None, :] - starts
    along = np.clip(np.sum(offsets * edges, axis=2) / np.sum(edges * edges, axis=2), 0.0, 1.0)
    closest = starts + along[:, :, None] * edges
    return np.linalg.norm(points[:, None, :] - closest, axis=2).min(axis=1)


@pytest.fixture
def no_gmsh_session():
    """The clouds must leave gmsh exactly as found: here, not initialised."""
    assert not gmsh.isInitialized()
    yield
    assert not gmsh.isInitialized()


# ---------------------------------------------------------------------------- rectangle
def test_rectangle_count_extent_and_order():
    points = rectangle_cloud((-1.0, 2.0), (5.0, 1.0), 0.1)
    assert points.shape == (51 * 11, 2)
    assert points.dtype == np.float64 and points.flags.c_contiguous
    assert points[:, 0].min() == -1.0 and points[:, 0].max() == 4.0
    assert points[:, 1].min() == 2.0 and points[:, 1].max() == 3.0
    # x fastest, then y; all four corners present
    np.testing.assert_allclose(points[1] - points[0], [0.1, 0.0], atol=1e-14)
    np.testing.assert_allclose(points[51] - points[0], [0.0, 0.1], atol=1e-14)
    for corner in ([-1.0, 2.0], [4.0, 2.0], [-1.0, 3.0], [4.0, 3.0]):
        assert np.any(np.all(points == corner, axis=1))
    assert nominal_spacing(points) == pytest.approx(0.1, rel=1e-12)


def test_rectangle_spacing_adjusted_to_fit():
    points = rectangle_cloud((0.0, 0.0), (1.0, 0.5), 0.3)  # 1/0.3 -> 3, 0.5/0.3 -> 2 intervals
    assert points.shape == (4 * 3, 2)
    assert np.unique(points[:, 0]).size == 4 and np.unique(points[:, 1]).size == 3


@pytest.mark.parametrize(
    ("corner", "size", "spacing", "match"),
    [
        ((0, 0), (1, 1), 0.0, "spacing must be > 0"),
        ((0, 0), (1, 1), -0.1, "spacing must be > 0"),
        ((0, 0), (1, 1), np.nan, "spacing must be finite"),
        ((0, np.inf), (1, 1), 0.1, "corner must be finite"),
        ((0, 0), (1, 0), 0.1, "side lengths > 0"),
        ((0, 0), (-1, 1), 0.1, "side lengths > 0"),
        ((0, 0), (5, 1), 1.5, "larger than the rectangle"),
        ((0, 0, 0), (1, 1), 0.1, "two numbers"),
    ],
)
def test_rectangle_rejects_bad_input(corner, size, spacing, match):
    with pytest.raises(ValueError, match=match):
        rectangle_cloud(corner, size, spacing)


# ---------------------------------------------------------------------------- disk
def test_disk_geometry_spacing_and_area(no_gmsh_session):
    center, radius, spacing = np.array([0.3, -0.2]), 1.0, 0.04
    points = disk_cloud(center, radius, spacing)
    assert points.ndim == 2 and points.shape[1] == 2 and points.dtype == np.float64
    assert np.all(np.linalg.norm(points - center, axis=1) <= radius + 1e-12)
    assert abs(nominal_spacing(points) - spacing) <= 0.25 * spacing
    assert ConvexHull(points).volume == pytest.approx(np.pi * radius**2, rel=0.02)
    assert np.unique(points, axis=0).shape == points.shape  # no duplicates


def test_disk_is_deterministic_and_silent(capfd, no_gmsh_session):
    first = disk_cloud((0.0, 0.0), 0.5, 0.05)
    second = disk_cloud((0.0, 0.0), 0.5, 0.05)
    assert np.array_equal(first, second)
    captured = capfd.readouterr()
    assert captured.out == "" and captured.err == ""


def test_disk_leaves_callers_gmsh_state_alone():
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("Mesh.Algorithm", 5)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.3)
        gmsh.model.add("callers_model")
        models_before = gmsh.model.list()
        points = disk_cloud((0.0, 0.0), 0.5, 0.05)
        assert gmsh.model.list() == models_before
        assert gmsh.model.getCurrent() == "callers_model"
        assert gmsh.option.getNumber("Mesh.Algorithm") == 5
        assert gmsh.option.getNumber("Mesh.MeshSizeMax") == 0.3
        # the caller's options do not change the cloud
        assert np.array_equal(points, disk_cloud((0.0, 0.0), 0.5, 0.05))
    finally:
        gmsh.finalize()
    assert np.array_equal(points, disk_cloud((0.0, 0.0), 0.5, 0.05))


@pytest.mark.parametrize(
    ("radius", "spacing", "match"),
    [(0.0, 0.1, "radius must be > 0"), (1.0, 0.0, "spacing must be > 0"),
     (1.0, 1.5, "larger than the disk radius"), (np.inf, 0.1, "radius must be finite")],
)
def test_disk_rejects_bad_input(radius, spacing, match, no_gmsh_session):
    with pytest.raises(ValueError, match=match):
        disk_cloud((0.0, 0.0), radius, spacing)


# ---------------------------------------------------------------------------- polygon
@pytest.mark.parametrize("orientation", [1, -1], ids=["counterclockwise", "clockwise"])
def test_polygon_l_shape_inside_with_vertices(orientation, no_gmsh_session):
    vertices = L_SHAPE[::orientation]
    spacing = 0.1
    points = polygon_cloud(vertices, spacing)
    inside = Path(vertices).contains_points(points)
    on_boundary = distance_to_polygon_boundary(points, vertices) <= 1e-12
    assert np.all(inside | on_boundary)
    assert np.array_equal(points[: len(vertices)], vertices)  # vertices first, exactly
    assert np.count_nonzero(on_boundary) == pytest.approx(8.0 / spacing, abs=2)
    assert abs(nominal_spacing(points) - spacing) <= 0.25 * spacing
    assert np.array_equal(points, polygon_cloud(vertices, spacing))


def test_polygon_accepts_closed_vertex_list(no_gmsh_session):
    closed = np.vstack([L_SHAPE, L_SHAPE[:1]])
    assert np.array_equal(polygon_cloud(closed, 0.2), polygon_cloud(L_SHAPE, 0.2))


@pytest.mark.parametrize(
    ("vertices", "spacing", "match"),
    [
        ([[0, 0], [1, 0]], 0.1, "at least 3"),
        ([[0, 0], [1, 1], [1, 0], [0, 1]], 0.1, "self-intersecting"),  # bow tie
        ([[0, 0], [2, 0], [1, 0], [1, 1]], 0.1, "self-intersecting"),  # spike
        ([[0, 0], [1, 0], [1, 0], [0, 1]], 0.1, "coincide"),
        ([[0, 0], [1, 0], [np.nan, 1]], 0.1, "finite"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], 0.1, r"\(N, 2\)"),
        ([[0, 0], [1, 0], [0, 1]], 0.0, "spacing must be > 0"),
        ([[0, 0], [1, 0], [0, 1]], 3.0, "larger than the polygon"),
    ],
)
def test_polygon_rejects_bad_input(vertices, spacing, match, no_gmsh_session):
    with pytest.raises(ValueError, match=match):
        polygon_cloud(vertices, spacing)


# ---------------------------------------------------------------------------- gmsh_cloud
@pytest.mark.parametrize("binary", [0, 1], ids=["ascii", "binary"])
def test_gmsh_cloud_msh_file_matches_model(tmp_path, binary):
    msh_file = tmp_path / "rectangle_and_lone_point.msh"
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("tiny")
        occ = gmsh.model.occ
        occ.addRectangle(0.0, 0.0, 0.0, 1.0, 0.5)
        occ.addPoint(5.0, 5.0, 0.0)  # a lone point: meshed as a node, but in no 2D element
        occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.2)
        gmsh.model.mesh.generate(2)
        from_model = gmsh_cloud(gmsh.model)
        assert np.array_equal(from_model, gmsh_cloud(None))
        tags, coordinates, _ = gmsh.model.mesh.getNodes(dim=2, tag=-1, includeBoundary=True)
        gmsh.option.setNumber("Mesh.Binary", binary)
        gmsh.write(str(msh_file))
        assert gmsh.model.getCurrent() == "tiny" and gmsh.model.list() == ["", "tiny"]
    finally:
        gmsh.finalize()
    from_file = gmsh_cloud(msh_file)
    assert not gmsh.isInitialized()
    # same nodes, same (tag) order; ASCII .msh keeps 16 significant digits, binary all
    if binary:
        assert np.array_equal(from_file, from_model)
    else:
        np.testing.assert_allclose(from_file, from_model, rtol=0.0, atol=1e-15)
    surface_nodes = np.asarray(coordinates).reshape(-1, 3)[:, :2]
    assert np.array_equal(np.unique(from_model, axis=0), np.unique(surface_nodes, axis=0))
    assert from_file[:, 0].min() == 0.0 and from_file[:, 0].max() == 1.0
    assert from_file[:, 1].max() == 0.5


def test_gmsh_cloud_errors(tmp_path, no_gmsh_session):
    with pytest.raises(ValueError, match="does not exist"):
        gmsh_cloud(tmp_path / "missing.msh")
    with pytest.raises(ValueError, match="not initialised"):
        gmsh_cloud(None)
    with pytest.raises(TypeError, match="gmsh.model, None or a .msh"):
        gmsh_cloud(42)
    not_a_mesh = tmp_path / "model.geo"
    not_a_mesh.write_text("Point(1) = {0, 0, 0};\n")
    with pytest.raises(ValueError, match=r"\.msh file"):
        gmsh_cloud(not_a_mesh)
    garbage = tmp_path / "garbage.msh"
    garbage.write_text("this is not a mesh\n")
    with pytest.raises(ValueError, match="could not read"):
        gmsh_cloud(garbage)

    line_only = tmp_path / "line_only.msh"
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("line")
        gmsh.model.occ.addLine(gmsh.model.occ.addPoint(0, 0, 0), gmsh.model.occ.addPoint(1, 0, 0))
        gmsh.model.occ.synchronize()
        gmsh.model.mesh.generate(1)
        with pytest.raises(ValueError, match="no 2D elements"):
            gmsh_cloud(gmsh.model)
        gmsh.write(str(line_only))
    finally:
        gmsh.finalize()
    with pytest.raises(ValueError, match="no 2D elements"):
        gmsh_cloud(line_only)


# ---------------------------------------------------------------------------- spacing
def test_nominal_spacing_errors():
    with pytest.raises(ValueError, match="at least 2 points"):
        nominal_spacing(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="coincide"):
        nominal_spacing(np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        nominal_spacing(np.zeros(4))
