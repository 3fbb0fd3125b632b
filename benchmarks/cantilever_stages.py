"""Wall time per PFEM step, split by stage, for the elastic cantilever.

Measured: the cantilever of benchmarks/drivers/cantilever.py (5 x 1 m, clamped at x = 0, E = 2.1e7 Pa,
nu = 0.3, rho = 800 kg/m^3, sudden gravity (0, -9.81), dt = 0.01 s) with remesh="always",
at particle spacing 0.1, 0.05 and 0.025 m (561, 2121, 8241 particles), N steps each
(--steps, default 50; --quick: 10 steps at 0.1 and 0.05). Per step, from
Simulation.history[k].times (max over ranks, then mean over steps 2..N; step 1 carries
the one-off PETSc/first-assembly costs and is reported on its own):

    Delaunay+alpha   alpha shape of the particles (rank 0)       times["delaunay_alpha"]
    mesh creation    dolfinx create_mesh + partition              times["mesh_creation"]
    form creation    spaces, create_form, Dirichlet, SNES, fields times["form_creation"]
    assembly+solve   SNES Newton: assembly and MUMPS LU           times["solve"]
    Step II smoothing  Gauss increments -> particles (the transfer) times["smoothing"]
    step end         the rest of Steps II-III: end-of-step stress and areas, particle
                     update, energies          times["transfer"] - times["smoothing"]
    other            wall time of sim.step() minus the stages above

plus the total per step, the cost per particle per step (us) and the remeshing share
(Delaunay+alpha + mesh creation + form creation + Step II smoothing, % of the step), and
beside it the share with the step end counted too (until 2026-12-13 the whole of Steps
II-III was the "transfer" column). Target: the remeshing stages (Delaunay,
alpha, boundary, mesh creation, transfer) should be <= 30 % of a step at 5e4 particles.

--ladder: the particle-count ladder 1e3 ... 2e5 instead (spacing 1/n m with
n = round(sqrt(N / 5)), so N = (5 n + 1)(n + 1) particles), fewer steps where a step is
long (--steps at N <= 1e4, then 10, 6 and 4 steps from 3e4, 5e4 and 1e5 particles).
--cpu-time: every timer (the library's stage timers too) reads the process's CPU time
instead of the wall clock: on a machine shared with other jobs that is, for one rank and
one thread, the wall time a quiet machine would show (not for several ranks, whose waits
for each other it leaves out).
--every-step-mesh: the method with no skip of remeshing work: a fresh Delaunay + alpha shape
(no reuse.py test), no hysteresis, and a new dolfinx mesh, forms and matrix every step
(the kept-mesh skip off), as benchmarks/skips.py's "without" columns.
Runs on 1 or 2 ranks (mpiexec -n 2); prints on rank 0. Writes
results/cantilever_stages.{json,md} (with _ladder for --ladder, _cpu for --cpu-time,
_np<N> on N > 1 ranks, _quick with --quick).
"""
import argparse
import json
import os
import sys
import time
import types
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "drivers"))
import cantilever as cl  # noqa: E402

import pfem_dolfinx as pfem  # noqa: E402
from mpi4py import MPI  # noqa: E402

STAGES = {"delaunay_alpha": "Delaunay+alpha", "mesh_creation": "mesh creation",
          "form_creation": "form creation", "solve": "assembly+solve",
          "smoothing": "Step II smoothing", "step_end": "step end"}
REMESHING = ("delaunay_alpha", "mesh_creation", "form_creation", "smoothing")
# until 2026-12-13 the whole of Steps II-III (smoothing, particle update, end-of-step
# stress, energies) counted as the transfer: that share is reported beside
REMESHING_WITH_STEP_END = REMESHING + ("step_end",)
LADDER = (1e3, 3e3, 1e4, 3e4, 5e4, 1e5, 2e5)


def ladder_spacing(n_particles):
    """Spacing 1/n (m) of the beam grid with about n_particles = (5 n + 1)(n + 1)."""
    return 1.0 / round(np.sqrt(n_particles / 5.0))


def ladder_steps(n_particles, steps):
    """Steps per ladder rung: `steps` up to 1e4 particles, fewer above."""
    for limit, rung_steps in ((1e4, steps), (3e4, 10), (5e4, 6)):
        if n_particles <= limit * 1.05:
            return min(steps, rung_steps)
    return min(steps, 4)


CLOCK = time.perf_counter


def measure(spacing, steps, comm, every_step_mesh=False, **options):
    """(particles, set-up s, per-step array [stages..., other, total] max over ranks, Newton)."""
    body, _ = cl.beam(spacing)
    t0 = CLOCK()
    # every_step_mesh: no reuse.py test (a fresh Delaunay), no repair by flips, no kept mesh
    shortcuts = (pfem.RemeshShortcuts(kept_shape=False, flip_repair=False, kept_mesh=False)
                 if every_step_mesh else pfem.RemeshShortcuts())
    sim = pfem.Simulation(pfem.Scene([body], gravity=(0.0, -cl.G)), dt=cl.DT, remesh="always",
                          progress=False, shortcuts=shortcuts, comm=comm, **options)
    setup = CLOCK() - t0
    if every_step_mesh:
        sim.flip_tolerance = -1.0                       # no hysteresis
    rows = np.zeros((steps, len(STAGES) + 2))
    for k in range(steps):
        t0 = CLOCK()
        rec = sim.step()
        rows[k, -1] = CLOCK() - t0
        times = dict(rec.times, step_end=rec.times.get("transfer", 0.0)
                     - rec.times.get("smoothing", 0.0))
        rows[k, :len(STAGES)] = [times.get(s, 0.0) for s in STAGES]
        rows[k, -2] = rows[k, -1] - rows[k, :len(STAGES)].sum()
    comm.Allreduce(MPI.IN_PLACE, rows, op=MPI.MAX)
    newton = np.mean([r.newton_iterations for r in sim.history])
    return len(body.points), comm.allreduce(setup, op=MPI.MAX), rows, newton


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--spacings", type=float, nargs="+", default=[0.1, 0.05, 0.025])
    p.add_argument("--quick", action="store_true", help="10 steps, spacings 0.1 and 0.05")
    p.add_argument("--ladder", action="store_true",
                   help="particle counts 1e3 ... 2e5 (see the docstring)")
    p.add_argument("--max-particles", type=float, default=2e5,
                   help="with --ladder: stop after this many particles")
    p.add_argument("--every-step-mesh", action="store_true",
                   help="no remeshing skips: fresh Delaunay and a new mesh every step")
    p.add_argument("--cpu-time", action="store_true",
                   help="time with the process's CPU time (see the docstring)")
    p.add_argument("--name", default=None,
                   help="results/<name>.{json,md} instead of the name the options give")
    a = p.parse_args()
    if a.cpu_time:
        global CLOCK
        CLOCK = time.process_time
        import pfem_dolfinx.simulation as simulation
        simulation.time = types.SimpleNamespace(perf_counter=time.process_time)
    if a.quick:
        a.steps, a.spacings = 10, [0.1, 0.05]
    plan = [(h, a.steps) for h in a.spacings]
    if a.ladder:
        plan = [(ladder_spacing(n), ladder_steps(n, a.steps)) for n in LADDER
                if n <= a.max_particles]
    comm = MPI.COMM_WORLD
    names = list(STAGES.values()) + ["other"]
    results = []
    for h, steps in plan:
        n, setup, rows, newton = measure(h, steps, comm, a.every_step_mesh)
        mean = rows[1:].mean(axis=0) if len(rows) > 1 else rows[0]
        share = lambda stages: 100 * sum(mean[list(STAGES).index(s)] for s in stages) / mean[-1]
        results.append(dict(spacing=h, particles=n, steps=steps, setup_s=setup,
                            first_step_s=rows[0, -1], newton_per_step=newton,
                            ms_per_step={k: 1e3 * v for k, v in zip(names, mean[:-1])},
                            total_ms_per_step=1e3 * mean[-1],
                            us_per_particle_step=1e6 * mean[-1] / n,
                            remeshing_pct=share(REMESHING),
                            remeshing_with_step_end_pct=share(REMESHING_WITH_STEP_END)))
        if comm.rank == 0:
            print(f"spacing {h:.4g}: {n} particles, {steps} steps, "
                  f"{1e3 * mean[-1]:.1f} ms/step", flush=True)
    if comm.rank != 0:
        return
    header = ["spacing", "particles", "steps"] + [f"{s} ms (%)" for s in names] + [
        "total ms/step", "us/particle/step", "remeshing %", "remeshing + step end %",
        "Newton it/step", "step 1 s",
        "set-up s"]
    table = [[f"{r['spacing']:.4g}", r["particles"], r["steps"]]
             + [f"{v:.2f} ({100 * v / r['total_ms_per_step']:.0f}%)" for v in r["ms_per_step"].values()]
             + [f"{r['total_ms_per_step']:.2f}", f"{r['us_per_particle_step']:.2f}",
                f"{r['remeshing_pct']:.1f}", f"{r['remeshing_with_step_end_pct']:.1f}",
                f"{r['newton_per_step']:.2f}",
                f"{r['first_step_s']:.3f}", f"{r['setup_s']:.3f}"]
             for r in results]
    md = cl.markdown_table(header, table)
    info = (f"remesh='always'{' with no remeshing skips' if a.every_step_mesh else ''}, {'CPU' if a.cpu_time else 'wall'} time, mean over steps "
            f"2..N (max over {comm.size} rank(s)), "
            f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, "
            f"load average at end {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(md + "\n" + info)
    clock = "CPU" if a.cpu_time else "wall"
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    stem = ("cantilever_stages" + ("_ladder" if a.ladder else "") + ("_cpu" if a.cpu_time else "")
            + ("_every_step_mesh" if a.every_step_mesh else "")
            + (f"_np{comm.size}" if comm.size > 1 else "") + ("_quick" if a.quick else ""))
    stem = a.name or stem
    (out / f"{stem}.json").write_text(json.dumps(dict(ranks=comm.size, info=info,
                                                      results=results), indent=2))
    (out / f"{stem}.md").write_text(f"# PFEM cantilever: {clock} time per step by stage\n\n"
                                    f"{md}\n\n{info}\n\nStages: see the docstring of "
                                    f"benchmarks/cantilever_stages.py.\n")


if __name__ == "__main__":
    main()
