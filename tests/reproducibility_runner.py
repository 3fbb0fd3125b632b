"""The two scenes of test_reproducible.py, run for their number of steps with the library's
defaults: a granular column collapse (a = 1 cohesionless Drucker-Prager column, 6
particles across, against a smooth wall on a floor of fixed particles: the scene of
demos/granular_collapse.py --quick; with particle insertion, the default for plastic
bodies, or without) and a block sliding on a rigid incline with Coulomb friction
(contact). As a script (under mpiexec) it runs one scene and writes the final particle
positions to OUT/positions.npy."""
import sys
from pathlib import Path

import numpy as np

import pfem_dolfinx as pfem
from pfem_dolfinx.clouds import rectangle_cloud

G = 9.81


def granular_column():
    """The scene of a cohesionless Drucker-Prager column (0.1 m square, 6 particles across)
    against a smooth back wall x = 0, on two fixed floor rows of the same body reaching
    0.3 m: the scene of the granular collapse demo's quick mode."""
    width, spacing = 0.1, 0.1 / 6
    grid = rectangle_cloud((0.0, 0.0), (width, width), spacing)
    floor = rectangle_cloud((0.0, -2.0 * spacing), (0.3, spacing), spacing)
    material = pfem.DruckerPrager(E=1e6, nu=0.3, rho=1500.0, cohesion=0.0,
                                  friction_angle=30.0)
    column = pfem.Body.from_points("column", np.vstack([grid, floor]), material,
                                   spacing=spacing)
    column.fix(lambda x: x[:, 1] < -0.5 * spacing)
    column.fix(lambda x: (x[:, 0] < 1e-12) & (x[:, 1] > -0.5 * spacing), components=(0,))
    return pfem.Scene([column], gravity=(0.0, -G))


def granular_collapse(refine=True, steps=200):
    """The column's collapse on the library's defaults; refine=False switches the default
    particle insertion off."""
    sim = pfem.Simulation(granular_column(), dt=2e-3, progress=False,
                          **({} if refine else {"refine": None}))
    return sim, steps


def sliding_block(steps=40):
    """A 0.5 x 0.25 m elastic block on a rigid 30-degree incline, mu = 0.3 < tan 30."""
    theta = np.radians(30.0)
    floor = pfem.Body.rectangle("floor", (-0.5, -0.2), (4.0, 0.2), 0.1, pfem.Rigid())
    block = pfem.Body.rectangle("block", (0.0, 0.0), (0.5, 0.25), 0.05,
                                pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0))
    scene = pfem.Scene([floor, block], gravity=(G * np.sin(theta), -G * np.cos(theta)),
                       contact=pfem.Contact(friction=0.3))
    return pfem.Simulation(scene, dt=0.01, progress=False), steps


SCENES = {"granular": granular_collapse,
          "granular_unrefined": lambda: granular_collapse(refine=False),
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
