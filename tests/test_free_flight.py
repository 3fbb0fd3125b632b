"""Free particles (in no cell) against rigid bodies (contact/free_flight.py): a flight that
would end inside a rigid body stops on its surface with the normal velocity removed.

- three grains too far apart to form a cell (all free) fall from 10 mm onto a fixed rigid
  plate with dt = 20 ms: after two steps they are 2.15 mm above it, the third flight
  would end 7.7 mm inside (the plate is 200 mm thick); they must end on the plate's top
  (within twice the clearance, 1e-3 h) at rest, while the grain that never reaches the
  plate falls freely (y = y0 - g t^2 / 2 exactly);
- the stop itself: a flight crossing a face keeps its tangential velocity and loses the
  normal one; a flight that ends outside is not touched.
"""
import numpy as np
import pytest

import pfem_dolfinx as pfem
from pfem_dolfinx.contact.free_flight import stop_at_rigid_surfaces

G = 9.81


def test_free_grains_stop_on_a_rigid_plate():
    h = 0.05
    plate = pfem.Body.rectangle("plate", (-0.2, -0.2), (0.4, 0.2), h, pfem.Rigid())
    plate.fix(lambda x: np.ones(len(x), bool))
    elastic = pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0)
    # a supported block beside the plate gives the step a mesh with dofs
    block = pfem.Body.rectangle("block", (0.3, 0.0), (0.1, 0.1), h, elastic)
    block.fix(lambda x: np.isclose(x[:, 1], 0.0))
    start = np.array([[-0.1, 0.01], [0.1, 0.01], [0.0, 0.3]])
    grains = pfem.Body.from_points("grains", start, elastic, spacing=h)
    scene = pfem.Scene([plate, block, grains], gravity=(0.0, -G), contact=pfem.Contact())
    dt, t_end = 0.02, 0.1
    sim = pfem.Simulation(scene, dt=dt, progress=False)
    sim.run(t_end)
    x, v = sim.positions("grains"), sim.velocities("grains")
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
