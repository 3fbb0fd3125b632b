"""demos/die_filling.py --quick, on 1 and 2 ranks: a Drucker-Prager
powder bed resting on the die plate in a shoe beside the die is carried at 0.1 m/s over
a 20 x 20 mm die cavity and falls in as the shoe's open bottom passes over it. The quick
mode is the full run's filling: it ends when the shoe's front wall reaches the cavity's
far edge (t = 0.32 s), before the surplus slides over the filled cavity and the trailing
wall strikes it off (the full run's strike-off: docs/demo_notes.md, section
"die_filling"). The demo runs with the library's defaults (generalized-alpha with
rho_inf = 0, augmented-Lagrangian contact with the automatic penalty).

Fill ratio = powder area inside the cavity / cavity area, from the powder's alpha-shape
triangles clipped exactly to the cavity rectangle (postprocess.area_fraction_inside).
"""
import numpy as np
import pytest
from mpi4py import MPI

from test_demos import load_demo

WIDTH = DEPTH = 20e-3                # the cavity (m)


@pytest.fixture(scope="module")
def die_filling(tmp_path_factory):
    comm = MPI.COMM_WORLD
    out = comm.bcast(tmp_path_factory.mktemp("die_filling") if comm.rank == 0 else None, root=0)
    result = load_demo("die_filling").main(["--quick", "--quiet", "--out", str(out),
                                            "--output-every", "10"])
    comm.Barrier()
    return out, result


def test_fill_ratio_rises_monotonically_and_exceeds_0_8(die_filling):
    _, r = die_filling
    fill = r["history"]["fill"]
    # Monotone up to two surface triangles (h^2 / 2 of the cavity each): where the
    # powder surface crosses the cavity's mouth at its two rounded edges the alpha shape
    # may drop or add a boundary triangle from one step to the next. Later the surplus
    # sliding over the filled cavity drags its surface: the quick run stops before.
    # Measured to t = 0.32 s with the defaults: a strictly monotone rise to 0.969 on 1
    # rank (199 steps, 69 dt halvings, Newton median 15, max 80) and to 0.963 on 2 (201
    # steps, 70 halvings, median 15, max 104).
    tolerance = r["spacing"] ** 2 / (WIDTH * DEPTH)
    assert r["fill_max_drop"] < tolerance, (r["fill_max_drop"], tolerance)
    assert fill[0] == 0.0 and r["fill_final"] > 0.8, (fill[0], r["fill_final"])


def test_the_shoe_carries_the_powder_to_the_cavity(die_filling):
    _, r = die_filling
    h = r["history"]
    # The powder starts on the plate beside the cavity: nothing enters before the shoe's
    # open bottom reaches the cavity's mouth, and until then the bed moves with the
    # shoe (its mean x follows the shoe's travel to within a spacing: the bed starts
    # 0.75 mm clear of the back wall).
    before = h["t"] < r["t_front_in"]
    assert before.sum() >= 10
    assert np.all(h["fill"][before] == 0.0)
    carried = h["powder_x"][before] - h["powder_x"][0]
    np.testing.assert_allclose(carried, h["shoe_x"][before], atol=r["spacing"])


def test_no_powder_passes_through_the_die_or_the_shoe(die_filling):
    _, r = die_filling
    # No powder particle deeper than half a spacing inside the die's or the shoe's
    # triangles (through a wall; measured: deepest 1.2e-5 mm). A particle cut loose from the powder's alpha shape has
    # no interface element (the core stops its ballistic flight at a rigid surface,
    # contact/free_flight.py): none is cut loose here.
    assert r["die_depth_max"] < 0.5 * r["spacing"], r["die_depth_max"]
    assert r["shoe_depth_max"] < 0.5 * r["spacing"], r["shoe_depth_max"]
    assert r["free_max"] == 0, r["free_max"]
    # the augmented-Lagrangian contact stops its updates at a penetration of 1 % of the
    # interface spacing (Contact(penetration_tolerance=0.01)); a step whose updates ran
    # out is accepted with a larger one: bounded here by a tenth of the spacing
    assert r["history"]["contact_penetration"].max() < 0.1, (
        r["history"]["contact_penetration"].max())


def test_outputs(die_filling):
    out, r = die_filling
    for name in ("pfem.pvd", "history.csv", "die_filling.csv", "fill_ratio.png",
                 "snapshots.png"):
        assert (out / name).stat().st_size > 0, name
    assert len((out / "history.csv").read_text().splitlines()) == r["steps"] + 1
    assert len((out / "die_filling.csv").read_text().splitlines()) == r["steps"] + 1
