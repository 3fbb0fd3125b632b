"""Strip footing on a weightless cohesive-frictional layer: Drucker-Prager limit load.

Plane strain, quasi-static, defaults only (formulation="auto"). Half model (x >= 0) of a
rough rigid footing of half-width a = 1 m pressed into a layer 12a wide (half width) and 6a
deep:

    x = 0            symmetry: u_x = 0
    x = 12a          u_x = 0
    y = -6a          fixed (u = 0)
    y = 0, x <= a    footing: velocity (0, -v) (rough: no horizontal slip)
    elsewhere        traction free, no gravity

Material: E = 100 MPa, nu = 0.3, c = 20 kPa, phi = 20 degrees, perfectly plastic, with
the plane-strain Mohr-Coulomb match of forms/drucker_prager.py (which is the match of the
limit loads for associated flow). Prandtl (1921): for a weightless layer the limit
pressure is c N_c, N_c = (exp(pi tan phi) tan^2(45 + phi/2) - 1) cot phi = 14.835 for
phi = 20 degrees, for a rough or a smooth footing alike. Associated flow (psi = phi) is
the case the value is for; psi = 0 (non-associated) carries somewhat less.

formulation="auto" solves both in the mixed formulation (dilatant flow with its plastic
volume change in the volumetric constraint, docs/method.md section 3.1); the associated
case is also run in the displacement formulation at the coarsest spacing, to show P1's
locking.

Particles: nodes of a gmsh mesh of spacing h = a/n in the box x <= 7a, y >= -3a (the
Prandtl mechanism reaches x = 6.1a at phi = 20 degrees), growing to a/2 over 2a outside
it; remesh="never" (the settlement is 5 % of a). The footing pressure is the work of the
supports per step over the footing displacement increment (as in prandtl_punch.py); the
limit is the mean over the last 20 % of the settlement.

    python benchmarks/footing_drucker_prager.py              # n = 8, 16
    python benchmarks/footing_drucker_prager.py --n 8 16 32

Writes benchmarks/results/footing_drucker_prager.{json,md}.
"""
import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem
from prandtl_punch import layer_nodes

HERE = Path(__file__).resolve().parent
A, WIDTH, DEPTH = 1.0, 12.0, 6.0                 # m
FINE_X, FINE_Y, COARSE = 7.0, 3.0, 0.5           # m
E, NU, COHESION, PHI = 100e6, 0.3, 20e3, 20.0    # Pa, -, Pa, degrees
SETTLEMENT, STEPS, VELOCITY = 0.05 * A, 40, 1.0  # m, -, m/s (quasi-static: any v)


def prandtl_nc(phi_deg: float) -> float:
    """Prandtl's bearing capacity factor N_c (2 + pi for phi = 0)."""
    if phi_deg == 0.0:
        return 2.0 + np.pi
    t = np.tan(np.radians(phi_deg))
    return (np.exp(np.pi * t) * np.tan(np.radians(45.0 + phi_deg / 2.0)) ** 2 - 1.0) / t


def footing_cloud(h, comm, width=WIDTH, depth=DEPTH, fine_x=FINE_X, fine_y=FINE_Y,
                  coarse=COARSE):
    """gmsh nodes of the layer (m), spacing h in the box x <= fine_x, y >= -fine_y and
    up to `coarse` outside (rank 0 meshes, every rank gets the points)."""
    def size_field(gmsh, lines):
        field = gmsh.model.mesh.field
        box = field.add("Box")
        for key, value in dict(VIn=h, VOut=max(coarse, h), XMin=-1.0, XMax=fine_x,
                               YMin=-fine_y, YMax=1.0, Thickness=2.0).items():
            field.setNumber(box, key, value)
        return box

    return layer_nodes(comm, width, depth, A, size_field)


def cloud_spacing(points, h, fine_x=FINE_X, fine_y=FINE_Y, coarse=COARSE):
    """The gmsh size field of footing_cloud at the points (m): h in the box, growing
    linearly to `coarse` over the 2 m of the box's thickness outside it."""
    dx = np.maximum(points[:, 0] - fine_x, 0.0)
    dy = np.maximum(-fine_y - points[:, 1], 0.0)
    return h + (max(coarse, h) - h) * np.clip(np.hypot(dx, dy) / 2.0, 0.0, 1.0)


def footing_scene(points, dilatancy, cohesion=COHESION, phi=PHI, width=WIDTH, depth=DEPTH,
                  spacing=COARSE):
    """The half-model scene: layer, symmetry, sides, base, footing velocity (0, -VELOCITY).
    spacing: the layer's declared spacing (m), one value or per particle; COARSE, the
    largest, makes the alpha test keep every gmsh triangle."""
    material = pfem.DruckerPrager(E=E, nu=NU, rho=2000.0, cohesion=cohesion,
                                  friction_angle=phi, dilatancy_angle=dilatancy)
    layer = pfem.Body.from_points("layer", points, material, spacing=spacing)
    tol = 1e-9 * A
    under = lambda x: (x[:, 1] > -tol) & (x[:, 0] < A + tol)
    base = lambda x: x[:, 1] < -depth + tol
    layer.fix(lambda x: (x[:, 0] < tol) & ~under(x) & ~base(x), components=(0,))
    layer.fix(lambda x: (x[:, 0] > width - tol) & ~base(x), components=(0,))
    layer.fix(base)
    layer.prescribe(under, velocity=lambda t: (0.0, -VELOCITY))
    return pfem.Scene([layer])


def run_footing(scene, settlement, steps, comm, formulation="auto", cohesion=COHESION,
                phi=PHI):
    """Settle the footing; returns the pressure curve (delta/a, p/(c N_c), Newton
    iterations, retries) per step, the failure message (None if it reached the end)
    and the simulation."""
    # the cloud is graded but declared with its coarsest spacing (every gmsh triangle
    # kept): particle removal against that spacing would thin it, so none
    sim = pfem.Simulation(scene, dt=settlement / VELOCITY / steps, quasi_static=True,
                          remesh="never", refine=None, formulation=formulation,
                          progress=False, comm=comm)
    reference = cohesion * prandtl_nc(phi)
    curve, work, failure = [], [0.0], None

    def pressure(sim, record):
        force_y = -(record.external_work - work[0]) / (VELOCITY * record.dt)
        work[0] = record.external_work
        curve.append((sim.time * VELOCITY / A, -force_y / A / reference,
                      record.newton_iterations, record.retries))

    try:
        sim.run(settlement / VELOCITY, callback=pressure)
    except pfem.StepFailed as exc:
        failure = str(exc)
    return np.array(curve).reshape(-1, 4), failure, sim


def summary(curve, failure):
    """Limit p/(c N_c) (mean over the last 20 % of the settlement reached), its slope,
    Newton median / max, dt cuts."""
    last = curve[:, 0] >= 0.8 * curve[-1, 0] - 1e-12
    return dict(limit_ratio=float(curve[last, 1].mean()), final_ratio=float(curve[-1, 1]),
                slope_per_a=float(np.polyfit(curve[last, 0], curve[last, 1], 1)[0])
                if last.sum() > 1 else float("nan"),
                reached_delta_per_a=float(curve[-1, 0]),
                newton_median=float(np.median(curve[:, 2])), newton_max=int(curve[:, 2].max()),
                dt_cuts=int(curve[:, 3].sum()), failure=failure)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, nargs="+", default=[8, 16],
                        help="footing half-width / particle spacing")
    parser.add_argument("--steps", type=int, default=STEPS)
    args = parser.parse_args()
    comm = MPI.COMM_WORLD
    cases = [(n, psi, "auto") for n in args.n for psi in (PHI, 0.0)]
    cases.append((min(args.n), PHI, "displacement"))   # P1 alone: how much it locks
    results = []
    for n, psi, formulation in cases:
        points = footing_cloud(A / n, comm)
        wall = time.perf_counter()
        curve, failure, sim = run_footing(footing_scene(points, psi), SETTLEMENT, args.steps,
                                          comm, formulation)
        wall = comm.allreduce(time.perf_counter() - wall, op=MPI.MAX)
        r = dict(n=n, dilatancy=psi, formulation=formulation,
                 solved_as="mixed" if sim.mixed_formulation("layer") else "displacement",
                 particles=len(points), wall_s=wall, curve=curve.tolist(),
                 **summary(curve, failure))
        results.append(r)
        if comm.rank == 0:
            print(f"a/{n:<3d} psi={psi:4.1f} {formulation:6s}({r['solved_as']}) {len(points)} "
                  f"particles: p/cNc = {r['limit_ratio']:.4f} at delta {r['reached_delta_per_a']:.4f}a, "
                  f"Newton median {r['newton_median']:.0f} max {r['newton_max']}, dt cuts "
                  f"{r['dt_cuts']}, {wall:.1f} s" + (f"; FAILED: {failure}" if failure else ""),
                  flush=True)
    if comm.rank != 0:
        return
    header = ["spacing", "particles", "psi (deg)", "formulation (solved as)",
              "limit p / c N_c", "d(p/cN_c)/d(delta/a)", "Newton median / max", "dt cuts",
              "wall s", "note"]
    rows = [[f"a/{r['n']}", r["particles"], f"{r['dilatancy']:g}",
             f"{r['formulation']} ({r['solved_as']})", f"{r['limit_ratio']:.3f}",
             f"{r['slope_per_a']:.2f}", f"{r['newton_median']:.0f} / {r['newton_max']}",
             r["dt_cuts"], f"{r['wall_s']:.1f}",
             f"SNES failed at delta = {r['reached_delta_per_a']:.4f}a" if r["failure"] else ""]
            for r in results]
    table = "\n".join(["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
                      + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows])
    info = (f"E = {E / 1e6:g} MPa, nu = {NU}, c = {COHESION / 1e3:g} kPa, phi = {PHI:g} deg, "
            f"c N_c = {COHESION * prandtl_nc(PHI) / 1e3:.1f} kPa (N_c = {prandtl_nc(PHI):.3f}); "
            f"layer {WIDTH:g}a x {DEPTH:g}a (half model), settlement {SETTLEMENT / A:g}a in "
            f"{args.steps} quasi-static steps; limit = mean over the last 20 % of the "
            f"settlement; {comm.size} rank(s), OMP_NUM_THREADS="
            f"{os.environ.get('OMP_NUM_THREADS')}, load average {os.getloadavg()[0]:.2f}")
    print(table + "\n\n" + info)
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "footing_drucker_prager.json").write_text(json.dumps(
        dict(info=info, results=results), indent=1))
    (out / "footing_drucker_prager.md").write_text(
        "# Strip footing on a Drucker-Prager layer (Prandtl), plane strain, quasi-static\n\n"
        f"{table}\n\n{info}\n")


if __name__ == "__main__":
    main()
