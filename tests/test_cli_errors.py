"""pfem_dolfinx.cli, the demos' command line: a failed run is reported once and ends with
exit code 1; --quick's values give way to explicit options; --help shows the defaults; a
bad option value, and a restart with nothing left to run, exit with code 2 and a message;
--log-level sets the pfem_dolfinx logger only."""
import pytest
from mpi4py import MPI

from pfem_dolfinx.cli import run_demo
from pfem_dolfinx.simulation import StepFailed


def test_a_step_failure_is_reported_once_with_exit_code_1(capsys):
    def failing_main(argv=None):
        raise StepFailed("step 3 from t=0.1 s did not converge after 4 dt halvings")

    with pytest.raises(SystemExit) as stop:
        run_demo(failing_main)
    assert stop.value.code == 1
    err = capsys.readouterr().err
    on_rank_0 = MPI.COMM_WORLD.rank == 0
    assert ("StepFailed: step 3 from t=0.1 s did not converge" in err) == on_rank_0
    assert "Traceback" not in err


def test_other_errors_are_not_swallowed():
    def broken_main(argv=None):
        raise ValueError("alpha must be > 1")

    with pytest.raises(ValueError, match="alpha must be > 1"):
        run_demo(broken_main)


def quick_parser():
    from pfem_dolfinx.cli import demo_parser
    parser = demo_parser("a demo", out="results/a")
    parser.add_argument("--t-end", type=float, default=2.0, help="end time (s)")
    parser.add_argument("--spacing", type=float, default=0.1, help="particle spacing (m)")
    return parser


def test_explicit_options_win_over_quick():
    from pfem_dolfinx.cli import parse
    quick = dict(t_end=0.6, spacing=0.2)
    args = parse(quick_parser(), ["--quick", "--t-end", "0.2"], quick=quick)
    assert (args.t_end, args.spacing) == (0.2, 0.2)
    args = parse(quick_parser(), ["--quick"], quick=quick)
    assert (args.t_end, args.spacing) == (0.6, 0.2)
    args = parse(quick_parser(), ["--t-end", "0.3"], quick=quick)
    assert (args.t_end, args.spacing) == (0.3, 0.1)


def test_help_shows_the_defaults(capsys):
    from pfem_dolfinx.cli import parse
    with pytest.raises(SystemExit) as stop:
        parse(quick_parser(), ["--help"])
    assert stop.value.code == 0
    text = " ".join(capsys.readouterr().out.split())    # argparse wraps the lines
    assert "end time (s) (default: 2.0)" in text
    assert "output folder (pfem.pvd time series, PNG, CSV) (default: results/a)" in text


@pytest.mark.parametrize("argv, message", [
    (["--log-level", "LOUD"], "--log-level: unknown level 'LOUD'"),
    (["--output-every", "-1"], "--output-every must be >= 0"),
    (["--restart", "/no/such/folder"], "--restart: no such checkpoint folder or file")])
def test_bad_common_options_exit_with_code_2(capsys, argv, message):
    from pfem_dolfinx.cli import parse
    with pytest.raises(SystemExit) as stop:
        parse(quick_parser(), argv)
    assert stop.value.code == 2 and message in capsys.readouterr().err


def test_log_level_sets_the_pfem_dolfinx_logger_only():
    import logging

    from pfem_dolfinx.cli import parse
    root = logging.getLogger().level
    parse(quick_parser(), ["--log-level", "debug"])
    on_rank_0 = MPI.COMM_WORLD.rank == 0
    assert logging.getLogger("pfem_dolfinx").level == (logging.DEBUG if on_rank_0
                                                       else logging.ERROR)
    assert logging.getLogger().level == root
    parse(quick_parser(), [])
    assert logging.getLogger("pfem_dolfinx").level == (logging.WARNING if on_rank_0
                                                       else logging.ERROR)


def test_a_restart_at_the_end_time_exits_2_and_leaves_the_series(shared_tmp, capsys):
    """run_with_output(restart=...) from a checkpoint at t_end: exit code 2 on every rank,
    the message on rank 0 only, and out/pfem.pvd byte for byte as the first run left it;
    a later t_end goes on from the checkpoint."""
    import pfem_dolfinx as pfem
    from pfem_dolfinx.cli import run_with_output

    from conftest import cantilever_body

    def simulation(**kwargs):
        return pfem.Simulation(pfem.Scene([cantilever_body(0.25)], gravity=(0.0, -9.81)),
                               dt=0.01, progress=False, **kwargs)
    out = shared_tmp / "ended"
    run_with_output(simulation(checkpoint_every=2, checkpoint_dir=out), 0.02,
                    lambda sim, record: None, out, 1)
    MPI.COMM_WORLD.Barrier()
    listing = (out / "pfem.pvd").read_bytes()
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        run_with_output(simulation(), 0.02, lambda sim, record: None, out, 1, restart=out)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert ("nothing left to run" in err and "t = 0.02 s" in err) == (MPI.COMM_WORLD.rank == 0)
    assert (out / "pfem.pvd").read_bytes() == listing
    steps = []
    run_with_output(simulation(), 0.03, lambda sim, record: steps.append(record.step), out, 1,
                    restart=out)
    assert steps == [3]
