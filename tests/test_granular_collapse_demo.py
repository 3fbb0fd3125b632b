"""demos/granular_collapse.py --quick (a = 1 Drucker-Prager column, h = L0 / 6, floor of
fixed particle rows, 3.5 tau), on 1 and 2 ranks: the column must really collapse and
come to rest on the floor, with its mass kept.

Measured on the quick case (1 rank): runout (L - L0) / L0 = 0.50 where the deposit
thins below one spacing and 1.05 to its farthest grain (Lube et al. 2005: 1.2; at
h = L0 / 6 the front is known to a spacing, 0.17), final height 0.080 m of 0.1 m,
meshed area +2.0 % of L0 H0 once the base layer the particle floor adds, h (tip - L0),
is taken off, kinetic energy at the end 1.4 % of its peak, floor force 273.9 N/m
against the 275.9 N/m weight of the mesh (0.7 %), 178 steps, one dt halving, median 6
Newton iterations.
"""
import pytest
from mpi4py import MPI

from test_demos import load_demo

H0 = 0.1          # a = 1, L0 = 0.1 m
SPACING = 0.1 / 6


@pytest.fixture(scope="module")
def collapse(tmp_path_factory):
    comm = MPI.COMM_WORLD
    out = comm.bcast(tmp_path_factory.mktemp("granular") if comm.rank == 0 else None, root=0)
    result = load_demo("granular_collapse").main(["--quick", "--quiet", "--out", str(out),
                                                  "--output-every", "20"])
    comm.Barrier()
    return out, result


def test_the_column_spreads_and_slumps(collapse):
    _, r = collapse
    # A column that does not yield stays at runout 0 (only the elastic bulge, ~1e-3);
    # one that the solver blows apart flies far beyond the experiments' 1.2. Both
    # fronts are known to about one spacing (0.17 in these units).
    assert r["runout"] >= 0.3, r["runout"]
    assert 0.6 < r["tip_runout"] < 2.0, r["tip_runout"]
    assert r["tip_runout"] >= r["runout"] - 1e-12
    # the top falls: the failure wedge takes the column's top corner with it
    assert r["final_height"] < 0.95 * H0, r["final_height"]
    # the flow is away from the wall: the front never falls back behind the column's face
    assert (r["history"]["front"] > 0.1 - 1e-3 * SPACING).all()


def test_the_mass_is_kept(collapse):
    _, r = collapse
    # Cohesionless Drucker-Prager with zero dilatancy flows at constant volume (the
    # elastic compression rho g H0 / K is 0.2 %); the particle floor meshes a layer one
    # spacing thick under the grains that cover new floor, which is taken off. What is
    # left is the alpha shape's own gain and loss at the free surface (+2.0 %) and the
    # tip's uncertainty (one spacing of base layer, h^2 / (L0 H0) = 2.8 %).
    assert abs(r["area_change"]) < 0.06, r["area_change"]


def test_the_deposit_comes_to_rest_on_the_floor(collapse):
    _, r = collapse
    assert r["kinetic_final"] < 0.05 * r["kinetic_peak"], (r["kinetic_final"], r["kinetic_peak"])
    # at rest the smooth back wall carries no vertical force: the floor carries the
    # weight of everything meshed (grains, base layer, floor rows)
    fy = r["floor_force_final"][1]
    assert abs(fy / r["supported_weight"] - 1.0) < 0.05, (fy, r["supported_weight"])
    # no grain passes through the floor's top row (y = -h)
    assert r["lowest"] > -SPACING, r["lowest"]
    assert r["loose"] <= 5, r["loose"]


def test_outputs(collapse):
    out, r = collapse
    for name in ("pfem.pvd", "history.csv", "collapse.csv", "collapse.png", "collapse.gif"):
        assert (out / name).stat().st_size > 0, name
    assert len((out / "collapse.csv").read_text().splitlines()) == r["steps"] + 1
    assert (out / "collapse.csv").read_text().startswith("t,dt,kinetic,strain")


def test_bad_command_line_values_exit_with_code_2():
    demo = load_demo("granular_collapse")
    for argv in (["--aspect", "0"], ["--sweep", "1", "-2"], ["--resolution", "1"],
                 ["--dt", "0"], ["--floor", "ice"]):
        with pytest.raises(SystemExit) as exit_info:
            demo.main(argv + ["--quiet"])
        assert exit_info.value.code == 2, argv
