"""1 against 2 ranks at 1e5 particles, side by side in one run: the speed-up.

The foundation cantilever (benchmarks/drivers/cantilever.py) with remesh="always" at
spacing 1/141 m (100252 particles), N steps (--steps, default 8; --quick: spacing 1/71,
25632 particles, 4 steps), run as `mpiexec -n 1` and then `mpiexec -n 2` of this script
(one after the other: the two must not share the cores). For each rank count, from
`cantilever_stages.measure`: the set-up (Simulation(): particle checks, the initial alpha
shape, compiled forms),
the first step (it partitions the first mesh and assembles the first PETSc objects),
the steady step (mean of steps 2..N, max over ranks) and the whole run, set-up + all N
steps. --repeat R runs R such pairs, 1 rank and 2 alternately, and reports the median of
each figure (and each pair's speed-up: runs of the same code on these shared machines
differ by about 3 %). Printed and written to results/rank_speedup{,_quick,_<N>_steps}.{json,md}:

    speed-up        (time on 1 rank) / (time on 2 ranks), steady step and whole run
    serial share    Step I's triangulation stage (rank 0's edge flips, or Qhull and
                    alpha shape, of all particles; the kept-shape test is split over
                    the ranks), % of the 2-rank steady step

Target: speed-up >= 1.6 at 1e5 particles. In the first ~10 steps the cells
do not change (the mesh is kept: no mesh creation, the reuse test instead of Qhull,
each rank testing its share of the cells and edges);
with --steps 30 the bending beam's cells flip and the run remeshes: rank 0 repairs the
cells by edge flips (remesh/repair.py) and a new mesh (partitioned by coordinate
bisection, partition.py), matrix and MUMPS analysis follow.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "drivers"))
sys.path.insert(0, str(HERE))
import cantilever as cl  # noqa: E402

SPACING, QUICK_SPACING = 1.0 / 141, 1.0 / 71
SERIAL_STAGES = ("Delaunay+alpha",)


def child(spacing, steps, path, reproducible=True):
    """Under mpiexec: measure one run and write its figures (rank 0) to `path`."""
    from mpi4py import MPI

    import cantilever_stages as stages
    comm = MPI.COMM_WORLD
    n, setup, rows, newton = stages.measure(spacing, steps, comm, reproducible=reproducible)
    if comm.rank == 0:
        mean = rows[1:].mean(axis=0)
        names = list(stages.STAGES.values()) + ["other"]
        Path(path).write_text(json.dumps(dict(
            ranks=comm.size, particles=n, steps=steps, setup_s=setup,
            first_step_s=float(rows[0, -1]), steady_step_s=float(mean[-1]),
            whole_run_s=float(setup + rows[:, -1].sum()), newton_per_step=newton,
            stage_ms={k: 1e3 * float(v) for k, v in zip(names, mean[:-1])})))


def run(ranks, spacing, steps, reproducible=True):
    mpiexec = Path(sys.executable).with_name("mpiexec")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "figures.json"
        subprocess.run([str(mpiexec), "-n", str(ranks), sys.executable, __file__, "--child",
                        str(path), "--spacing", repr(spacing), "--steps", str(steps)]
                       + ([] if reproducible else ["--parallel-factor"]),
                       check=True, env=dict(os.environ, OMP_NUM_THREADS="1"))
        return json.loads(path.read_text())


def median_run(runs):
    """The figures of several runs of one rank count: the median of each."""
    med = lambda values: float(np.median(values))
    out = dict(runs[0])
    for key in ("setup_s", "first_step_s", "steady_step_s", "whole_run_s"):
        out[key] = med([r[key] for r in runs])
    out["stage_ms"] = {s: med([r["stage_ms"][s] for r in runs]) for s in runs[0]["stage_ms"]}
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=8)
    p.add_argument("--quick", action="store_true", help="25632 particles, 4 steps")
    p.add_argument("--repeat", type=int, default=1,
                   help="pairs of runs (1 rank, 2 ranks, alternately); medians are reported")
    p.add_argument("--parallel-factor", action="store_true",
                   help="Simulation(reproducible=False): MUMPS factorises on all ranks")
    p.add_argument("--spacing", type=float, default=None, help=argparse.SUPPRESS)
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = p.parse_args()
    spacing = a.spacing or (QUICK_SPACING if a.quick else SPACING)
    steps = 4 if a.quick else a.steps
    if a.child:
        return child(spacing, steps, a.child, not a.parallel_factor)
    pairs = [(run(1, spacing, steps, not a.parallel_factor),
              run(2, spacing, steps, not a.parallel_factor)) for _ in range(a.repeat)]
    one, two = (median_run([pair[i] for pair in pairs]) for i in (0, 1))
    serial = sum(two["stage_ms"][s] for s in SERIAL_STAGES) / (1e3 * two["steady_step_s"])
    keys = (("set-up s", "setup_s"), ("first step s", "first_step_s"),
            ("steady step s (mean of 2..N)", "steady_step_s"),
            (f"whole run s (set-up + {steps} steps)", "whole_run_s"))
    rows = [[label, f"{one[k]:.3f}", f"{two[k]:.3f}", f"{one[k] / two[k]:.2f}",
             ", ".join(f"{o[k] / t[k]:.2f}" for o, t in pairs)] for label, k in keys]
    md = cl.markdown_table(["", "1 rank", "2 ranks", "speed-up", "speed-up of each pair"], rows)
    info = (f"{one['particles']} particles, {steps} steps, remesh='always', wall time (max "
            f"over ranks), OMP_NUM_THREADS=1, median of {a.repeat} pair(s) of runs (1 rank, "
            f"then 2, alternately); serial share (Step I triangulation stage) "
            f"{100 * serial:.0f} % of the 2-rank steady step; Newton {one['newton_per_step']:.2f}"
            f" / {two['newton_per_step']:.2f} iterations per step; load average at end "
            f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
            + ("MUMPS on all ranks (reproducible=False)" if a.parallel_factor else
               "the factorisation on rank 0 (reproducible=True, the default)"))
    print(md + "\n\n" + info)
    stem = ("rank_speedup" + ("_quick" if a.quick else "")
            + (f"_{steps}_steps" if not a.quick and steps != 8 else "")
            + ("_parallel_factor" if a.parallel_factor else ""))
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / f"{stem}.json").write_text(json.dumps(dict(one_rank=one, two_ranks=two,
                                                      serial_share=serial, info=info), indent=2))
    (out / f"{stem}.md").write_text(f"# PFEM cantilever: 1 against 2 ranks\n\n{md}\n\n{info}\n\n"
                                    "See the docstring of benchmarks/rank_speedup.py.\n")


if __name__ == "__main__":
    main()
