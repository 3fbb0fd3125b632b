"""Upsetting (open-die forging) of a billet between two rigid platens with Coulomb friction.

A steel billet, 1.0 mm wide and 1.5 mm high (plane strain, per mm of depth), is squeezed
between two flat pfem.Rigid() platens 3 mm wide: the bottom one stays put, the top one
moves down at v = 1 mm/s (body.prescribe). Billet and platens touch with Coulomb friction
mu = 0.2 (--friction; scene.contact_between). The particles on the symmetry axis x = 0
are fixed in x (what symmetry imposes); vertically the billet is held by the two contacts
alone. The platens' particles lie on the billet's grid.

Material: J2 plasticity with linear isotropic hardening in the mm / MPa / tonne / s
system: E = 210 GPa, nu = 0.3, sigma_y = 250 MPa + H eps_p, H = 400 MPa,
rho = 7.85e-9 t/mm^3. Forces are in N per mm of depth. Quasi-static (quasi_static=True):
an elastic wave crosses the billet in 0.25 us, 1e6 times faster than the platen moves a
spacing.

Key number: the platen force F = -sim.contact_force("billet", "top")[1] (the bottom
platen's is equal and opposite) against the slab method for plane-strain upsetting with
sliding Coulomb friction, F = 2 k w (1 + mu w / (2 h)) (postprocess.slab_force; w the
contact width, h the current height, k = sigma_y(eps) / sqrt 3 at the homogeneous
strain). With mu = 0 the upsetting is homogeneous and F = 2 k w exactly.

--axisymmetric: the billet is a cylinder of radius 0.5 mm and height 1.5 mm (x the
radius, y the axis; pfem.Scene(axisymmetric=True)), forces in N, and the slab estimate
is F = sigma_y(eps) pi R^2 (1 + 2 mu R / (3 h)) on the contact radius R, exact with mu = 0.

Outputs in --out: pfem.pvd, history.csv, forging.csv (per step: reduction, platen forces,
billet area, row widths, contact width, penetration, energies, Newton iterations, slab
estimate), eps_p.png, force.png, forging.gif. The slab method's derivation and the
measured figures: docs/demo_notes.md, section "forging".

    mpirun -n 2 python demos/forging.py --out results/forging   # h 0.05 mm, 50 % in 100 steps
    python demos/forging.py --quick        # h 0.1 mm, 10 % in 20 steps (the test suite)
    python demos/forging.py --friction 0   # homogeneous upsetting
    python demos/forging.py --axisymmetric # a cylinder, H/D = 1.5
"""
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.cli import demo_parser, parse, run_with_output, run_demo
from pfem_dolfinx.postprocess import (animate_frames, columns, contact_face_width,
                                      deepest_penetration, plot_frames, plot_lines,
                                      slab_force, step_statistics, write_columns_csv)

WIDTH, HEIGHT, VELOCITY = 1.0, 1.5, 1.0                 # mm, mm, mm/s
PLATEN_WIDTH = 3.0                                      # mm: > the final contact width
STEEL = dict(E=210e3, nu=0.3, rho=7.85e-9, yield_stress=250.0, hardening=400.0)


def make_bodies(spacing, axisymmetric=False, platen_rows=3):
    """[billet, bottom platen, top platen]: the rigid platens, PLATEN_WIDTH wide and
    `platen_rows` particle rows thick, on the billet's own grid (docs/demo_notes.md,
    "forging": a shifted grid can miss interface elements). Axisymmetric: the half
    x >= 0 of each, x the radius."""
    left = 0.0 if axisymmetric else -0.5 * WIDTH
    billet = pfem.Body.rectangle("billet", corner=(left, 0.0), size=(0.5 * WIDTH - left, HEIGHT),
                                 spacing=spacing, material=pfem.J2Plastic(**STEEL))
    billet.fix(lambda x: np.abs(x[:, 0]) < 1e-9 * WIDTH, components=(0,))
    half = np.ceil(0.5 * PLATEN_WIDTH / spacing) * spacing
    corner = 0.0 if axisymmetric else -half
    size = (half - corner, (platen_rows - 1) * spacing)
    bottom = pfem.Body.rectangle("bottom", corner=(corner, -size[1]), size=size,
                                 spacing=spacing, material=pfem.Rigid())
    top = pfem.Body.rectangle("top", corner=(corner, HEIGHT), size=size, spacing=spacing,
                              material=pfem.Rigid())
    top.prescribe(velocity=lambda t: (0.0, -VELOCITY))
    return [billet, bottom, top]


def main(argv=None):
    parser = demo_parser(__doc__.splitlines()[0], out="results/forging")
    parser.add_argument("--spacing", type=float, default=0.05,
                        help="particle spacing (mm); --quick: 0.1")
    parser.add_argument("--steps", type=int, default=100,
                        help="steps to the final reduction; --quick: 20")
    parser.add_argument("--reduction", type=float, default=0.5,
                        help="final height reduction (fraction of 1.5 mm); --quick: 0.1")
    parser.add_argument("--friction", type=float, default=0.2,
                        help="Coulomb coefficient billet-platens")
    parser.add_argument("--axisymmetric", action="store_true",
                        help="a cylindrical billet of radius 0.5 mm (x the radius)")
    args = parse(parser, argv, quick=dict(spacing=0.1, reduction=0.1, steps=20), checks=[
        (lambda a: 0 < a.spacing <= 0.25, "--spacing must be in (0, 0.25] mm"),
        (lambda a: a.steps >= 1, "--steps must be >= 1"),
        (lambda a: 0 < a.reduction <= 0.6, "--reduction must be in (0, 0.6]"),
        (lambda a: a.friction >= 0, "--friction must be >= 0")])
    comm = MPI.COMM_WORLD
    out = Path(args.out)

    axisymmetric = args.axisymmetric
    bodies = make_bodies(args.spacing, axisymmetric)
    n = len(bodies[0].points)
    rows_y = np.unique(bodies[0].points[:, 1])
    y_middle = rows_y[np.argmin(np.abs(rows_y - 0.5 * HEIGHT))]
    thickness = np.ptp(bodies[1].points[:, 1])
    scene = pfem.Scene(bodies, axisymmetric=axisymmetric)
    # the billet's initial area (mm^2 per mm) or volume (mm^3): plastic flow keeps it
    initial = np.pi * (0.5 * WIDTH) ** 2 * HEIGHT if axisymmetric else WIDTH * HEIGHT
    measure = (lambda s: s.mesh_volume("billet")) if axisymmetric else (
        lambda s: s.mesh_area("billet"))
    unit = "N" if axisymmetric else "N/mm"
    for platen in ("bottom", "top"):
        scene.contact_between("billet", platen, friction=args.friction)
    t_end = args.reduction * HEIGHT / VELOCITY
    sim = pfem.Simulation(scene, dt=t_end / args.steps, quasi_static=True,
                          progress=not args.quiet, checkpoint_every=args.checkpoint_every,
                          checkpoint_dir=out)
    frame_every = max(1, args.steps // (10 if args.quick else 50))
    rows, frames = [], []

    def snapshot(sim):              # the billet coloured by eps_p between the platens
        top, half = HEIGHT - VELOCITY * sim.time, 0.5 * PLATEN_WIDTH
        left = 0.0 if axisymmetric else -half
        shape = sim.alpha_shape("billet")              # rank 0; None on the others
        return dict(x=sim.positions("billet"), values=sim.field("billet", "eps_p"),
                    cells=shape.cells if shape is not None else None,
                    polygons=[[(left, y0), (half, y0), (half, y1), (left, y1)]
                              for y0, y1 in ((-thickness, 0.0), (top, top + thickness))],
                    xlim=(left, half), ylim=(-thickness, top + thickness),
                    title=f"{100 * VELOCITY * sim.time / HEIGHT:.0f} % reduction")

    def record(sim, step):
        x, x0 = sim.positions("billet"), sim.initial_positions("billet")
        # the material rows: the initial top row and the row at mid-height
        top_row = x0[:, 1] > HEIGHT - 1e-9 * HEIGHT
        middle_row = np.abs(x0[:, 1] - y_middle) < 1e-9 * HEIGHT
        top_force = sim.contact_force("billet", "top")
        bottom_force = sim.contact_force("billet", "bottom")
        rows.append(dict(
            t=sim.time, reduction=VELOCITY * sim.time / HEIGHT, force=-top_force[1],
            bottom_force=bottom_force[1], top_shear=top_force[0],
            support_reaction=sim.reaction("top")[1], area=measure(sim),
            top_row_width=float(np.ptp(x[top_row, 0])),
            middle_width=float(np.ptp(x[middle_row, 0])),
            face_width=contact_face_width(x, HEIGHT - VELOCITY * sim.time, args.spacing),
            penetration=deepest_penetration(sim), strain_energy=step.strain_energy,
            contact_energy=step.contact_energy, external_work=step.external_work,
            newton=step.newton_iterations, augmentations=step.contact_augmentations,
            retries=step.retries))
        if sim.step_index % frame_every == 0:
            frames.append(snapshot(sim))

    wall = run_with_output(sim, t_end, record, out, args.output_every, comm, args.restart)

    h = columns(rows)
    slab = slab_force(h["reduction"], h["face_width"], args.friction, HEIGHT,
                      STEEL["yield_stress"], STEEL["hardening"], axisymmetric)
    pressure = sim.field("billet", "pressure")
    bulk = STEEL["E"] / (3.0 * (1.0 - 2.0 * STEEL["nu"]))
    eps_p = sim.field("billet", "eps_p")
    summary = dict(
        ranks=comm.size, particles=n, particles_final=len(sim.positions("billet")),
        steps=len(rows), wall_s=wall,
        friction=args.friction, axisymmetric=axisymmetric, reduction=float(h["reduction"][-1]),
        final_force=float(h["force"][-1]),
        force_balance=float(np.max(np.abs(h["force"] - h["bottom_force"]) / h["force"])),
        area_change_percent=100.0 * (h["area"][-1] / initial - 1.0),
        area_change_max_percent=100.0 * float(np.abs(h["area"] / initial - 1.0).max()),
        elastic_area_change_percent=-100.0 * float(np.mean(pressure)) / bulk,
        **step_statistics(h),
        # a step's Newton solves: the first and one after each Uzawa update of the
        # contact multipliers (each attempt's, a dt cut's included, are in "newton")
        newton_per_solve_median=float(np.median(h["newton"] / (1 + h["augmentations"]))),
        augmentations_median=float(np.median(h["augmentations"])),
        eps_p_max=float(eps_p.max()),
        eps_p_min=float(eps_p.min()),
        penetration_percent=100.0 * float(h["penetration"].max()) / args.spacing,
        middle_width=float(h["middle_width"][-1]), top_row_width=float(h["top_row_width"][-1]),
        face_width=float(h["face_width"][-1]), history=h, slab=slab)
    summary["force_at"] = at = {     # (PFEM, slab) at 10, 20, ... % reduction
        r: tuple(float(np.interp(r, h["reduction"], y)) for y in (h["force"], slab))
        for r in (0.1, 0.2, 0.3, 0.4, 0.5) if r <= summary["reduction"] + 1e-9}

    pfem.write_history_csv(out / "history.csv", sim.history, comm)
    write_columns_csv(out / "forging.csv", {**h, "slab_force": slab}, comm)
    frame = snapshot(sim)
    if comm.rank == 0:
        plot_frames(out / "eps_p.png", [frame], "equivalent plastic strain",
                    vmax=max(frame["values"].max(), 1e-3), panel_size=(7.5, 4.0),
                    title=f"upsetting, rigid platens, friction {args.friction}"
                    + (", axisymmetric" if axisymmetric else ""))
        plot_lines(out / "force.png", 100 * h["reduction"], {
            "PFEM, top platen": h["force"], "slab method": slab}, "height reduction (%)",
            f"platen force ({unit})", "upsetting between rigid platens, Coulomb friction"
            + (", axisymmetric" if axisymmetric else ""), dashed=("slab method",))
        animate_frames(out / "forging.gif", frames + [frame],
                       vmax=max(max(float(f["values"].max()) for f in frames + [frame]), 1e-3))
        s = summary
        print(f"upsetting to {100 * s['reduction']:.1f} % reduction, friction {args.friction}: "
              f"platen force {s['final_force']:.1f} {unit} (slab method {slab[-1]:.1f}); "
              + ", ".join(f"{100 * r:.0f} %: {f:.0f} ({fs:.0f})" for r, (f, fs) in at.items())
              + f"\n  top/bottom force balance {s['force_balance']:.1e}; area change "
              f"{s['area_change_percent']:+.3f} % (max {s['area_change_max_percent']:.3f} %, "
              f"elastic compression alone {s['elastic_area_change_percent']:+.3f} %); "
              f"Newton per step median {s['newton_median']:.0f} (max {s['newton_max']}, "
              f"{s['retries']} dt halvings; per solve {s['newton_per_solve_median']:.1f}, "
              f"Uzawa updates per step {s['augmentations_median']:.0f})\n  "
              f"eps_p max {s['eps_p_max']:.2f} (min {s['eps_p_min']:.4f}); "
              f"{'radii' if axisymmetric else 'widths'}: mid-height row {s['middle_width']:.3f}, "
              f"top row {s['top_row_width']:.3f}, contact face {s['face_width']:.3f} mm; "
              f"max penetration {s['penetration_percent']:.3f} % of the spacing\n  "
              f"{n} billet particles ({s['particles_final']} at the end), {s['steps']} "
              f"steps in {wall:.1f} s on {comm.size} "
              f"rank(s); results in {out}/")
    return summary


if __name__ == "__main__":
    run_demo(main)
