"""Orthogonal metal cutting: a rigid tool cuts a chip off a J2-hardening workpiece.

Plane strain, mm / MPa / tonne / s units (forces in N per mm of cut width). The workpiece,
1.0 x 0.3 mm, is fixed at its bottom and at its left end. A rigid tool (pfem.Rigid(),
rake angle 8 deg, clearance angle 6 deg, cutting-edge radius of one particle spacing)
starts just right of the workpiece with its edge one depth of cut d = 3.5 spacings below
the free surface and moves in -x at the cutting speed v = 1 m/s (body.prescribe).
Coulomb friction mu = 0.3 acts between chip and tool (scene.contact_between). The
material ahead of the edge shears up the rake face into a chip; the alpha shape makes the
new surfaces of the chip and of the machined surface, and particles it cuts loose keep
flying ballistically.

Material: J2 plasticity with Voce saturation hardening, steel-like: E = 200 GPa, nu = 0.3,
rho = 7.85e-9 t/mm^3, sigma_y = 300 MPa rising to 450 MPa (saturation rate 5) plus a
linear 50 MPa per unit plastic strain. Quasi-static: the inertia stress rho v^2 is 1e-5
of the flow stress; each step solves equilibrium for a tool advance of spacing / 5.

Key numbers: the steady-state (last third of the travel) cutting and thrust forces
F_c, F_t of F = sim.contact_force("tool", "workpiece"), beside Merchant's shear-plane
estimate at the initial yield stress (postprocess.merchant_forces); the chip height
above the free surface, the contact and chip lengths along the rake face and the curl of
the chip's end (postprocess.chip_measures). Why these measures, and the measured figures:
docs/demo_notes.md, section "cutting".

Outputs in --out: pfem.pvd, history.csv, cutting.csv (per step: travel, F_c, F_t, tool
reaction, chip measures, free particles, Newton iterations), forces.png, eps_p.png and
von_mises.png (the last state, tool drawn), cutting.gif.

    mpirun -n 2 python demos/cutting.py --out results/cutting  # h 0.02 mm, 0.6 mm of travel
    python demos/cutting.py --quick    # h 0.025 mm, 0.6 x 0.2 mm workpiece, 0.3 mm (tests)
"""
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.cli import demo_parser, parse, run_with_output, run_demo
from pfem_dolfinx.postprocess import (active_contact_particles, animate_frames,
                                      cell_integral, chip_measures, columns,
                                      merchant_forces, plot_frames, plot_lines,
                                      step_statistics, write_columns_csv)

STEEL = dict(E=200e3, nu=0.3, rho=7.85e-9, yield_stress=300.0, hardening=50.0,
             saturation_stress=450.0, saturation_rate=5.0)     # MPa, t/mm^3
TOOL_HEIGHT = 0.6          # mm above the cutting edge (the chip must not climb over it)
TOOL_LENGTH = 0.4          # mm along the clearance face


def tool_outline(edge, rake, clearance, radius, spacing):
    """Vertices (K, 2) (mm) of the tool, counter-clockwise: the rounded cutting edge,
    the clearance face (rising at `clearance` from the +x axis), the back and top, the
    rake face (leaning back by `rake` from the vertical). `edge` is the lowest-left point
    of the edge's arc envelope: the corner of the sharp wedge is shifted so that the arc
    touches x = edge[0] (its leftmost point) and y = edge[1] (the depth of cut).
    Angles in radians; the arc gets vertices about spacing / 2 apart."""
    clearance_dir = np.array([np.cos(clearance), np.sin(clearance)])
    rake_dir = np.array([np.sin(rake), np.cos(rake)])
    wedge = 0.5 * np.pi - rake - clearance                  # included angle of the tool
    corner = np.zeros(2)
    if radius > 0:
        bisector = (clearance_dir + rake_dir) / np.linalg.norm(clearance_dir + rake_dir)
        centre = corner + bisector * radius / np.sin(0.5 * wedge)
        start = np.arctan2(rake_dir[0], -rake_dir[1])       # outward normal of the rake face
        angles = np.linspace(start, start + np.pi - wedge,   # round to the clearance normal
                             max(2, int(np.ceil((np.pi - wedge) * radius / (0.5 * spacing)))) + 1)
        arc = centre + radius * np.column_stack([np.cos(angles), np.sin(angles)])
    else:
        arc = corner[None, :]
    shift = np.asarray(edge, float) - np.array([arc[:, 0].min(), arc[:, 1].min()])
    arc, corner = arc + shift, corner + shift
    back = corner[0] + TOOL_LENGTH * np.cos(clearance)
    top = corner[1] + TOOL_HEIGHT
    rest = [corner + TOOL_LENGTH * clearance_dir, (back, top),
            corner + (TOOL_HEIGHT / rake_dir[1]) * rake_dir]
    return np.vstack([arc, rest]), corner, rake_dir


def make_scene(spacing, length, height, depth, rake, clearance, radius, friction):
    """Workpiece and tool bodies and the scene; the tool's outline and rake direction."""
    material = pfem.J2Plastic(**STEEL)
    workpiece = pfem.Body.rectangle("workpiece", corner=(0.0, 0.0), size=(length, height),
                                    spacing=spacing, material=material)
    tol = 1e-9 * length
    workpiece.fix(lambda x: x[:, 1] < tol)
    workpiece.fix(lambda x: x[:, 0] < tol)
    outline, corner, rake_dir = tool_outline((length + 0.5 * spacing, height - depth),
                                             rake, clearance, radius, spacing)
    tool = pfem.Body.polygon("tool", outline, spacing, pfem.Rigid())
    scene = pfem.Scene([workpiece, tool])
    scene.contact_between("workpiece", "tool", friction=friction)
    return scene, outline, corner, rake_dir


def main(argv=None):
    parser = demo_parser(__doc__.splitlines()[0], out="results/cutting")
    parser.add_argument("--spacing", type=float, default=0.02,
                        help="particle spacing (mm); --quick: 0.025")
    parser.add_argument("--depth", type=float, default=3.5,
                        help="depth of cut, in particle spacings")
    parser.add_argument("--travel", type=float, default=0.6, help="tool travel (mm); --quick: 0.3")
    parser.add_argument("--steps-per-spacing", type=float, default=5.0,
                        help="steps per spacing of tool travel")
    parser.add_argument("--rake", type=float, default=8.0, help="rake angle (deg)")
    parser.add_argument("--clearance", type=float, default=6.0, help="clearance angle (deg)")
    parser.add_argument("--edge-radius", type=float, default=1.0,
                        help="cutting-edge radius, in particle spacings (0: sharp)")
    parser.add_argument("--friction", type=float, default=0.3, help="Coulomb mu, tool-chip")
    parser.add_argument("--speed", type=float, default=1000.0, help="cutting speed (mm/s)")
    args = parse(parser, argv, quick=dict(spacing=0.025, travel=0.3), checks=[
        (lambda a: 0 < a.spacing <= 0.05, "--spacing must be in (0, 0.05] mm"),
        (lambda a: 2.0 <= a.depth <= 6.0, "--depth must be in [2, 6] spacings"),
        (lambda a: 0 < a.travel <= 0.8, "--travel must be in (0, 0.8] mm"),
        (lambda a: a.steps_per_spacing >= 1, "--steps-per-spacing must be >= 1"),
        (lambda a: 0 <= a.rake <= 30, "--rake must be in [0, 30] deg"),
        (lambda a: 1 <= a.clearance <= 15, "--clearance must be in [1, 15] deg"),
        (lambda a: 0 <= a.edge_radius <= 3, "--edge-radius must be in [0, 3] spacings"),
        (lambda a: 0 <= a.friction <= 1, "--friction must be in [0, 1]"),
        (lambda a: a.speed > 0, "--speed must be > 0")])
    length, height = (0.6, 0.2) if args.quick else (1.0, 0.3)
    travel, spacing = args.travel, args.spacing
    if travel > length - 0.2:
        parser.error(f"--travel must leave 0.2 mm of the {length} mm workpiece uncut")
    comm = MPI.COMM_WORLD
    out = Path(args.out)

    depth = args.depth * spacing
    rake, clearance = np.radians(args.rake), np.radians(args.clearance)
    scene, outline, corner, rake_dir = make_scene(
        spacing, length, height, depth, rake, clearance, args.edge_radius * spacing,
        args.friction)
    scene.bodies[1].prescribe(velocity=lambda t: (-args.speed, 0.0))
    dt = spacing / args.steps_per_spacing / args.speed
    sim = pfem.Simulation(scene, dt=dt, quasi_static=True,
                          progress=not args.quiet, checkpoint_every=args.checkpoint_every,
                          checkpoint_dir=out)
    n_work = len(scene.bodies[0].points)
    frame_every = max(1, int(round(travel / (args.speed * dt) / (25 if args.quick else 60))))
    rows, frames = [], []

    def work_cells(sim):
        """The workpiece's cells (M, 3) over its own particle indices, on every rank."""
        shape = sim.alpha_shape("workpiece")
        return comm.bcast(shape.cells if comm.rank == 0 else None, root=0)

    def snapshot(sim, cells):       # the workpiece, the tool where it is now
        tool = outline - [args.speed * sim.time, 0.0]
        edge = tool[:, 0].min()
        return dict(travel=args.speed * sim.time, x=sim.positions("workpiece"), cells=cells,
                    eps_p=sim.field("workpiece", "eps_p"), polygons=[tool], hline=height,
                    von_mises=sim.field("workpiece", "von_mises"),
                    xlim=(edge - 0.45, edge + 0.3), ylim=(height - 0.2, height + 0.4))

    def record(sim, step):
        shift = np.array([-args.speed * sim.time, 0.0])
        force = sim.contact_force("tool", "workpiece")
        reaction = sim.reaction("tool")
        x = sim.positions("workpiece")
        cells = work_cells(sim)
        meshed = np.zeros(len(x), bool)
        meshed[cells.ravel()] = True
        in_contact = active_contact_particles(sim, len(x))   # the workpiece is body 0
        chip, contact, extent, free_gap = chip_measures(
            x, meshed, height, corner + shift, rake_dir, in_contact, spacing)
        rows.append(dict(t=sim.time, travel=args.speed * sim.time, cutting_force=force[0],
                         thrust_force=force[1], reaction_x=reaction[0], reaction_y=reaction[1],
                         chip_height=chip, contact_length=contact, chip_length=extent,
                         curl_gap=free_gap, free_particles=int((~meshed).sum()),
                         newton=step.newton_iterations, retries=step.retries))
        if sim.step_index % frame_every == 0:
            frames.append(snapshot(sim, cells))

    wall = run_with_output(sim, travel / args.speed, record, out, args.output_every, comm,
                           args.restart)

    h = columns(rows)
    cells = work_cells(sim)
    strain_area = cell_integral(sim.positions("workpiece"), sim.field("workpiece", "eps_p"),
                                cells)
    steady = h["travel"] >= h["travel"][-1] - travel / 3.0
    merchant = merchant_forces(depth, rake, args.friction, STEEL["yield_stress"])
    force_scale = max(float(np.abs(h["cutting_force"]).max()), 1e-300)
    summary = dict(
        ranks=comm.size, particles=n_work, particles_final=len(sim.positions("workpiece")),
        steps=len(rows), wall_s=wall,
        spacing=spacing, depth=depth, travel=float(h["travel"][-1]),
        cutting_force=float(h["cutting_force"][steady].mean()),
        thrust_force=float(h["thrust_force"][steady].mean()),
        cutting_force_std=float(h["cutting_force"][steady].std()),
        thrust_force_std=float(h["thrust_force"][steady].std()),
        merchant_cutting_force=merchant[0], merchant_thrust_force=merchant[1],
        merchant_shear_angle=merchant[2],
        chip_height=float(h["chip_height"][-1]), chip_height_max=float(h["chip_height"].max()),
        contact_length=float(h["contact_length"][steady].mean()),
        chip_length=float(h["chip_length"][-1]), curl_gap=float(h["curl_gap"][-1]),
        free_particles=int(h["free_particles"][-1]),
        action_reaction=float(np.max(np.hypot(h["cutting_force"] + h["reaction_x"],
                                              h["thrust_force"] + h["reaction_y"]))
                              / force_scale),
        tool_work=float(sim.history[-1].external_work),
        plastic_work_lower_bound=STEEL["yield_stress"] * strain_area,
        **step_statistics(h), eps_p_max=float(sim.field("workpiece", "eps_p").max()),
        # the workpiece's meshed mass int rho dA since the first step (what remeshing
        # added or dropped) and its meshed area then and now (mm^2)
        mass_change=sim.mass_balance("workpiece"),
        area_first=float(sim.history[0].body_area[0]),
        area_final=float(sim.history[-1].body_area[0]),
        history=h)

    pfem.write_history_csv(out / "history.csv", sim.history, comm)
    write_columns_csv(out / "cutting.csv", h, comm)
    final = snapshot(sim, cells)
    if comm.rank == 0:
        means = {f"{key} (steady mean)": np.where(steady, summary[key], np.nan)
                 for key in ("cutting_force", "thrust_force")}
        plot_lines(out / "forces.png", h["travel"], {
            "cutting force F_c": h["cutting_force"], "thrust force F_t": h["thrust_force"],
            **means}, "tool travel (mm)", "force on the tool (N per mm width)",
            "orthogonal cutting: forces", dashed=tuple(means))
        for field, label, cmap in (("eps_p", "equivalent plastic strain", "inferno"),
                                   ("von_mises", "von Mises stress (MPa)", "viridis")):
            plot_frames(out / f"{field}.png", [{**final, "values": final[field]}], label,
                        cmap=cmap, panel_size=(7.0, 5.2), xlabel="x (mm)", ylabel="y (mm)",
                        title=f"orthogonal cutting, tool travel {final['travel']:.3f} mm")
        if frames:      # the GIF's view: from the last frame's tool back to the first's
            view = (frames[-1]["xlim"][0], frames[0]["xlim"][1])
            animate_frames(out / "cutting.gif", [
                {**f, "xlim": view, "values": f["eps_p"],
                 "title": f"eps_p, tool travel {f['travel']:.3f} mm"} for f in frames])
        s = summary
        print(f"orthogonal cutting: depth of cut {depth:.3f} mm ({args.depth:g} spacings of "
              f"{spacing} mm), rake {args.rake:g} deg, clearance {args.clearance:g} deg, "
              f"mu {args.friction:g}, travel {s['travel']:.3f} mm\n"
              f"  steady state (last third of the travel): cutting force "
              f"{s['cutting_force']:.1f} +- {s['cutting_force_std']:.1f} N/mm, thrust force "
              f"{s['thrust_force']:.1f} +- {s['thrust_force_std']:.1f} N/mm "
              f"(Merchant, sigma_y = {STEEL['yield_stress']:.0f} MPa perfectly plastic: "
              f"{s['merchant_cutting_force']:.1f} / {s['merchant_thrust_force']:.1f} N/mm, "
              f"shear angle {s['merchant_shear_angle']:.1f} deg)\n"
              f"  chip height above the free surface {s['chip_height']:.3f} mm "
              f"({s['chip_height'] / depth:.2f} x the depth of cut); tool-chip contact "
              f"length {s['contact_length']:.3f} mm, chip length along the rake face "
              f"{s['chip_length']:.3f} mm; its end has curled {s['curl_gap']:.3f} mm away "
              f"from the rake face\n"
              f"  work of the tool {s['tool_work']:.2f} N (per mm width) >= sigma_y int eps_p dA = "
              f"{s['plastic_work_lower_bound']:.2f} N (the least plastic work)\n"
              f"  workpiece mass (its particles') {100 * s['mass_change']:+.2f} % (meshed area "
              f"{s['area_first']:.4f} -> {s['area_final']:.4f} mm^2)\n"
              f"  eps_p max {s['eps_p_max']:.2f}; {s['free_particles']} particle(s) cut "
              f"loose; |F + reaction| / max F = {s['action_reaction']:.1e}\n"
              f"  Newton iterations per step median {s['newton_median']:.0f} (max "
              f"{s['newton_max']}, {s['retries']} dt halvings); {n_work} particles "
              f"({s['particles_final']} at the end), "
              f"{s['steps']} steps in {wall:.1f} s on {comm.size} rank(s); results in {out}/")
    return summary


if __name__ == "__main__":
    run_demo(main)
