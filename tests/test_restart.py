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


@pytest.mark.parametrize("settings", [dict(rho_inf=0.8), dict(quasi_static=True)],
                         ids=["generalized-alpha", "quasi-static"])
def test_restart_keeps_the_step_start_loads(shared_tmp, settings):
    """A cantilever under a tip traction that rises with t, checkpointed after 4 steps
    and restarted in a new Simulation ends where the uninterrupted run does, to the bit:
    the force-averaged generalized-alpha residual takes its step-start loads at the
    checkpoint's time (not at t = 0), and a quasi-static run its load ramp."""
    import pfem_dolfinx as pfem

    def simulation():
        beam = pfem.Body.rectangle("beam", (0.0, 0.0), (5.0, 1.0), 0.25,
                                   pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0))
        beam.fix(lambda x: x[:, 0] < 1e-9)
        beam.traction(lambda x: x[:, 0] > 5.0 - 1e-9, value=lambda t: (0.0, -2e3 * t))
        return pfem.Simulation(pfem.Scene([beam]), dt=0.05, progress=False, **settings)

    full = simulation()
    for _ in range(4):
        full.step()
    path = full.checkpoint(shared_tmp)
    full.run(0.4)
    resumed = simulation().restart(path)
    resumed.run(0.4)
    assert resumed.step_index == full.step_index == 8
    assert np.array_equal(resumed.positions("beam"), full.positions("beam"))
