"""Upsetting (open-die forging) of a billet between two flat platens, remeshed every step.

A rectangular steel billet, 1.0 mm wide and 1.5 mm high (plane strain, per mm of depth),
is squeezed between two rigid platens to half its height. The platens stick to the
billet: the bottom particle row is fixed, the top particle row moves down with the
platen at v = 1 mm/s (prescribed motion; the masks pick the rows once, on the initial
positions, so the rows stay glued to the platens whatever the billet does).

Material: J2 plasticity with linear isotropic hardening, mild-steel-like numbers in the
mm / MPa / tonne / s system: E = 210 GPa, nu = 0.3, sigma_y = 250 MPa + H eps_p with
H = 400 MPa, rho = 7.85e-9 t/mm^3. Forces come out in N per mm of depth.

Quasi-static, not dynamic: forging at platen speeds of mm/s is ~1e6 times slower than an
elastic wave crossing the billet (c = 6 km/s = 6e6 mm/s, 1.5 mm in 0.25 us), so inertia
is negligible; a dynamic Newmark run would need dt well below a microsecond to resolve
waves nobody cares about, or, with the large dt of the forming process, would add
undamped remeshing noise (trapezoidal Newmark) for no physics. `quasi_static=True` drops
the mass term; each step solves equilibrium for one platen increment.

Every step the particles are re-triangulated (remesh="always", the PFEM method): the mesh
follows the large plastic flow (equivalent plastic strain up to ~1.7 at the platen edges) without
the mesh distortion a Lagrangian mesh would suffer. Two settings differ from the library
defaults, both public options:

* alpha = 2.0 (default 1.3): the billet's cloud stretches ~2x sideways and halves in
  height; with alpha = 1.3 the alpha shape drops stretched interior triangles from ~40 %
  reduction on, the holes collapse with their area lost, and the run stops at 42 %
  (SNES line-search failure). Kratos uses 2.4 for a generic domain; the billet surface
  is convex except for the fold at the platen edges.
* snes_linesearch_type = "bt" (backtracking; the library default was "basic" and is now
  "l2"): a remesh re-initialises the Gauss state of new triangles from the particles,
  which leaves a small out-of-balance force that does not shrink with dt; from it,
  Newton with the "basic" or "l2" line search stalls at ~20-21 % reduction (SNES
  reasons -9 / -5, even at dt/32); backtracking converges in the usual 4-6 iterations.

Platen force: `sim.reaction("billet")` sums all supports of the body -- both platens --
and their forces cancel in a quasi-static step. The top platen's force is taken from the
work of the supports instead (the fixed row does no work; every top-row particle moves
by (0, -v dt)): F = (W_ext,k - W_ext,k-1) / (v dt_k).

Time step: 100 steps to 50 % (platen increment 0.0075 mm = 0.15 spacing per step);
median 5 Newton iterations per step. The area loss beyond the elastic compression comes
from the remeshing (triangles dropped and re-formed at the folds and in the shear bands)
and grows with the number of remeshes: -0.35 % at these defaults, -0.45 % with 200
steps, -0.59 % at spacing 0.04 mm (130 steps); about -0.2 % of each is the elastic
compression under the forging pressure (printed).

Not modelled: contact of the bulging sides with the platens. With sticking faces the
free sides fold around the platen edges as the billet spreads; here the folded material
passes the platen planes (reported as "fold-over beyond the platen planes").

Outputs in --out: pfem.pvd (ParaView series) and eps_p.pvd (equivalent plastic strain,
same meshes), eps_p.png (deformed billet coloured by equivalent plastic strain),
force.png (platen force vs height reduction), history.csv (per step: energies, Newton
iterations, stage times), forging.csv (reduction, platen force, area, Newton iterations).

    mpirun -n 2 python demos/forging.py --out results/forging
    python demos/forging.py --quick          # 10 % reduction, coarse (the test suite)
"""
import csv
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.cli import demo_parser, parse
from pfem_dolfinx.output import ParaViewSeries, write_history_csv

WIDTH, HEIGHT, VELOCITY = 1.0, 1.5, 1.0                 # mm, mm, mm/s
STEEL = dict(E=210e3, nu=0.3, rho=7.85e-9, yield_stress=250.0, hardening=400.0)


def billet(spacing):
    """The billet body: bottom row fixed (sticking), top row moving down with the platen."""
    body = pfem.Body.rectangle("billet", corner=(-0.5 * WIDTH, 0.0), size=(WIDTH, HEIGHT),
                               spacing=spacing, material=pfem.J2Plastic(**STEEL))
    tol = 1e-9 * HEIGHT
    body.fix(lambda x: x[:, 1] < tol)
    body.prescribe(lambda x: x[:, 1] > HEIGHT - tol, velocity=lambda t: (0.0, -VELOCITY))
    return body


def plot_eps_p(path, sim, title):
    """Deformed billet (last alpha shape) coloured by equivalent plastic strain."""
    eps_p = sim.field("billet", "eps_p")
    x = sim.positions("billet")
    if sim.comm.rank != 0:
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    cells = sim.current_cells()          # one body: global ids are the body's ids
    aspect = np.ptp(x[:, 1]) / np.ptp(x[:, 0])
    fig, ax = plt.subplots(figsize=(7.5, max(3.0, min(7.5, 6.0 * aspect + 0.6))),
                           constrained_layout=True)
    tri = Triangulation(x[:, 0], x[:, 1], cells)
    shade = ax.tripcolor(tri, eps_p, shading="gouraud", cmap="inferno")
    ax.triplot(tri, lw=0.15, color="w", alpha=0.35)
    top = x[:, 1].max()
    for y in (0.0, HEIGHT - VELOCITY * sim.time):        # the platen planes
        ax.axhline(y, color="0.4", lw=1.2, ls="--")
    fig.colorbar(shade, ax=ax, label="equivalent plastic strain")
    ax.set_aspect("equal")
    ax.set_ylim(min(-0.05, x[:, 1].min() - 0.05), top + 0.05)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(title)
    fig.savefig(path, dpi=150)
    plt.close(fig)


class PlasticStrainSeries:
    """eps_p.pvd: the equivalent plastic strain as P1 point data on the current mesh.
    (pfem's ParaViewSeries writes displacement, velocity, von Mises, pressure and stress,
    not eps_p; this writes it beside them, nodes = particles.)"""

    def __init__(self, folder, comm):
        from dolfinx import io
        self.file = io.VTKFile(comm, str(Path(folder) / "eps_p.pvd"), "w")

    def write(self, sim):
        from dolfinx import fem
        prob = sim.problem
        msh = prob.spaces.V.mesh
        space = fem.functionspace(msh, ("Lagrange", 1))
        index_map = space.dofmap.index_map
        particle = np.empty(index_map.size_local + index_map.num_ghosts, np.int64)
        particle[space.dofmap.list.ravel()] = prob.pmesh.node_particle[
            msh.geometry.dofmaps[0].ravel()]
        eps_p = fem.Function(space, name="eps_p")
        eps_p.x.array[:] = sim.particles.eps_p[particle]
        self.file.write_function(eps_p, sim.time)

    def close(self):
        self.file.close()


def plot_force(path, rows, comm):
    if comm.rank != 0:
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = np.array(rows)
    fig, ax = plt.subplots(figsize=(6.0, 4.0), constrained_layout=True)
    ax.plot(100 * r[:, 1], r[:, 2], "-", lw=1.5)
    ax.set_xlabel("height reduction (%)")
    ax.set_ylabel("platen force (N per mm depth)")
    ax.set_title("upsetting, sticking platens: platen force")
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=150)
    plt.close(fig)


def main(argv=None):
    parser = demo_parser(__doc__.splitlines()[0], out="results/forging")
    parser.add_argument("--spacing", type=float, default=0.05, help="particle spacing (mm)")
    parser.add_argument("--steps", type=int, default=100, help="steps to the final reduction")
    parser.add_argument("--reduction", type=float, default=0.5,
                        help="final height reduction (fraction of 1.5 mm)")
    parser.add_argument("--alpha", type=float, default=2.0, help="alpha-shape parameter")
    args = parse(parser, argv, checks=[
        (lambda a: 0 < a.spacing <= 0.25, "--spacing must be in (0, 0.25] mm"),
        (lambda a: a.steps >= 1, "--steps must be >= 1"),
        (lambda a: 0 < a.reduction <= 0.6, "--reduction must be in (0, 0.6]"),
        (lambda a: a.alpha > 1, "--alpha must be > 1"),
        (lambda a: a.output_every >= 0, "--output-every must be >= 0")])
    if args.quick:
        args.spacing, args.reduction, args.steps = 0.1, 0.1, 20
    comm = MPI.COMM_WORLD
    out = Path(args.out)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)

    body = billet(args.spacing)
    t_end = args.reduction * HEIGHT / VELOCITY
    sim = pfem.Simulation(pfem.Scene([body]), dt=t_end / args.steps, quasi_static=True,
                          alpha=args.alpha, petsc_options={"snes_linesearch_type": "bt"},
                          progress=not args.quiet)
    area0 = WIDTH * HEIGHT
    series = ParaViewSeries(out, comm) if args.output_every else None
    strain_series = PlasticStrainSeries(out, comm) if args.output_every else None
    rows, work = [], [0.0]

    def record(sim, step):
        force = (step.external_work - work[0]) / (VELOCITY * step.dt)   # top platen, N/mm
        work[0] = step.external_work
        rows.append((sim.time, VELOCITY * sim.time / HEIGHT, force, sim.mesh_area(),
                     step.newton_iterations, step.retries))
        if series and sim.step_index % args.output_every == 0:
            series.write(sim)
            strain_series.write(sim)

    wall = time.perf_counter()
    sim.run(t_end, callback=record)
    wall = comm.allreduce(time.perf_counter() - wall, op=MPI.MAX)
    if series:
        if sim.step_index % args.output_every:       # always end with the final state
            series.write(sim)
            strain_series.write(sim)
        series.close()
        strain_series.close()

    x = sim.positions("billet")
    platen_top = HEIGHT - VELOCITY * sim.time
    fold_over = max(0.0, -x[:, 1].min(), x[:, 1].max() - platen_top)
    pressure = sim.field("billet", "pressure")
    material = pfem.J2Plastic(**STEEL)
    bulk = material.E / (3.0 * (1.0 - 2.0 * material.nu))
    summary = dict(
        ranks=comm.size, particles=len(x), steps=sim.step_index, wall_s=wall,
        reduction=rows[-1][1], final_force=rows[-1][2],
        area_change_percent=100.0 * (sim.mesh_area() / area0 - 1.0),
        elastic_area_change_percent=-100.0 * float(np.mean(pressure)) / bulk,
        newton_median=float(np.median([r[4] for r in rows])),
        newton_max=int(max(r[4] for r in rows)), retries=int(sum(r[5] for r in rows)),
        eps_p_max=float(sim.field("billet", "eps_p").max()),
        eps_p_min=float(sim.field("billet", "eps_p").min()),
        fold_over=fold_over, history=np.array(rows))

    write_history_csv(out / "history.csv", sim.history, comm)
    plot_eps_p(out / "eps_p.png", sim, f"upsetting, {100 * summary['reduction']:.0f} % height "
               f"reduction, sticking platens")
    plot_force(out / "force.png", rows, comm)
    if comm.rank == 0:
        with open(out / "forging.csv", "w", newline="") as fh:
            csv.writer(fh).writerows([("t_s", "reduction", "platen_force_N_per_mm",
                                       "mesh_area_mm2", "newton_iterations", "retries"),
                                      *rows])
        print(f"upsetting to {100 * summary['reduction']:.1f} % reduction: final platen force "
              f"{summary['final_force']:.1f} N/mm; area change {summary['area_change_percent']:+.3f} % "
              f"(elastic compression alone {summary['elastic_area_change_percent']:+.3f} %); "
              f"Newton iterations per step median {summary['newton_median']:.0f} "
              f"(max {summary['newton_max']}, {summary['retries']} dt halvings); "
              f"eps_p max {summary['eps_p_max']:.2f} (min {summary['eps_p_min']:.4f}); fold-over beyond the platen planes "
              f"{summary['fold_over']:.3f} mm; {summary['particles']} particles, "
              f"{summary['steps']} steps in {wall:.1f} s on {comm.size} rank(s); results in {out}/")
    return summary


if __name__ == "__main__":
    main()
