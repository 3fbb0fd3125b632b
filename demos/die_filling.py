"""Powder die filling: a Drucker-Prager powder carried by a shoe over a die cavity falls in.

Modelled, in plane strain with gravity 9.81 m/s^2, three bodies remeshed every step:

* die: rigid and fixed (pfem.Rigid()), a thin-walled U: a plate at y = 0 with a 20 x 20
  mm cavity at x in [0, 20 mm], its edges rounded (radius 2 spacings; --far-edge chamfer
  cuts the far one at 45 deg);
* shoe: rigid, two walls sliding on the plate (a box open at the bottom), 40 mm apart
  inside; it rests 20 ms, speeds up to --shoe-speed = 0.1 m/s over 20 ms and slides (+x)
  over the cavity until its trailing wall has cleared it, then stops;
* powder: a bed 40 mm wide and 30 mm tall inside the shoe,
  pfem.DruckerPrager(E = 1 MPa, nu = 0.3, rho = 1500 kg/m^3, cohesion 100 Pa, friction
  angle 30 deg, dilatancy 0), Coulomb friction 0.3 with die and shoe.

As the open bottom passes over the cavity the bed's nose breaks off into it (the bed
over the mouth cracks once rho g L^2 / H exceeds its tensile strength c cot(phi) =
173 Pa), the rest follows, and the trailing wall strikes off the surplus.

Key number: the fill ratio, powder area inside the cavity / cavity area, from the powder's
triangles clipped exactly to the cavity. A full cavity reads 1 - h^2 / (W D) at most (the
die's alpha shape keeps a triangle across each bottom corner). Also checked per step: no
powder particle deeper than h / 2 inside the die or the shoe (through a wall), and the
bed carried with the shoe until it reaches the cavity.

    mpirun -n 2 python demos/die_filling.py    # h = 3 mm, dt = 2 ms, to the shoe's stop + 50 ms
    python demos/die_filling.py --quick        # the filling, to t = 0.32 s (the test suite)

Outputs in --out: pfem.pvd, history.csv, die_filling.csv (per step: fill ratio, shoe and
bed position, penetrations, energies, Newton iterations), fill_ratio.png and
snapshots.png (the powder coloured by its speed). Measured runs: docs/demo_notes.md,
section "die_filling".
"""
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.cli import demo_parser, parse, run_with_output, run_demo
from pfem_dolfinx.postprocess import (area_fraction_inside, columns, depth_inside,
                                      plot_frames, plot_lines, step_statistics,
                                      write_columns_csv)

MM = 1e-3
W = D = 20 * MM                         # the cavity's width and depth (m)
NAMES = ("die", "shoe", "powder")
DWELL, RAMP = 0.02, 0.02                # the shoe's rest and start-up (s)
SHOE_WIDTH, FILL_HEIGHT = 40 * MM, 30 * MM          # inside the shoe, the powder bed (m)


def rounded_corner(corner, start, end, radius, segments):
    """Vertices of a round of `radius` replacing the convex corner between an edge
    arriving along `start` and one leaving along `end` (unit vectors at right angles)."""
    corner, a, b = (np.asarray(v, float) for v in (corner, start, end))
    angles = np.linspace(0.0, 0.5 * np.pi, segments + 1)[:, None]
    return corner - radius * a + radius * b + radius * (-np.cos(angles) * b + np.sin(angles) * a)


def die_outline(wall, left, right, radius, far_segments):
    """Counter-clockwise vertices (m) of the die: a plate at y = 0 from -left to W + right,
    the cavity [0, W] x [-D, 0], walls `wall` thick; the near edge rounded in 4 chords,
    the far one in `far_segments` (1: a 45 deg chamfer)."""
    near = rounded_corner((0, 0), (1, 0), (0, -1), radius, 4)
    far = rounded_corner((W, 0), (0, 1), (1, 0), radius, far_segments)
    top = [(-left, 0.0), *near, (0.0, -D), (W, -D), *far, (W + right, 0.0)]
    bottom = [(W + right, -wall), (W + wall, -wall), (W + wall, -D - wall), (-wall, -D - wall),
              (-wall, -wall), (-left, -wall)]
    return np.array((top + bottom)[::-1])


def make_scene(args, h):
    """Die, shoe and powder; returns the scene and the times (s) at which the shoe's front
    wall reaches the cavity's near and far edge and its back wall leaves it, and its stop."""
    wall = max(2.0 * h, 4 * MM)
    front = -3.0 * h                        # the front wall's inner face at the start
    back = front - SHOE_WIDTH
    travel = W + h - (back - wall)          # until the back wall has cleared the cavity
    die = pfem.Body.polygon("die", die_outline(wall, wall - back + 2 * wall,
                                               travel + 2 * wall + 10 * MM, 2 * h,
                                               1 if args.far_edge == "chamfer" else 4),
                            h, pfem.Rigid())
    walls = [pfem.Body.rectangle("w", (x, 0.0), (wall, FILL_HEIGHT + 10 * MM), h,
                                 pfem.Rigid()).points for x in (back - wall, back + SHOE_WIDTH)]
    shoe = pfem.Body.from_points("shoe", np.concatenate(walls), pfem.Rigid(), spacing=h)
    speed = args.shoe_speed
    stop = DWELL + 0.5 * RAMP + travel / speed
    shoe.prescribe(velocity=lambda t: (0.0 if t >= stop else
                                       speed * float(np.clip((t - DWELL) / RAMP, 0, 1)), 0.0))
    material = pfem.DruckerPrager(E=1e6, nu=0.3, rho=1500.0, cohesion=args.cohesion,
                                  friction_angle=args.friction_angle)
    powder = pfem.Body.rectangle("powder", (back + 0.25 * h, 0.0),
                                 (SHOE_WIDTH - 0.5 * h, FILL_HEIGHT), h, material)
    scene = pfem.Scene([die, shoe, powder], gravity=(0.0, -9.81),
                       contact=pfem.Contact(friction=args.wall_friction))
    reach = lambda x0, x: DWELL + 0.5 * RAMP + (x - x0) / speed      # noqa: E731
    return scene, dict(t_front_in=reach(front, 0.0), t_front_out=reach(front, W),
                       t_back_out=reach(back, W), stop=stop)


def measure(sim):
    """Rank 0: fill ratio, the powder's mean x (m), free powder particles, and the deepest
    powder particle inside the die and inside the shoe (m)."""
    x = sim.positions("powder")
    shape = sim.alpha_shape("powder")
    depth = {n: depth_inside(x, sim.positions(n), sim.alpha_shape(n)) for n in ("die", "shoe")}
    return dict(fill=area_fraction_inside(x, shape.cells, (0.0, -D), (W, 0.0)),
                powder_x=float(x[:, 0].mean()),
                free=len(shape.isolated), die_depth=float(depth["die"].max()),
                shoe_depth=float(depth["shoe"].max()))


def main(argv=None):
    parser = demo_parser(__doc__.splitlines()[0], out="results/die_filling")
    parser.add_argument("--spacing", type=float, default=3 * MM, help="particle spacing (m)")
    parser.add_argument("--dt", type=float, default=2e-3, help="time step (s)")
    parser.add_argument("--t-end", type=float, default=None,
                        help="end time (s); default the shoe's stop + 0.05 s, --quick 0.32 s "
                             "(the front wall at the cavity's far edge)")
    parser.add_argument("--shoe-speed", type=float, default=0.1, help="shoe speed (m/s)")
    parser.add_argument("--far-edge", choices=("round", "chamfer"), default="round",
                        help="the cavity's far edge: a round (4 chords) or a 45 deg chamfer")
    parser.add_argument("--cohesion", type=float, default=100.0, help="powder cohesion (Pa)")
    parser.add_argument("--friction-angle", type=float, default=30.0,
                        help="powder internal friction angle (degrees)")
    parser.add_argument("--wall-friction", type=float, default=0.3,
                        help="Coulomb friction coefficient powder-die and powder-shoe")
    args = parse(parser, argv, checks=[
        (lambda a: 0 < a.spacing <= 4 * MM, "--spacing must be in (0, 4e-3] m"),
        (lambda a: a.dt > 0, "--dt must be > 0"),
        (lambda a: a.t_end is None or a.t_end > 0, "--t-end must be > 0"),
        (lambda a: a.shoe_speed > 0, "--shoe-speed must be > 0"),
        (lambda a: a.cohesion >= 0, "--cohesion must be >= 0"),
        (lambda a: 0 <= a.friction_angle < 90, "--friction-angle must be in [0, 90) degrees"),
        (lambda a: a.wall_friction >= 0, "--wall-friction must be >= 0")])
    h = args.spacing
    comm = MPI.COMM_WORLD
    out = Path(args.out)

    scene, times = make_scene(args, h)
    t_end = args.t_end or (times["t_front_out"] if args.quick else times["stop"] + 0.05)
    sim = pfem.Simulation(scene, dt=args.dt, progress=not args.quiet,
                          checkpoint_every=args.checkpoint_every, checkpoint_dir=out)
    shoe0 = sim.positions("shoe")[:, 0].mean()
    snapshot_times = list(np.linspace(0.0, t_end, 6))
    rows, frames = [], []

    def record(sim, rec):
        m = sim.on_rank0(lambda: measure(sim))
        rows.append(dict(t=rec.t, dt=rec.dt, **m,
                         shoe_x=sim.positions("shoe")[:, 0].mean() - shoe0,
                         kinetic=rec.kinetic_energy, strain=rec.strain_energy,
                         contact=rec.contact_energy, external_work=rec.external_work,
                         contact_penetration=rec.contact_penetration,
                         augmentations=rec.contact_augmentations,
                         newton=rec.newton_iterations, retries=rec.retries))
        if snapshot_times and rec.t >= snapshot_times[0] - 1e-9:
            while snapshot_times and rec.t >= snapshot_times[0] - 1e-9:
                snapshot_times.pop(0)
            frames.append(sim.on_rank0(lambda: dict(    # in mm, the powder's speed in mm/s
                title=f"t = {rec.t:.3f} s, fill ratio {m['fill']:.3f}",
                x=sim.positions("powder") / MM, cells=sim.alpha_shape("powder").cells,
                values=np.linalg.norm(sim.velocities("powder"), axis=1) / MM,
                rigid=[(sim.positions(n) / MM, sim.alpha_shape(n).cells) for n in NAMES[:2]],
                xlim=(-60, 75), ylim=(-25, 45))))

    try:
        wall = run_with_output(sim, t_end, record, out, args.output_every, comm, args.restart)
    finally:        # a run that stops keeps its measured history
        if rows:
            write_columns_csv(out / "die_filling.csv", columns(rows), comm)

    hist = columns(rows)
    fill = hist["fill"]
    r = dict(fill_final=float(fill[-1]), fill_max=float(fill.max()),
             # the largest fall of the fill ratio below its running maximum
             fill_max_drop=float(np.max(np.maximum.accumulate(fill) - fill)),
             fill_at_strike_off=float(np.interp(times["t_back_out"], hist["t"], fill)),
             die_depth_max=float(hist["die_depth"].max()),
             shoe_depth_max=float(hist["shoe_depth"].max()), free_max=int(hist["free"].max()),
             **step_statistics(hist), steps=len(rows), wall=wall, spacing=h,
             t_end=t_end, history=hist, **times)

    pfem.write_history_csv(out / "history.csv", sim.history, comm)
    if comm.rank == 0:
        plot_lines(out / "fill_ratio.png", hist["t"], {
            "powder area in the cavity / cavity area": hist["fill"]}, "t (s)", "fill ratio",
            "die filling", ylim=(0.0, 1.05),
            span=(DWELL, min(times["stop"], hist["t"][-1]), "shoe moving"))
        plot_frames(out / "snapshots.png", frames, "powder speed (mm/s)", cmap="viridis",
                    columns=2, panel_size=(5.0, 3.0), xlabel="x (mm)", ylabel="y (mm)")
        print(f"die filling: h {h * 1e3:g} mm, dt {args.dt:g} s, shoe {args.shoe_speed:g} m/s "
              f"until t = {times['stop']:.3f} s, run to {t_end:.3f} s\n"
              f"  fill ratio {r['fill_final']:.3f} at the end (max {r['fill_max']:.3f}, "
              f"{r['fill_at_strike_off']:.3f} when the back wall leaves the cavity, largest "
              f"drop {r['fill_max_drop']:.4f})\n"
              f"  deepest powder particle inside the die {r['die_depth_max'] * 1e3:.3f} mm, "
              f"inside the shoe {r['shoe_depth_max'] * 1e3:.3f} mm; free particles at most "
              f"{r['free_max']}\n"
              f"  Newton median {r['newton_median']:.0f} (max {r['newton_max']}), "
              f"{r['retries']} dt halvings, {r['steps']} steps in {wall:.1f} s on "
              f"{comm.size} rank(s); results in {out}/")
    return r


if __name__ == "__main__":
    run_demo(main)
