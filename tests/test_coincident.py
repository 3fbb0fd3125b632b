"""The coincidence rule (remesh/insertion.py coincident_particles, Simulation(
coincident_distance=0.05), on by default): of two particles of one deformable body closer
than coincident_distance h, the younger goes, boundary particles included, unless it is
supported or loaded and its partner is not in the same supports and loads.

The facts checked: a boundary pair 1e-3 h apart loses its younger particle (which the
min_distance rule of pfem.Refinement, sparing the boundary, keeps), and the area changes
by at most d l / 2; ordinary clouds (jittered grids, the bodies' own clouds) lose
nothing; supported and loaded particles stay unless both of the pair are held alike; the choice is the greedy one in index
order; bad values raise on every rank; a Simulation drops the pair's younger particle at
its first remesh and then runs exactly as the cloud without it (1 and 2 ranks).
"""
import numpy as np
import pytest

import pfem_dolfinx as pfem
from pfem_dolfinx.clouds import rectangle_cloud
from pfem_dolfinx.remesh.alpha_shape import alpha_shape_triangles, triangle_areas
from pfem_dolfinx.remesh.insertion import close_pairs, coincident_particles, crowded_particles

H = 0.1           # spacing (m)
DISTANCE = 0.05   # the default coincident_distance (spacings)


def grid(nx=8, ny=5):
    return rectangle_cloud((0.0, 0.0), (nx * H, ny * H), H)


def with_boundary_twin(x, offset=1e-3 * H * np.array([np.cos(0.1), np.sin(0.1)])):
    """x plus a particle `offset` from the middle particle of its top row (appended: the
    younger), and that top particle's index. 0.1 rad above the row: the triangle of the
    pair and the row's next particle has the circumradius h / (2 sin 0.1) = 5 h and is
    not in the alpha shape, so that both are boundary particles (at 0.5 rad it is
    1.04 h, a needle that passes the alpha test, and the older particle is inside)."""
    top = np.flatnonzero(np.isclose(x[:, 1], x[:, 1].max()))
    i = top[len(top) // 2]
    return np.vstack([x, x[i] + np.asarray(offset)]), i


def mesh_area(x, h):
    tri = alpha_shape_triangles(x, h, 1.3)
    return triangle_areas(x, tri.cells).sum(), tri


def test_a_boundary_pair_1e3_h_apart_loses_its_younger_particle():
    x, i = with_boundary_twin(grid())
    h = np.full(len(x), H)
    area, tri = mesh_area(x, h)
    twin = len(x) - 1
    assert {i, twin} <= set(tri.boundary_particles)       # both on the boundary
    assert np.array_equal(coincident_particles(x, h, DISTANCE, np.zeros(len(x), bool)), [twin])
    # Refinement's min_distance rule spares boundary particles: it keeps both
    removable = np.ones(len(x), bool)
    removable[tri.boundary_particles] = False
    assert len(crowded_particles(x, h, 0.5, removable)) == 0
    # the removal cuts the boundary i-twin-k to i-k: |dA| <= d l / 2 (l = h on the grid)
    area_after, _ = mesh_area(x[:-1], h[:-1])
    d = np.linalg.norm(x[twin] - x[i])
    assert 0.0 < abs(area_after - area) <= 0.5 * d * H * (1 + 1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_jittered_grids_lose_no_particle(seed):
    # jitter up to 0.3 h per component: pairs stay >= (1 - 0.6 sqrt 2) h = 0.15 h apart,
    # and 0.3 h of jitter gives pairs down to about 0.2 h (a strongly disordered cloud)
    rng = np.random.default_rng(seed)
    x = grid(20, 12) + 0.3 * H * rng.uniform(-1.0, 1.0, (21 * 13, 2))
    h = np.full(len(x), H)
    nearest = np.sort(np.linalg.norm(x[:, None] - x[None], axis=2), axis=1)[:, 1]
    assert nearest.min() < 0.5 * H                       # the cloud is disordered
    assert len(coincident_particles(x, h, DISTANCE, np.zeros(len(x), bool))) == 0


def test_the_bodies_own_clouds_lose_no_particle():
    material = pfem.LinearElastic(1e6, 0.3, 1000.0)
    bodies = [pfem.Body.rectangle("r", (0, 0), (1.0, 0.4), H, material),
              pfem.Body.disk("d", (0, 0), 0.5, H, material),
              pfem.Body.polygon("p", [(0, 0), (1, 0), (1.2, 0.6), (0.2, 0.4)], H, material)]
    for body in bodies:
        h = np.full(len(body.points), H)
        assert len(coincident_particles(body.points, h, DISTANCE,
                                        np.zeros(len(h), bool))) == 0, body.name


def test_supported_or_loaded_particles_stay():
    x, i = with_boundary_twin(grid())
    h, twin = np.full(len(x), H), len(x) - 1
    protected = np.zeros(len(x), bool)
    protected[twin] = True                    # the younger is supported: the older goes
    assert np.array_equal(coincident_particles(x, h, DISTANCE, protected), [i])
    protected[i] = True                       # both protected: both stay
    assert len(coincident_particles(x, h, DISTANCE, protected)) == 0


def test_of_two_in_the_same_supports_and_loads_the_younger_goes():
    # two particles on a symmetry line or the axis, held alike: the older carries the same
    # boundary condition where the younger was (within 1e-3 h), so the younger goes;
    # held differently (or one loaded), both stay
    x, i = with_boundary_twin(grid())
    h, twin = np.full(len(x), H), len(x) - 1
    protected = np.zeros(len(x), bool)
    protected[[i, twin]] = True
    tags = np.zeros((len(x), 3), bool)        # columns: two supports and a load
    tags[[i, twin], 0] = True
    assert np.array_equal(coincident_particles(x, h, DISTANCE, protected, tags=tags), [twin])
    for column in (1, 2):
        other = tags.copy()
        other[twin, column] = True
        assert len(coincident_particles(x, h, DISTANCE, protected, tags=other)) == 0


def test_a_chain_of_close_particles_is_thinned_greedily_in_index_order():
    # a, b, c on a line 0.03 h apart: b is within 0.05 h of both, a and c are 0.06 h apart
    x = np.array([[0.0, 0.0], [0.03 * H, 0.0], [0.06 * H, 0.0], [1.0 * H, 0.0]])
    h = np.full(len(x), H)
    assert np.array_equal(coincident_particles(x, h, DISTANCE, np.zeros(4, bool)), [1])
    kept = np.array([0, 2, 3])
    assert len(close_pairs(x[kept], h[kept], DISTANCE)) == 0


@pytest.mark.parametrize("value", [-0.01, 0.3, float("nan"), "x", None])
def test_bad_coincident_distances_raise_on_every_rank(value):
    body = pfem.Body.rectangle("b", (0, 0), (0.4, 0.2), H, pfem.LinearElastic(1e6, 0.3, 1000.0))
    with pytest.raises(ValueError, match="coincident_distance"):
        pfem.Simulation(pfem.Scene([body]), dt=1e-3, coincident_distance=value, progress=False)


def plate(points):
    """An elastic plate on a fixed bottom row, under gravity."""
    body = pfem.Body.from_points("plate", points, pfem.LinearElastic(1e5, 0.3, 1000.0), spacing=H)
    body.fix(lambda y: y[:, 1] < 1e-9)
    return body


def run_plate(points, steps=2, **kwargs):
    sim = pfem.Simulation(pfem.Scene([plate(points)], gravity=(0.0, -9.81)), dt=2e-3,
                          progress=False, remesh="always",
                          petsc_options={"snes_lag_jacobian": 1}, **kwargs)
    for _ in range(steps):
        sim.step()
    return sim


def test_a_simulation_drops_a_near_coincident_boundary_particle():
    x = grid()
    twinned, _ = with_boundary_twin(x)
    sim = run_plate(twinned)
    assert len(sim.particles.x) == len(x)                # the pair is one particle now
    assert len(close_pairs(sim.particles.x, sim.particles.h, DISTANCE)) == 0
    # the survivors are the grid's particles in their order: the run is the grid's own
    reference = run_plate(x)
    scale = np.abs(reference.displacements("plate")).max()
    assert scale > 0
    assert np.abs(sim.positions("plate") - reference.positions("plate")).max() <= 1e-12 * scale
    # switched off, the pair stays
    off = pfem.Simulation(pfem.Scene([plate(twinned)], gravity=(0.0, -9.81)), dt=2e-3,
                          progress=False, coincident_distance=0.0)
    off.step()
    assert len(off.particles.x) == len(twinned)


def test_with_refinement_the_pair_is_reduced_too():
    # the rule is folded into the refinement's plan: the grid needs no insertion (its
    # diagonals, sqrt 2 h, are below max_edge h) and has no pair closer than min_distance
    # h but the twin, which min_distance alone would keep (it is on the boundary)
    x = grid()
    twinned, _ = with_boundary_twin(x)
    sim = run_plate(twinned, refine=pfem.Refinement())
    assert len(sim.particles.x) == len(x)
    reference = run_plate(x, refine=pfem.Refinement())
    scale = np.abs(reference.displacements("plate")).max()
    assert np.abs(sim.positions("plate") - reference.positions("plate")).max() <= 1e-12 * scale
