"""Memory over many remeshes: the resident set size (RSS) of every rank while a
cantilever is remeshed at every step.

The scene is the cantilever of benchmarks/drivers/cantilever.py (5 x 1 m, clamped at
x = 0, E = 2.1e7 Pa, nu = 0.3, rho = 800 kg/m^3, gravity) at spacing 0.2 m (156
particles), dt = 0.01 s, remesh="always": every step builds a new mesh, function spaces,
forms and PETSc objects, so anything a step keeps alive shows as RSS growing with the
step count. RSS (VmRSS of /proc/self/status, MiB) is sampled every `--every` steps on
every rank; the figure is the growth from the first sample after the warm-up (the
first `--warmup` steps, where caches and the allocator's pools fill) to the last, and
the least-squares slope over those samples (MiB per 1000 steps).

The run keeps one StepRecord per step (sim.history: energies, areas, masses, residual
norms, timings; a few kB each), which grows the RSS by design; `--drop-records` deletes
all but the last record after every step, so what growth remains is what the steps
themselves keep alive (meshes, forms, PETSc objects left behind).

    mpiexec -n 2 python benchmarks/memory_remesh.py --steps 2000
"""
import argparse
import time

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem


def rss_mib() -> float:
    """This process's resident set size (MiB), from /proc/self/status."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status (not Linux?)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--every", type=int, default=100)
    parser.add_argument("--warmup", type=int, default=200)
    parser.add_argument("--drop-records", action="store_true",
                        help="keep only the last StepRecord (sim.history[-1])")
    args = parser.parse_args()
    comm = MPI.COMM_WORLD
    beam = pfem.Body.rectangle("beam", (0.0, 0.0), (5.0, 1.0), 0.2,
                               pfem.LinearElastic(E=2.1e7, nu=0.3, rho=800.0))
    beam.fix(lambda x: x[:, 0] < 1e-9)
    sim = pfem.Simulation(pfem.Scene([beam], gravity=(0.0, -9.81)), dt=0.01,
                          remesh="always", progress=False)
    samples, remeshed, start = [], 0, time.perf_counter()
    for _ in range(args.steps):
        remeshed += sim.step().remeshed
        if args.drop_records:
            del sim.history[:-1]
        if sim.step_index % args.every == 0:
            samples.append((sim.step_index, comm.allgather(rss_mib())))
    wall = time.perf_counter() - start
    if comm.rank != 0:
        return
    steps = np.array([s for s, _ in samples])
    rss = np.array([r for _, r in samples])                   # (samples, ranks)
    kept = steps >= args.warmup
    print(f"{comm.size} rank(s), {args.steps} steps, {remeshed} remeshed, {wall:.1f} s, "
          f"{len(sim.particles.x)} particles, "
          f"{'last StepRecord only' if args.drop_records else 'every StepRecord kept'}")
    print("step  " + "  ".join(f"rank {r} RSS (MiB)" for r in range(comm.size)))
    for s, r in zip(steps, rss):
        print(f"{s:5d}  " + "  ".join(f"{v:16.1f}" for v in r))
    for r in range(comm.size):
        growth = rss[kept, r][-1] - rss[kept, r][0]
        slope = np.polyfit(steps[kept], rss[kept, r], 1)[0] * 1000.0
        print(f"rank {r}: RSS {rss[kept, r][0]:.1f} MiB at step {steps[kept][0]}, "
              f"{rss[kept, r][-1]:.1f} MiB at step {steps[kept][-1]}: growth {growth:+.1f} MiB, "
              f"slope {slope:+.2f} MiB per 1000 steps, peak {rss[:, r].max():.1f} MiB")


if __name__ == "__main__":
    main()
