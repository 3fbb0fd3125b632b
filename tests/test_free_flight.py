"""Free particles (in no cell) against rigid bodies (contact/free_flight.py): a flight that
would enter a rigid body stops on its surface with the normal velocity removed.

- three grains, loose particles of a supported block (too far from it and from each
  other to be in a cell: free), fall from 10 mm onto a fixed rigid plate with dt = 20 ms:
  after two steps they are 2.15 mm above it, the third flight would end 7.7 mm inside
  (the plate is 200 mm thick); they must end on the plate's top (within twice the
  clearance, 1e-3 h) at rest, while the grain that never reaches the plate falls freely
  (y = y0 - g t^2 / 2 exactly);
- a particle dropped from 500 m reaches 98 m/s: with dt = 1 s its 11th flight goes from
  9.5 m above a 0.2 m thick rigid floor to 93.5 m below it, through the whole floor; it
  must stop on the floor's top and stay there;
- the stop itself: a flight crossing a face keeps its tangential velocity and loses the
  normal one; a flight through the whole body stops at the face it enters; a flight that
  ends outside is not touched; the KD-tree prefilter finds the crossings a test of every
  pair finds.
"""
import numpy as np
import pytest

import pfem_dolfinx as pfem
from pfem_dolfinx.contact.free_flight import stop_at_rigid_surfaces

G = 9.81


def block_with_loose_particles(corner, size, h, loose):
    """A block supported on its bottom row, with the particles `loose` (too far from it
    to be in a cell of its alpha shape: free from the start) appended."""
    grid = pfem.Body.rectangle("grid", corner, size, h, pfem.Rigid()).points
    elastic = pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0)
    block = pfem.Body.from_points("block", np.vstack([grid, loose]), elastic, spacing=h)
    block.fix(lambda x: np.isclose(x[:, 1], corner[1]))
    return block


def test_free_grains_stop_on_a_rigid_plate():
    h = 0.05
    plate = pfem.Body.rectangle("plate", (-0.2, -0.2), (0.4, 0.2), h, pfem.Rigid())
    plate.fix(lambda x: np.ones(len(x), bool))
    start = np.array([[-0.1, 0.01], [0.1, 0.01], [0.0, 0.3]])
    # a supported block beside the plate gives the step a mesh with dofs; the grains are
    # its loose particles
    block = block_with_loose_particles((0.3, 0.0), (0.1, 0.1), h, start)
    scene = pfem.Scene([plate, block], gravity=(0.0, -G), contact=pfem.Contact())
    dt, t_end = 0.02, 0.1
    sim = pfem.Simulation(scene, dt=dt, progress=False)
    sim.run(t_end)
    x, v = sim.positions("block")[-3:], sim.velocities("block")[-3:]
    landed = slice(0, 2)
    np.testing.assert_allclose(x[landed, 0], start[landed, 0], rtol=0, atol=1e-12)
    assert (x[landed, 1] >= 0.0).all() and (x[landed, 1] <= 2e-3 * h).all(), x[landed]
    np.testing.assert_allclose(v[landed], 0.0, rtol=0, atol=1e-12)
    # the high grain never reaches the plate (falls 49 mm of its 300)
    np.testing.assert_allclose(x[2], start[2] - [0.0, 0.5 * G * t_end**2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(v[2], [0.0, -G * t_end], rtol=0, atol=1e-12)


def unit_square_body():
    """A rigid unit square [0, 1]^2 as two triangles, boundary counter-clockwise."""
    points = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    cells = np.array([[0, 1, 2], [0, 2, 3]])
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])
    return points, cells, edges, np.arange(4)


@pytest.mark.parametrize("clearance", [0.0, 1e-3])
def test_a_flight_into_the_top_face_stops_there_and_slides_on(clearance):
    points, cells, edges, boundary = unit_square_body()
    x_start = np.array([[0.2, 1.1], [0.5, 1.5]])
    x_end = np.array([[0.4, 0.9], [0.6, 1.2]])        # the second stays outside
    v = np.array([[1.0, -1.0], [0.5, -2.0]])
    caught, x, v_new = stop_at_rigid_surfaces(x_start, x_end, v, points, cells, edges,
                                              boundary, clearance)
    np.testing.assert_array_equal(caught, [True, False])
    # the segment crosses y = 1 halfway: (0.3, 1.0)
    np.testing.assert_allclose(x, [[0.3, 1.0 + clearance]], rtol=0, atol=1e-14)
    np.testing.assert_allclose(v_new, [[1.0, 0.0]], rtol=0, atol=1e-14)


def test_a_flight_that_starts_inside_goes_to_the_nearest_face():
    points, cells, edges, boundary = unit_square_body()
    caught, x, v_new = stop_at_rigid_surfaces([[0.9, 0.5]], [[0.95, 0.5]], [[2.0, 3.0]],
                                              points, cells, edges, boundary, 0.0)
    assert caught.all()
    np.testing.assert_allclose(x, [[1.0, 0.5]], rtol=0, atol=1e-14)
    np.testing.assert_allclose(v_new, [[2.0, 3.0]], rtol=0, atol=1e-14)   # moving out: kept


def test_a_fast_particle_stops_on_a_thin_floor_it_would_cross_in_one_step():
    h, dt = 0.1, 1.0
    floor = pfem.Body.rectangle("floor", (-0.5, -0.2), (1.0, 0.2), h, pfem.Rigid())
    block = block_with_loose_particles((2.0, 0.0), (0.2, 0.2), h, [[0.0, 500.0]])
    sim = pfem.Simulation(pfem.Scene([floor, block], gravity=(0.0, -G)), dt=dt,
                          progress=False)
    sim.run(10 * dt)
    y10 = 500.0 - 0.5 * G * (10 * dt) ** 2                   # 9.5 m above the floor
    np.testing.assert_allclose(sim.positions("block")[-1], [0.0, y10], rtol=0, atol=1e-9)
    assert y10 - 0.5 * G * (11 * dt) ** 2 + 0.5 * G * (10 * dt) ** 2 < -0.2   # crosses it
    for _ in range(3):                                      # lands, then rests on the floor
        sim.step()
        x, v = sim.positions("block")[-1], sim.velocities("block")[-1]
        assert 0.0 <= x[1] <= 2e-3 * h and x[0] == 0.0, x
        np.testing.assert_allclose(v, 0.0, rtol=0, atol=1e-12)


def test_a_flight_through_the_whole_body_stops_at_the_face_it_enters():
    points, cells, edges, boundary = unit_square_body()
    x_start = np.array([[0.5, 1.5], [-0.5, 0.25], [0.5, 1.5]])
    x_end = np.array([[0.5, -1.0], [2.0, 0.25], [0.5, 1.1]])     # the third stays outside
    v = np.array([[0.3, -50.0], [40.0, 1.0], [0.0, -1.0]])
    caught, x, v_new = stop_at_rigid_surfaces(x_start, x_end, v, points, cells, edges,
                                              boundary, 1e-3)
    np.testing.assert_array_equal(caught, [True, True, False])
    np.testing.assert_allclose(x, [[0.5, 1.001], [-0.001, 0.25]], rtol=0, atol=1e-14)
    np.testing.assert_allclose(v_new, [[0.3, 0.0], [0.0, 1.0]], rtol=0, atol=1e-14)


def test_the_prefilter_finds_every_first_entry():
    """first_entries (KD-tree candidates) against a test of every (flight, edge) pair:
    800 random flights, half aimed at it, against a 64-gon of radius 1 (edges 0.1 m)."""
    from pfem_dolfinx.contact.free_flight import _edge_geometry, first_entries

    rng = np.random.default_rng(5)
    angle = np.linspace(0.0, 2.0 * np.pi, 65)[:-1]
    points = np.column_stack([np.cos(angle), np.sin(angle)])
    edges = np.column_stack([np.arange(64), (np.arange(64) + 1) % 64])   # counter-clockwise
    a, tangent, length, normal = _edge_geometry(points, edges)
    p = rng.uniform(-2.0, 2.0, (800, 2))
    # half aimed at the disk, half anywhere
    target = np.where(np.arange(800)[:, None] < 400, rng.uniform(-0.5, 0.5, (800, 2)),
                      rng.uniform(-2.0, 2.0, (800, 2)))
    d = (target - p) * rng.uniform(0.2, 1.5, (800, 1))
    s, edge = first_entries(p, d, a, tangent, length, normal)
    # every pair
    cross = d[:, None, 0] * tangent[None, :, 1] - d[:, None, 1] * tangent[None, :, 0]
    w = a[None] - p[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        s_all = (w[..., 0] * tangent[None, :, 1] - w[..., 1] * tangent[None, :, 0]) / cross
        r_all = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / cross
    valid = ((np.einsum("fd,bd->fb", d, normal) < 0.0) & (s_all >= 0.0) & (s_all <= 1.0)
             & (r_all >= -1e-12) & (r_all <= 1.0 + 1e-12))
    expected = np.where(valid, s_all, np.inf).min(axis=1)
    assert 200 < np.isfinite(expected).sum() < 700
    np.testing.assert_array_equal(s, expected)
    hit = np.isfinite(expected)
    np.testing.assert_array_equal(s_all[hit, edge[hit]], expected[hit])
