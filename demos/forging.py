"""Upsetting (open-die forging) of a billet between two rigid platens with Coulomb friction.

A steel billet, 1.0 mm wide and 1.5 mm high (plane strain, per mm of depth), is squeezed
to half its height between two flat pfem.Rigid() platens 3 mm wide: the bottom one stays
put, the top one moves down at v = 1 mm/s (body.prescribe). Billet and platens touch
with Coulomb friction mu = 0.2 (--friction; scene.contact_between). The particles on the
symmetry axis x = 0 are fixed in x (what symmetry imposes; it removes the horizontal
translation and the rotation); vertically the billet is held by the two contacts alone.
The platens' particles lie on the billet's grid.

Material: J2 plasticity with linear isotropic hardening in the mm / MPa / tonne / s
system: E = 210 GPa, nu = 0.3, sigma_y = 250 MPa + H eps_p, H = 400 MPa,
rho = 7.85e-9 t/mm^3. Forces are in N per mm of depth. Quasi-static (quasi_static=True):
an elastic wave crosses the billet in 0.25 us, 1e6 times faster than the platen moves a
spacing; 100 steps to 50 % reduction.

Platen force F = -sim.contact_force("billet", "top")[1] (the bottom platen's is equal
and opposite), against the slab method for plane-strain upsetting with sliding Coulomb
friction. A slab dx of the billet (height h, x from the axis) balances the friction of
both platens: h dp/dx = -2 mu p, from p = 2k at the free edge x = w/2, so
p = 2k exp(mu (w - 2|x|) / h) ~ 2k (1 + mu (w - 2|x|) / h), whose mean over the face is
    p_mean = 2k (1 + mu w / (2 h)),     F = p_mean w,
w the full contact width (the extent of the billet particles within 0.1 spacing of the
top platen), h the current height (the platens' distance), k = sigma_y(eps) / sqrt 3 at
the homogeneous plane-strain strain eps = (2 / sqrt 3) ln(h0 / h). With mu = 0 the
upsetting is homogeneous and F = 2 k w exactly (to the elastic strain).

Outputs in --out: pfem.pvd (displacement, velocity, von Mises, pressure, eps_p, stress),
eps_p.png (deformed billet coloured by equivalent plastic strain), force.png (platen
force against the reduction, with the slab estimate), forging.gif, history.csv (per step:
energies, Newton iterations, stage times), forging.csv (per step: reduction, platen
forces, billet area, row widths, contact width, penetration, energies, Newton iterations,
slab estimate). Measured figures: docs/demo_notes.md, section "forging".

Default: spacing 0.05 mm, 50 % reduction in 100 steps; --quick: spacing 0.1 mm, 10 % in
20 steps.

    mpirun -n 2 python demos/forging.py --out results/forging
    python demos/forging.py --quick          # 10 % reduction, coarse (the test suite)
    python demos/forging.py --friction 0     # homogeneous upsetting
"""
import csv
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.cli import demo_parser, parse, resume, run_with_output, run_demo
from pfem_dolfinx.output import write_history_csv, pyplot

WIDTH, HEIGHT, VELOCITY = 1.0, 1.5, 1.0                 # mm, mm, mm/s
PLATEN_WIDTH = 3.0                                      # mm: > the final contact width
STEEL = dict(E=210e3, nu=0.3, rho=7.85e-9, yield_stress=250.0, hardening=400.0)


def make_bodies(spacing, platen_rows=3):
    """[billet, bottom platen, top platen]. The billet is held in x on its symmetry axis
    x = 0 only; vertically by the platens' contact alone. The rigid platens,
    PLATEN_WIDTH wide (wider than the final contact face) and `platen_rows` particle
    rows thick, touch the billet's faces on the billet's own grid (a billet particle
    that has just slid past a platen particle of a shifted grid can miss its interface
    element: docs/demo_notes.md, "forging"). The top one moves down at VELOCITY; the
    bottom one stays put."""
    billet = pfem.Body.rectangle("billet", corner=(-0.5 * WIDTH, 0.0), size=(WIDTH, HEIGHT),
                                 spacing=spacing, material=pfem.J2Plastic(**STEEL))
    billet.fix(lambda x: np.abs(x[:, 0]) < 1e-9 * WIDTH, components=(0,))
    half = np.ceil(0.5 * PLATEN_WIDTH / spacing) * spacing
    size = (2.0 * half, (platen_rows - 1) * spacing)
    bottom = pfem.Body.rectangle("bottom", corner=(-half, -size[1]), size=size,
                                 spacing=spacing, material=pfem.Rigid())
    top = pfem.Body.rectangle("top", corner=(-half, HEIGHT), size=size, spacing=spacing,
                              material=pfem.Rigid())
    top.prescribe(velocity=lambda t: (0.0, -VELOCITY))
    return [billet, bottom, top]


def material_rows(x0, y_middle):
    """Masks of the billet's particles on its initial top row and on its row at
    y_middle (mm), from their initial positions x0 (N, 2) (mm; interpolated for the
    particles the library inserts)."""
    tol = 1e-9 * HEIGHT
    return x0[:, 1] > HEIGHT - tol, np.abs(x0[:, 1] - y_middle) < tol


def penetration(sim):
    """Deepest penetration (mm) of the active interface elements (billet-platen: the
    only contact pairs, rigid bodies do not touch each other)."""
    state = sim.contact_state()
    if len(state["gap"]) == 0 or not state["active"].any():
        return 0.0
    return float(max(0.0, -state["gap"][state["active"]].min()))


def plot_eps_p(path, frame, title):
    """Deformed billet coloured by equivalent plastic strain, with the platen faces."""
    plt = pyplot()

    x = frame["x"]
    aspect = np.ptp(x[:, 1]) / np.ptp(x[:, 0])
    fig, ax = plt.subplots(figsize=(7.5, max(3.0, min(7.5, 6.0 * aspect + 0.6))),
                           constrained_layout=True)
    shade = _draw(ax, frame, vmax=max(frame["eps_p"].max(), 1e-3))
    fig.colorbar(shade, ax=ax, label="equivalent plastic strain")
    ax.set_title(title)
    fig.savefig(path, dpi=150)
    plt.close(fig)


def _draw(ax, frame, vmax):
    from matplotlib.tri import Triangulation
    x = frame["x"]
    tri = Triangulation(x[:, 0], x[:, 1], frame["cells"])
    shade = ax.tripcolor(tri, frame["eps_p"], shading="gouraud", cmap="inferno", vmin=0.0,
                         vmax=vmax)
    ax.triplot(tri, lw=0.15, color="w", alpha=0.35)
    for y0, y1 in frame["platens"]:                       # the rigid platens
        ax.axhspan(y0, y1, color="0.6", alpha=0.8, lw=0)
    ax.set_aspect("equal")
    ax.set_xlim(-0.5 * PLATEN_WIDTH, 0.5 * PLATEN_WIDTH)
    ax.set_ylim(frame["platens"][0][0], frame["platens"][1][1])
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    return shade


def animate(path, frames):
    """GIF of the upsetting, coloured by equivalent plastic strain (matplotlib + Pillow)."""
    if not frames:
        return
    plt = pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter

    vmax = max(max(float(f["eps_p"].max()) for f in frames), 1e-3)
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.13, top=0.9)

    def show(i):
        ax.clear()
        _draw(ax, frames[i], vmax)
        ax.set_title(f"eps_p (0 to {vmax:.2f}), {100 * frames[i]['reduction']:.0f} % reduction")
        return []

    FuncAnimation(fig, show, frames=len(frames)).save(path, writer=PillowWriter(fps=8), dpi=72)
    plt.close(fig)


def plot_force(path, h, slab):
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(6.0, 4.0), constrained_layout=True)
    ax.plot(100 * h["reduction"], h["force"], "-", lw=1.5, label="PFEM, top platen")
    ax.plot(100 * h["reduction"], slab, "--", lw=1.2, label="slab method")
    ax.set_xlabel("height reduction (%)")
    ax.set_ylabel("platen force (N per mm depth)")
    ax.set_title("upsetting between rigid platens, Coulomb friction")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=150)
    plt.close(fig)


def slab_force(reduction, face_width, friction):
    """Slab-method estimate of the platen force (N/mm) for plane-strain upsetting with
    sliding Coulomb friction (module docstring): F = 2 k w (1 + mu w / (2 h)),
    k = sigma_y(eps) / sqrt(3) at the homogeneous plane-strain equivalent strain
    eps = (2 / sqrt 3) ln(h0 / h), h the current height and w the full contact width
    (mm)."""
    height = HEIGHT * (1.0 - reduction)
    strain = 2.0 / np.sqrt(3.0) * np.log(HEIGHT / height)
    k = (STEEL["yield_stress"] + STEEL["hardening"] * strain) / np.sqrt(3.0)
    return 2.0 * k * face_width * (1.0 + friction * face_width / (2.0 * height))


def main(argv=None):
    parser = demo_parser(__doc__.splitlines()[0], out="results/forging")
    parser.add_argument("--spacing", type=float, default=0.05, help="particle spacing (mm)")
    parser.add_argument("--steps", type=int, default=100, help="steps to the final reduction")
    parser.add_argument("--reduction", type=float, default=0.5,
                        help="final height reduction (fraction of 1.5 mm)")
    parser.add_argument("--friction", type=float, default=0.2,
                        help="Coulomb coefficient billet-platens")
    args = parse(parser, argv, checks=[
        (lambda a: 0 < a.spacing <= 0.25, "--spacing must be in (0, 0.25] mm"),
        (lambda a: a.steps >= 1, "--steps must be >= 1"),
        (lambda a: 0 < a.reduction <= 0.6, "--reduction must be in (0, 0.6]"),
        (lambda a: a.friction >= 0, "--friction must be >= 0"),
        (lambda a: a.output_every >= 0, "--output-every must be >= 0")])
    if args.quick:
        args.spacing, args.reduction, args.steps = 0.1, 0.1, 20
    comm = MPI.COMM_WORLD
    out = Path(args.out)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)

    bodies = make_bodies(args.spacing)
    n = len(bodies[0].points)
    rows_y = np.unique(bodies[0].points[:, 1])
    y_middle = rows_y[np.argmin(np.abs(rows_y - 0.5 * HEIGHT))]
    thickness = np.ptp(bodies[1].points[:, 1])
    scene = pfem.Scene(bodies)
    for platen in ("bottom", "top"):
        scene.contact_between("billet", platen, friction=args.friction)
    t_end = args.reduction * HEIGHT / VELOCITY
    sim = pfem.Simulation(scene, dt=t_end / args.steps, quasi_static=True,
                          progress=not args.quiet, checkpoint_every=args.checkpoint_every,
                          checkpoint_dir=out)
    if args.restart:        # histories below then cover the resumed part of the run
        resume(sim, args.restart, t_end)
    frame_every = max(1, args.steps // (10 if args.quick else 50))
    rows, frames = [], []

    def snapshot(sim):
        top_face = HEIGHT - VELOCITY * sim.time
        shape = sim.alpha_shape("billet")              # rank 0; None on the others
        return dict(x=sim.positions("billet"), eps_p=sim.field("billet", "eps_p"),
                    cells=shape.cells if shape is not None else None,
                    reduction=VELOCITY * sim.time / HEIGHT,
                    platens=[(-thickness, 0.0), (top_face, top_face + thickness)])

    def record(sim, step):
        x = sim.positions("billet")
        top_row, middle_row = material_rows(sim.initial_positions("billet"), y_middle)
        top_force = sim.contact_force("billet", "top")
        bottom_force = sim.contact_force("billet", "bottom")
        rows.append(dict(
            t=sim.time, reduction=VELOCITY * sim.time / HEIGHT, force=-top_force[1],
            bottom_force=bottom_force[1], top_shear=top_force[0],
            support_reaction=sim.reaction("top")[1], area=sim.mesh_area("billet"),
            top_row_width=float(np.ptp(x[top_row, 0])),
            middle_width=float(np.ptp(x[middle_row, 0])),
            face_width=_face_width(x, HEIGHT - VELOCITY * sim.time, args.spacing),
            penetration=penetration(sim), strain_energy=step.strain_energy,
            contact_energy=step.contact_energy, external_work=step.external_work,
            newton=step.newton_iterations, augmentations=step.contact_augmentations,
            retries=step.retries))
        if sim.step_index % frame_every == 0:
            frames.append(snapshot(sim))

    wall = run_with_output(sim, t_end, record, out, args.output_every, comm)

    h = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    slab = slab_force(h["reduction"], h["face_width"], args.friction)
    pressure = sim.field("billet", "pressure")
    material = pfem.J2Plastic(**STEEL)
    bulk = material.E / (3.0 * (1.0 - 2.0 * material.nu))
    eps_p = sim.field("billet", "eps_p")
    summary = dict(
        ranks=comm.size, particles=n, particles_final=len(sim.positions("billet")),
        steps=sim.step_index, wall_s=wall,
        friction=args.friction, reduction=float(h["reduction"][-1]),
        final_force=float(h["force"][-1]),
        force_balance=float(np.max(np.abs(h["force"] - h["bottom_force"]) / h["force"])),
        area_change_percent=100.0 * (h["area"][-1] / (WIDTH * HEIGHT) - 1.0),
        area_change_max_percent=100.0 * float(np.abs(h["area"] / (WIDTH * HEIGHT) - 1.0).max()),
        elastic_area_change_percent=-100.0 * float(np.mean(pressure)) / bulk,
        newton_median=float(np.median(h["newton"])), newton_max=int(h["newton"].max()),
        # a step's Newton solves: the first and one after each Uzawa update of the
        # contact multipliers (each attempt's, a dt cut's included, are in "newton")
        newton_per_solve_median=float(np.median(h["newton"] / (1 + h["augmentations"]))),
        augmentations_median=float(np.median(h["augmentations"])),
        retries=int(h["retries"].sum()), eps_p_max=float(eps_p.max()),
        eps_p_min=float(eps_p.min()),
        penetration_percent=100.0 * float(h["penetration"].max()) / args.spacing,
        middle_width=float(h["middle_width"][-1]), top_row_width=float(h["top_row_width"][-1]),
        face_width=float(h["face_width"][-1]), history=h, slab=slab)
    at = {}
    for r in (0.1, 0.2, 0.3, 0.4, 0.5):
        if r <= summary["reduction"] + 1e-9:
            at[r] = (float(np.interp(r, h["reduction"], h["force"])),
                     float(np.interp(r, h["reduction"], slab)))
    summary["force_at"] = at

    write_history_csv(out / "history.csv", sim.history, comm)
    if comm.rank == 0:
        frame = snapshot(sim)
        plot_eps_p(out / "eps_p.png", frame, f"upsetting, {100 * summary['reduction']:.0f} % "
                   f"height reduction, rigid platens, friction {args.friction}")
        plot_force(out / "force.png", h, slab)
        animate(out / "forging.gif", frames + [frame])
        with open(out / "forging.csv", "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow([*h, "slab_force"])
            writer.writerows(np.column_stack([*h.values(), slab]).tolist())
        s = summary
        print(f"upsetting to {100 * s['reduction']:.1f} % reduction, friction {args.friction}: "
              f"platen force {s['final_force']:.1f} N/mm (slab method {slab[-1]:.1f}); "
              + ", ".join(f"{100 * r:.0f} %: {f:.0f} ({fs:.0f})" for r, (f, fs) in at.items())
              + f"\n  top/bottom force balance {s['force_balance']:.1e}; area change "
              f"{s['area_change_percent']:+.3f} % (max {s['area_change_max_percent']:.3f} %, "
              f"elastic compression alone {s['elastic_area_change_percent']:+.3f} %); "
              f"Newton per step median {s['newton_median']:.0f} (max {s['newton_max']}, "
              f"{s['retries']} dt halvings; per solve {s['newton_per_solve_median']:.1f}, "
              f"Uzawa updates per step {s['augmentations_median']:.0f})\n  eps_p max {s['eps_p_max']:.2f} "
              f"(min {s['eps_p_min']:.4f}); widths: mid-height row {s['middle_width']:.3f}, "
              f"top row {s['top_row_width']:.3f}, contact face {s['face_width']:.3f} mm; "
              f"max penetration {s['penetration_percent']:.3f} % of the spacing\n  "
              f"{n} billet particles ({s['particles_final']} at the end), {s['steps']} "
              f"steps in {wall:.1f} s on {comm.size} "
              f"rank(s); results in {out}/")
    return summary


def _face_width(x, top_face, spacing):
    """Width (mm) of the billet's contact face on the top platen: the x extent of the
    billet particles within a tenth of a spacing of the platen face."""
    on_face = x[x[:, 1] > top_face - 0.1 * spacing]
    return float(np.ptp(on_face[:, 0])) if len(on_face) else 0.0


if __name__ == "__main__":
    run_demo(main)
