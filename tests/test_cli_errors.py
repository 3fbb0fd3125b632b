"""pfem_dolfinx.cli.run_demo: a failed run is reported once and ends with exit code 1."""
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
