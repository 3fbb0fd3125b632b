"""MUMPS factors of smooth displacement problems (solver.py, SMOOTH_DISPLACEMENT_MUMPS):
double precision by default; single precision on request (pc_precision "single"), whose
factor is float32 and whose steps converge to the same tolerances, leaving no option in
PETSc's table; LDL^T of the tangent's symmetric part where no surface load is applied."""
import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

import pfem_dolfinx as pfem

from conftest import cantilever_body

# 161 x 33 particles, 10626 unknowns: MUMPS on one rank too (SMALL_PROBLEM_UNKNOWNS 8000)
SPACING = 1.0 / 32
STEPS = 3
LAGGED_STEPS = 8


def run(petsc_options=None, material=None, steps=STEPS):
    beam = cantilever_body(SPACING, material)
    sim = pfem.Simulation(pfem.Scene([beam], gravity=(0.0, -9.81)), dt=0.01, progress=False,
                          comm=MPI.COMM_WORLD, petsc_options=petsc_options)
    for _ in range(steps):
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
    double = run()
    # double factors by default: MUMPS's single-precision solves keep memory alive
    assert "pc_precision" not in double.petsc_options
    assert double.petsc_options["mat_mumps_icntl_8"] == 0
    double_res = relative_residual_of_one_factor_solve(double)
    single = run({"pc_precision": "single"})
    single_res = relative_residual_of_one_factor_solve(single)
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


def asymmetry(A):
    """|A - A^T|_F / |A|_F."""
    transpose = A.transpose(PETSc.Mat())
    difference = A.copy()
    difference.axpy(-1.0, transpose, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
    norms = difference.norm(PETSc.NormType.FROBENIUS), A.norm(PETSc.NormType.FROBENIUS)
    transpose.destroy()
    difference.destroy()
    return norms[0] / norms[1]


def factorising_pc_type(snes, folder):
    """The type of the PC that factorises: SNES's own, or on several ranks (the
    factorisation on rank 0 alone, reproducible=True) its PCTELESCOPE's inner one, the
    last PC that KSPView lists (collective)."""
    pc = snes.getKSP().getPC()
    if pc.getType() != "telescope":
        return pc.getType()
    path = str(MPI.COMM_WORLD.bcast(folder, root=0) / "ksp_view.txt")
    viewer = PETSc.Viewer().createASCII(path, comm=MPI.COMM_WORLD)
    snes.getKSP().view(viewer)
    viewer.destroy()
    lines = open(path).read().splitlines()
    pcs = [i for i, line in enumerate(lines) if line.strip().startswith("PC Object")]
    return lines[pcs[-1] + 1].split("type:")[1].strip()


def test_symmetric_part_factor_converges_to_the_lu_steps(tmp_path):
    # without surface loads MUMPS factorises the tangent's symmetric part by LDL^T;
    # 8 steps: the tangent lagged over 16 iterates is refreshed in the bending beam
    ldlt = run(steps=LAGGED_STEPS)
    assert ldlt.petsc_options["pc_type"] == "cholesky"
    # the factorised matrix is the symmetric part: symmetric to round-off
    assert asymmetry(ldlt.problem.A) < 1e-15
    lu = run({"pc_type": "lu"}, steps=LAGGED_STEPS)
    # modified Newton with another approximate tangent, the same residual and
    # tolerances: the same particles to far below the displacement the Newton
    # tolerance allows (as between single and double factors above)
    assert np.abs(ldlt.particles.x - lu.particles.x).max() < 1e-10
    ldlt_its = [r.newton_iterations for r in ldlt.history]
    lu_its = [r.newton_iterations for r in lu.history]
    print(f"Newton iterations: LDL^T {ldlt_its}, LU {lu_its}")
    # the symmetric part is nearly as good a tangent: at most one more iterate per step
    # (the 1e5-particle cantilever over 30 steps: 5.53 against 5.23)
    assert sum(ldlt_its) <= sum(lu_its) + LAGGED_STEPS, (ldlt_its, lu_its)
    # the exact-tangent retry of a failed step factorises the full tangent by LU; the
    # full tangent of the stressed beam is unsymmetric, slightly (the updated-
    # Lagrangian stress update), and its symmetric part was factorised instead
    for sim in (ldlt, lu):
        prob = sim.problem
        reason, _ = prob.solve(prob.du(), sim.absolute_tolerance(), variant="exact")
        assert reason > 0
        assert factorising_pc_type(prob.exact_snes, tmp_path) == "lu"
        full = asymmetry(prob.A)
        print(f"|A - A^T| / |A| of the full tangent: {full:.1e}")
        assert 1e-6 < full < 1e-2, full
        sim.close()


def test_surface_loads_keep_lu():
    # a traction per current length has an unsymmetric load stiffness: LU of the full one
    beam = cantilever_body(SPACING).traction(lambda x: x[:, 0] > 5.0 - 1e-9, (0.0, -1e3))
    sim = pfem.Simulation(pfem.Scene([beam]), dt=0.01, progress=False, comm=MPI.COMM_WORLD)
    assert sim.petsc_options["pc_type"] == "lu"
    sim.close()
