"""Cantilever under sudden gravity, remeshed every step: the PFEM loop's first test.

A 5 x 1 m elastic beam (E = 2.1e7 Pa, nu = 0.3, rho = 800 kg/m^3, plane strain) is
clamped at x = 0 and released under gravity (9.81 m/s^2) at t = 0. Every step the
particles are re-triangulated (Delaunay + alpha shape), a new dolfinx mesh is built, the
Newmark step is solved with SNES, and the Gauss-point increments go back to the
particles. The run prints the first peak of the tip deflection u_y(5, 0.5) (m) and its
time; tip.csv holds the tip displacement per step, von_mises.png the last state.

Reference: Kratos 10.4.4 on a fixed 50 x 10 mesh gives a first peak of the tip deflection
u_y(5, 0.5) = -0.634 m at t = 0.48 s. Timings against Kratos and dolfinx:
benchmarks/cantilever_peers.py; notes: docs/demo_notes.md, section "cantilever".

Default: spacing 0.1 m, dt = 0.01 s, to t = 2 s; --quick: to t = 0.6 s (the first peak).

    mpirun -n 2 python demos/cantilever.py --out results/cantilever
    python demos/cantilever.py --quick
"""
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.cli import demo_parser, parse, run_with_output, run_demo
from pfem_dolfinx.postprocess import first_trough, write_columns_csv


def main(argv=None):
    parser = demo_parser(__doc__.splitlines()[0], out="results/cantilever")
    parser.add_argument("--spacing", type=float, default=0.1, help="particle spacing (m)")
    parser.add_argument("--dt", type=float, default=0.01, help="time step (s)")
    parser.add_argument("--t-end", type=float, default=2.0, help="end time (s); --quick: 0.6")
    args = parse(parser, argv, quick=dict(t_end=0.6), checks=[
        (lambda a: a.spacing > 0 and a.spacing <= 0.5, "--spacing must be in (0, 0.5] m"),
        (lambda a: a.dt > 0, "--dt must be > 0"),
        (lambda a: a.t_end > 0, "--t-end must be > 0")])
    comm = MPI.COMM_WORLD
    out = Path(args.out)

    material = pfem.LinearElastic(E=2.1e7, nu=0.3, rho=800.0)
    beam = pfem.Body.rectangle("beam", corner=(0.0, 0.0), size=(5.0, 1.0),
                               spacing=args.spacing, material=material)
    beam.fix(lambda x: x[:, 0] < 1e-9)
    sim = pfem.Simulation(pfem.Scene([beam], gravity=(0.0, -9.81)), dt=args.dt,
                          progress=not args.quiet, checkpoint_every=args.checkpoint_every,
                          checkpoint_dir=out)
    tip = int(np.argmin(np.linalg.norm(beam.points - [5.0, 0.5], axis=1)))

    tip_history = []

    def record(sim, step):
        tip_history.append((sim.time, *sim.displacements("beam")[tip]))

    wall = run_with_output(sim, args.t_end, record, out, args.output_every, comm, args.restart)

    tip_history = np.array(tip_history)
    i = first_trough(tip_history[:, 2])
    pfem.write_history_csv(out / "history.csv", sim.history, comm)
    write_columns_csv(out / "tip.csv", dict(zip(("t", "ux", "uy"), tip_history.T)), comm)
    pfem.plot_von_mises(out / "von_mises.png", sim, title=f"cantilever, t = {sim.time:.2f} s")
    if comm.rank == 0:
        print(f"first peak u_y(5, 0.5) = {tip_history[i, 2]:.4f} m at t = {tip_history[i, 0]:.2f} s "
              f"(Kratos: -0.634 m at 0.48 s); {len(tip_history)} steps in {wall:.1f} s on "
              f"{comm.size} rank(s); results in {out}/")
    return tip_history


if __name__ == "__main__":
    run_demo(main)
