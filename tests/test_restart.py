"""A run killed with SIGKILL mid-way and restarted from its last checkpoint ends with
the particle positions of an uninterrupted run (to 1e-12 of the displacement), on 1
and on 2 ranks. The runs are subprocesses (mpiexec), so this test runs in the serial
session only."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from pfem_dolfinx.clouds import rectangle_cloud

RUNNER = Path(__file__).with_name("restart_runner.py")
MPIEXEC = Path(sys.executable).with_name("mpiexec")


def run(ranks, out, steps, kill_after=-1, restart="-"):
    cmd = [str(MPIEXEC), "-n", str(ranks), sys.executable, str(RUNNER), str(out), str(steps),
           str(kill_after), restart]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONUNBUFFERED": "1"})


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="spawns its own mpiexec runs")
@pytest.mark.parametrize("ranks", [1, 2])
def test_killed_run_restarts_exactly(tmp_path, ranks):
    full, crashed = tmp_path / "full", tmp_path / "crashed"
    done = run(ranks, full, 30)
    assert done.returncode == 0, done.stderr[-2000:]
    killed = run(ranks, crashed, 30, kill_after=17)
    assert killed.returncode != 0                    # it really died mid-run
    assert not (crashed / "positions.npy").exists()
    assert (crashed / "checkpoint.pkl").exists()      # the step-15 checkpoint survived
    resumed = run(ranks, crashed, 30, restart=str(crashed / "checkpoint.pkl"))
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    x_full, x_resumed = np.load(full / "positions.npy"), np.load(crashed / "positions.npy")
    scale = np.abs(x_full - rectangle_cloud((0.0, 0.0), (5.0, 1.0), 0.1)).max()
    assert scale > 0.1                                # the beam has moved (tip ~0.3 m)
    diff = np.abs(x_full - x_resumed).max()
    print(f"{ranks} rank(s): max |x_full - x_restarted| = {diff:.2e} m = {diff / scale:.1e} "
          "of the largest displacement")
    assert diff <= 1e-12 * scale
