"""Orthogonal metal cutting: a rigid tool cuts a chip off a J2-hardening workpiece.

Plane strain, mm / MPa / tonne / s units (forces in N per mm of cut width). The workpiece,
1.0 x 0.3 mm, is fixed at its bottom and at its left end. A rigid tool (pfem.Rigid(),
rake angle 8 deg, clearance angle 6 deg, cutting-edge radius of one particle spacing)
starts just right of the workpiece with its edge one depth of cut d = 3.5 spacings below
the free surface (0.07 mm at the default spacing 0.02 mm) and moves in -x at the cutting
speed v = 1 m/s (prescribed velocity, body.prescribe). Coulomb friction mu = 0.3 acts
between chip and tool (scene.contact_between). The material ahead of the edge shears
up the rake face into a chip; the alpha shape makes the new surfaces of the chip and of
the machined surface as the tool edge splits the material, and particles it cuts loose
keep flying ballistically (they stay valid particles, counted in the summary).

Material: J2 plasticity with Voce saturation hardening, steel-like: E = 200 GPa, nu = 0.3,
rho = 7.85e-9 t/mm^3, sigma_y = 300 MPa rising to 450 MPa (saturation rate 5) plus a
linear 50 MPa per unit plastic strain.

Quasi-static, not dynamic: at v = 1 m/s the inertia stress rho v^2 = 7.85e-3 MPa is
1e-5 of the flow stress, and the transit time of an elastic wave through the chip
(0.1 mm at 6 km/s, 17 ns) is 1/1000 of the time the tool takes to move one spacing, so
inertia is negligible (thermal softening, which does matter at cutting speeds, is not
modelled). Each step solves equilibrium for a tool advance of spacing / 5; v only
sets the time axis.

The cutting edge is rounded (radius one spacing, 20 um at the default spacing; real
tools have 5-50 um): an exact convex corner of the tool would leave the workpiece
particle facing it without an interface element.

Forces: F = sim.contact_force("tool", "workpiece"), the force the workpiece exerts on the
tool through the interface; cutting force F_c = F_x (the tool moves in -x, the chip
resists in +x), thrust force F_t = F_y (positive: pushes the tool away from the machined
surface). They equal minus the support reaction of the tool (checked, printed). The
steady-state forces are the means over the last third of the travel. For scale the
summary prints Merchant's shear-plane estimate for a rigid-perfectly plastic material at
the initial yield stress (shear angle phi = 45 + rake/2 - atan(mu)/2 deg).

Chip measures: the chip height is the height of the highest meshed workpiece particle
above the original free surface (tests/test_cutting_demo.py asserts it exceeds the depth
of cut); the contact length is the extent along the rake face of the workpiece particles
in active contact with the tool; the chip length is the extent of the chip along the rake
face, and the curl gap the distance of the chip's end from the rake-face line: the chip
leaves the tool beyond the contact length and its end curls away from the face.

Measured forces and chip figures: docs/demo_notes.md, section "cutting".

Outputs in --out: pfem.pvd (ParaView series, eps_p included), history.csv (per step:
energies, Newton iterations, stage times), cutting.csv (travel, F_c, F_t, tool reaction,
chip height, contact and chip length, curl gap, free particles, Newton iterations),
forces.png (F_c and F_t against tool travel), eps_p.png and von_mises.png (the last
state, tool drawn), cutting.gif.

Default: spacing 0.02 mm, 0.6 mm of travel, 5 steps per spacing; --quick: spacing
0.025 mm, a 0.6 x 0.2 mm workpiece, 0.3 mm of travel.

    mpirun -n 2 python demos/cutting.py --out results/cutting
    python demos/cutting.py --quick          # coarse and short (the test suite)
"""
import csv
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.cli import demo_parser, parse, run_with_output, run_demo
from pfem_dolfinx.output import write_history_csv, pyplot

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


def merchant_forces(depth, rake, friction, yield_stress):
    """Merchant's shear-plane forces (N/mm) on a rigid-perfectly plastic material of
    shear yield stress k = sigma_y / sqrt(3): shear angle phi = pi/4 + rake/2 - beta/2,
    beta = atan(mu); F_c = k d cos(beta - rake) / (sin phi cos(phi + beta - rake)),
    F_t = F_c tan(beta - rake)."""
    beta = np.arctan(friction)
    phi = 0.25 * np.pi + 0.5 * rake - 0.5 * beta
    k = yield_stress / np.sqrt(3.0)
    cutting = k * depth * np.cos(beta - rake) / (np.sin(phi) * np.cos(phi + beta - rake))
    return cutting, cutting * np.tan(beta - rake), np.degrees(phi)


def chip_measures(x_work, meshed, surface, edge, rake_dir, contact_nodes, spacing):
    """(chip height above the free surface, tool-chip contact length along the rake face,
    chip length along the rake face, gap of the chip's end to the rake face), all mm.

    x_work: (N, 2) workpiece positions; meshed: (N,) in the last alpha shape; surface: y
    of the original free surface; edge: a point of the (moving) rake-face line at the
    edge; rake_dir: unit vector up the rake face; contact_nodes: workpiece particles in
    active contact. The chip's end is its particles within one spacing (along the rake
    face) of its farthest one; their smallest distance to the rake-face line is how far
    the chip has curled away from the tool (0: it still slides on the face)."""
    chip = meshed & (x_work[:, 1] > surface)
    if not chip.any():
        return 0.0, 0.0, 0.0, 0.0
    along = (x_work - edge) @ rake_dir
    gap = (x_work - edge) @ np.array([-rake_dir[1], rake_dir[0]])   # out of the tool
    contact = float(along[contact_nodes].max()) if len(contact_nodes) else 0.0
    length = float(along[chip].max())
    end = chip & (along > length - spacing)
    return (float(x_work[chip, 1].max() - surface), contact, length,
            max(0.0, float(gap[end].min())))


def plastic_strain_integral(x, eps_p, cells):
    """int eps_p dA (mm^2) over the triangles `cells` (N, 3), eps_p linear per triangle."""
    d1, d2 = x[cells[:, 1]] - x[cells[:, 0]], x[cells[:, 2]] - x[cells[:, 0]]
    areas = 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    return float(np.sum(areas * eps_p[cells].mean(axis=1)))


def main(argv=None):
    parser = demo_parser(__doc__.splitlines()[0], out="results/cutting")
    parser.add_argument("--spacing", type=float, default=0.02, help="particle spacing (mm)")
    parser.add_argument("--depth", type=float, default=3.5,
                        help="depth of cut, in particle spacings")
    parser.add_argument("--travel", type=float, default=None,
                        help="tool travel (mm); default 0.6, --quick 0.3")
    parser.add_argument("--steps-per-spacing", type=float, default=5.0,
                        help="steps per spacing of tool travel")
    parser.add_argument("--rake", type=float, default=8.0, help="rake angle (deg)")
    parser.add_argument("--clearance", type=float, default=6.0, help="clearance angle (deg)")
    parser.add_argument("--edge-radius", type=float, default=1.0,
                        help="cutting-edge radius, in particle spacings (0: sharp)")
    parser.add_argument("--friction", type=float, default=0.3, help="Coulomb mu, tool-chip")
    parser.add_argument("--speed", type=float, default=1000.0, help="cutting speed (mm/s)")
    args = parse(parser, argv, checks=[
        (lambda a: 0 < a.spacing <= 0.05, "--spacing must be in (0, 0.05] mm"),
        (lambda a: 2.0 <= a.depth <= 6.0, "--depth must be in [2, 6] spacings"),
        (lambda a: a.travel is None or 0 < a.travel <= 0.8, "--travel must be in (0, 0.8] mm"),
        (lambda a: a.steps_per_spacing >= 1, "--steps-per-spacing must be >= 1"),
        (lambda a: 0 <= a.rake <= 30, "--rake must be in [0, 30] deg"),
        (lambda a: 1 <= a.clearance <= 15, "--clearance must be in [1, 15] deg"),
        (lambda a: 0 <= a.edge_radius <= 3, "--edge-radius must be in [0, 3] spacings"),
        (lambda a: 0 <= a.friction <= 1, "--friction must be in [0, 1]"),
        (lambda a: a.speed > 0, "--speed must be > 0"),
        (lambda a: a.output_every >= 0, "--output-every must be >= 0")])
    length, height = (0.6, 0.2) if args.quick else (1.0, 0.3)
    travel = args.travel or (0.3 if args.quick else 0.6)
    spacing = 0.025 if args.quick else args.spacing
    if travel > length - 0.2:
        parser.error(f"--travel must leave 0.2 mm of the {length} mm workpiece uncut")
    comm = MPI.COMM_WORLD
    out = Path(args.out)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)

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
    if args.restart:
        sim.restart(args.restart)
    n_work = len(scene.bodies[0].points)
    frame_every = max(1, int(round(travel / (args.speed * dt) / (25 if args.quick else 60))))
    rows, frames = [], []

    def record(sim, step):
        shift = np.array([-args.speed * sim.time, 0.0])
        force = sim.contact_force("tool", "workpiece")
        reaction = sim.reaction("tool")
        x = sim.positions("workpiece")
        cells = work_cells(sim)
        meshed = np.zeros(len(x), bool)
        meshed[cells.ravel()] = True
        state = sim.contact_state()
        in_contact = np.zeros(0, np.int64)
        if "active" in state:       # global ids: the workpiece's are 0..len(x) - 1
            nodes = np.concatenate([state["slave"][state["active"]],
                                    state["master_edge"][state["active"]].ravel()])
            in_contact = np.unique(nodes[nodes < len(x)])
        chip, contact, extent, free_gap = chip_measures(
            x, meshed, height, corner + shift, rake_dir, in_contact, spacing)
        rows.append(dict(t=sim.time, travel=args.speed * sim.time, cutting_force=force[0],
                         thrust_force=force[1], reaction_x=reaction[0], reaction_y=reaction[1],
                         chip_height=chip, contact_length=contact, chip_length=extent,
                         curl_gap=free_gap, free_particles=int((~meshed).sum()),
                         newton=step.newton_iterations, retries=step.retries))
        if sim.step_index % frame_every == 0:
            frames.append(snapshot(sim, cells, shift))

    def work_cells(sim):
        """The workpiece's cells (M, 3) over its own particle indices, on every rank."""
        shape = sim.alpha_shape("workpiece")
        return comm.bcast(shape.cells if comm.rank == 0 else None, root=0)

    def snapshot(sim, cells, shift):
        return dict(t=sim.time, travel=-shift[0], x=sim.positions("workpiece"),
                    cells=cells, tool=outline + shift,
                    eps_p=sim.field("workpiece", "eps_p"),
                    von_mises=sim.field("workpiece", "von_mises"))

    wall = run_with_output(sim, travel / args.speed, record, out, args.output_every, comm)

    h = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    cells = work_cells(sim)
    strain_area = plastic_strain_integral(sim.positions("workpiece"),
                                          sim.field("workpiece", "eps_p"), cells)
    steady = h["travel"] >= h["travel"][-1] - travel / 3.0
    merchant = merchant_forces(depth, rake, args.friction, STEEL["yield_stress"])
    force_scale = max(float(np.abs(h["cutting_force"]).max()), 1e-300)
    summary = dict(
        ranks=comm.size, particles=n_work, particles_final=len(sim.positions("workpiece")),
        steps=sim.step_index, wall_s=wall,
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
        newton_median=float(np.median(h["newton"])), newton_max=int(h["newton"].max()),
        retries=int(h["retries"].sum()), eps_p_max=float(sim.field("workpiece", "eps_p").max()),
        # the workpiece's meshed mass int rho dA since the first step (what remeshing
        # added or dropped) and its meshed area then and now (mm^2)
        mass_change=sim.mass_balance("workpiece"),
        area_first=float(sim.history[0].body_area[0]),
        area_final=float(sim.history[-1].body_area[0]),
        history=h)

    write_history_csv(out / "history.csv", sim.history, comm)
    if comm.rank == 0:
        with open(out / "cutting.csv", "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(list(h))
            writer.writerows(np.column_stack(list(h.values())).tolist())
        final = snapshot(sim, cells, np.array([-args.speed * sim.time, 0.0]))
        _plot_forces(out / "forces.png", h, steady, summary)
        _plot_state(out / "eps_p.png", final, "eps_p", height)
        _plot_state(out / "von_mises.png", final, "von_mises", height)
        _animate(out / "cutting.gif", frames, height)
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


def _tool_patch(tool):
    from matplotlib.patches import Polygon
    return Polygon(tool, closed=True, facecolor="0.65", edgecolor="0.2", lw=0.8, zorder=3)


FIELD_LABELS = {"eps_p": ("equivalent plastic strain", "inferno", 1.0),
                "von_mises": ("von Mises stress (MPa)", "viridis", 1.0)}


def _draw(ax, frame, field, vmax=None):
    from matplotlib.tri import Triangulation

    label, cmap, scale = FIELD_LABELS[field]
    x = frame["x"]
    tri = Triangulation(x[:, 0], x[:, 1], frame["cells"])
    shade = ax.tripcolor(tri, frame[field] * scale, shading="gouraud", cmap=cmap, vmin=0.0,
                         vmax=vmax)
    ax.triplot(tri, lw=0.12, color="w", alpha=0.3)
    meshed = np.zeros(len(x), bool)
    meshed[frame["cells"].ravel()] = True
    if (~meshed).any():          # particles cut loose by the alpha shape
        ax.plot(x[~meshed, 0], x[~meshed, 1], ".", color="k", ms=2)
    ax.add_patch(_tool_patch(frame["tool"]))
    return shade, label


def _view(ax, frame, surface):
    edge_x = frame["tool"][:, 0].min()
    ax.set_xlim(edge_x - 0.45, edge_x + 0.3)
    ax.set_ylim(surface - 0.2, surface + 0.4)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")


def _plot_state(path, frame, field, surface):
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(7.0, 5.2), constrained_layout=True)
    shade, label = _draw(ax, frame, field)
    ax.axhline(surface, color="0.5", lw=0.8, ls=":")
    _view(ax, frame, surface)
    fig.colorbar(shade, ax=ax, label=label, shrink=0.8)
    ax.set_title(f"orthogonal cutting, tool travel {frame['travel']:.3f} mm")
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _plot_forces(path, h, steady, summary):
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(6.5, 4.0), constrained_layout=True)
    ax.plot(h["travel"], h["cutting_force"], lw=1.2, label="cutting force $F_c$")
    ax.plot(h["travel"], h["thrust_force"], lw=1.2, label="thrust force $F_t$")
    for key, colour in (("cutting_force", "C0"), ("thrust_force", "C1")):
        ax.hlines(summary[key], h["travel"][steady][0], h["travel"][-1], colors=colour,
                  linestyles="--", lw=1.0)
    ax.set_xlabel("tool travel (mm)")
    ax.set_ylabel("force on the tool (N per mm width)")
    ax.set_title("orthogonal cutting: forces (dashed: steady-state means)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _animate(path, frames, surface):
    """GIF of the equivalent plastic strain (matplotlib + Pillow), tool drawn."""
    if not frames:
        return
    plt = pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter

    vmax = max(float(f["eps_p"].max()) for f in frames) or 1.0
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.12, top=0.92)

    def show(i):
        ax.clear()
        _draw(ax, frames[i], "eps_p", vmax=vmax)
        ax.axhline(surface, color="0.5", lw=0.8, ls=":")
        _view(ax, frames[-1], surface)
        ax.set_xlim(frames[-1]["tool"][:, 0].min() - 0.45, frames[0]["tool"][:, 0].min() + 0.3)
        ax.set_title(f"eps_p (0 to {vmax:.1f}), tool travel {frames[i]['travel']:.3f} mm")
        return []

    FuncAnimation(fig, show, frames=len(frames)).save(path, writer=PillowWriter(fps=8), dpi=72)
    plt.close(fig)


if __name__ == "__main__":
    run_demo(main)
