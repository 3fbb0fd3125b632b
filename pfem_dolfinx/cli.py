"""Command-line helpers shared by the demos, and the `pfem-dolfinx` entry point."""
import argparse
import logging
import sys
import time
from pathlib import Path

from mpi4py import MPI


def demo_parser(description: str, **defaults) -> argparse.ArgumentParser:
    """The options every demo takes (--out, --quick, --quiet, --output-every)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--out", default=defaults.get("out", "results/demo"),
                        help="output folder (pfem.pvd time series, PNG, CSV)")
    parser.add_argument("--quick", action="store_true", help="short run (used by the tests)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--output-every", type=int, default=defaults.get("output_every", 5),
                        help="a frame of pfem.pvd every N steps, at the start, at the end (0: none)")
    parser.add_argument("--log-level", default="WARNING", help="Python logging level")
    parser.add_argument("--checkpoint-every", type=int, default=0,
                        help="write a restartable checkpoint into --out every N steps (0: never)")
    parser.add_argument("--restart", default=None, metavar="FOLDER",
                        help="resume from the checkpoint in FOLDER")
    return parser


def parse(parser: argparse.ArgumentParser, argv=None, checks=()):
    """Parse arguments; a bad value exits with code 2 and a readable message (argparse's
    own convention), on every rank alike. `checks`: (predicate(args), message) pairs."""
    args = parser.parse_args(argv)
    checks = [(lambda a: a.checkpoint_every >= 0, "--checkpoint-every must be >= 0"),
              (lambda a: a.restart is None or Path(a.restart).exists(),
               "--restart: no such checkpoint folder or file"), *checks]
    for ok, message in checks:
        if not ok(args):
            parser.error(message)
    level = getattr(logging, str(args.log_level).upper(), None)
    if not isinstance(level, int):
        parser.error(f"--log-level: unknown level {args.log_level!r}")
    logging.basicConfig(level=level if MPI.COMM_WORLD.rank == 0 else logging.ERROR,
                        format="%(levelname)s %(name)s: %(message)s")
    return args


def resume(sim, folder, t_end):
    """--restart FOLDER: continue `sim` from the checkpoint in FOLDER; a checkpoint that
    is already at t_end (s) leaves nothing to run: exit code 2 with a message, on every
    rank alike."""
    sim.restart(folder)
    if sim.time >= t_end * (1.0 - 1e-12):
        if MPI.COMM_WORLD.rank == 0:
            print(f"--restart: the checkpoint in {folder} is at t = {sim.time:.6g} s, already "
                  f"at the end time {t_end:.6g} s: nothing left to run (give a later end "
                  "time or an earlier checkpoint)", file=sys.stderr)
        raise SystemExit(2)


def run_demo(main, argv=None):
    """A demo's `__main__`: main(argv), where a StepFailed (raised on every rank alike)
    is reported once, on rank 0, with what to try, and ends the process with exit code 1
    instead of a traceback from every rank."""
    from .simulation import StepFailed
    try:
        main(argv)
    except StepFailed as exc:
        if MPI.COMM_WORLD.rank == 0:
            print(f"StepFailed: {exc}\n(the output folder holds the run up to the last good "
                  "step)", file=sys.stderr)
        raise SystemExit(1) from None


def run_with_output(sim, t_end, record, out, output_every, comm=MPI.COMM_WORLD):
    """Run `sim` to t_end (s), calling record(sim, step) after every step, and write the
    time series out/pfem.pvd (output.Output): the starting state (t = 0 for a new run),
    every `output_every`-th step and the final state; output_every 0: no series. A
    StepFailed leaves the series readable up to its last frame and is raised on.
    Returns the run's wall time (s, the slowest rank's)."""
    from .output import Output
    series = Output(out, every=output_every, comm=comm) if output_every else None
    if series is not None:
        series.write(sim)

    def after_step(sim, step):
        record(sim, step)
        if series is not None:
            series(sim, step)

    wall = time.perf_counter()
    try:
        sim.run(t_end, callback=after_step)
        wall = comm.allreduce(time.perf_counter() - wall, op=MPI.MAX)
        if series is not None:
            series.write(sim)       # the final state (skipped if just written)
    finally:
        if series is not None:
            series.close()
    return wall


def main(argv=None):
    """`pfem-dolfinx`: print the versions of the stack this installation runs on."""
    import dolfinx
    import petsc4py
    import scipy

    import pfem_dolfinx

    if MPI.COMM_WORLD.rank == 0:
        print(f"pfem-dolfinx {pfem_dolfinx.__version__}: dolfinx {dolfinx.__version__}, "
              f"PETSc {'.'.join(map(str, petsc4py.PETSc.Sys.getVersion()))}, scipy {scipy.__version__}, "
              f"MPI ranks {MPI.COMM_WORLD.size}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
