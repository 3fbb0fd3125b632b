"""Remeshing keeps nothing alive: the resident memory of a run remeshed at every step stays
flat once its caches are warm (benchmarks/memory_remesh.py measures the same over 2000
steps: +0.1 MiB on 1 rank)."""
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem


def rss_mib() -> float:
    """This process's resident set size (MiB), from /proc/self/status (Linux)."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    pytest.skip("no VmRSS in /proc/self/status")


def test_memory_is_flat_over_800_remeshes():
    """A cantilever of 156 particles remeshed at every step (new mesh, spaces, forms and
    PETSc objects each time), its StepRecords dropped (they are kept by design, about
    3.4 kB per step): after 200 warm-up steps, 800 more grow the RSS by less than 1 MiB.
    Anything a remesh left behind would be at least its mesh and matrix, over 10 kB per
    step here, 8 MiB in all; the measured growth is 0.1 MiB over 1800 steps. On every rank
    (on 2 ranks rank 0 factorises with MUMPS, in double precision: single-precision
    factors would add 140 bytes per solve, benchmarks/results/faults_audit.md)."""
    beam = pfem.Body.rectangle("beam", (0.0, 0.0), (5.0, 1.0), 0.2,
                               pfem.LinearElastic(E=2.1e7, nu=0.3, rho=800.0))
    beam.fix(lambda x: x[:, 0] < 1e-9)
    sim = pfem.Simulation(pfem.Scene([beam], gravity=(0.0, -9.81)), dt=0.01,
                          remesh="always", progress=False)

    def run(steps):
        for _ in range(steps):
            assert sim.step().remeshed
            del sim.history[:-1]

    run(200)
    before = rss_mib()
    run(800)
    growth = MPI.COMM_WORLD.allreduce(rss_mib() - before, op=MPI.MAX)    # the same on every rank
    assert growth < 1.0, f"RSS grew by {growth:.2f} MiB over 800 remeshed steps"
