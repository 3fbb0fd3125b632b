"""Prandtl punch: a flat rigid punch indenting a J2 perfectly plastic block.

Plane strain, quasi-static, small penetration. Half model (x >= 0) of a rough flat punch
of half-width a = 1 mm pressed into a block 10a wide (half width) and 5a deep:

    x = 0            symmetry: u_x = 0               body.fix(..., components=(0,))
    y = -5a          bottom fixed (u = 0)            body.fix(...)
    y = 0, x <= a    punch: velocity (0, -v)         body.prescribe(..., velocity=...)
    elsewhere        traction free

Material: E = 200 GPa, nu = 0.3, yield stress 200 MPa (E / sigma_y = 1000), perfectly
plastic (mm, MPa, N/mm). Rigid-plastic limit (Prandtl 1920; Hill 1950 for the rough
punch, same value): mean punch pressure p = (2 + pi) k, k = sigma_y / sqrt(3) = 593.8 MPa.

Particles: nodes of a gmsh mesh graded towards the punch face: spacing h = a/n within
0.3a of the segment 0 <= x <= a, y = 0, growing linearly to a/2 at 4a from it (the punch
edge is a stress singularity: the error of the plateau is O(h) there). The PFEM mesh is
the alpha shape of these particles (remesh="never": the penetration is 5 % of a, the first
mesh stays good; one remesh="always" run is reported for comparison, with per-particle
alpha-shape spacings, see run()). Two earlier
layouts are not used: a block only 5a wide carries ~12 % *less* than Prandtl (Hill's
finite-block mechanism; the Prandtl field needs a width/punch-width ratio above ~8.7), and
regular grids are Delaunay-degenerate (co-circular squares), so remeshing every step flips
many diagonals and re-initialises their Gauss stresses from particles.

Punch force: `sim.reaction(name)` sums *all* supports of a body, so here it is ~0 (the
punch, the bottom and the symmetry line balance each other in a quasi-static step). The
punch force is taken from the work of the supports instead, which the step record keeps:
the fixed supports do no work (du = 0) and the punch particles all move by (0, -v dt), so

    F_punch,y = -(W_ext(t_k) - W_ext(t_{k-1})) / (v dt_k),     p = -F_punch,y / a.

(Checked against the support-row residual of the last step where that internal API is
available.) The plateau value is the mean of p over the last 20 % of the penetration
(0.04a..0.05a): the curve still rises slowly there by the geometric (updated-Lagrangian)
stiffening of the sinking punch, ~1 % per 0.02a.

    python benchmarks/prandtl_punch.py            # n = 8, 16, 32, 64 + remesh run, ~2 min
    python benchmarks/prandtl_punch.py --quick    # n = 8, 16

Writes benchmarks/results/prandtl_punch{_quick}.{json,md}.
"""
import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI
from scipy.spatial import cKDTree

import pfem_dolfinx as pfem

HERE = Path(__file__).resolve().parent
A, WIDTH, DEPTH = 1.0, 10.0, 5.0            # mm: punch half-width, block half-width, depth
E, NU, SIGMA_Y = 200e3, 0.3, 200.0           # MPa
K = SIGMA_Y / np.sqrt(3.0)
PRANDTL = (2.0 + np.pi) * K                  # MPa
PENETRATION, STEPS, VELOCITY = 0.05 * A, 25, 1.0   # mm, -, mm/s (quasi-static: any v)
COARSE, FINE_ZONE, GRADING_ZONE = 0.5 * A, 0.3 * A, 4.0 * A


def layer_nodes(comm, width, depth, a, size_field):
    """gmsh nodes (m or mm) of the half layer [0, width] x [-depth, 0] with a vertex at the
    edge (a, 0) of the punch or footing face, meshed on rank 0 with the background size
    field size_field(gmsh, lines) returns (lines: the outline's five curves, the face
    [0, a] x {0} being lines[3]); every rank gets the points."""
    points = None
    if comm.rank == 0:
        import gmsh
        gmsh.initialize()
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("layer")
        g = gmsh.model.geo
        corners = [(0.0, -depth), (width, -depth), (width, 0.0), (a, 0.0), (0.0, 0.0)]
        p = [g.addPoint(x, y, 0.0) for x, y in corners]
        lines = [g.addLine(p[i], p[(i + 1) % 5]) for i in range(5)]
        g.addPlaneSurface([g.addCurveLoop(lines)])
        g.synchronize()
        gmsh.model.mesh.field.setAsBackgroundMesh(size_field(gmsh, lines))
        for option in ("MeshSizeExtendFromBoundary", "MeshSizeFromPoints", "MeshSizeFromCurvature"):
            gmsh.option.setNumber(f"Mesh.{option}", 0)
        gmsh.model.mesh.generate(2)
        _, xyz, _ = gmsh.model.mesh.getNodes()
        points = xyz.reshape(-1, 3)[:, :2].copy()
        gmsh.finalize()
    return comm.bcast(points, root=0)


def graded_cloud(h, comm):
    """gmsh nodes of the block, size h near the punch face growing to COARSE (rank 0)."""
    def size_field(gmsh, lines):
        field = gmsh.model.mesh.field
        distance = field.add("Distance")
        field.setNumbers(distance, "CurvesList", [lines[3]])     # the punch face
        field.setNumber(distance, "Sampling", 400)
        size = field.add("Threshold")
        field.setNumber(size, "InField", distance)
        field.setNumber(size, "SizeMin", h)
        field.setNumber(size, "SizeMax", COARSE)
        field.setNumber(size, "DistMin", FINE_ZONE)
        field.setNumber(size, "DistMax", GRADING_ZONE)
        return size

    return layer_nodes(comm, WIDTH, DEPTH, A, size_field)


def punch_rows_force(sim, punch_ids):
    """Cross-check: the support-row residual of the punch particles at the end of the
    last step (internal API; None if unavailable). Valid quasi-statically: after a step
    the mesh sits at x_{n+1} with sigma_{n+1}, so the residual at du = 0 is the end-of-step
    internal force."""
    try:
        prob = sim.problem
        forces = prob.support_forces()
        rows = prob.block_particle[: prob.n_owned_blocks]
        local = forces[np.isin(rows, punch_ids)].sum(axis=0)
        return sim.comm.allreduce(local)
    except Exception:        # the core's internals move; the work-based value stands alone
        return None


def run(n, formulation, remesh, steps, comm):
    """Penetration curve (delta/a, p/p_Prandtl) and summary for punch spacing a/n."""
    h = A / n
    points = graded_cloud(h, comm)
    material = pfem.J2Plastic(E=E, nu=NU, rho=7.85e-9, yield_stress=SIGMA_Y)
    block = pfem.Body.from_points("block", points, material, spacing=COARSE)
    tol = 1e-9 * A
    under_punch = lambda x: (x[:, 1] > -tol) & (x[:, 0] < A + tol)
    # the corner (0, 0) is the punch's: its prescribed velocity holds u_x = 0 already
    block.fix(lambda x: (x[:, 0] < tol) & ~under_punch(x), components=(0,))
    block.fix(lambda x: x[:, 1] < -DEPTH + tol)
    block.prescribe(under_punch, velocity=lambda t: (0.0, -VELOCITY))
    punch_ids = np.flatnonzero(under_punch(block.points))
    # the graded cloud is declared with its coarsest spacing: particle removal against
    # it would thin the cloud, so none
    sim = pfem.Simulation(pfem.Scene([block]), dt=PENETRATION / VELOCITY / steps,
                          quasi_static=True, remesh=remesh, refine=None,
                          formulation=formulation, progress=False, comm=comm)
    if remesh != "never":
        # A Body has one spacing, but this cloud is graded: with h = COARSE everywhere the
        # alpha shape would accept triangles up to 1.3 * 0.5a and bridge the surface dent
        # at the punch edge with a sliver (SNES then fails). Work-around (internal state,
        # set before the first mesh): per-particle h = median distance to 6 neighbours.
        distances, _ = cKDTree(points).query(points, k=7)
        sim.particles.h[:] = np.median(distances[:, 1:], axis=1)
    curve, work, failure, changed, previous = [], [0.0], None, [], [None]

    def punch_pressure(sim, record):
        if record.remeshed and sim.comm.rank == 0:     # triangles new since the last mesh
            cells = set(map(tuple, np.sort(sim.current_cells(), axis=1).tolist()))
            if previous[0] is not None:
                changed.append(len(cells - previous[0]))
            previous[0] = cells
        force_y = -(record.external_work - work[0]) / (VELOCITY * record.dt)
        work[0] = record.external_work
        curve.append((sim.time * VELOCITY / A, -force_y / A / PRANDTL, record.newton_iterations))

    wall = time.perf_counter()
    try:
        sim.run(PENETRATION / VELOCITY, callback=punch_pressure)
    except pfem.StepFailed as exc:          # reported, not hidden (see the remesh row)
        failure = str(exc)
    wall = comm.allreduce(time.perf_counter() - wall, op=MPI.MAX)
    rows_force = None if failure else punch_rows_force(sim, punch_ids)
    curve = np.array(curve)
    last = curve[:, 0] >= 0.8 * curve[-1, 0] - 1e-12
    plateau = float(curve[last, 1].mean())
    slope = float(np.polyfit(curve[last, 0], curve[last, 1], 1)[0])
    return dict(n=n, spacing=h, formulation=formulation, remesh=remesh,
                particles=len(points), steps=len(curve), failure=failure,
                reached_delta_per_a=float(curve[-1, 0]),
                plateau_ratio=plateau, plateau_MPa=plateau * PRANDTL,
                final_ratio=float(curve[-1, 1]),
                plateau_slope_per_a=slope,
                newton_median=float(np.median(curve[:, 2])), newton_max=int(curve[:, 2].max()),
                retries=int(sum(r.retries for r in sim.history)),
                new_triangles_per_remesh=(sim.comm.bcast(changed, root=0)
                                          if remesh != "never" else None),
                sum_of_all_reactions_N_per_mm=sim.reaction("block").tolist(),
                rows_check_ratio=(None if rows_force is None
                                  else float(-rows_force[1] / A / PRANDTL)),
                wall_s=wall, curve=curve.tolist())


def markdown_table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(out + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="n = 8, 16 only")
    parser.add_argument("--n", type=int, nargs="+", default=[8, 16, 32, 64],
                        help="punch half-width / particle spacing under the punch")
    parser.add_argument("--steps", type=int, default=STEPS)
    args = parser.parse_args()
    comm = MPI.COMM_WORLD
    ns = [8, 16] if args.quick else args.n
    cases = [(n, f, "never") for n in ns for f in ("mixed", "displacement")]
    cases.append((16 if args.quick else 32, "mixed", "always"))
    results = []
    for n, formulation, remesh in cases:
        r = run(n, formulation, remesh, args.steps, comm)
        results.append(r)
        if comm.rank == 0:
            print(f"a/{n:<3d} {formulation:12s} remesh={remesh:6s} particles {r['particles']:5d}: "
                  f"p/p_Prandtl = {r['plateau_ratio']:.4f}, last step {r['final_ratio']:.4f} (rows check "
                  f"{r['rows_check_ratio']}), delta reached {r['reached_delta_per_a']:.4f}a, "
                  f"Newton median {r['newton_median']:.0f}, {r['wall_s']:.1f} s"
                  + (f"; FAILED: {r['failure']}" if r["failure"] else ""), flush=True)
    if comm.rank != 0:
        return
    header = ["spacing under punch", "particles", "formulation", "remesh",
              "p plateau (MPa)", "p / (2+pi)k", "error", "d(p/p_P)/d(delta/a)",
              "Newton median (max)", "wall s", "note"]
    table = [[f"a/{r['n']}", r["particles"], r["formulation"], r["remesh"],
              f"{r['plateau_MPa']:.1f}", f"{r['plateau_ratio']:.4f}",
              f"{100 * (r['plateau_ratio'] - 1):+.1f} %", f"{r['plateau_slope_per_a']:.2f}",
              f"{r['newton_median']:.0f} ({r['newton_max']})", f"{r['wall_s']:.1f}",
              (f"SNES failed at delta = {r['reached_delta_per_a']:.3f}a (plateau column: "
               "last 20 % before it)" if r["failure"] else "")]
             for r in results]
    side = {}
    for r in results:
        if r["remesh"] == "never":
            side.setdefault(r["n"], {})[r["formulation"]] = r["plateau_ratio"]
    pairs = markdown_table(["spacing", "mixed p/p_P", "displacement (P1) p/p_P"],
                           [[f"a/{n}", f"{v['mixed']:.4f}", f"{v['displacement']:.4f}"]
                            for n, v in side.items()])
    finest = max(side)
    mixed = [side[n]["mixed"] for n in sorted(side)]
    extrapolated = None
    if len(mixed) >= 3:       # Aitken: geometric convergence of the last three values
        d1, d2 = mixed[-2] - mixed[-3], mixed[-1] - mixed[-2]
        if d1 != d2 and d2 / d1 > 0:
            extrapolated = mixed[-1] + d2 * (d2 / d1) / (1 - d2 / d1)
    verdict = (f"Finest run (a/{finest}): mixed {side[finest]['mixed']:.4f}, i.e. "
               f"{100 * (side[finest]['mixed'] - 1):+.1f} % from (2+pi)k "
               f"({'within' if abs(side[finest]['mixed'] - 1) < 0.05 else 'NOT within'} 5 %); "
               f"pure displacement {side[finest]['displacement']:.4f} "
               f"({100 * (side[finest]['displacement'] - 1):+.1f} %)."
               + (f" Aitken extrapolation of the last three mixed values: {extrapolated:.4f}."
                  if extrapolated else ""))
    remeshed = [r for r in results if r["remesh"] != "never"]
    for r in remeshed:
        t = r["new_triangles_per_remesh"] or [0]
        verdict += (f" remesh='always' at a/{r['n']}: {r['plateau_ratio']:.4f} (vs "
                    f"{side.get(r['n'], {}).get('mixed', float('nan')):.4f} without remeshing); "
                    f"new triangles per remesh: mean {np.mean(t):.1f}, max {max(t)} of "
                    f"~{2 * r['particles']}.")
    info = (f"E = {E:g} MPa, nu = {NU}, sigma_y = {SIGMA_Y:g} MPa, (2+pi)k = {PRANDTL:.1f} MPa; "
            f"block {WIDTH:g}a x {DEPTH:g}a (half model), penetration {PENETRATION / A:g}a in "
            f"{args.steps} quasi-static steps; plateau = mean over the last 20 % of the "
            f"penetration; {comm.size} rank(s), OMP_NUM_THREADS="
            f"{os.environ.get('OMP_NUM_THREADS')}, load average {os.getloadavg()[0]:.2f}")
    print(markdown_table(header, table) + "\n\n" + pairs + "\n\n" + verdict + "\n" + info)
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    stem = "prandtl_punch" + ("_quick" if args.quick else "")
    (out / f"{stem}.json").write_text(json.dumps(dict(
        prandtl_MPa=PRANDTL, k_MPa=K, info=info, verdict=verdict, results=results), indent=1))
    (out / f"{stem}.md").write_text(
        "# Prandtl punch: J2 perfectly plastic block, plane strain, quasi-static\n\n"
        f"{markdown_table(header, table)}\n\n{pairs}\n\n{verdict}\n\n{info}\n\n"
        "The error is dominated by the punch edge (a stress singularity): it falls with the "
        "spacing there, and the (Aitken) extrapolation of the mixed values is the best "
        "estimate of the converged plateau. The remaining excess at the finest spacing "
        "includes ~1-2 % of geometric stiffening (the punch has sunk 0.05a; the "
        "d(p/p_P)/d(delta/a) column is that slope). The pure displacement P1 element is "
        "locked: at every spacing it is about three times further above Prandtl than "
        "the mixed one, and it has no plateau (its slope column is 3.5-6 times the "
        "mixed one's: the locked element keeps stiffening).\n\n"
        "remesh='always' row: the same problem with the PFEM remeshing every step (alpha "
        "shape of the moving particles, Gauss history kept on triangles that survive, "
        "Step II smoothing for new ones). It needs a per-particle spacing for the alpha "
        "test (see the docstring): with the body's single spacing (the coarse 0.5a) the "
        "alpha shape bridges the dent at the punch edge with a sliver and SNES stalls "
        "(reason -5, 25 iterations at dt/32) at delta ~ 0.034a.\n\n"
        "The punch force is the work of the supports per step divided by the punch "
        "displacement increment (`sim.reaction` sums all supports of a body and is ~0 here; "
        "see the docstring). 'rows check' in the JSON: the same force from the punch "
        "particles' residual rows at the last step.\n")


if __name__ == "__main__":
    main()
