"""The cantilever of benchmarks/drivers/cantilever.py (5 x 1 m, E = 2.1e7 Pa, nu = 0.3,
rho = 800 kg/m^3, sudden gravity, dt = 0.01 s, spacing 0.1 m), remeshed every step."""
import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem

from conftest import cantilever_body, tip_index

# Kratos Multiphysics 10.4.4, updated-Lagrangian linear triangles, Neo-Hookean, fixed 50 x 10
# grid (benchmarks/cantilever_peers.py, benchmarks/results/cantilever_peers.md): first
# peak of u_y(5, 0.5) = -0.634 m at t = 0.48 s.
KRATOS_PEAK, KRATOS_PEAK_TIME = -0.634, 0.48


def run_cantilever(steps, comm=MPI.COMM_WORLD, **options):
    beam = cantilever_body(0.1)
    options.setdefault("remesh", "always")      # the method: remesh every step
    sim = pfem.Simulation(pfem.Scene([beam], gravity=(0.0, -9.81)), dt=0.01,
                          progress=False, comm=comm, **options)
    tip = tip_index(beam)
    uy, boundary, area = [], [], []
    for _ in range(steps):
        sim.step()
        uy.append(sim.displacements("beam")[tip, 1])
        boundary.append(sim.boundary_particles("beam"))
        area.append(sim.mesh_area())
    return sim, np.array(uy), boundary, np.array(area)


def test_first_peak_matches_kratos():
    sim, uy, _, _ = run_cantilever(60)
    i = int(np.argmin(uy))
    peak, t_peak = uy[i], sim.history[i].t
    print(f"first peak u_y = {peak:.4f} m at t = {t_peak:.2f} s (Kratos {KRATOS_PEAK} at 0.48)")
    assert abs(peak - KRATOS_PEAK) < 0.03 * abs(KRATOS_PEAK)
    assert abs(t_peak - KRATOS_PEAK_TIME) <= 0.02 + 1e-9
    # the supports carry the beam: the reaction is upward and of the order of its weight
    assert sim.reaction("beam")[1] > 0


@pytest.mark.slow
def test_energy_boundary_and_area_over_500_remeshed_steps():
    """Trapezoidal Newmark conserves K + U - W; the remesh and Step II transfer must not
    spoil that by more than 1 % of the work done over 500 steps (5 s, ~10 periods)."""
    sim, uy, boundary, area = run_cantilever(500)
    total = np.array([r.total_energy for r in sim.history])
    work = max(r.external_work for r in sim.history)
    drift = np.abs(total).max() / work
    print(f"energy drift max|K+U-W|/max W = {drift:.2e}; area deviation "
          f"{np.abs(area / 5.0 - 1).max():.2e}")
    assert all(r.remeshed for r in sim.history)
    assert drift < 0.01
    assert all(np.array_equal(b, boundary[0]) for b in boundary)
    assert len(boundary[0]) == 2 * 51 + 2 * 9
    assert np.abs(area / 5.0 - 1.0).max() < 0.005


@pytest.mark.mpi(min_size=2)
def test_two_ranks_agree_with_one():
    """The distributed run and a serial run of the same scene on each rank agree."""
    world, self_ = (run_cantilever(30, comm=c)[0] for c in (MPI.COMM_WORLD, MPI.COMM_SELF))
    x_w, x_s = world.positions("beam"), self_.positions("beam")
    u_scale = np.abs(x_s - world.particles.x0).max()
    rel = np.abs(x_w - x_s).max() / u_scale
    print(f"1 vs {MPI.COMM_WORLD.size} ranks: max position difference / max |u| = {rel:.2e}")
    assert rel < 1e-8


def test_mesh_area_per_body():
    """mesh_area(name) is the body's cells' area, mesh_area() all bodies' with the rigid
    ones: a rigid floor 1 m below the beam keeps its 6 x 0.5 m^2 exactly, and the two
    add up (the beam's own area is measured, it deflects)."""
    beam = cantilever_body(0.1)
    floor = pfem.Body.rectangle("floor", (-0.5, -1.5), (6.0, 0.5), 0.1, pfem.Rigid())
    sim = pfem.Simulation(pfem.Scene([beam, floor], gravity=(0.0, -9.81)), dt=0.01,
                          progress=False)
    assert sim.mesh_area("beam") == 0.0 and sim.mesh_area() == 0.0    # no mesh yet
    sim.step()
    assert abs(sim.mesh_area("floor") - 3.0) < 1e-12
    assert abs(sim.mesh_area("beam") / 5.0 - 1.0) < 1e-3
    assert abs(sim.mesh_area() - sim.mesh_area("beam") - sim.mesh_area("floor")) < 1e-12
