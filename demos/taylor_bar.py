"""Taylor bar: a copper cylinder hits a rigid wall at 227 m/s (axisymmetric, J2).

Modelled: the (r, z) section of a cylinder of length L0 = 32.4 mm and radius R0 = 3.2 mm,
pfem.J2Plastic(E = 117 GPa, nu = 0.35, rho = 8930 kg/m^3, yield_stress = 0.4 GPa,
hardening = 0.1 GPa), in pfem.Scene(..., axisymmetric=True), moving at v0 = 227 m/s
onto a pfem.Rigid() wall with the default frictionless pfem.Contact(), to t = 80 us.
The library holds the particles on the axis (u_r = 0) by itself; every option not named
here is the library's default.

Time step: dt = h / (4 v0) (the bar moves a quarter spacing a step), but through the impact,
while the elastic front crosses the bar once (t < L0 / c, c the dilatational wave speed,
7.1 us), dt = 0.3 h / c: the wall sends a shock into the bar, and at h / (4 v0), 5 h / c,
the time integrator's damping takes 3 % of K0 out of it in the first steps
(benchmarks/results/taylor_bar.md).

Reference (Wilkins and Guinan 1973; Simo 1992; Zienkiewicz et al. 1998; converged
hexahedra of Foulk et al. 2021): at 80 us the impact face has a radius of 7.11-7.22 mm
and the bar a length of 21.42-21.48 mm, and nearly all of the kinetic energy
K0 = rho pi R0^2 L0 v0^2 / 2 = 239.8 J has become plastic work. The run prints the face
radius (the largest radius of the particles within half a spacing of the wall), the
largest radius of the bar, its length, the plastic work and the energy balance
(K + U + W_p) / K0 (what is missing is the numerical dissipation of the time
integrator and of the remeshing).

    mpirun -n 2 python demos/taylor_bar.py             # h = R0/4, to 80 us
    python demos/taylor_bar.py --quick                 # the same to 20 us (the test suite)

Outputs in --out: pfem.pvd, history.csv (per step: energies, Newton iterations) and
taylor_bar.png (the deformed section, coloured by the equivalent plastic strain).
"""
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.cli import demo_parser, parse, run_with_output, run_demo
from pfem_dolfinx.postprocess import plot_frames

LENGTH, RADIUS, SPEED = 32.4e-3, 3.2e-3, 227.0        # m, m, m/s
COPPER = pfem.J2Plastic(E=117e9, nu=0.35, rho=8930.0, yield_stress=0.4e9, hardening=0.1e9)


def make_scene(spacing):
    """The bar standing on the wall's top face (z = 0), moving down at SPEED."""
    bar = pfem.Body.rectangle("bar", (0.0, 0.0), (RADIUS, LENGTH), spacing, COPPER)
    bar.set_velocity((0.0, -SPEED))
    width = np.ceil(3.0 * RADIUS / spacing) * spacing     # beyond the final face radius
    wall = pfem.Body.rectangle("wall", (0.0, -spacing), (width, spacing), spacing,
                               pfem.Rigid())
    return pfem.Scene([bar, wall], axisymmetric=True)


def time_step(spacing, dt=None):
    """dt(t) (s): 0.3 h / c through the impact (t < L0 / c), h / (4 v0) after it; a given
    dt throughout."""
    if dt is not None:
        return dt
    c = COPPER.dilatational_wave_speed
    return lambda t: 0.3 * spacing / c if t < LENGTH / c else spacing / (4.0 * SPEED)


def measures(sim, spacing):
    """(face radius, largest radius, length) of the bar (m)."""
    x = sim.positions("bar")
    bottom = x[:, 1].min()
    face = x[:, 1] < bottom + 0.5 * spacing
    return float(x[face, 0].max()), float(x[:, 0].max()), float(x[:, 1].max() - bottom)


def main(argv=None):
    parser = demo_parser(__doc__.splitlines()[0], out="results/taylor_bar")
    parser.add_argument("--spacing", type=float, default=RADIUS / 4,
                        help="particle spacing (m)")
    parser.add_argument("--dt", type=float, default=None,
                        help="time step throughout (s); default: 0.3 spacing / c through "
                             "the impact, spacing / (4 v0) after it")
    parser.add_argument("--t-end", type=float, default=80e-6,
                        help="end time (s); --quick: 2e-5")
    args = parse(parser, argv, quick=dict(t_end=20e-6), checks=[
        (lambda a: 0 < a.spacing <= RADIUS / 2, "--spacing must be in (0, R0/2 = 1.6e-3] m"),
        (lambda a: a.dt is None or a.dt > 0, "--dt must be > 0"),
        (lambda a: a.t_end > 0, "--t-end must be > 0")])
    comm = MPI.COMM_WORLD
    out = Path(args.out)
    dt = time_step(args.spacing, args.dt)

    sim = pfem.Simulation(make_scene(args.spacing), dt=dt, progress=not args.quiet,
                          checkpoint_every=args.checkpoint_every, checkpoint_dir=out)
    wall = run_with_output(sim, args.t_end, lambda sim, step: None, out, args.output_every,
                           comm, args.restart)

    kinetic0 = 0.5 * COPPER.rho * np.pi * RADIUS**2 * LENGTH * SPEED**2
    last = sim.history[-1]
    face, largest, length = measures(sim, args.spacing)
    r = dict(face_radius=face, largest_radius=largest, length=length,
             plastic_work=last.plastic_work, kinetic0=kinetic0,
             balance=(last.kinetic_energy + last.strain_energy + last.contact_energy
                      + last.plastic_work) / kinetic0,
             newton_median=float(np.median([s.newton_iterations for s in sim.history])),
             retries=int(sum(s.retries for s in sim.history)), steps=sim.step_index,
             wall=wall, positions=sim.positions("bar"), spacing=args.spacing, dt=dt)

    pfem.write_history_csv(out / "history.csv", sim.history, comm)
    shape = sim.alpha_shape("bar")                     # rank 0; None on the others
    frame = dict(x=sim.positions("bar"), values=sim.field("bar", "eps_p"),
                 cells=shape.cells if shape is not None else None,
                 polygons=[[(0.0, -args.spacing), (3 * RADIUS, -args.spacing),
                            (3 * RADIUS, 0.0), (0.0, 0.0)]],
                 title=f"t = {1e6 * sim.time:.0f} us")
    if comm.rank == 0:
        plot_frames(out / "taylor_bar.png", [frame], "equivalent plastic strain",
                    panel_size=(3.2, 6.0), xlabel="r (m)", ylabel="z (m)")
        taken = [s.dt for s in sim.history]
        steps = f"dt {min(taken):.3g} to {max(taken):.3g} s"
        print(f"Taylor bar: h = {1e3 * args.spacing:.3g} mm, {steps}, t = "
              f"{1e6 * sim.time:.1f} us\n"
              f"  impact-face radius {1e3 * face:.3f} mm (largest radius "
              f"{1e3 * largest:.3f} mm), length {1e3 * length:.3f} mm\n"
              f"  plastic work {last.plastic_work:.1f} J of K0 = {kinetic0:.1f} J; "
              f"(K + U + W_p) / K0 = {r['balance']:.4f}\n"
              f"  Newton median {r['newton_median']:.0f}, {r['retries']} dt halvings, "
              f"{r['steps']} steps in {wall:.1f} s on {comm.size} rank(s); results in {out}/")
    return r


if __name__ == "__main__":
    run_demo(main)
