"""Two elastic disks collide and bounce apart: frictionless contact, remeshed every step.

Modelled: two disks of radius 0.5 m, pfem.LinearElastic(E = 1e6 Pa, nu = 0.3,
rho = 1000 kg/m^3), plane strain, no gravity. They start 1.5 spacings apart with
x velocities 1.5 and -0.5 m/s (total momentum p(0) != 0) and meet in the default
frictionless pfem.Contact(). The right disk's particle cloud is turned by half its
boundary spacing, so the first touch is particle on segment (a generic impact, not two
particles head-on).

Reference: no external force acts, so the total momentum p must stay p(0) to round-off,
and the total energy E = K + U + contact must never exceed E(0) = K(0) (an elastic
impact conserves it; the time integrator may only damp the vibrations the impact leaves
in the disks). The run prints the momentum drift max|p - p(0)| / |p(0)|, the largest
energy growth max(E - E(0)) / E(0), the coefficient of restitution (relative velocity
after / before, 1 for a perfectly elastic impact), the contact interval, the peak contact
force (N/m), the deepest penetration (fraction of the spacing) and the final gap (m).

    mpirun -n 2 python demos/impact.py                # h = 0.05 m, dt = 0.5 ms, to 0.2 s
    python demos/impact.py --quick                    # h = 0.1 m, dt = 2 ms (the test suite)

Outputs in --out: pfem.pvd, history.csv (per step: energies, Newton iterations, contact
augmentations and penetration), impact.csv (energies, momentum, contact force, relative
velocity per step) and energies.png. Measured runs: docs/demo_notes.md, "impact".
"""
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.cli import demo_parser, parse, run_with_output, run_demo
from pfem_dolfinx.postprocess import (boundary_gap, columns, plot_lines, triangle_areas,
                                      write_columns_csv)

NAMES = ("left", "right")
RADIUS, RHO = 0.5, 1000.0          # m, kg/m^3


def make_bodies(spacing, material):
    """The two disks, 1.5 spacings apart along x; the right one's cloud turned by half its
    boundary spacing."""
    gap = 1.5 * spacing
    centre = np.array([RADIUS + 0.5 * gap, 0.0])
    left = pfem.Body.disk("left", center=-centre, radius=RADIUS, spacing=spacing,
                          material=material)
    r = pfem.Body.disk("right", center=centre, radius=RADIUS, spacing=spacing,
                       material=material).points - centre
    turn = np.pi / np.sum(np.linalg.norm(r, axis=1) > RADIUS * (1.0 - 1e-9))
    rotation = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    right = pfem.Body.from_points("right", r @ rotation.T + centre, material, spacing=spacing)
    return [left, right]


def main(argv=None):
    parser = demo_parser(__doc__.splitlines()[0], out="results/impact")
    parser.add_argument("--spacing", type=float, default=0.05,
                        help="particle spacing (m); --quick: 0.1")
    parser.add_argument("--dt", type=float, default=5e-4,
                        help="time step (s); --quick: 2e-3")
    parser.add_argument("--t-end", type=float, default=0.2, help="end time (s)")
    parser.add_argument("--speed", type=float, nargs=2, default=(1.5, -0.5),
                        metavar=("VL", "VR"), help="initial x velocities of the disks (m/s)")
    parser.add_argument("--E", type=float, default=1e6, help="Young's modulus (Pa)")
    args = parse(parser, argv, quick=dict(spacing=0.1, dt=2e-3), checks=[
        (lambda a: 0 < a.spacing <= 0.25, "--spacing must be in (0, 0.25] m"),
        (lambda a: a.dt > 0, "--dt must be > 0"),
        (lambda a: a.t_end > 0, "--t-end must be > 0"),
        (lambda a: a.speed[0] > a.speed[1], "--speed: the disks must approach (VL > VR)"),
        (lambda a: a.speed[0] + a.speed[1] != 0,
         "--speed: VL + VR must not be 0 (the momentum drift is relative to |p(0)|)"),
        (lambda a: a.E > 0, "--E must be > 0")])
    spacing, dt = args.spacing, args.dt
    comm = MPI.COMM_WORLD
    out = Path(args.out)

    material = pfem.LinearElastic(E=args.E, nu=0.3, rho=RHO)
    bodies = make_bodies(spacing, material)
    for body, v in zip(bodies, args.speed):
        body.set_velocity((v, 0.0))
    scene = pfem.Scene(bodies, gravity=(0.0, 0.0))
    sim = pfem.Simulation(scene, dt=dt, progress=not args.quiet,
                          checkpoint_every=args.checkpoint_every, checkpoint_dir=out)
    # p(0), K(0) of the consistent mass on the first mesh: the initial alpha shapes' areas
    areas = [sim.on_rank0(lambda n=n: float(triangle_areas(
        sim.positions(n), sim.alpha_shape(n).cells).sum())) for n in NAMES]
    p0 = np.array([sum(RHO * a * v for a, v in zip(areas, args.speed)), 0.0])
    K0 = sum(0.5 * RHO * a * v * v for a, v in zip(areas, args.speed))

    rows = []

    def record(sim, rec):
        force = sim.contact_force("left", "right")
        reaction = sim.contact_force("right", "left")
        v = [sim.velocities(n)[:, 0].mean() for n in NAMES]
        rows.append(dict(t=rec.t, kinetic=rec.kinetic_energy, strain=rec.strain_energy,
                         contact=rec.contact_energy, total=rec.total_energy,
                         px=rec.momentum[0], py=rec.momentum[1], fx=force[0], fy=force[1],
                         action_reaction=float(np.linalg.norm(force + reaction)),
                         relative_velocity=v[1] - v[0], penetration=rec.contact_penetration,
                         augmentations=rec.contact_augmentations,
                         newton=rec.newton_iterations, retries=rec.retries))

    wall = run_with_output(sim, args.t_end, record, out, args.output_every, comm, args.restart)

    h = columns(rows)
    force = np.hypot(h["fx"], h["fy"])
    touching = np.flatnonzero(force > 0)
    gap = sim.on_rank0(lambda: boundary_gap(sim, "left", "right"))
    r = dict(
        momentum_drift=float(np.linalg.norm(np.column_stack([h["px"], h["py"]]) - p0,
                                            axis=1).max() / np.linalg.norm(p0)),
        energy_growth=float(np.max(h["total"] - K0) / K0),
        energy_final=float(h["total"][-1] / K0 - 1.0),
        initial_kinetic_error=float(abs(sim.history[0].kinetic_energy - K0) / K0),
        restitution=float(h["relative_velocity"][-1] / (args.speed[0] - args.speed[1])),
        final_gap=gap, final_force=float(force[-1]),
        peak_force=float(force.max()), peak_force_time=float(h["t"][np.argmax(force)]),
        contact_interval=(float(h["t"][touching[0]]), float(h["t"][touching[-1]]))
        if len(touching) else (np.nan, np.nan),
        action_reaction=float(h["action_reaction"].max() / max(force.max(), 1e-300)),
        # the deepest penetration as a fraction of the interface spacing h_c
        penetration_max=float(h["penetration"].max()),
        newton_median=float(np.median(h["newton"])), newton_max=int(h["newton"].max()),
        retries=int(h["retries"].sum()), steps=len(rows), wall=wall, history=h,
        p0=p0, K0=K0, spacing=spacing)

    pfem.write_history_csv(out / "history.csv", sim.history, comm)
    write_columns_csv(out / "impact.csv", h, comm)
    if comm.rank == 0:
        plot_lines(out / "energies.png", h["t"], {
            "kinetic K": h["kinetic"], "strain U": h["strain"], "contact": h["contact"],
            "total K + U + contact": h["total"], "initial": np.full(len(h["t"]), K0)},
            "t (s)", "energy (J/m)", "two elastic disks colliding", dashed=("initial",))
        print(f"impact: spacing {spacing} m, dt {dt} s; contact {r['contact_interval'][0]:.4f}"
              f"-{r['contact_interval'][1]:.4f} s, peak force {r['peak_force']:.4g} N/m at "
              f"t = {r['peak_force_time']:.4f} s, deepest penetration "
              f"{100 * r['penetration_max']:.2f} % of the spacing\n"
              f"  momentum drift max|p - p0|/|p0| = {r['momentum_drift']:.2e}\n"
              f"  energy growth max(E - E0)/E0 = {r['energy_growth']:+.2e} (final "
              f"{r['energy_final']:+.2e}; E = K + U + contact)\n"
              f"  restitution {r['restitution']:.3f}, final gap {gap:.4f} m\n"
              f"  Newton median {r['newton_median']:.0f} (max {r['newton_max']}), "
              f"{r['retries']} dt halvings, {r['steps']} steps in {wall:.1f} s on "
              f"{comm.size} rank(s); results in {out}/")
    return r


if __name__ == "__main__":
    run_demo(main)
