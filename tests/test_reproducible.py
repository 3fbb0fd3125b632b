"""Same inputs, same result: a scene run twice gives bit-identical particle positions,
in one process and in fresh processes, on 1 and on 2 ranks (each rank count against
itself: the partition changes the order of the sums, so 1 and 2 ranks agree to
round-off only, test_contact.py). The granular collapse flows chaotically, so a
difference at round-off anywhere in the run (a solver whose reductions follow message
timings, a decision taken from measured times) grows into a different deposit; the
sliding block adds contact with friction and the interface mesh."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from reproducibility_runner import final_positions

RUNNER = Path(__file__).with_name("reproducibility_runner.py")
MPIEXEC = Path(sys.executable).with_name("mpiexec")


# ("granular_unrefined", the column without particle insertion, is in the runner for
# studies: the demo's quick mode inserts, and the suite runs what the demo runs)
@pytest.mark.parametrize("scene", ["granular", "sliding_block"])
def test_twice_in_one_process(scene):
    first, second = final_positions(scene), final_positions(scene)
    assert first.shape == second.shape
    moved = np.abs(first - second).max()
    assert np.array_equal(first, second), f"{scene}: runs differ by up to {moved:.3e} m"


def run(ranks, scene, out):
    out.mkdir()
    cmd = [str(MPIEXEC), "-n", str(ranks), sys.executable, str(RUNNER), scene, str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert done.returncode == 0, done.stderr[-2000:]
    return np.load(out / "positions.npy")


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="spawns its own mpiexec runs")
@pytest.mark.parametrize("ranks", [1, 2])
@pytest.mark.parametrize("scene", ["granular", "sliding_block"])
def test_twice_in_fresh_processes(tmp_path, ranks, scene):
    first, second = (run(ranks, scene, tmp_path / name) for name in ("first", "second"))
    assert np.array_equal(first, second), \
        f"{scene}, {ranks} rank(s): runs differ by up to {np.abs(first - second).max():.3e} m"
