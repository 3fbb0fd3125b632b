"""With remeshing off, the PFEM loop is a plain dolfinx updated-Lagrangian run.

The reference below uses only dolfinx (NonlinearProblem, Expression interpolation, mesh
motion) and the physics of pfem_dolfinx.forms on the same triangles (with the Lagrangian density update rho_{n+1} = rho_n / det f); the
PFEM loop adds
particles, SNES callbacks, numpy Newmark updates and the particle gather. Both solve to
the same Newton tolerance, so they must agree to roundoff (1e-10 relative to the tip
displacement after 50 steps; the displacement is O(0.5 m), roundoff O(1e-15 m)).
"""
import basix
import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem.petsc import NonlinearProblem
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx import compiled_forms as cf
from pfem_dolfinx import mesh as pmesh
from pfem_dolfinx.forms import momentum
from pfem_dolfinx.remesh import alpha_shape_triangles

from conftest import cantilever_body

DT, STEPS = 0.01, 50


def plain_dolfinx_run(points, cells, lmbda, mu, rho, gravity, fixed):
    comm = MPI.COMM_WORLD
    m = pmesh.create_particle_mesh(comm, pmesh.ufl_domain(), points, cells)
    msh = m.mesh
    sp = cf.Spaces.on(msh, mixed=False)
    f = cf.Fields.on(sp)
    for fn, value in ((f.lmbda, lmbda), (f.mu, mu), (f.rho, rho)):
        fn.x.array[:] = value
    const = lambda v: fem.Constant(msh, np.asarray(v, dtype=np.float64))
    f.mixed.x.array[:] = 0.0
    c = cf.coefficients(f, dict(dt=const(DT), beta=const(0.25), gamma=const(0.5),
                                inertia=const(1.0), gravity=const(gravity)),
                        mixed=False, plastic=False)
    du = f.unknown
    dx_stress, dx_mass = cf.quadrature_measures(msh)
    R = momentum.residual(c, ufl.TestFunction(sp.V), dx_stress, dx_mass)
    clamped = np.flatnonzero(fixed[m.node_particle]).astype(np.int32)
    n2d = pmesh.node_to_dof_block(msh, sp.V)
    bc = fem.dirichletbc(np.zeros(2), n2d[clamped], sp.V)
    problem = NonlinearProblem(R, du, bcs=[bc], petsc_options_prefix="ref_", petsc_options={
        "snes_type": "newtonls", "snes_linesearch_type": "basic", "snes_rtol": 1e-10,
        "snes_atol": 1e-12 * 2.1e7 * 0.1, "snes_stol": 0.0, "ksp_type": "preonly",
        "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"})
    X = sp.Q.element.interpolation_points
    sigma_expr = fem.Expression(momentum.end_of_step_stress(c), X)
    a_expr = fem.Expression(momentum.newmark_acceleration(c), sp.V.element.interpolation_points)
    v_expr = fem.Expression(momentum.newmark_velocity(c), sp.V.element.interpolation_points)
    # Lagrangian mass: rho_{n+1} = rho_n / det(f) on each (affine) cell
    rho_expr = fem.Expression(f.rho / ufl.det(ufl.Identity(2) + ufl.grad(du)),
                              sp.DG0.element.interpolation_points)
    a_new, v_new, s_new = fem.Function(sp.V), fem.Function(sp.V), fem.Function(sp.Q)
    rho_new = fem.Function(sp.DG0)
    for _ in range(STEPS):
        du.x.array[:] = DT * f.v_n.x.array          # the same predictor as the PFEM loop
        bc.set(du.x.array)
        problem.solve()
        assert problem.solver.getConvergedReason() > 0
        a_new.interpolate(a_expr)
        v_new.interpolate(v_expr)
        s_new.interpolate(sigma_expr)
        rho_new.interpolate(rho_expr)
        f.rho.x.array[:] = rho_new.x.array
        msh.geometry.x[:, :2] += du.x.array.reshape(-1, 2)[n2d]
        f.a_n.x.array[:], f.v_n.x.array[:] = a_new.x.array, v_new.x.array
        f.sigma_n.x.array[:] = s_new.x.array
    n_own = msh.geometry.index_map().size_local
    parts = comm.allgather((m.node_particle[:n_own], msh.geometry.x[:n_own, :2].copy()))
    x = np.zeros_like(points)
    for ids, xs in parts:
        x[ids] = xs
    return x


def test_no_remesh_equals_plain_dolfinx_updated_lagrangian():
    beam = cantilever_body()
    sim = pfem.Simulation(pfem.Scene([beam], gravity=(0.0, -9.81)), dt=DT, remesh="never",
                          progress=False)
    for _ in range(STEPS):
        sim.step()
    cells = alpha_shape_triangles(beam.points, beam.spacing, 1.3).cells
    lmbda, mu = beam.material.lame
    fixed = beam.points[:, 0] < 1e-9
    x_ref = plain_dolfinx_run(beam.points, cells, lmbda, mu, beam.material.rho, (0.0, -9.81), fixed)
    x = sim.positions("beam")
    scale = np.abs(x_ref - beam.points).max()
    assert scale > 0.1              # the beam has really moved (tip ~ 0.5 m)
    rel = np.abs(x - x_ref).max() / scale
    print(f"max |x_pfem - x_dolfinx| / max|u| after {STEPS} steps: {rel:.2e}")
    assert rel < 1e-10
