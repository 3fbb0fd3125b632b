"""MUMPS factors in single precision for smooth displacement problems (solver.py,
SMOOTH_DISPLACEMENT_MUMPS): the factor is float32, the step converges to the same
tolerances as with a double factor, and no option is left in PETSc's table."""
import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

import pfem_dolfinx as pfem

from conftest import cantilever_body

# 161 x 33 particles, 10626 unknowns: MUMPS on one rank too (SMALL_PROBLEM_UNKNOWNS 8000)
SPACING = 1.0 / 32
STEPS = 3


def run(petsc_options=None, material=None):
    beam = cantilever_body(SPACING, material)
    sim = pfem.Simulation(pfem.Scene([beam], gravity=(0.0, -9.81)), dt=0.01, progress=False,
                          comm=MPI.COMM_WORLD, petsc_options=petsc_options)
    for _ in range(STEPS):
        sim.step()
    return sim


def relative_residual_of_one_factor_solve(sim):
    """||A x - b|| / ||b|| for x from the SNES's factor of its tangent A and b = A x0,
    x0 random: the backward error of the solve, a small multiple of the unit round-off
    of the factor's precision (6e-8 single, 1.1e-16 double)."""
    ksp, A = sim.problem.snes.getKSP(), sim.problem.A
    x0 = A.createVecRight()
    x0.setRandom()
    b = A.createVecLeft()
    A.mult(x0, b)
    x, r = b.duplicate(), b.duplicate()
    ksp.solve(b, x)
    A.mult(x, r)
    r.axpy(-1.0, b)
    return r.norm() / b.norm()


def test_single_precision_factor_same_steps_as_double():
    single = run()
    assert single.petsc_options["pc_precision"] == "single"
    assert single.petsc_options["mat_mumps_icntl_8"] == 0
    single_res = relative_residual_of_one_factor_solve(single)
    double = run({"pc_precision": "double"})
    double_res = relative_residual_of_one_factor_solve(double)
    # float32 round-off is 6e-8, float64 1.1e-16; the effective stiffness is well
    # conditioned (mass term), so each solve is accurate to a few hundred round-offs
    print(f"relative residual of a solve: single {single_res:.1e}, double {double_res:.1e}")
    assert 1e-9 < single_res < 1e-5, single_res
    assert double_res < 1e-12, double_res
    # Newton converges to the same tolerances: the same iterations, the same particles
    # to far below the Newton tolerance on the displacements (atol on the residual)
    assert [r.newton_iterations for r in single.history] == \
        [r.newton_iterations for r in double.history]
    assert np.abs(single.particles.x - double.particles.x).max() < 1e-10
    left = [key for key in PETSc.Options().getAll() if "pc_precision" in key]
    assert left == [], left
    single.close()
    double.close()


def test_mixed_formulation_keeps_double_factors():
    # nu > 0.45: the u-theta formulation, whose indefinite tangent needs double factors
    material = pfem.LinearElastic(E=2.1e7, nu=0.49, rho=800.0)
    sim = run(material=material)
    assert "pc_precision" not in sim.petsc_options
    residual = relative_residual_of_one_factor_solve(sim)
    print(f"relative residual of a solve (u-theta): {residual:.1e}")
    sim.close()
    assert residual < 1e-12, residual
