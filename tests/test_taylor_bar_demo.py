"""demos/taylor_bar.py --quick (the copper Taylor bar, axisymmetric, h = R0/4, to 20 us,
library defaults, the demo's dt: 0.3 h / c through the impact, h / (4 v0) after it), on 1
and 2 ranks.

Measured at 20 us: face radius 5.40 mm (largest radius 6.01 mm), length 28.08 mm, plastic
work 90.2 J of the 239.8 J impact energy, (K + U + W_p) / K0 = 0.9975, Newton median 3, no
dt halving, 152 steps in 8.6 s on 1 rank.
"""
import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem
from test_demos import load_demo


@pytest.fixture(scope="module")
def taylor(tmp_path_factory):
    comm = MPI.COMM_WORLD
    out = comm.bcast(tmp_path_factory.mktemp("taylor") if comm.rank == 0 else None, root=0)
    demo = load_demo("taylor_bar")
    result = demo.main(["--quick", "--quiet", "--out", str(out), "--output-every", "10"])
    comm.Barrier()
    return demo, out, result


def test_the_energy_goes_into_plastic_work(taylor):
    _, _, r = taylor
    # No energy may be created: K + U + W_p <= K0 up to round-off. What is lost is the
    # integrator's damping (measured 0.25 %; 3.3 % at h / (4 v0) through the impact);
    # the check's bound is 1 %.
    assert 0.99 < r["balance"] <= 1.0 + 1e-9, r["balance"]
    # by 20 us a third of K0 is plastic work (86 J measured): the bar has yielded
    assert 0.25 * r["kinetic0"] < r["plastic_work"] < 0.5 * r["kinetic0"]


def test_the_bar_shortens_and_mushrooms(taylor):
    _, _, r = taylor
    # 20 us at 227 m/s would shorten a rigid bar by 4.5 mm; the elastic-plastic bar's far
    # end is still moving at nearly v0 (measured 4.32 mm), its foot spreads to about
    # twice R0 (5.40 mm measured on the wall)
    shortening = 32.4e-3 - r["length"]
    assert 3.5e-3 < shortening < 4.54e-3, shortening
    assert 1.6 * 3.2e-3 < r["face_radius"] < 2.2 * 3.2e-3, r["face_radius"]


def test_the_axis_is_held(taylor):
    _, _, r = taylor
    x = r["positions"]
    on_axis = np.abs(x[:, 0]) < 1e-12
    assert on_axis.sum() >= 30 and np.all(x[:, 0] >= 0.0)


@pytest.mark.skipif(MPI.COMM_WORLD.size == 1, reason="compares with the 1-rank run")
def test_one_and_two_ranks_agree(taylor):
    demo, _, r = taylor
    # the same scene on one rank (each rank runs it alone): PFEM steps are deterministic
    # and the 2-rank solve differs only by the order of floating-point sums
    sim = pfem.Simulation(demo.make_scene(r["spacing"]), dt=demo.time_step(r["spacing"]),
                          progress=False,
                          comm=MPI.COMM_SELF)
    sim.run(20e-6)
    x1 = sim.positions("bar")
    assert x1.shape == r["positions"].shape
    assert np.abs(x1 - r["positions"]).max() < 1e-8 * 32.4e-3


def test_outputs_are_written(taylor):
    _, out, _ = taylor
    for name in ("pfem.pvd", "history.csv", "taylor_bar.png"):
        assert (out / name).stat().st_size > 0
