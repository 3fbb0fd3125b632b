"""Contact patch test: two elastic blocks with non-matching spacings.

Lower block [0, 1] x [0, 0.5] on rollers at y = 0, upper block [0, 1] x [0.5, 1], both
E = 1e6 Pa, nu = 0.3, x fixed at x = 0 for both; a uniform pressure p = 1e3 Pa on top,
quasi-static in 2 load steps, frictionless default contact (augmented Lagrangian). The exact
solution is a uniform stress sigma_yy = -p in both blocks (same material: same lateral
strain, no slip), so every face particle must receive the consistent share of p: its
contact force over its tributary length (half its adjacent face edges) equals p.

Measured (benchmarks/contact_patch.py): max |p_i / p - 1| = 2e-14 for spacings
0.1 / 0.0625 (ratio 1.6) either way up and 0.1 / 0.1 (1 and 2 ranks alike), penetration
below 1 % of the spacing after the Uzawa updates, 0.4 s per case. The test
asserts a 2 % bound; the merged-tributary weights (pfem_dolfinx/contact/tributary.py,
docs/method.md section 4.4) make the two-pass scheme exact for this load, so a failure
means an element is missing or weighted wrongly (before them: 36 % at the ends, 3 % at
coincident particles).
"""
import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem

E, NU, P = 1.0e6, 0.3, 1.0e3
Y_INTERFACE = 0.5


def pressed_blocks(h_lower, h_upper, comm=MPI.COMM_WORLD, **law):
    material = pfem.LinearElastic(E=E, nu=NU, rho=1000.0)
    lower = pfem.Body.rectangle("lower", (0.0, 0.0), (1.0, 0.5), h_lower, material)
    upper = pfem.Body.rectangle("upper", (0.0, 0.5), (1.0, 0.5), h_upper, material)
    lower.fix(lambda x: x[:, 1] < 1e-9, (1,))
    lower.fix(lambda x: x[:, 0] < 1e-9, (0,))
    upper.fix(lambda x: x[:, 0] < 1e-9, (0,))
    upper.pressure(lambda x: x[:, 1] > 1.0 - 1e-9, lambda t: P * min(t, 1.0))
    sim = pfem.Simulation(pfem.Scene([lower, upper], contact=pfem.Contact(**law)), dt=0.5,
                          quasi_static=True,
                          progress=False, comm=comm)
    sim.run(1.0)
    return sim


def face_pressure(sim, body):
    """|contact force| / tributary length of the face particles of `body` (Pa), by x."""
    p = sim.particles
    rows = np.arange(p.offsets[body], p.offsets[body + 1])
    ids = rows[np.abs(p.x0[rows, 1] - Y_INTERFACE) < 1e-9]
    ids = ids[np.argsort(p.x0[ids, 0])]
    edge = np.linalg.norm(np.diff(p.x[ids], axis=0), axis=1)
    tributary = np.zeros(len(ids))
    tributary[:-1] += 0.5 * edge
    tributary[1:] += 0.5 * edge
    force = sim.contact_state()["particle_forces"][ids]
    return np.linalg.norm(force, axis=1) / tributary


@pytest.mark.parametrize("h_lower, h_upper", [(0.1, 0.0625), (0.0625, 0.1), (0.1, 0.1)])
def test_uniform_pressure_crosses_non_matching_faces(h_lower, h_upper):
    sim = pressed_blocks(h_lower, h_upper)
    for body in (0, 1):
        deviation = face_pressure(sim, body) / P - 1.0
        print(f"h = {h_lower}/{h_upper}, body {body}: max |p_i/p - 1| = "
              f"{np.abs(deviation).max():.2e}")
        assert np.abs(deviation).max() < 0.02, deviation
    state = sim.contact_state()
    penetration = -state["gap"][state["active"]].min()
    print(f"penetration {penetration:.2e} m, Uzawa updates "
          f"{[r.contact_augmentations for r in sim.history]}")
    assert penetration < 0.01 * min(h_lower, h_upper)
    # the support carries the load on the current (laterally stretched) top width
    top = sim.positions("upper")[:, 1] > 1.0 - 0.01
    width = np.ptp(sim.positions("upper")[top, 0])
    np.testing.assert_allclose(sim.reaction("lower")[1], P * width, rtol=1e-8)


def test_patch_pressure_independent_of_penalty():
    """Penalty /10 and x10 move the face pressures by less than 1 %."""
    base = [face_pressure(pressed_blocks(0.1, 0.0625), body) for body in (0, 1)]
    for factor in (1.0, 100.0):
        sim = pressed_blocks(0.1, 0.0625, penalty_factor=factor)
        for body in (0, 1):
            change = np.abs(face_pressure(sim, body) / base[body] - 1.0).max()
            print(f"penalty_factor {factor:g}, body {body}: max pressure change {change:.2e}")
            assert change < 0.01
