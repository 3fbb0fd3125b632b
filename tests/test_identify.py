"""pfem.identify.fit: the demo's --quick identification, and the optimiser's machinery on
a tiny elastic block (a forward run of 2 quasi-static steps, ~0.1 s): failed runs inside
the search, determinism for a seed, the same result on 1 and 2 ranks, errors and bad
input raised on every rank."""
import logging

import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem
from test_demos import load_demo

LOAD = 1e3                      # Pa on the block's top, E ~ 2e6 Pa: strains ~ 5e-4
KNOWN = dict(E=2e6, nu=0.3)
BOUNDS = dict(E=(5e5, 1e7), nu=(0.0, 0.6))      # nu >= 0.5 is refused by LinearElastic
SEARCH = dict(log_scale=["E"], popsize=3, maxiter=2)


def block(params):
    """A 1 x 1 m elastic block on rollers (x = 0, y = 0) under a top traction rising to
    LOAD over 1 s, in 2 quasi-static steps."""
    body = pfem.Body.rectangle("block", corner=(0.0, 0.0), size=(1.0, 1.0), spacing=0.5,
                               material=pfem.LinearElastic(E=params["E"], nu=params["nu"],
                                                           rho=1.0))
    body.fix(lambda x: x[:, 0] < 1e-9, components="x")
    body.fix(lambda x: x[:, 1] < 1e-9, components="y")
    body.traction(lambda x: x[:, 1] > 1.0 - 1e-9, value=lambda t: (0.0, -LOAD * t))
    return pfem.Scene([body]), dict(dt=0.5, quasi_static=True)


def corner_displacement(sim):
    """(u_x, u_y) of the top right corner (m) after each of the 2 steps."""
    rows = []
    sim.run(1.0, callback=lambda s, r: rows.append(s.displacements("block")[-1]))
    return np.ravel(rows)


def measured():
    """The block's response at KNOWN, run on each rank alone (the same on all ranks)."""
    scene, options = block(KNOWN)
    return corner_displacement(pfem.Simulation(scene, comm=MPI.COMM_SELF, progress=False,
                                               **options))


def fit(data, observe=corner_displacement, **kwargs):
    # weights 1e6 / m: residuals in micrometres
    return pfem.identify.fit(block, observe, data, BOUNDS, weights=np.full(len(data), 1e6),
                             **{**SEARCH, **kwargs})


@pytest.mark.parametrize("case, parameters", [
    ("voce", 3),
    # the Drucker-Prager case on 2 ranks only: on 1 rank it would add 18 s to the serial
    # half, the longer of the two (make test stays within 20 min on two loaded cores)
    pytest.param("drucker-prager", 2, marks=pytest.mark.skipif(
        MPI.COMM_WORLD.size == 1, reason="the Drucker-Prager case runs on 2 ranks"))])
def test_demo_quick_recovers_the_parameters(case, parameters, shared_tmp):
    out = shared_tmp / f"identify_{case}"
    # 9 measured points on the 6 model steps: the abscissae fall between the steps (the
    # run interpolated there, as for the default 600 points)
    run = load_demo("identify_hardening").main(["--quick", "--quiet", "--noise", "0",
                                                "--points", "9", "--case", case,
                                                "--out", str(out)])
    assert len(run["data"]) == 9 * (1 if case == "voce" else 2)     # DP: two curves
    # noise-free data from the same model: the misfit is the model's round-off (Newton's
    # tolerance), so the check of 0.5 % is met with orders of magnitude to spare; a wrong
    # Jacobian, scaling or a stage that stops early shows as a percent-level error
    for name, error in run["errors"].items():
        assert abs(error) < 0.5, (name, error)
    # popsize 3 x n parameters x (maxiter 1 + the initial population)
    assert run["result"].runs["global"] == 3 * parameters * (1 + 1)
    MPI.COMM_WORLD.Barrier()
    for name in (f"identify_{case}.png", f"identify_{case}.csv", f"identify_{case}_runs.csv"):
        assert (out / name).stat().st_size > 0


def test_failed_forward_runs_count_as_misfit_and_are_logged(caplog):
    """nu >= 0.5, a sixth of the range, is refused by the library (ValueError), and a
    run at E > 4e6 Pa raises StepFailed: both are large misfits, logged, and the search
    still recovers E and nu."""
    def observe(sim):
        if sim.scene.bodies[0].material.E > 4e6:
            raise pfem.StepFailed("step 1 at t = 0.5 s: -5 DIVERGED_MAX_IT (a test failure)")
        return corner_displacement(sim)

    with caplog.at_level(logging.WARNING, logger="pfem_dolfinx"):
        result = fit(measured(), observe)
    failed = [h for h in result.history if not h["ok"]]
    reasons = {h["reason"].split(":")[0] for h in failed}
    assert reasons == {"ValueError", "StepFailed"}, reasons
    assert all(h["cost"] == max(h["cost"] for h in result.history) for h in failed)
    assert sum("failed, counted as misfit" in r.getMessage() for r in caplog.records) == len(failed)
    # noise-free data from the same model: the optimum is the known point to the
    # least-squares tolerance (xtol 1e-6 of the scaled range); 1e-4 leaves a margin
    assert result.parameters["E"] == pytest.approx(KNOWN["E"], rel=1e-4)
    assert result.parameters["nu"] == pytest.approx(KNOWN["nu"], rel=1e-4)


def test_deterministic_for_a_seed():
    data = measured()
    first, again = fit(data, seed=3), fit(data, seed=3)
    other = fit(data, seed=4, maxiter=1, max_local_runs=1)     # its first generation only
    # the same seed: the same candidates, costs and optimum, bit for bit
    assert [h["parameters"] for h in first.history] == [h["parameters"] for h in again.history]
    assert [h["cost"] for h in first.history] == [h["cost"] for h in again.history]
    assert first.parameters == again.parameters
    # another seed: another first generation
    assert first.history[0]["parameters"] != other.history[0]["parameters"]


@pytest.mark.mpi(min_size=2)
def test_the_same_result_on_1_and_2_ranks():
    """Every forward run is a one-rank run on either count, so the identification over
    COMM_WORLD (2 rank groups) equals the serial one on COMM_SELF: to round-off at most
    (1e-12), in fact bit for bit, with the same forward runs."""
    data = measured()
    parallel, serial = fit(data), fit(data, comm=MPI.COMM_SELF)
    for name in BOUNDS:
        assert parallel.parameters[name] == pytest.approx(serial.parameters[name], rel=1e-12)
    assert parallel.runs == serial.runs
    np.testing.assert_allclose(parallel.covariance, serial.covariance, rtol=1e-9)


@pytest.mark.mpi(min_size=2)
def test_a_forward_run_over_both_ranks():
    """ranks_per_run=2: one group, each run a 2-rank simulation; the local stage from a
    start 20 % off still lands on the known point (noise-free data; the 2-rank runs
    differ from the 1-rank data at round-off only, far below the tolerance 1e-4)."""
    result = fit(measured(), start=dict(E=2.4e6, nu=0.25), ranks_per_run=2)
    assert result.runs["global"] == 0 and {h["group"] for h in result.history} == {0}
    assert result.parameters["E"] == pytest.approx(KNOWN["E"], rel=1e-4)
    assert result.parameters["nu"] == pytest.approx(KNOWN["nu"], rel=1e-4)


def test_the_statistics_do_not_depend_on_the_scaling():
    """Noisy data (1 %, seeded) fitted in ln E and in E: the same optimum and the same
    standard errors in physical units, i.e. the Jacobian is mapped back with the right
    d p / d z (a missing or inverted factor is off by E ln(high / low) / (high - low), 5x)."""
    data = measured() * (1.0 + 0.01 * np.random.default_rng(7).standard_normal(4))
    start = dict(E=2.2e6, nu=0.28)
    in_log, linear = fit(data, start=start), fit(data, start=start, log_scale=[])
    for name in BOUNDS:
        # the optima agree to least_squares' tolerance (xtol 1e-6 of the range: 5e-6 of
        # E; measured 2e-9) and the standard errors to the finite differences' truncation
        # error (the linear step, 1e-3 of the range, is 0.5 % of E; measured 3e-3)
        assert in_log.parameters[name] == pytest.approx(linear.parameters[name], rel=1e-4)
        assert in_log.standard_errors[name] == pytest.approx(linear.standard_errors[name],
                                                             rel=2e-2)
        low, high = in_log.confidence_intervals[name]
        assert low < in_log.parameters[name] < high


def test_an_error_in_observe_is_raised_on_every_rank():
    """An exception that is not a failed simulation (a bug in observe), met by one
    candidate only, is raised as RuntimeError on every rank: the other rank group does
    not wait for ever."""
    def observe(sim):
        if sim.scene.bodies[0].material.E > 3e6:
            raise KeyError("no such column")
        return corner_displacement(sim)

    with pytest.raises(RuntimeError, match="KeyError"):
        fit(measured(), observe)


@pytest.mark.parametrize("change, message", [
    (dict(bounds={"E": (2e6, 1e6)}), "finite low < high"),
    (dict(bounds={"E": (0.0, 1e6)}, log_scale=["E"]), "needs low > 0"),
    (dict(log_scale=["G"]), "not in bounds"),
    (dict(data=np.zeros(2)), "more points than parameters"),
    (dict(data=np.full(4, np.nan)), "finite numbers"),
    (dict(weights=-np.ones(4)), "positive finite"),
    (dict(ranks_per_run=3), "divides"),
    (dict(start={"E": 1e8, "nu": 0.3}), "outside the bounds"),
])
def test_bad_input_names_what_to_fix(change, message):
    arguments = dict(bounds=BOUNDS, data=np.ones(4), log_scale=["E"])
    arguments.update(change)
    with pytest.raises(ValueError, match=message):
        pfem.identify.fit(block, corner_displacement, arguments.pop("data"),
                          arguments.pop("bounds"), **arguments)
