"""The forging demo's --quick mode (upsetting to 10 % height reduction between rigid platens
in frictional contact), on 1 and 2 ranks: the physical facts it must show, and its outputs."""
import numpy as np
from mpi4py import MPI

from test_demos import load_demo

PLANE_STRAIN_YIELD_FORCE = 2.0 / np.sqrt(3.0) * 250.0 * 1.0   # 2k x width (N/mm) = 288.7


def test_forging_demo_quick(shared_tmp):
    """mu = 0.2 with the library defaults: the platen force is the plane-strain yield
    load and grows with the reduction, the area is kept, the billet barrels."""
    out = shared_tmp / "forging"
    summary = load_demo("forging").main(["--quick", "--quiet", "--out", str(out),
                                         "--output-every", "5"])
    h = summary["history"]
    reduction, force = h["reduction"], h["force"]
    assert abs(reduction[-1] - 0.10) < 1e-9 and summary["steps"] >= 20
    assert summary["friction"] > 0
    # Quasi-static equilibrium of the billet: the bottom platen carries what the top one
    # pushes (SNES converges the residual to ~1e-8 N/mm, forces are ~300 N/mm).
    assert np.allclose(h["bottom_force"], force, rtol=1e-6)
    # Once the billet has yielded (1 % reduction) the platen force is the plane-strain
    # yield load 2k x width plus a little hardening and friction (slab method: +3 %);
    # from there it grows with the reduction: hardening (H = 400 MPa), the friction hill
    # and the growing contact face. Monotonic within noise: no step loses more than 1 %
    # of the force, 90 % of the steps gain.
    assert 1.0 < np.interp(0.01, reduction, force) / PLANE_STRAIN_YIELD_FORCE < 1.15
    increments = np.diff(force)
    assert (increments > -0.01 * force[:-1]).all()
    assert (increments > 0).mean() >= 0.9
    assert force[-1] > 1.25 * force[0]
    # Plastic flow is isochoric: the billet's area changes only by the elastic compression.
    assert abs(summary["area_change_percent"]) < 0.5
    assert summary["area_change_max_percent"] < 0.5
    assert summary["eps_p_max"] > 0.1                  # the billet has really yielded
    # Friction holds the faces back: the billet barrels. The material row at mid-height
    # spreads more than the row on the platen face (without friction both stay equal to
    # 1e-3 mm, test below); at 10 % reduction and mu = 0.2 the difference is 0.11 mm,
    # more than a spacing (0.1 mm).
    assert summary["middle_width"] - summary["top_row_width"] > 0.05
    # The penalty keeps the platens out of the billet: penetration far below a spacing.
    assert summary["penetration_percent"] < 1.0
    # SNES: quadratic Newton with the consistent tangent from the last step's solution
    # converges in 3-5 iterates per solve (rtol 1e-10). A step solves once more after each
    # Uzawa update of the contact pressures (1 per step here, as the pressure grows by
    # ~2 % a step): the count per step is about twice that.
    assert summary["newton_per_solve_median"] <= 5
    assert summary["augmentations_median"] <= 2
    MPI.COMM_WORLD.Barrier()
    for name in ("pfem.pvd", "eps_p.png", "force.png", "forging.gif", "history.csv",
                 "forging.csv"):
        assert (out / name).stat().st_size > 0
    rows = (out / "forging.csv").read_text().splitlines()
    assert rows[0].startswith("t,reduction,force") and len(rows) == len(force) + 1


def test_forging_demo_frictionless(shared_tmp):
    """mu = 0: the upsetting is homogeneous. The platen force is then exactly the
    plane-strain flow load 2 k w of the current face width w, k = sigma_y(eps) / sqrt 3
    at the homogeneous strain eps = (2 / sqrt 3) ln(h0 / h) (the slab formula with
    mu = 0; it neglects only the elastic part of the strain, 0.1 %: tolerance 1 %), and
    every material row keeps the same width (no barrelling)."""
    out = shared_tmp / "forging_frictionless"
    summary = load_demo("forging").main(["--quick", "--quiet", "--out", str(out),
                                         "--output-every", "0", "--friction", "0"])
    h = summary["history"]
    yielded = h["reduction"] > 0.01
    assert np.allclose(h["force"][yielded], summary["slab"][yielded], rtol=0.01)
    assert abs(summary["middle_width"] - summary["top_row_width"]) < 1e-3
    assert abs(summary["face_width"] / summary["middle_width"] - 1.0) < 1e-3
    assert abs(summary["area_change_percent"]) < 0.5


def test_forging_demo_axisymmetric(shared_tmp):
    """--axisymmetric: a cylinder of radius 0.5 mm and height 1.5 mm, mu = 0.2, to 10 %.
    The platen force (N) against the axisymmetric slab estimate sigma_y pi R^2
    (1 + 2 mu R / (3 h)): an estimate that assumes uniform flow, while the faces stick
    and the billet barrels, so the band is wide; measured 0.97 at 0.5 % (still elastic
    in part), 1.00-1.04 from 2.5 % on (h = 0.1 mm). The volume is kept, the billet
    barrels, the bottom platen carries the top one's load."""
    out = shared_tmp / "forging_axisymmetric"
    summary = load_demo("forging").main(["--quick", "--quiet", "--out", str(out),
                                         "--output-every", "0", "--axisymmetric"])
    h = summary["history"]
    assert summary["axisymmetric"] and summary["friction"] > 0
    assert np.allclose(h["bottom_force"], h["force"], rtol=1e-6)
    ratio = h["force"] / summary["slab"]
    assert np.all((ratio[h["reduction"] > 0.02] > 0.97) & (ratio[h["reduction"] > 0.02] < 1.1))
    # the volume changes by the elastic compression alone (-0.069 %), as in plane strain
    assert abs(summary["area_change_percent"]) < 0.5
    # friction holds the faces back: the mid-height radius exceeds the face's by 0.026
    # mm (a quarter spacing; without friction the radii agree to 1e-3 mm)
    assert summary["middle_width"] - summary["top_row_width"] > 0.01
    assert summary["eps_p_max"] > 0.1 and summary["penetration_percent"] < 1.0
