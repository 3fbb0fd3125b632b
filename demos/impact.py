"""Two elastic disks collide and bounce apart: frictionless penalty contact, remeshed every step.

Two disks (radius 0.5 m, LinearElastic E = 1e6 Pa, nu = 0.3, rho = 1000 kg/m^3, plane
strain) start 1.5 spacings apart with x velocities 1.5 and -0.5 m/s (total momentum
p(0) != 0), no gravity, the default frictionless pfem.Contact() (penalty 100 E), the
anticipating interface mesh and both bodies re-triangulated at every step. They touch at
t = 1.5 h / 2 m/s, stay in contact for about 0.095 s and fly apart. The run reports the
total linear momentum drift max|p(t) - p(0)| / |p(0)|, the largest growth of the total
energy E = K + U + contact over E(0) = K(0), the final relative velocity and gap,
the particles of each disk left inside the other (scene_checks.particles_inside_body on
the last alpha shapes), the peak contact force (N/m) and the wall time. p(0) and K(0) are
computed from the initial alpha shapes (exact for the consistent mass of the first mesh,
which takes its velocities from sim.particles.v).

Time integration: Newmark gamma = 0.6, beta = (gamma + 1/2)^2 / 4 = 0.3025 (--gamma).
The penalty contact mode (a period of a few ms) is resolved by no usable dt; the
trapezoidal rule (gamma = 1/2) does not damp it and the impact rings, the energy grows.
gamma = 0.6 damps it; run --gamma 0.5 to see the ringing.

Staggered disks: the right disk's particle cloud is turned by half its boundary spacing,
so the first touch is particle on segment. A particle facing a convex corner of the other
body projects beyond both faces there and gets no interface element (rule 5 of
docs/method.md, section 4.1), so head-on particles are caught only once they have crossed;
--aligned restores them.

Measured figures, the ringing with gamma = 1/2 and the aligned disks:
docs/demo_notes.md, section "impact".

Outputs in --out: pfem.pvd (ParaView series), history.csv (the core's per-step record),
impact.csv (energies, momentum, contact force, gap, relative velocity per step),
energies.png, closest_approach.png (von Mises at the closest approach) and impact.gif.

Default: spacing h = 0.05 m, dt = 0.5 ms, to t = 0.2 s (400 steps); --quick: h = 0.1 m,
dt = 2 ms (100 steps).

    mpirun -n 2 python demos/impact.py --out results/impact
    python demos/impact.py --quick
    python demos/impact.py --quick --gamma 0.5          # the ringing trapezoidal rule
"""
import csv
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.cli import demo_parser, parse, resume, run_with_output, run_demo
from pfem_dolfinx.output import particle_fields, write_history_csv, pyplot
from pfem_dolfinx.remesh import alpha_shape_triangles
from pfem_dolfinx.remesh.alpha_shape import triangle_areas
from pfem_dolfinx.scene_checks import particles_inside_body

NAMES = ("left", "right")


def _point_segment_distance(points, a, b):
    """(P,) distance of each point to the nearest of the segments a-b (S, 2) each."""
    d = b - a
    t = np.einsum("psd,sd->ps", points[:, None, :] - a[None], d) / np.einsum("sd,sd->s", d, d)
    foot = a[None] + np.clip(t, 0.0, 1.0)[..., None] * d[None]
    return np.linalg.norm(points[:, None, :] - foot, axis=2).min(axis=1)


def body_geometry(x, triangulation, offsets):
    """Rank 0: (gap (m), [particles of left inside right, of right inside left]) from each
    body's last alpha shape (Triangulation, offset) at the current positions x. gap is the
    distance between the two boundary polygons, or minus the deepest penetration of a
    particle into the other body."""
    gap, depth, inside = np.inf, 0.0, [0, 0]
    for a, b in ((0, 1), (1, 0)):
        tri, off = triangulation[a]
        edges = tri.boundary_edges + off
        others = x[offsets[b]:offsets[b + 1]]
        hit = particles_inside_body(x, tri.cells + off, edges, tri.boundary_particles + off,
                                    others)
        inside[b] = int(hit.sum())
        dist = _point_segment_distance(others, x[edges[:, 0]], x[edges[:, 1]])
        if hit.any():
            depth = max(depth, float(dist[hit].max()))
        gap = min(gap, float(dist.min()))
    return (-depth if depth > 0.0 else gap), inside


def make_bodies(spacing, radius, gap, material, aligned=False):
    """The two disks, `gap` apart along x. Unless `aligned`, the right disk's particle
    cloud is turned by half its boundary spacing, so the first touch is particle on
    segment rather than particle on particle (see the module docstring)."""
    centres = [np.array([-(radius + 0.5 * gap), 0.0]), np.array([radius + 0.5 * gap, 0.0])]
    left = pfem.Body.disk(NAMES[0], center=centres[0], radius=radius, spacing=spacing,
                          material=material)
    right = pfem.Body.disk(NAMES[1], center=centres[1], radius=radius, spacing=spacing,
                           material=material)
    if not aligned:
        r = right.points - centres[1]
        on_circle = int(np.sum(np.linalg.norm(r, axis=1) > radius * (1.0 - 1e-9)))
        turn = np.pi / on_circle
        rotation = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
        right = pfem.Body.from_points(NAMES[1], r @ rotation.T + centres[1], material,
                                      spacing=spacing)
    return [left, right]


def main(argv=None):
    parser = demo_parser(__doc__.splitlines()[0], out="results/impact")
    parser.add_argument("--spacing", type=float, default=0.05, help="particle spacing (m)")
    parser.add_argument("--dt", type=float, default=None,
                        help="time step (s); default 5e-4, --quick 2e-3")
    parser.add_argument("--t-end", type=float, default=0.2, help="end time (s)")
    parser.add_argument("--speed", type=float, nargs=2, default=(1.5, -0.5),
                        metavar=("VL", "VR"), help="initial x velocities of the disks (m/s)")
    parser.add_argument("--E", type=float, default=1e6, help="Young's modulus (Pa)")
    parser.add_argument("--gamma", type=float, default=0.6,
                        help="Newmark gamma, beta = (gamma + 1/2)^2 / 4 (0.5: trapezoidal)")
    parser.add_argument("--penalty-factor", type=float, default=100.0,
                        help="contact penalty / E (pfem.Contact's default: 100)")
    parser.add_argument("--aligned", action="store_true",
                        help="do not turn the right disk: the two particles on the x axis "
                             "meet head-on")
    args = parse(parser, argv, checks=[
        (lambda a: 0 < a.spacing <= 0.25, "--spacing must be in (0, 0.25] m"),
        (lambda a: a.dt is None or a.dt > 0, "--dt must be > 0"),
        (lambda a: a.t_end > 0, "--t-end must be > 0"),
        (lambda a: a.speed[0] > a.speed[1], "--speed: the disks must approach (VL > VR)"),
        (lambda a: a.speed[0] + a.speed[1] != 0,
         "--speed: VL + VR must not be 0 (the momentum drift is relative to |p(0)|)"),
        (lambda a: a.E > 0, "--E must be > 0"),
        (lambda a: 0.5 <= a.gamma <= 1.0, "--gamma must be in [0.5, 1]"),
        (lambda a: a.penalty_factor > 0, "--penalty-factor must be > 0"),
        (lambda a: a.output_every >= 0, "--output-every must be >= 0")])
    spacing = 0.1 if args.quick else args.spacing
    dt = args.dt or (2e-3 if args.quick else 5e-4)
    t_end = args.t_end
    comm = MPI.COMM_WORLD
    out = Path(args.out)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)

    radius, rho = 0.5, 1000.0
    material = pfem.LinearElastic(E=args.E, nu=0.3, rho=rho)
    bodies = make_bodies(spacing, radius, 1.5 * spacing, material, aligned=args.aligned)
    scene = pfem.Scene(bodies, gravity=(0.0, 0.0),
                       contact=pfem.Contact(penalty_factor=args.penalty_factor))
    gamma = args.gamma
    sim = pfem.Simulation(scene, dt=dt, gamma=gamma, beta=(gamma + 0.5) ** 2 / 4,
                          progress=not args.quiet, checkpoint_every=args.checkpoint_every,
                          checkpoint_dir=out)
    # Initial velocities: the first step's mesh takes its v_n from sim.particles.v.
    for i, v in enumerate(args.speed):
        sim.particles.v[sim.particles.body_slice(i)] = (v, 0.0)
    if args.restart:        # histories below then cover the resumed part of the run
        resume(sim, args.restart, t_end)
    # p(0), E(0): exact for the consistent mass on the first mesh (same alpha shapes).
    areas = [float(np.sum(triangle_areas(b.points, alpha_shape_triangles(
        b.points, np.full(len(b.points), spacing), sim.alpha).cells))) for b in bodies]
    p0 = np.array([sum(rho * a * v for a, v in zip(areas, args.speed)), 0.0])
    K0 = sum(0.5 * rho * a * v * v for a, v in zip(areas, args.speed))

    frame_every = max(1, int(round(t_end / dt / (20 if args.quick else 50))))
    rows, frames, closest = [], [], {"distance": np.inf}

    def snapshot(sim):
        return dict(t=sim.time, x=sim.particles.x.copy(),
                    von_mises=particle_fields(sim.particles.stress)["von_mises"],
                    cells=sim.current_cells() if comm.rank == 0 else None)

    def record(sim, rec):
        gap, inside = sim.on_rank0(lambda: body_geometry(
            sim.particles.x, [(sim.alpha_shape(n), sim.particles.offsets[i])
                              for i, n in enumerate(NAMES)], sim.particles.offsets))
        centres = [sim.positions(n).mean(axis=0) for n in NAMES]
        velocity = [sim.velocities(n).mean(axis=0) for n in NAMES]
        force = sim.contact_force("left", "right")
        reaction = sim.contact_force("right", "left")
        rows.append(dict(t=rec.t, kinetic=rec.kinetic_energy, strain=rec.strain_energy,
                         contact=rec.contact_energy, total=rec.total_energy,
                         px=rec.momentum[0], py=rec.momentum[1], fx=force[0], fy=force[1],
                         action_reaction=float(np.linalg.norm(force + reaction)),
                         gap=gap, left_inside_right=inside[0], right_inside_left=inside[1],
                         distance=centres[1][0] - centres[0][0],
                         relative_velocity=velocity[1][0] - velocity[0][0],
                         newton=rec.newton_iterations, retries=rec.retries))
        if rows[-1]["distance"] < closest["distance"]:
            closest.update(distance=rows[-1]["distance"], **snapshot(sim))
        if sim.step_index % frame_every == 0:
            frames.append(snapshot(sim))

    wall = run_with_output(sim, t_end, record, out, args.output_every, comm)

    h = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    momentum_drift = float(np.max(np.linalg.norm(np.column_stack([h["px"], h["py"]]) - p0,
                                                 axis=1)) / np.linalg.norm(p0))
    force = np.hypot(h["fx"], h["fy"])
    peak = int(np.argmax(force))
    touching = np.flatnonzero(force > 0)
    result = dict(
        momentum_drift=momentum_drift,
        energy_growth=float(np.max(h["total"] - K0) / K0),
        energy_final=float(h["total"][-1] / K0 - 1.0),
        initial_kinetic_error=float(abs(sim.history[0].kinetic_energy - K0) / K0),
        separated=bool(h["relative_velocity"][-1] > 0 and h["gap"][-1] > 0),
        final_relative_velocity=float(h["relative_velocity"][-1]),
        restitution=float(h["relative_velocity"][-1] / (args.speed[0] - args.speed[1])),
        final_gap=float(h["gap"][-1]),
        inside=(int(h["left_inside_right"][-1]), int(h["right_inside_left"][-1])),
        peak_force=float(force[peak]), peak_force_time=float(h["t"][peak]),
        contact_interval=(float(h["t"][touching[0]]), float(h["t"][touching[-1]]))
        if len(touching) else (np.nan, np.nan),
        action_reaction=float(h["action_reaction"].max() / max(force.max(), 1e-300)),
        closest_time=float(closest["t"]), min_gap=float(h["gap"].min()),
        retries=int(h["retries"].sum()), steps=sim.step_index, wall=wall, ranks=comm.size,
        history=h, p0=p0, K0=K0)

    write_history_csv(out / "history.csv", sim.history, comm)
    if comm.rank == 0:
        with open(out / "impact.csv", "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(list(h))
            writer.writerows(np.column_stack(list(h.values())).tolist())
        _plot_energies(out / "energies.png", h, K0, gamma)
        _plot_snapshot(out / "closest_approach.png", closest,
                       f"closest approach, t = {closest['t']:.4f} s")
        _animate(out / "impact.gif", frames)
        r = result
        print(f"impact: spacing {spacing} m, dt {dt} s, Newmark gamma {gamma}; contact "
              f"{r['contact_interval'][0]:.4f}-{r['contact_interval'][1]:.4f} s\n"
              f"  momentum drift max|p - p0|/|p0| = {r['momentum_drift']:.2e}\n"
              f"  energy growth max(E - E0)/E0 = {r['energy_growth']:+.2e} "
              f"(final {r['energy_final']:+.2e}; E = K + U + contact)\n"
              f"  separated: {r['separated']} (relative velocity "
              f"{r['final_relative_velocity']:+.4f} m/s, restitution {r['restitution']:.3f}, "
              f"gap {r['final_gap']:.4f} m)\n"
              f"  particles inside the other disk at the end: left in right {r['inside'][0]}, "
              f"right in left {r['inside'][1]}\n"
              f"  peak contact force {r['peak_force']:.4g} N/m at t = {r['peak_force_time']:.4f} s "
              f"(closest approach t = {r['closest_time']:.4f} s)\n"
              f"  {sim.step_index} steps ({r['retries']} dt halvings) in {wall:.1f} s on "
              f"{comm.size} rank(s); results in {out}/")
    return result


def _plot_energies(path, h, K0, gamma):
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    for key, label in (("kinetic", "kinetic K"), ("strain", "strain U"),
                       ("contact", "contact (penalty)"), ("total", "total K + U + contact")):
        ax.plot(h["t"], h[key], label=label, lw=2.0 if key == "total" else 1.2)
    ax.axhline(K0, color="k", lw=0.6, ls=":", label="initial")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("energy (J/m)")
    ax.set_title(f"two disks colliding, Newmark gamma = {gamma}")
    ax.legend()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def _draw(ax, frame, vmax=None):
    from matplotlib.tri import Triangulation

    x = frame["x"]
    tri = Triangulation(x[:, 0], x[:, 1], frame["cells"])
    shade = ax.tripcolor(tri, frame["von_mises"] / 1e3, shading="gouraud", cmap="viridis",
                         vmin=0.0, vmax=vmax)
    ax.triplot(tri, lw=0.15, color="k", alpha=0.4)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return shade


def _plot_snapshot(path, frame, title):
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(8, 4), constrained_layout=True)
    fig.colorbar(_draw(ax, frame), ax=ax, label="von Mises stress (kPa)")
    ax.set_title(title)
    fig.savefig(path, dpi=150)
    plt.close(fig)


def _animate(path, frames):
    """GIF of the von Mises stress, one frame per stored snapshot (matplotlib + Pillow)."""
    if not frames:
        return
    plt = pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.tri import Triangulation

    vmax = max(float(f["von_mises"].max()) for f in frames) / 1e3 or 1.0
    xs = np.concatenate([f["x"] for f in frames])
    fig, ax = plt.subplots(figsize=(7, 3.5))
    fig.subplots_adjust(left=0.09, right=0.97, bottom=0.14, top=0.9)
    ax.set_xlim(xs[:, 0].min() - 0.05, xs[:, 0].max() + 0.05)
    ax.set_ylim(xs[:, 1].min() - 0.05, xs[:, 1].max() + 0.05)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    artists = []

    def show(i):
        for artist in artists:
            artist.remove()
        x = frames[i]["x"]
        tri = Triangulation(x[:, 0], x[:, 1], frames[i]["cells"])
        artists[:] = [ax.tripcolor(tri, frames[i]["von_mises"] / 1e3, shading="gouraud",
                                   cmap="viridis", vmin=0.0, vmax=vmax)]
        ax.set_title(f"von Mises stress (0 to {vmax:.0f} kPa), t = {frames[i]['t']:.3f} s")
        return artists

    FuncAnimation(fig, show, frames=len(frames)).save(path, writer=PillowWriter(fps=8), dpi=72)
    plt.close(fig)


if __name__ == "__main__":
    run_demo(main)
