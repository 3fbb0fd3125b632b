"""Plain dolfinx updated-Lagrangian Newmark run of the cantilever on a fixed mesh.

The peer "dolfinx on a fixed mesh" of benchmarks/cantilever_peers.py, self-contained (dolfinx + UFL only, so it
does not move when pfem_dolfinx changes): the physics of PFEM's elastic law
(forms/momentum.py, forms/elastic.py, forms/kinematics.py): unknown du on Omega_n,
midpoint strain and spin increments, Hughes-Winget rotation of sigma_n, hypoelastic
plane-strain update, stress at one Gauss point (a DG0 field), consistent mass (degree 2),
Newmark beta = 1/4, gamma = 1/2; the solver of tests/test_reference_ul.py (SNES newtonls,
basic line search, rtol 1e-10, atol 1e-12 E h, MUMPS LU). The mesh is the Kratos grid:
nx x ny squares, each split along the diagonal (i, j)-(i+1, j+1) (DiagonalType.right), and
moves by du every step; forms are compiled once. One rank.

usage: dolfinx_fixed_cantilever.py --spacing 0.1 --t-end 2.0   (prints RESULT {...})
"""
import argparse
import time

import numpy as np

import cantilever as cl

p = argparse.ArgumentParser()
p.add_argument("--spacing", type=float, default=0.1)
p.add_argument("--t-end", type=float, default=2.0)
a = p.parse_args()

import dolfinx_solver  # noqa: E402,F401  (sets up the PETSc/MPI libraries before dolfinx)
import ufl  # noqa: E402
from dolfinx import fem, mesh  # noqa: E402
from dolfinx.fem.petsc import NonlinearProblem  # noqa: E402
from mpi4py import MPI  # noqa: E402

t_start = time.perf_counter()
nx, ny = cl.grid(a.spacing)
msh = mesh.create_rectangle(MPI.COMM_SELF, [[0.0, 0.0], [cl.L, cl.H]], [nx, ny],
                            mesh.CellType.triangle, diagonal=mesh.DiagonalType.right)
V = fem.functionspace(msh, ("Lagrange", 1, (2,)))
S = fem.functionspace(msh, ("DG", 0, (4,)))          # stress [xx, yy, zz, xy], one point
du, v, acc, sig = fem.Function(V), fem.Function(V), fem.Function(V), fem.Function(S)
lmbda, mu = cl.E * cl.NU / ((1 + cl.NU) * (1 - 2 * cl.NU)), cl.E / (2 * (1 + cl.NU))
dt, beta, gamma, rho = cl.DT, 0.25, 0.5, cl.RHO
g = fem.Constant(msh, np.array([0.0, -cl.G]))

I2, G = ufl.Identity(2), ufl.grad(du)
F = I2 + G
Lmid = G * ufl.inv(I2 + 0.5 * G)                      # increment gradient on Omega_{n+1/2}
deps, spin = ufl.sym(Lmid), ufl.skew(Lmid)
Q = ufl.inv(I2 - 0.5 * spin) * (I2 + 0.5 * spin)      # Hughes-Winget rotation
s_n = ufl.as_matrix([[sig[0], sig[3]], [sig[3], sig[1]]])
s_in = Q * s_n * Q.T + lmbda * ufl.tr(deps) * I2 + 2 * mu * deps
s_new = ufl.as_vector([s_in[0, 0], s_in[1, 1], sig[2] + lmbda * ufl.tr(deps), s_in[0, 1]])
a_new = (du - dt * v - dt**2 * (0.5 - beta) * acc) / (beta * dt**2)
v_new = v + dt * ((1 - gamma) * acc + gamma * a_new)
w = ufl.TestFunction(V)
dx_s, dx_m = ufl.dx(metadata={"quadrature_degree": 1}), ufl.dx(metadata={"quadrature_degree": 2})
R = (rho * ufl.dot(a_new - g, w) * dx_m
     + ufl.inner(s_in, ufl.grad(w) * ufl.inv(F)) * ufl.det(F) * dx_s)
bc = fem.dirichletbc(np.zeros(2), fem.locate_dofs_geometrical(V, lambda x: x[0] < 1e-9), V)
problem = NonlinearProblem(R, du, bcs=[bc], petsc_options_prefix="fixed_", petsc_options={
    "snes_type": "newtonls", "snes_linesearch_type": "basic", "snes_rtol": 1e-10,
    "snes_atol": 1e-12 * cl.E * a.spacing, "snes_stol": 0.0, "ksp_type": "preonly",
    "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"})
updates = [(fem.Function(s), fem.Expression(e, s.element.interpolation_points), target)
           for e, s, target in ((a_new, V, acc), (v_new, V, v), (s_new, S, sig))]
n2d = np.empty(msh.geometry.x.shape[0], np.int32)    # geometry node -> dof block
n2d[msh.geometry.dofmaps[0].ravel()] = V.dofmap.list.ravel()
tip = n2d[np.argmin(np.linalg.norm(msh.geometry.x[:, :2] - np.asarray(cl.TIP), axis=1))]
u_tip, t, uy, newton = np.zeros(2), [0.0], [0.0], 0
n_steps = int(round(a.t_end / dt))

t0 = time.perf_counter()
for k in range(n_steps):
    du.x.array[:] = dt * v.x.array + 0.5 * dt**2 * acc.x.array
    bc.set(du.x.array)
    problem.solve()
    reason = problem.solver.getConvergedReason()
    assert reason > 0, f"step {k + 1}: SNES reason {reason}"
    newton += problem.solver.getIterationNumber()
    for new, e, _ in updates:          # every end-of-step field from the step-start state
        new.interpolate(e)
    inc = du.x.array.reshape(-1, 2)
    msh.geometry.x[:, :2] += inc[n2d]
    u_tip += inc[tip]
    for new, _, target in updates:
        target.x.array[:] = new.x.array
    t.append((k + 1) * dt)
    uy.append(u_tip[1])
loop = time.perf_counter() - t0
peak, t_peak = cl.first_peak(t, uy)
cl.report(code="dolfinx fixed mesh", spacing=a.spacing, nodes=len(n2d),
          cells=msh.topology.index_map(2).size_local, steps=n_steps, newton_iterations=newton,
          first_peak=peak, t_first_peak=t_peak, uy_end=float(uy[-1]), loop_wall_s=loop,
          setup_wall_s=t0 - t_start)
