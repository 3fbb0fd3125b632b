"""demos/impact.py --quick (two elastic disks colliding), on 1 and 2 ranks.

Measured on the quick case (h = 0.1 m, dt = 2 ms, Newmark gamma 0.6, 100 steps):
momentum drift 3.2e-15 (1 rank) / 3.5e-15 (2 ranks), energy never above E(0) (growth
<= 2e-15, final -3.5 %), relative velocity +1.924 m/s and gap 0.055 m at the end, no
particle inside the other disk, penetration at most 2.6e-4 m (0.26 % of the spacing),
max |F(left by right) + F(right by left)| 3.6e-12 N/m against a peak of 2.4e4 N/m.
"""
import numpy as np
import pytest
from mpi4py import MPI

from test_demos import load_demo

SPACING = 0.1     # the --quick spacing (m)
T_END = 0.2       # the demo's end time (s)


@pytest.fixture(scope="module")
def impact(tmp_path_factory):
    comm = MPI.COMM_WORLD
    out = comm.bcast(tmp_path_factory.mktemp("impact") if comm.rank == 0 else None, root=0)
    result = load_demo("impact").main(["--quick", "--quiet", "--out", str(out),
                                       "--output-every", "10"])
    comm.Barrier()
    return out, result


def test_momentum_is_conserved(impact):
    _, r = impact
    # No external force; the contact forces of each interface element sum to zero and the
    # consistent mass carries the same momentum over every remesh that keeps the mass.
    assert np.linalg.norm(r["p0"]) > 0.0
    assert r["momentum_drift"] < 1e-10, r["momentum_drift"]
    assert r["action_reaction"] < 1e-10, r["action_reaction"]


def test_initial_velocities_are_honoured(impact):
    _, r = impact
    # the first step is free flight: its kinetic energy is K(0) of the initial alpha shapes
    assert r["initial_kinetic_error"] < 1e-12, r["initial_kinetic_error"]


def test_total_energy_never_grows_by_more_than_one_percent(impact):
    _, r = impact
    assert r["energy_growth"] <= 0.01, r["energy_growth"]
    # gamma = 0.6 damps the vibrations the impact leaves (measured -3.5 %); more than 5 %
    # lost would mean the contact itself dissipates
    assert r["energy_final"] > -0.05, r["energy_final"]


def test_the_disks_touch_then_separate(impact):
    _, r = impact
    start, end = r["contact_interval"]
    assert 0.0 < start < end < T_END - 0.01 and r["peak_force"] > 0.0
    assert r["closest_time"] > start and r["closest_time"] < end
    # penalty contact: a small penetration while in contact, below 1 % of the spacing
    assert -0.01 * SPACING < r["min_gap"] < 0.0, r["min_gap"]
    assert r["separated"] and r["final_relative_velocity"] > 0.0 and r["final_gap"] > 0.0
    # elastic impact, a little numerical damping: 0.9 < e <= 1
    assert 0.9 < r["restitution"] <= 1.0, r["restitution"]


def test_no_particle_ends_inside_the_other_disk(impact):
    _, r = impact
    assert r["inside"] == (0, 0), r["inside"]


def test_outputs(impact):
    out, r = impact
    for name in ("pfem.pvd", "history.csv", "impact.csv", "energies.png",
                 "closest_approach.png", "impact.gif"):
        assert (out / name).stat().st_size > 0, name
    assert len((out / "history.csv").read_text().splitlines()) == r["steps"] + 1
    assert len((out / "impact.csv").read_text().splitlines()) == r["steps"] + 1
