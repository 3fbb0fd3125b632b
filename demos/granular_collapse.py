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

Printed: the runout beside the law, the farthest meshed grain, the final height, the
kinetic energy at the end against its peak (rest), the floor force over the weight of the
mesh. Outputs in --out: pfem.pvd, history.csv, collapse.csv (per step: energies, front,
farthest grain, height, meshed areas, free grains, floor force, Newton iterations) and
collapse.png (the column coloured by the equivalent plastic strain). Measured runouts
and the measure's reasons: docs/demo_notes.md, section "granular_collapse".
"""
import csv
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.cli import demo_parser, parse, resume, run_with_output, run_demo

G = 9.81                 # m/s^2
WIDTH = 0.1              # L0 (m)
GRANULAR = dict(E=1e6, nu=0.3, rho=1500.0, cohesion=0.0, friction_angle=30.0)


def lube_runout(a):
    """(L_inf - L0) / L0 of Lube et al. (2005): 1.2 a below a = 2.3, 1.9 a^(2/3) above."""
    a = np.asarray(a, dtype=float)
    return np.where(a < 2.3, 1.2 * a, 1.9 * a ** (2.0 / 3.0))


def make_scene(aspect, spacing, floor, floor_friction, E):
    """The column against the wall x = 0 on a floor reaching 2.5 times the law's runout
    beyond the face (the tongue of single grains runs to about twice it); returns the
    scene and its column."""
    material = pfem.DruckerPrager(**{**GRANULAR, "E": E})
    reach = spacing * np.ceil(WIDTH * (1.0 + 2.5 * float(lube_runout(aspect))) / spacing)
    grid = pfem.Body.rectangle("g", (0.0, 0.0), (WIDTH, aspect * WIDTH), spacing, material).points
    if floor == "particles":
        rows = pfem.Body.rectangle("f", (0.0, -2.0 * spacing), (reach, spacing), spacing,
                                   material).points
        column = pfem.Body.from_points("column", np.vstack([grid, rows]), material,
                                       spacing=spacing)
        column.fix(lambda x: x[:, 1] < -0.5 * spacing)
        column.fix(lambda x: (x[:, 0] < 1e-9) & (x[:, 1] > -0.5 * spacing), components="x")
        return pfem.Scene([column], gravity=(0.0, -G)), column
    column = pfem.Body.from_points("column", grid, material, spacing=spacing)
    column.fix(lambda x: x[:, 0] < 1e-9, components="x")
    # half a spacing off the column's grid: no floor particle right under a grain
    rigid = pfem.Body.rectangle("floor", (-2.5 * spacing, -2.0 * spacing),
                                (reach + 2.5 * spacing, 2.0 * spacing), spacing, pfem.Rigid())
    return pfem.Scene([rigid, column], gravity=(0.0, -G),
                      contact=pfem.Contact(friction=floor_friction)), column


def triangle_areas(x, cells):
    d1, d2 = x[cells[:, 1]] - x[cells[:, 0]], x[cells[:, 2]] - x[cells[:, 0]]
    return 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])


def area_left_of(x, cells, edges):
    """(cells, edges): the area (m^2) of each triangle left of each line x = edge (m).
    With its vertices sorted by x, x1 <= x2 <= x3, and A its area: 0 for c <= x1,
    A (c - x1)^2 / ((x2 - x1)(x3 - x1)) up to x2 (the tip cut off is similar to the part
    left of x2), A - A (x3 - c)^2 / ((x3 - x1)(x3 - x2)) up to x3, then A."""
    x1, x2, x3 = np.sort(x[cells, 0], axis=1).T[:, :, None]
    area = triangle_areas(x, cells)[:, None]
    c = np.asarray(edges, dtype=float)[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):     # the unused branches
        rising = area * (c - x1) ** 2 / ((x2 - x1) * (x3 - x1))
        falling = area - area * (x3 - c) ** 2 / ((x3 - x1) * (x3 - x2))
    return np.where(c <= x1, 0.0, np.where(c >= x3, area, np.where(c <= x2, rising, falling)))


def thickness_profile(x, cells, grains, spacing):
    """Deposit thickness (m) on strips [k h, (k + 1) h), k = 0, 1, ...: the area of the
    cells of grains only (not the layer a particle floor meshes between its rows and the
    grains) inside each strip, over h."""
    cells = cells[grains[cells].all(axis=1)]
    edges = spacing * np.arange(int(np.ceil(x[cells, 0].max(initial=0.0) / spacing)) + 2)
    return np.diff(area_left_of(x, cells, edges).sum(axis=0)) / spacing


def deposit(x, cells, grains, spacing):
    """Rank 0: front L_inf (m, the far edge of the last strip at least h thick), farthest
    and highest meshed grain (m), lowest meshed grain y (m), meshed area of the grains'
    cells and of the cells joining grains to the floor rows (m^2)."""
    thin = np.flatnonzero(thickness_profile(x, cells, grains, spacing) < spacing)
    meshed = np.zeros(len(x), bool)
    meshed[cells.ravel()] = True
    meshed &= grains
    own = grains[cells]
    return dict(front=spacing * thin[0] if len(thin) else np.nan, tip=x[meshed, 0].max(),
                height=x[meshed, 1].max(), lowest=x[meshed, 1].min(),
                area=triangle_areas(x, cells[own.all(axis=1)]).sum(),
                base_layer=triangle_areas(x, cells[own.any(axis=1) & ~own.all(axis=1)]).sum())


def main(argv=None):
    parser = demo_parser(__doc__.splitlines()[0], out="results/granular_collapse",
                         output_every=10)
    parser.add_argument("--aspect", type=float, default=1.0, help="aspect ratio a = H0 / L0")
    parser.add_argument("--resolution", type=int, default=10,
                        help="particles across the column: spacing h = L0 / N")
    parser.add_argument("--dt", type=float, default=None,
                        help="time step (s); default 1 ms x 10 / resolution")
    parser.add_argument("--duration", type=float, default=4.0,
                        help="run length in units of tau = sqrt(H0 / g)")
    parser.add_argument("--floor", choices=("particles", "contact"), default="particles",
                        help="particles: two fixed particle rows of the column's body (grains "
                             "stick); contact: a rigid body in Coulomb contact")
    parser.add_argument("--floor-friction", type=float, default=0.5,
                        help="Coulomb friction coefficient of the contact floor")
    parser.add_argument("--E", type=float, default=GRANULAR["E"], help="Young's modulus (Pa)")
    args = parse(parser, argv, checks=[
        (lambda a: 0.25 <= a.aspect <= 8.0, "--aspect must be in [0.25, 8]"),
        (lambda a: 3 <= a.resolution <= 60, "--resolution must be in [3, 60]"),
        (lambda a: a.dt is None or a.dt > 0, "--dt must be > 0"),
        (lambda a: a.duration > 0, "--duration must be > 0"),
        (lambda a: a.floor_friction >= 0, "--floor-friction must be >= 0"),
        (lambda a: a.E > 0, "--E must be > 0"),
        (lambda a: a.output_every >= 0, "--output-every must be >= 0")])
    if args.quick:
        args.aspect, args.resolution, args.dt = 1.0, 6, 2e-3
    spacing = WIDTH / args.resolution
    dt = args.dt or 1e-3 * 10 / args.resolution       # in proportion to h
    height = args.aspect * WIDTH
    t_end = args.duration * np.sqrt(height / G)
    comm = MPI.COMM_WORLD
    out = Path(args.out)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)

    scene, column = make_scene(args.aspect, spacing, args.floor, args.floor_friction, args.E)
    on_floor = args.floor == "particles"
    floor_rows = (lambda x: x[:, 1] < -0.5 * spacing) if on_floor else None
    floor_top = -spacing if on_floor else 0.0
    sim = pfem.Simulation(scene, dt=dt, progress=not args.quiet,
                          checkpoint_every=args.checkpoint_every, checkpoint_dir=out)
    if args.restart:
        resume(sim, args.restart, t_end)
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
        return sim.on_rank0(lambda: dict(t=sim.time, x=sim.positions("column"),
                                          eps_p=sim.field("column", "eps_p"), cells=grain_cells()))

    wall = run_with_output(sim, t_end, record, out, args.output_every, comm)
    frames.append(snapshot(sim))

    h = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    law = float(lube_runout(args.aspect))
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
        mass_gain=float(h["mass"][-1] - h["mass"][0]) / (GRANULAR["rho"] * WIDTH * height),
        mass_balance=sim.mass_balance("column"), free_mass_fraction=free_mass,
        meshed_mass_fraction=sim.meshed_mass_fraction("column"),
        kinetic_peak=float(h["kinetic"].max()), kinetic_final=float(h["kinetic"][-1]),
        # median over the last 20 steps: a grain joining or leaving the alpha shape at the
        # tip changes the meshed weight by a cell and kicks the floor force for one step
        floor_force_ratio=float(np.median(h["floor_fy"][-20:] / (G * h["mass"][-20:]))),
        lowest=float(h["lowest"].min()), floor_top=floor_top, free=int(h["free"][-1]),
        grains=int(np.sum(column.points[:, 1] > -0.5 * spacing)),
        particles_start=len(column.points), particles_final=int(h["particles"][-1]),
        newton_median=float(np.median(h["newton"])), newton_max=int(h["newton"].max()),
        retries=int(h["retries"].sum()), steps=sim.step_index, wall=wall, history=h)

    pfem.write_history_csv(out / "history.csv", sim.history, comm)
    if comm.rank == 0:
        with open(out / "collapse.csv", "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(list(h))
            writer.writerows(np.column_stack(list(h.values())).tolist())
        plot_snapshots(out / "collapse.png", frames, r, floor_top)
        print(f"granular collapse a = {args.aspect:g} (L0 = {WIDTH} m, H0 = {height:.3g} m, "
              f"h = {spacing:.3g} m, floor: {args.floor}):\n"
              f"  runout (L_inf - L0)/L0 = {runout:.3f}, Lube et al. 2005: {law:.3f} "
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


def plot_snapshots(path, frames, r, floor_top):
    """The column at four times, coloured by the equivalent plastic strain."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    vmax = max(1e-3, float(np.percentile(frames[-1]["eps_p"], 98)))
    right = max(r["tip_runout"], r["law"]) * WIDTH + 1.1 * WIDTH
    top = r["aspect"] * WIDTH * 1.04
    fig, axes = plt.subplots(len(frames), 1, sharex=True, constrained_layout=True,
                             figsize=(8.0, 1.6 + len(frames) * 8.0 * top / right))
    for ax, f in zip(np.atleast_1d(axes), frames):
        shade = ax.tripcolor(Triangulation(f["x"][:, 0], f["x"][:, 1], f["cells"]), f["eps_p"],
                             shading="gouraud", cmap="inferno", vmin=0.0, vmax=vmax)
        ax.axhspan(floor_top - 0.05 * WIDTH, floor_top, color="0.75", lw=0)
        ax.set_xlim(-0.02 * WIDTH, right)
        ax.set_ylim(floor_top - 0.05 * WIDTH, top)
        ax.set_aspect("equal")
        ax.set_title(f"t = {f['t']:.3f} s", fontsize=9, loc="left")
    ax.axvline(WIDTH * (1 + r["law"]), color="tab:cyan", ls="--", label="Lube et al. 2005")
    ax.axvline(r["front"], color="tab:green", label="computed front")
    ax.legend(fontsize=8, loc="upper right")
    ax.set_xlabel("x (m)")
    fig.colorbar(shade, ax=list(np.atleast_1d(axes)), label="equivalent plastic strain")
    fig.suptitle(f"granular column collapse, a = {r['aspect']:g}: runout {r['runout']:.2f} "
                 f"(law {r['law']:.2f})")
    fig.savefig(path, dpi=150)
    plt.close(fig)


if __name__ == "__main__":
    run_demo(main)
