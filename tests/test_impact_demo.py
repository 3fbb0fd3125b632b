"""demos/impact.py --quick (two elastic disks colliding, h = 0.1 m, dt = 2 ms, 100 steps,
the library's defaults: generalized-alpha with rho_inf = 0 and augmented-Lagrangian
contact), on 1 and 2 ranks.

Measured: momentum drift 2.6e-15, energy never above E(0) (growth <= 2e-15, final
-1.7 %), restitution 0.976, gap 0.061 m at the end, deepest penetration 0.04 % of the
spacing, peak contact force 2.45e4 N/m; Newton median 2 (max 20), no dt halving.
"""
import numpy as np
import pytest
from mpi4py import MPI

from test_demos import load_demo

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


def test_total_energy_never_grows(impact):
    _, r = impact
    # An elastic impact conserves K + U + contact; the integrator may only damp. Round-off
    # of the energy sums is about 1e-15 of E(0): 1e-9 leaves room for it, not for a
    # contact that adds work.
    assert r["energy_growth"] <= 1e-9, r["energy_growth"]
    # rho_inf = 0 damps the vibrations the impact leaves in the disks (measured -1.7 %);
    # more than 5 % lost would mean the contact itself dissipates
    assert r["energy_final"] > -0.05, r["energy_final"]


def test_the_disks_touch_then_separate(impact):
    _, r = impact
    start, end = r["contact_interval"]
    assert 0.0 < start < end < T_END - 0.01 and r["peak_force"] > 0.0
    assert start < r["peak_force_time"] < end
    # augmented-Lagrangian contact: the Uzawa updates stop at a penetration of at most 1 %
    # of the interface spacing (Contact(penetration_tolerance=0.01))
    assert 0.0 < r["penetration_max"] <= 0.01, r["penetration_max"]
    # apart at the end: no contact force, a positive gap between the boundaries, moving
    # apart; elastic impact with a little numerical damping: 0.9 < e <= 1
    assert r["final_force"] == 0.0 and r["final_gap"] > 0.0, (r["final_force"], r["final_gap"])
    assert 0.9 < r["restitution"] <= 1.0, r["restitution"]


def test_outputs(impact):
    out, r = impact
    for name in ("pfem.pvd", "history.csv", "impact.csv", "energies.png"):
        assert (out / name).stat().st_size > 0, name
    assert len((out / "history.csv").read_text().splitlines()) == r["steps"] + 1
    assert len((out / "impact.csv").read_text().splitlines()) == r["steps"] + 1
