"""Cook's membrane, plane strain, nearly incompressible.

Trapezoid (0,0), (48,44), (48,60), (0,44); clamped at x = 0; a uniform vertical shear
traction F/16 on the edge x = 48 (total force F); lambda = 0.75e4, mu = 0.375, i.e.
E = mu (3 lambda + 2 mu)/(lambda + mu) = 1.12497 and nu = lambda / (2 (lambda + mu)) =
0.499975. The load is small (F = 1e-4): the response is linear, and u/F is the linear
compliance (with F = 1 this membrane deforms visibly and the updated-Lagrangian PFEM
answer is geometrically nonlinear, not comparable with a linear reference).

PFEM runs: particles = nodes of a gmsh mesh of the trapezoid (Body.polygon) at spacing
4, 2, 1, 0.5; quasi-static, remesh="never", one load step; formulation "mixed" (u-theta,
P1/P1) and "displacement" (P1, locks). Measured: u_y / F at the corner (48, 60) and at
the mid-point (48, 52) of the loaded edge (linear interpolation between the edge
particles), wall time of the Simulation set-up + step.

Reference run, in this file: plain dolfinx, Taylor-Hood P2/P1 (displacement, pressure;
inf-sup stable), linear elasticity with the same data, gmsh meshes of the same sizes,
MUMPS LU.

Which reference? The value usually quoted is 16.43 (FinEtools/FinEALE
`Cook_3D_strain`, 16.432584 "NICE-T6 with Richardson"). FinEALE's own script measures the
displacement at the node box x = 48, y = 52 -- the *mid-point of the loaded edge*
(`fenode_select(fens, struct('box', [48,48,52,52,0,thickness], ...))`), not the corner
(48, 60). Both points are in the table; the markdown states which the data support.

    python benchmarks/cooks_membrane.py            # spacings 4, 2, 1, 0.5
    python benchmarks/cooks_membrane.py --quick    # spacings 4, 2

Writes benchmarks/results/cooks_membrane{_quick}.{json,md}. One rank (the TH reference
runs on COMM_SELF of rank 0; under mpiexec the PFEM runs use all ranks).
"""
import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem

HERE = Path(__file__).resolve().parent
VERTICES = np.array([(0.0, 0.0), (48.0, 44.0), (48.0, 60.0), (0.0, 44.0)])
LMBDA, MU = 0.75e4, 0.375
E = MU * (3 * LMBDA + 2 * MU) / (LMBDA + MU)
NU = LMBDA / (2 * (LMBDA + MU))
F = 1e-4
CORNER, MID_EDGE = (48.0, 60.0), (48.0, 52.0)
FINEALE_REFERENCE = 16.432584376299037        # at (48, 52), see the docstring


def pfem_run(spacing, formulation, comm):
    """u_y/F at the corner and mid-edge, particles, wall time (s), mesh area, reaction."""
    comm.Barrier()
    t0 = time.perf_counter()
    body = pfem.Body.polygon("cook", VERTICES, spacing=spacing,
                             material=pfem.LinearElastic(E=E, nu=NU, rho=1.0))
    body.fix(lambda x: x[:, 0] < 1e-9)
    body.traction(lambda x: x[:, 0] > 48.0 - 1e-9, value=(0.0, F / 16.0))
    sim = pfem.Simulation(pfem.Scene([body]), dt=1.0, quasi_static=True, remesh="never",
                          formulation=formulation, progress=False, comm=comm)
    record = sim.step()
    wall = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    u = sim.displacements("cook")
    corner = int(np.argmin(np.linalg.norm(body.points - CORNER, axis=1)))
    edge = np.flatnonzero(body.points[:, 0] > 48.0 - 1e-9)
    edge = edge[np.argsort(body.points[edge, 1])]
    mid = float(np.interp(MID_EDGE[1], body.points[edge, 1], u[edge, 1]))
    return dict(spacing=spacing, formulation=formulation, particles=len(body.points),
                corner=float(u[corner, 1] / F), mid_edge=mid / F, wall_s=wall,
                solve_s=record.times.get("solve"), newton=record.newton_iterations,
                mesh_area=sim.mesh_area(), reaction_y_over_F=float(sim.reaction("cook")[1] / F))


def taylor_hood_run(h):
    """Plain dolfinx P2/P1 linear elasticity on a gmsh mesh of size h (COMM_SELF)."""
    import basix.ufl
    import gmsh
    import ufl
    from dolfinx import fem, geometry
    from dolfinx.fem.petsc import LinearProblem
    from dolfinx.io import gmsh as dolfinx_gmsh

    t0 = time.perf_counter()
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("cook")
    points = [gmsh.model.geo.addPoint(x, y, 0.0, h) for x, y in VERTICES]
    lines = [gmsh.model.geo.addLine(points[i], points[(i + 1) % 4]) for i in range(4)]
    surface = gmsh.model.geo.addPlaneSurface([gmsh.model.geo.addCurveLoop(lines)])
    gmsh.model.geo.synchronize()
    gmsh.model.addPhysicalGroup(2, [surface], 1)
    gmsh.model.addPhysicalGroup(1, [lines[1]], 2)     # x = 48, loaded
    gmsh.model.addPhysicalGroup(1, [lines[3]], 3)     # x = 0, clamped
    gmsh.model.mesh.generate(2)
    data = dolfinx_gmsh.model_to_mesh(gmsh.model, MPI.COMM_SELF, 0, gdim=2)
    gmsh.finalize()
    msh, facets = data.mesh, data.facet_tags
    cell = msh.basix_cell()
    W = fem.functionspace(msh, basix.ufl.mixed_element([
        basix.ufl.element("Lagrange", cell.name, 2, shape=(2,)),
        basix.ufl.element("Lagrange", cell.name, 1)]))
    (u, p), (v, q) = ufl.TrialFunctions(W), ufl.TestFunctions(W)
    eps = lambda w: ufl.sym(ufl.grad(w))
    ds = ufl.Measure("ds", domain=msh, subdomain_data=facets)
    traction = fem.Constant(msh, np.array([0.0, F / 16.0]))
    a = (2 * MU * ufl.inner(eps(u), eps(v)) - p * ufl.div(v) - q * ufl.div(u)
         - p * q / LMBDA) * ufl.dx                      # sigma = 2 mu eps - p I, p = -lambda div u
    L = ufl.dot(traction, v) * ds(2)
    V0, _ = W.sub(0).collapse()
    clamped = fem.locate_dofs_topological((W.sub(0), V0), 1, facets.find(3))
    bc = fem.dirichletbc(fem.Function(V0), clamped, W.sub(0))
    problem = LinearProblem(a, L, bcs=[bc], petsc_options_prefix="cook_th_", petsc_options={
        "ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"})
    uh = problem.solve().sub(0).collapse()
    x = np.array([[*CORNER, 0.0], [*MID_EDGE, 0.0]])
    tree = geometry.bb_tree(msh, 2)
    colliding = geometry.compute_colliding_cells(msh, geometry.compute_collisions_points(tree, x), x)
    values = uh.eval(x, [colliding.links(i)[0] for i in range(2)])[:, 1] / F
    return dict(spacing=h, formulation="Taylor-Hood P2/P1 (dolfinx)",
                dofs=int(W.dofmap.index_map.size_global * W.dofmap.index_map_bs),
                corner=float(values[0]), mid_edge=float(values[1]),
                wall_s=time.perf_counter() - t0)


def markdown_table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(out + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="spacings 4 and 2 only")
    parser.add_argument("--spacings", type=float, nargs="+", default=[4.0, 2.0, 1.0, 0.5])
    args = parser.parse_args()
    comm = MPI.COMM_WORLD
    spacings = [4.0, 2.0] if args.quick else args.spacings
    for formulation in ("mixed", "displacement"):     # warm-up: JIT and caches out of the timings
        pfem_run(max(spacings), formulation, comm)
    if comm.rank == 0:
        taylor_hood_run(max(spacings))
    pfem_rows = [pfem_run(h, f, comm) for f in ("mixed", "displacement") for h in spacings]
    th_rows = [taylor_hood_run(h) for h in spacings] if comm.rank == 0 else []
    if comm.rank != 0:
        return
    th = {r["spacing"]: r for r in th_rows}
    finest = th[min(spacings)]
    header = ["spacing", "formulation", "particles / dofs", "u_y(48,60)/F", "u_y(48,52)/F",
              "corner / TH finest", "wall s"]
    rows = [[r["spacing"], r["formulation"], r["particles"], f"{r['corner']:.3f}",
             f"{r['mid_edge']:.3f}", f"{r['corner'] / finest['corner']:.4f}",
             f"{r['wall_s']:.2f}"] for r in pfem_rows]
    rows += [[r["spacing"], r["formulation"], r["dofs"], f"{r['corner']:.3f}",
              f"{r['mid_edge']:.3f}", f"{r['corner'] / finest['corner']:.4f}",
              f"{r['wall_s']:.2f}"] for r in th_rows]
    mixed_fine = [r for r in pfem_rows if r["formulation"] == "mixed"][-1]
    disp_fine = [r for r in pfem_rows if r["formulation"] == "displacement"][-1]
    verdict = (
        f"Taylor-Hood P2/P1 at h = {finest['spacing']:g}: u_y(48,60)/F = {finest['corner']:.3f}, "
        f"u_y(48,52)/F = {finest['mid_edge']:.3f}. The data support ~{finest['corner']:.2f} "
        f"for the corner (48,60) (the lead's check: 17.20/17.24/17.25 at h = 2/1/0.5) and "
        f"{finest['mid_edge']:.2f} for the mid-edge point (48,52); the quoted 16.43 "
        f"(FinEALE, {FINEALE_REFERENCE:.4f}) is the mid-edge value: our TH mid-edge value "
        f"differs from it by {100 * (finest['mid_edge'] / FINEALE_REFERENCE - 1):+.2f} %, our "
        f"TH corner value by {100 * (finest['corner'] / FINEALE_REFERENCE - 1):+.1f} %. "
        f"PFEM mixed at spacing {mixed_fine['spacing']:g}: corner {mixed_fine['corner']:.3f} "
        f"({100 * (mixed_fine['corner'] / finest['corner'] - 1):+.1f} % from TH), mid-edge "
        f"{mixed_fine['mid_edge']:.3f} ({100 * (mixed_fine['mid_edge'] / finest['mid_edge'] - 1):+.1f} %);"
        f" PFEM displacement (P1) corner {disp_fine['corner']:.3f} "
        f"({100 * (disp_fine['corner'] / finest['corner'] - 1):+.0f} %: locked).")
    info = (f"lambda = {LMBDA:g}, mu = {MU:g} (E = {E:.6g}, nu = {NU:.6f}), F = {F:g}, plane "
            f"strain; PFEM: quasi-static, remesh='never', one step, {comm.size} rank(s); "
            f"reaction/F (should be -1): "
            + ", ".join(f"{r['reaction_y_over_F']:.4f}" for r in pfem_rows)
            + "; meshed area (should be 1440): "
            + ", ".join(f"{r['mesh_area']:.3f}" for r in pfem_rows)
            + f"; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, load average "
            f"{os.getloadavg()[0]:.2f}")
    md = markdown_table(header, rows)
    print(md + "\n\n" + verdict + "\n" + info)
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    stem = "cooks_membrane" + ("_quick" if args.quick else "")
    (out / f"{stem}.json").write_text(json.dumps(dict(
        E=E, nu=NU, F=F, fineale_reference_mid_edge=FINEALE_REFERENCE, info=info,
        verdict=verdict, pfem=pfem_rows, taylor_hood=th_rows), indent=1))
    (out / f"{stem}.md").write_text(
        "# Cook's membrane, plane strain, nu = 0.499975: tip displacement / F\n\n"
        f"{md}\n\n**Which reference.** {verdict}\n\n{info}\n\n"
        "Wall time (after one warm-up run of each kind, so no JIT): PFEM = Body (gmsh "
        "cloud) + Simulation set-up + one quasi-static step; Taylor-Hood = gmsh + dolfinx mesh, "
        "assembly and MUMPS solve.\n")


if __name__ == "__main__":
    main()
