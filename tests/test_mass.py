"""The particles carry the mass (pfem_dolfinx/mass.py): refinement moves it between
particles without changing its sum, a mesh built from the particles' masses holds exactly
their mass, and a run with conserve_mass=True (the default) keeps every body's mass
through remeshing while conserve_mass=False reports what remeshing adds."""
import numpy as np
from mpi4py import MPI
from scipy.spatial import Delaunay

import pfem_dolfinx as pfem
from pfem_dolfinx.mass import densities_from_masses, initial_masses, tributary_areas
from pfem_dolfinx.remesh.alpha_shape import triangle_areas
from pfem_dolfinx.remesh.insertion import (interior_edges, mass_receivers, mass_shares,
                                           refined_arrays, refined_masses)
from reproducibility_runner import granular_column


def jittered_cloud(n=12, seed=3):
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(np.arange(n), np.arange(n)), -1).reshape(-1, 2).astype(float)
    return g + rng.uniform(-0.2, 0.2, g.shape)


def test_refinement_moves_mass_and_keeps_its_sum():
    x = jittered_cloud()
    cells = Delaunay(x).simplices
    n = len(x)
    mass = 1000.0 * tributary_areas(MPI.COMM_SELF, cells, triangle_areas(x, cells), n)
    edges = interior_edges(cells)[::7]
    removed = np.array([5, 40, 77])
    shares = mass_shares(x, cells, edges)
    # each end gives A_c / 6 of each cell on the edge over its A_c / 3 tributary: at most
    # half of its mass in all
    given = np.bincount(edges.ravel(), weights=shares.ravel(), minlength=n)
    assert (shares > 0.0).all() and given.max() <= 0.5 + 1e-12
    receivers = mass_receivers(x, np.zeros(n, np.int64), removed)
    assert not np.isin(receivers, removed).any()
    _, _, old_to_new, midpoints = refined_arrays({"x": x}, np.zeros(n, np.int64), removed, edges)
    new = refined_masses(mass, edges, shares, removed, receivers, old_to_new, midpoints)
    assert len(new) == n - len(removed) + len(edges)
    assert (new > 0.0).all()
    assert abs(new.sum() - mass.sum()) < 1e-12 * mass.sum()
    # a midpoint holds what the two ends gave it
    np.testing.assert_allclose(new[midpoints], (shares * mass[edges]).sum(axis=1), rtol=1e-14)


def test_cells_from_the_particles_masses_hold_their_mass():
    x = jittered_cloud()
    cells = Delaunay(x).simplices
    n = len(x)
    areas = triangle_areas(x, cells)
    tributary = tributary_areas(MPI.COMM_SELF, cells, areas, n)
    rng = np.random.default_rng(0)
    mass = rng.uniform(0.5, 2.0, n)
    rho = densities_from_masses(cells, mass, tributary)
    assert abs((rho * areas).sum() - mass.sum()) < 1e-12 * mass.sum()
    # the first mesh: rho_0 V_I per particle gives back rho_0 on every cell
    first = initial_masses(np.full(n, 1500.0), tributary, np.zeros(n, np.int64), np.ones(n))
    np.testing.assert_allclose(densities_from_masses(cells, first, tributary), 1500.0,
                               rtol=1e-13)


def granular(conserve_mass):
    """The granular column (reproducibility_runner.granular_column) with particle
    insertion and removal and the demo's former solver settings (Newmark gamma 0.6,
    backtracking)."""
    return pfem.Simulation(granular_column(), dt=2e-3, gamma=0.6, beta=1.1 ** 2 / 4,
                           progress=False, petsc_options={"snes_linesearch_type": "bt"},
                           refine=pfem.Refinement(), conserve_mass=conserve_mass)


def free_share(sim, name):
    """The body's particles in no cell of its last alpha shape: their share of its
    particles' mass (on every rank)."""
    def share():
        meshed = np.zeros(len(sim.positions(name)), bool)
        meshed[sim.alpha_shape(name).cells.ravel()] = True
        mass = sim.field(name, "mass")
        return mass[~meshed].sum() / mass.sum()
    return sim.on_rank0(share)


def test_a_conserving_run_keeps_the_mass_through_remeshing():
    # 60 steps (0.12 s) of the collapse: the column slumps, the alpha shape closes and
    # opens cells at its face and over the floor, particles are inserted
    sim = granular(conserve_mass=True)
    for _ in range(60):
        sim.step()
    counts = [r.body_particle_mass[0] for r in sim.history]
    assert len(sim.positions("column")) > 87                 # particles were inserted
    # the particles' sum changes by round-off only (a few 1e-16 per step)
    assert abs(sim.mass_balance("column")) < 1e-12, sim.mass_balance("column")
    assert np.ptp(counts) < 1e-12 * counts[0]
    # the mesh holds what its particles carry
    assert abs(sim.meshed_mass_fraction("column") - 1.0 + free_share(sim, "column")) < 1e-12
    low, high = sim.history[-1].body_density_range[0]
    assert 0.0 < low < high


def test_without_conservation_the_mass_remeshing_adds_is_reported():
    # the same run with new cells at the particles' density: the particles' mass follows
    # the mesh's (a meshed particle holds its lumped share of its cells' masses)
    sim = granular(conserve_mass=False)
    for _ in range(60):
        sim.step()
    first, last = sim.history[0], sim.history[-1]
    gained = last.body_particle_mass[0] / first.body_particle_mass[0] - 1.0
    assert abs(sim.mass_balance("column") - gained) < 1e-14
    assert abs(sim.meshed_mass_fraction("column") - 1.0 + free_share(sim, "column")) < 1e-12
    # the alpha shape's new cells add mass here (measured +4.2 % over these 60 steps, 1
    # and 2 ranks)
    assert sim.mass_balance("column") > 1e-3
