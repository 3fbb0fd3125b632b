"""demos/cutting.py --quick (orthogonal cutting of a J2-hardening workpiece by a rigid tool),
on 1 and 2 ranks: a chip forms, the forces are those of cutting, the outputs exist.
Measured figures: docs/demo_notes.md, section "cutting".
"""
import numpy as np
import pytest
from mpi4py import MPI

from test_demos import load_demo


@pytest.fixture(scope="module")
def cutting(tmp_path_factory):
    comm = MPI.COMM_WORLD
    out = comm.bcast(tmp_path_factory.mktemp("cutting") if comm.rank == 0 else None, root=0)
    summary = load_demo("cutting").main(["--quick", "--quiet", "--out", str(out),
                                         "--output-every", "20"])
    comm.Barrier()
    return out, summary


def test_a_chip_forms(cutting):
    _, s = cutting
    assert abs(s["travel"] - 0.3) < 1e-9
    # Material of the cut layer (depth d) shears up the rake face: without a chip the
    # material ahead of the tool would only bulge by the elastic-plastic pile-up of a
    # blunt indenter, well below d. Continuity of volume puts a chip of thickness t_c >= d
    # (chip ratio >= 1) on the rake face.
    assert s["chip_height"] > s["depth"], (s["chip_height"], s["depth"])
    # the tool really cuts: the chip is sheared well beyond the initial yield strain
    assert s["eps_p_max"] > 1.0


def test_cutting_forces(cutting):
    _, s = cutting
    # Energy: the work of the tool goes into plastic work, friction, stored elastic and
    # penalty energy, all >= 0; the plastic work int int sigma_y(eps_p) d eps_p dA is at
    # least sigma_y0 int eps_p dA (the flow stress never falls below the initial yield
    # stress). The discrete balance holds to the remeshing error (a few %), far inside the
    # measured margin.
    assert s["tool_work"] > s["plastic_work_lower_bound"] > 0.0
    # Merchant's shear-plane estimate (perfectly plastic at the initial yield stress) sets
    # the scale: the hardening flow stress (300 -> 450+ MPa), the edge radius and the
    # thick chip put the simulated force above it; 4 x would mean the tool ploughs
    # rather than cuts
    assert s["merchant_cutting_force"] < s["cutting_force"] < 4.0 * s["merchant_cutting_force"]
    # with mu = 0.3 (friction angle 16.7 deg) above the rake angle (8 deg) the thrust
    # pushes the tool away from the machined surface, and it is smaller than F_c
    assert 0.0 < s["thrust_force"] < s["cutting_force"]
    # the interface force on the tool is what its prescribed-motion support holds
    assert s["action_reaction"] < 1e-10


def test_outputs(cutting):
    out, s = cutting
    for name in ("pfem.pvd", "history.csv", "cutting.csv", "forces.png", "eps_p.png",
                 "von_mises.png", "cutting.gif"):
        assert (out / name).stat().st_size > 0, name
    assert len((out / "history.csv").read_text().splitlines()) == s["steps"] + 1
    rows = (out / "cutting.csv").read_text().splitlines()
    assert rows[0].startswith("t,travel,cutting_force,thrust_force") and len(rows) == s["steps"] + 1
