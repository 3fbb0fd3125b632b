"""The two scenes of test_reproducible.py, run for their number of steps: the granular
column collapse of demos/granular_collapse.py --quick (a = 1 Drucker-Prager, h = L0 / 6,
remeshed every step, optionally with particle insertion and removal) and a block sliding
on a rigid incline with Coulomb friction (contact). As a script (under mpiexec) it runs
one scene and writes the final particle positions to OUT/positions.npy."""
import sys
from pathlib import Path

import numpy as np

import pfem_dolfinx as pfem

DEMOS = Path(__file__).resolve().parents[1] / "demos"
G = 9.81


def granular_collapse(refine=False, steps=200):
    """demos/granular_collapse.py --quick's scene and Simulation (the demo's settings)."""
    sys.path.insert(0, str(DEMOS))
    import granular_collapse as demo
    spacing = demo.WIDTH / 6
    scene, _, _ = demo.make_scene(1.0, spacing, "particles", 0.5, demo.GRANULAR["E"],
                                  symmetric=False, refine=refine)
    gamma = 0.6
    sim = pfem.Simulation(scene, dt=2e-3, gamma=gamma, beta=(gamma + 0.5) ** 2 / 4,
                          progress=False, petsc_options={"snes_linesearch_type": "bt"},
                          refine=pfem.Refinement() if refine else None)
    return sim, steps


def sliding_block(steps=40):
    """A 0.5 x 0.25 m elastic block on a rigid 30-degree incline, mu = 0.3 < tan 30."""
    theta = np.radians(30.0)
    floor = pfem.Body.rectangle("floor", (-0.5, -0.2), (4.0, 0.2), 0.1, pfem.Rigid())
    block = pfem.Body.rectangle("block", (0.0, 0.0), (0.5, 0.25), 0.05,
                                pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0))
    scene = pfem.Scene([floor, block], gravity=(G * np.sin(theta), -G * np.cos(theta)),
                       contact=pfem.Contact(friction=0.3))
    return pfem.Simulation(scene, dt=0.01, gamma=0.9, beta=0.49, progress=False), steps


SCENES = {"granular": granular_collapse,
          "granular_refined": lambda: granular_collapse(refine=True),
          "sliding_block": sliding_block}


def final_positions(scene):
    """All particles' positions (m) at the end of the scene's run, on every rank."""
    sim, steps = SCENES[scene]()
    for _ in range(steps):
        sim.step()
    x = sim.particles.x.copy()
    sim.close()
    return x


if __name__ == "__main__":
    from mpi4py import MPI
    scene, out = sys.argv[1], Path(sys.argv[2])
    x = final_positions(scene)
    if MPI.COMM_WORLD.rank == 0:
        np.save(out / "positions.npy", x)
