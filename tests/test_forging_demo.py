"""The forging demo's --quick mode (upsetting to 10 % height reduction), on 1 and 2 ranks:
the physical facts it must show, and its outputs."""
import numpy as np
from mpi4py import MPI

from test_demos import load_demo

PLANE_STRAIN_YIELD_FORCE = 2.0 / np.sqrt(3.0) * 250.0 * 1.0   # 2k x width (N/mm) = 288.7


def test_forging_demo_quick(shared_tmp):
    out = shared_tmp / "forging"
    summary = load_demo("forging").main(["--quick", "--quiet", "--out", str(out),
                                         "--output-every", "5"])
    history = summary["history"]          # t, reduction, force, area, newton, retries
    reduction, force = history[:, 1], history[:, 2]
    assert abs(reduction[-1] - 0.10) < 1e-9 and summary["steps"] >= 20
    # Once the billet has yielded (1 % reduction) the platen force is the plane-strain
    # yield load 2k x width plus a little hardening and friction; from there it grows
    # with the reduction: hardening (H = 400 MPa) and the friction hill of the sticking
    # platens as the billet gets flatter. Monotonic within noise: no step loses more
    # than 1 % of the force, 90 % of the steps gain.
    assert 1.0 < np.interp(0.01, reduction, force) / PLANE_STRAIN_YIELD_FORCE < 1.15
    increments = np.diff(force)
    assert (increments > -0.01 * force[:-1]).all()
    assert (increments > 0).mean() >= 0.9
    assert force[-1] > 1.25 * force[0]
    # Plastic flow is isochoric: the meshed area changes only by the elastic compression.
    assert abs(summary["area_change_percent"]) < 0.5
    assert abs(history[:, 3] / 1.5 - 1.0).max() < 0.005
    assert summary["eps_p_max"] > 0.1                  # the billet has really yielded
    # SNES: quadratic Newton with the consistent tangent, at the demo's dt.
    assert summary["newton_median"] <= 6
    MPI.COMM_WORLD.Barrier()
    for name in ("pfem.pvd", "eps_p.pvd", "eps_p.png", "force.png", "history.csv",
                 "forging.csv"):
        assert (out / name).stat().st_size > 0
    rows = (out / "forging.csv").read_text().splitlines()
    assert rows[0].startswith("t_s,reduction,platen_force") and len(rows) == len(history) + 1
