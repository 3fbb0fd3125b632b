"""Collapse of a granular column on a rough floor: runout against the 2D experiments.

Modelled: a column of a cohesionless pfem.DruckerPrager material (E = 1e6 Pa, nu = 0.3,
rho = 1500 kg/m^3, friction angle 30 deg, dilatancy 0: glass beads or dry sand), L0 =
0.1 m wide and H0 = a L0 high (aspect ratio a = --aspect), stands against a smooth wall
(x fixed on the particles at x = 0) on a rough floor and collapses under gravity
(9.81 m/s^2) from t = 0, in plane strain, dynamic, until 4 tau, tau = sqrt(H0 / g). The
floor (--floor particles) is two rows of fixed particles of the column's own body at
y = -h and -2h: a grain that reaches it is meshed with its rows and sticks (no slip, as on
the sandpaper-lined floors of the experiments); --floor contact is a rigid body in
Coulomb contact (friction --floor-friction = 0.5) instead.

Reference: the runout of the quasi-2D channel experiments of Lube, Huppert, Sparks and
Freundt (2005, Phys. Rev. E 72, 041301), (L_inf - L0) / L0 = 1.2 a for a < 2.3 and
1.9 a^(2/3) above. L_inf is where the deposit, going out from the wall, first gets
thinner than one spacing h (the thickness of a strip one spacing wide: the area of the
grains' cells inside it, each cell cut exactly at the strip's edges, over h); ahead of
it a tongue of single grains, no continuum at spacing h, runs on to the farthest grain.

    mpirun -n 2 python demos/granular_collapse.py --aspect 1     # h = L0 / 10, dt 1 ms
    python demos/granular_collapse.py --quick    # a = 1, h = L0 / 6, dt 2 ms (the test suite)
    python demos/granular_collapse.py --axisymmetric --aspect 1   # a cylinder, R0 = L0

--axisymmetric collapses a cylindrical column of radius R0 = L0 (x the radius, the wall
becomes the axis) against the axisymmetric runout of Lube, Huppert, Sparks and Hallworth
(2004, J. Fluid Mech. 508, 175), (R_inf - R0) / R0 = 1.24 a below a = 1.7 and 1.6 a^(1/2)
above; the area figures are then those of the (r, z) section. Its spacing is R0 / 20: the
deposit thins as 1 / r, and at R0 / 10 its front is under one spacing thick short of the
law (-35 % at a = 1). Measured (benchmarks/results/granular_axisymmetric.md): a = 0.5,
1, 3 run out -3 %, -15 %, -8 % from the law.

Printed: the runout beside the law, the farthest meshed grain, the final height, the
kinetic energy at the end against its peak (rest), the floor force over the weight of the
mesh. Outputs in --out: pfem.pvd, history.csv, collapse.csv (per step: energies, front,
farthest grain, height, meshed areas, free grains, floor force, Newton iterations) and
collapse.png (the column coloured by the equivalent plastic strain). Measured runouts
and the measure's reasons: docs/demo_notes.md, section "granular_collapse".
"""
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.cli import demo_parser, parse, run_with_output, run_demo
from pfem_dolfinx.postprocess import (columns, deposit, lube_runout, plot_frames,
                                      step_statistics, write_columns_csv)

G = 9.81                 # m/s^2
WIDTH = 0.1              # L0 (m)
GRANULAR = dict(E=1e6, nu=0.3, rho=1500.0, cohesion=0.0, friction_angle=30.0)


def make_scene(aspect, spacing, floor, floor_friction, E, axisymmetric=False):
    """The column against the wall x = 0 (axisymmetric: around the axis x = 0) on a floor
    reaching 2.5 times the law's runout beyond the face (the tongue of single grains runs
    to about twice it); returns the scene and its column."""
    material = pfem.DruckerPrager(**{**GRANULAR, "E": E})
    law = float(lube_runout(aspect, axisymmetric))
    reach = spacing * np.ceil(WIDTH * (1.0 + 2.5 * law) / spacing)
    grid = pfem.Body.rectangle("g", (0.0, 0.0), (WIDTH, aspect * WIDTH), spacing, material).points
    if floor == "particles":
        rows = pfem.Body.rectangle("f", (0.0, -2.0 * spacing), (reach, spacing), spacing,
                                   material).points
        column = pfem.Body.from_points("column", np.vstack([grid, rows]), material,
                                       spacing=spacing)
        column.fix(lambda x: x[:, 1] < -0.5 * spacing)
        column.fix(lambda x: (x[:, 0] < 1e-9) & (x[:, 1] > -0.5 * spacing), components="x")
        return pfem.Scene([column], gravity=(0.0, -G), axisymmetric=axisymmetric), column
    column = pfem.Body.from_points("column", grid, material, spacing=spacing)
    column.fix(lambda x: x[:, 0] < 1e-9, components="x")
    # half a spacing off the column's grid: no floor particle right under a grain
    start = 0.0 if axisymmetric else -2.5 * spacing     # an axisymmetric floor ends at r = 0
    rigid = pfem.Body.rectangle("floor", (start, -2.0 * spacing),
                                (reach - start, 2.0 * spacing), spacing, pfem.Rigid())
    return pfem.Scene([rigid, column], gravity=(0.0, -G), axisymmetric=axisymmetric,
                      contact=pfem.Contact(friction=floor_friction)), column


def main(argv=None):
    parser = demo_parser(__doc__.splitlines()[0], out="results/granular_collapse",
                         output_every=10)
    parser.add_argument("--aspect", type=float, default=1.0,
                        help="aspect ratio a = H0 / L0; --quick: 1")
    parser.add_argument("--resolution", type=int, default=None,
                        help="particles across the column: spacing h = L0 / N; default 10, "
                             "20 with --axisymmetric; --quick: 6")
    parser.add_argument("--dt", type=float, default=None,
                        help="time step (s); default 1 ms x 10 / resolution, --quick: 2e-3")
    parser.add_argument("--duration", type=float, default=4.0,
                        help="run length in units of tau = sqrt(H0 / g)")
    parser.add_argument("--floor", choices=("particles", "contact"), default="particles",
                        help="particles: two fixed particle rows of the column's body (grains "
                             "stick); contact: a rigid body in Coulomb contact")
    parser.add_argument("--floor-friction", type=float, default=0.5,
                        help="Coulomb friction coefficient of the contact floor")
    parser.add_argument("--E", type=float, default=GRANULAR["E"], help="Young's modulus (Pa)")
    parser.add_argument("--axisymmetric", action="store_true",
                        help="a cylindrical column of radius L0 (x the radius), against "
                             "Lube et al. 2004")
    args = parse(parser, argv, quick=dict(aspect=1.0, resolution=6, dt=2e-3), checks=[
        (lambda a: 0.25 <= a.aspect <= 8.0, "--aspect must be in [0.25, 8]"),
        (lambda a: a.resolution is None or 3 <= a.resolution <= 60,
         "--resolution must be in [3, 60]"),
        (lambda a: a.dt is None or a.dt > 0, "--dt must be > 0"),
        (lambda a: a.duration > 0, "--duration must be > 0"),
        (lambda a: a.floor_friction >= 0, "--floor-friction must be >= 0"),
        (lambda a: a.E > 0, "--E must be > 0")])
    if args.resolution is None:
        args.resolution = 20 if args.axisymmetric else 10
    spacing = WIDTH / args.resolution
    dt = args.dt or 1e-3 * 10 / args.resolution       # in proportion to h
    height = args.aspect * WIDTH
    t_end = args.duration * np.sqrt(height / G)
    comm = MPI.COMM_WORLD
    out = Path(args.out)

    scene, column = make_scene(args.aspect, spacing, args.floor, args.floor_friction, args.E,
                               args.axisymmetric)
    on_floor = args.floor == "particles"
    floor_rows = (lambda x: x[:, 1] < -0.5 * spacing) if on_floor else None
    floor_top = -spacing if on_floor else 0.0
    sim = pfem.Simulation(scene, dt=dt, progress=not args.quiet,
                          checkpoint_every=args.checkpoint_every, checkpoint_dir=out)
    body = scene.body_index("column")
    rows, frames = [], []

    def geometry(sim):              # rank 0; the grains: the particles not in the floor rows
        grains = ~sim.supported("column").all(axis=1)
        shape = sim.alpha_shape("column")
        return dict(deposit(sim.positions("column"), shape.cells, grains, spacing),
                    free=int(np.sum(grains[shape.isolated])))

    def record(sim, rec):
        g = sim.on_rank0(lambda: geometry(sim))
        force = (sim.reaction("column", where=floor_rows) if on_floor
                 else sim.contact_force("column", "floor"))
        rows.append(dict(t=rec.t, dt=rec.dt, kinetic=rec.kinetic_energy,
                         strain=rec.strain_energy, gravity_work=rec.external_work, **g,
                         floor_fx=force[0], floor_fy=force[1], mass=rec.body_mass[body],
                         particles=len(sim.positions("column")),
                         newton=rec.newton_iterations, retries=rec.retries))
        if sim.step_index in (1, int(0.25 * t_end / dt), int(0.5 * t_end / dt)):
            frames.append(snapshot(sim))

    def snapshot(sim):              # rank 0: the cells with a grain (not the floor's own)
        def grain_cells():
            cells, grains = sim.alpha_shape("column").cells, ~sim.supported("column").all(axis=1)
            return cells[grains[cells].any(axis=1)]
        return sim.on_rank0(lambda: dict(
            title=f"t = {sim.time:.3f} s", x=sim.positions("column"),
            values=sim.field("column", "eps_p"), cells=grain_cells()))

    wall = run_with_output(sim, t_end, record, out, args.output_every, comm, args.restart)
    frames.append(snapshot(sim))

    h = columns(rows)
    law = float(lube_runout(args.aspect, args.axisymmetric))
    reference = "Lube et al. 2004" if args.axisymmetric else "Lube et al. 2005"
    # the column's mass (kg/m; axisymmetric: kg) and its section's area (m^2)
    mass0 = GRANULAR["rho"] * WIDTH * height * (np.pi * WIDTH if args.axisymmetric else 1.0)
    runout = (h["front"][-1] - WIDTH) / WIDTH
    area0 = h["area"][0] + h["base_layer"][0]
    free_mass = sim.on_rank0(lambda: float(
        sim.field("column", "mass")[sim.alpha_shape("column").isolated].sum()
        / sim.field("column", "mass").sum()))
    r = dict(
        aspect=args.aspect, spacing=spacing, runout=runout, law=law,
        runout_error=runout / law - 1.0, front=float(h["front"][-1]),
        tip_runout=float(h["tip"][-1] - WIDTH) / WIDTH, final_height=float(h["height"][-1]),
        # meshed area of grains and base layer against the first step's, over L0 H0, and
        # the most the particle floor can add under the grains that cover new floor
        area_gain=float(h["area"][-1] + h["base_layer"][-1] - area0) / (WIDTH * height),
        base_bound=float(on_floor * spacing * (h["tip"][-1] - WIDTH)) / (WIDTH * height),
        mass_gain=float(h["mass"][-1] - h["mass"][0]) / mass0,
        mass_balance=sim.mass_balance("column"), free_mass_fraction=free_mass,
        meshed_mass_fraction=sim.meshed_mass_fraction("column"),
        kinetic_peak=float(h["kinetic"].max()), kinetic_final=float(h["kinetic"][-1]),
        # median over the last 20 steps: a grain joining or leaving the alpha shape at the
        # tip changes the meshed weight by a cell and kicks the floor force for one step
        floor_force_ratio=float(np.median(h["floor_fy"][-20:] / (G * h["mass"][-20:]))),
        lowest=float(h["lowest"].min()), floor_top=floor_top, free=int(h["free"][-1]),
        grains=int(np.sum(column.points[:, 1] > -0.5 * spacing)),
        particles_start=len(column.points), particles_final=int(h["particles"][-1]),
        **step_statistics(h), steps=len(rows), wall=wall, history=h)

    pfem.write_history_csv(out / "history.csv", sim.history, comm)
    write_columns_csv(out / "collapse.csv", h, comm)
    if comm.rank == 0:
        # the column at four times coloured by eps_p, the law's and the computed front
        left, right = -0.02 * WIDTH, max(r["tip_runout"], law) * WIDTH + 1.1 * WIDTH
        bottom = floor_top - 0.05 * WIDTH
        floor_band = [(left, bottom), (right, bottom), (right, floor_top), (left, floor_top)]
        for f in frames:
            f.update(xlim=(left, right), ylim=(bottom, 1.04 * height), polygons=[floor_band])
        frames[-1]["vlines"] = [(WIDTH * (1 + law), reference, "tab:cyan"),
                                (r["front"], "computed front", "tab:green")]
        plot_frames(out / "collapse.png", frames, "equivalent plastic strain",
                    vmax=max(1e-3, float(np.percentile(frames[-1]["values"], 98))),
                    panel_size=(8.0, 8.0 * 1.04 * height / right), xlabel="x (m)",
                    ylabel="y (m)", title=f"granular column collapse, a = {args.aspect:g}: "
                    f"runout {runout:.2f} (law {law:.2f})")
        print(f"granular collapse a = {args.aspect:g} (L0 = {WIDTH} m, H0 = {height:.3g} m, "
              f"h = {spacing:.3g} m, floor: {args.floor}):\n"
              f"  runout (L_inf - L0)/L0 = {runout:.3f}, {reference}: {law:.3f} "
              f"({100 * r['runout_error']:+.1f} %); farthest meshed grain "
              f"{r['tip_runout']:.3f}; final height {r['final_height']:.4f} m\n"
              f"  kinetic energy at t = {t_end:.3f} s {r['kinetic_final']:.3e} J/m (peak "
              f"{r['kinetic_peak']:.3e}); floor force / weight of the mesh "
              f"{r['floor_force_ratio']:.4f}; free grains {r['free']}; particles "
              f"{r['particles_start']} -> {r['particles_final']}\n"
              f"  {r['steps']} steps ({r['retries']} dt halvings), Newton median "
              f"{r['newton_median']:.0f} (max {r['newton_max']}), {wall:.1f} s on "
              f"{comm.size} rank(s); results in {out}/", flush=True)
    return r


if __name__ == "__main__":
    run_demo(main)
