"""Run the cantilever for a number of steps with checkpoints; optionally SIGKILL itself
after a given step (a crash mid-run), or restart from a checkpoint first. Writes the
final particle positions to OUT/positions.npy. Used by test_restart.py."""
import os
import signal
import sys

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem

out, steps, kill_after, restart = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
beam = pfem.Body.rectangle("beam", (0.0, 0.0), (5.0, 1.0), 0.1, pfem.LinearElastic(2.1e7, 0.3, 800.0))
beam.fix(lambda x: x[:, 0] < 1e-9)
sim = pfem.Simulation(pfem.Scene([beam], gravity=(0.0, -9.81)), dt=0.01, progress=False,
                      checkpoint_every=5, checkpoint_dir=out)
if restart != "-":
    sim.restart(restart)
while sim.step_index < steps:
    sim.step()
    if sim.step_index == kill_after:
        os.kill(os.getpid(), signal.SIGKILL)
if MPI.COMM_WORLD.rank == 0:
    np.save(os.path.join(out, "positions.npy"), sim.positions("beam"))
