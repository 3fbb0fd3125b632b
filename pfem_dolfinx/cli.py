"""Command-line helpers shared by the demos, and the `pfem-dolfinx` entry point."""
import argparse
import logging
import sys
import time
from pathlib import Path

from mpi4py import MPI


def demo_parser(description: str, **defaults) -> argparse.ArgumentParser:
    """The options every demo takes (--out, --quick, --quiet, --output-every, --log-level,
    --checkpoint-every, --restart); --help lists them with their defaults."""
    parser = argparse.ArgumentParser(description=description,
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--out", default=defaults.get("out", "results/demo"), metavar="FOLDER",
                        help="output folder (pfem.pvd time series, PNG, CSV)")
    parser.add_argument("--quick", action="store_true",
                        help="short run (used by the tests); options given explicitly keep "
                             "their values")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar (drawn only when stderr is a terminal)")
    parser.add_argument("--output-every", type=int, default=defaults.get("output_every", 5),
                        metavar="N", help="a frame of pfem.pvd every N steps, at the start, at the end (0: none)")
    parser.add_argument("--log-level", default="WARNING", metavar="LEVEL",
                        help="level of the pfem_dolfinx logger only (DEBUG, INFO: a line per "
                             "step, WARNING, ERROR)")
    parser.add_argument("--checkpoint-every", type=int, default=0, metavar="N",
                        help="write a restartable checkpoint into --out every N steps (0: never)")
    parser.add_argument("--restart", default=None, metavar="FOLDER",
                        help="resume from the checkpoint in FOLDER, continuing the pfem.pvd "
                             "series in --out")
    return parser


def parse(parser: argparse.ArgumentParser, argv=None, checks=(), quick=None):
    """Parse arguments; a bad value exits with code 2 and a readable message (argparse's
    own convention), on every rank alike. `checks`: (predicate(args), message) pairs.
    quick: {option dest: value} of the --quick mode, for the options not given on the
    command line. Sets the level of the pfem_dolfinx logger (not the root logger's)."""
    args = parser.parse_args(argv)
    if args.quick and quick:
        parser.set_defaults(**quick)        # defaults only: explicit options win
        args = parser.parse_args(argv)
    checks = [(lambda a: a.checkpoint_every >= 0, "--checkpoint-every must be >= 0"),
              (lambda a: a.output_every >= 0, "--output-every must be >= 0"),
              (lambda a: a.restart is None or Path(a.restart).exists(),
               "--restart: no such checkpoint folder or file"), *checks]
    for ok, message in checks:
        if not ok(args):
            parser.error(message)
    level = getattr(logging, str(args.log_level).upper(), None)
    if not isinstance(level, int):
        parser.error(f"--log-level: unknown level {args.log_level!r}")
    set_log_level(level)
    return args


def set_log_level(level: int, comm=MPI.COMM_WORLD):
    """The pfem_dolfinx logger at `level` on rank 0 and at ERROR on the others (one copy of
    each line), its records shown on stderr by the root logger's handler (basicConfig,
    if the root has none). The root logger's level stays: other libraries' DEBUG and
    INFO lines (matplotlib's) are not shown."""
    logging.basicConfig(format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("pfem_dolfinx").setLevel(level if comm.rank == 0 else logging.ERROR)


def resume(sim, folder, t_end):
    """--restart FOLDER: continue `sim` from the checkpoint in FOLDER; a checkpoint that
    is already at t_end (s) leaves nothing to run: exit code 2 with a message, on every
    rank alike."""
    sim.restart(folder)
    if sim.time >= t_end * (1.0 - 1e-12):
        if sim.comm.rank == 0:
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


def run_with_output(sim, t_end, record, out, output_every, comm=MPI.COMM_WORLD, restart=None):
    """Run `sim` to t_end (s), calling record(sim, step) after every step, and write the
    time series out/pfem.pvd (output.Output): the starting state (t = 0 for a new run),
    every `output_every`-th step and the final state; output_every 0: no series.
    restart: a checkpoint folder or file to resume from first (resume(): exit code 2 if
    it is already at t_end); the series in `out` is then continued (Output(...,
    append=True): its frames up to the checkpoint's time kept, those of a run that went
    on beyond it dropped, the resumed run's appended). A StepFailed leaves the series
    readable up to its last frame and is raised on. Returns the run's wall time (s, the
    slowest rank's)."""
    from .output import Output
    if restart is not None:
        resume(sim, restart, t_end)
    series = Output(out, every=output_every, append=restart is not None, comm=comm) \
        if output_every else None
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
