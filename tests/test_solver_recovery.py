"""A step whose Newton fails is tried again with the same dt (the exact tangent, another
line search) before dt is cut; in a quasi-static run the loads ramp over the step, so a
cut step applies a part of the load increment."""
import numpy as np
import pytest

import pfem_dolfinx as pfem
from pfem_dolfinx.newton import recovery_variants

L, H, NU = 5.0, 1.0, 0.3


def cantilever(E, spacing=0.1):
    beam = pfem.Body.rectangle("beam", corner=(0.0, 0.0), size=(L, H), spacing=spacing,
                               material=pfem.LinearElastic(E=E, nu=NU, rho=1000.0))
    beam.fix(lambda x: x[:, 0] < 1e-9)
    return beam


def tip_deflection(sim, beam):
    tip = int(np.argmin(np.linalg.norm(beam.points - (L, 0.5 * H), axis=1)))
    return sim.displacements("beam")[tip, 1]


def end_traction(E, deflection_over_span):
    """The end shear traction (Pa) that bends the beam by deflection_over_span L in
    Euler-Bernoulli theory: P = 3 E' I delta / L^3 over the end of height H."""
    stiffness = E / (1 - NU**2) * H**3 / 12
    return 3 * stiffness * deflection_over_span * L / L**3 / H


def test_recovery_variants_follow_the_options():
    assert list(recovery_variants({"snes_linesearch_type": "l2"})) == ["line_search"]
    lagged = recovery_variants({"snes_linesearch_type": "bt", "snes_lag_jacobian": 8})
    assert list(lagged) == ["exact", "line_search"]
    assert lagged["exact"]["snes_lag_jacobian"] == 1
    assert lagged["line_search"]["snes_linesearch_type"] == "basic"
    # the LDL^T factor of the tangent's symmetric part is not the exact tangent
    assert "exact" in recovery_variants({"pc_type": "cholesky"})


def test_an_end_load_in_one_quasi_static_step_takes_few_iterations():
    """Full Newton steps on the exact tangent: the elastic cantilever bent 3 % of its span
    by an end traction applied at once converges quadratically (4 iterations measured;
    backtracking took 19). Its deflection is the one of the same load applied over ten
    steps to 1e-3 (measured: 2.8e-4): the hypo-elastic stress update of the updated-Lagrangian step makes
    the elastic response depend on the path at second order in the strain increment."""
    E = 1e6
    traction = end_traction(E, 0.03)
    tips = []
    for dt, load in ((1.0, lambda t: (0.0, -traction)),
                     (0.1, lambda t: (0.0, -traction * min(t, 1.0)))):
        beam = cantilever(E)
        beam.traction(lambda x: x[:, 0] > L - 1e-9, value=load)
        sim = pfem.Simulation(pfem.Scene([beam]), dt=dt, quasi_static=True, progress=False)
        sim.run(1.0)
        tips.append(tip_deflection(sim, beam))
        if dt == 1.0:
            (record,) = sim.history
            assert record.retries == 0 and record.newton_iterations <= 6, record
    assert abs(tips[0] - tips[1]) <= 1e-3 * abs(tips[1]), tips
    assert 0.02 * L < -tips[0] < 0.04 * L, tips


def test_another_line_search_rescues_a_step_before_dt_is_cut():
    """Backtracking fails (DIVERGED_MAX_IT) on the cantilever sagging 17 % of its span
    under gravity applied in one quasi-static step; the line-search variant (full steps)
    then solves the same step: no dt cut, and the failed attempt's iterations count."""
    beam = cantilever(1e7)
    sim = pfem.Simulation(pfem.Scene([beam], gravity=(0.0, -9.81)), dt=1.0,
                          quasi_static=True, progress=False,
                          petsc_options={"snes_linesearch_type": "bt"})
    record = sim.step()
    assert record.retries == 0
    assert record.newton_iterations > sim.petsc_options["snes_max_it"]
    assert -tip_deflection(sim, beam) > 0.1 * L


def test_a_cut_quasi_static_step_applies_part_of_the_load():
    """Gravity on a soft cantilever (E = 1 MPa: it sags by 0.8 L) is too much for one
    Newton solve from the unloaded beam; the step is cut, and the cut step applies the
    fraction of gravity it takes of the step. The run reaches the full load at t = 1 (the
    tip 4.00 m down), where its sag matches a run with dt = 1/8 (whose first step is cut
    differently and then holds the load) to 1 %: the hypo-elastic stress update makes
    the response depend on the load path at this strain (measured: 5e-4)."""
    g = np.array([0.0, -9.81])
    beam = cantilever(1e6)
    sim = pfem.Simulation(pfem.Scene([beam], gravity=tuple(g)), dt=1.0, quasi_static=True,
                          progress=False)
    first = sim.step()
    assert first.retries >= 1
    assert sim.time == pytest.approx(0.5**first.retries)
    assert np.allclose(sim.load_ramp.applied[-1], g * sim.time, rtol=1e-12)
    sim.run(1.0)
    assert np.allclose(sim.load_ramp.applied[-1], g, rtol=0, atol=0)
    other = cantilever(1e6)
    reference = pfem.Simulation(pfem.Scene([other], gravity=tuple(g)), dt=0.125,
                                quasi_static=True, progress=False)
    reference.run(1.0)
    assert tip_deflection(sim, beam) == pytest.approx(tip_deflection(reference, other),
                                                      rel=0.01)


def test_dt_is_kept_after_a_cut_and_grows_after_a_step_without_one():
    """Clock: the step after a cut tries the dt that worked again; a step without a cut
    lets it double, up to the nominal dt."""
    from pfem_dolfinx.clock import Clock

    clock = Clock(dt=1.0, min_dt=1e-3, max_retries=4)
    clock.advance(0.25, cut=True)
    assert clock.dt_next == 0.25
    clock.advance(0.25)
    assert clock.dt_next == 0.5
    clock.advance(0.5)
    clock.advance(1.0)
    assert clock.dt_next == 1.0 and clock.step == 4 and clock.t == 2.0


def test_a_dt_schedule_sets_each_step_s_dt():
    """Simulation(dt=lambda t: ...): smaller steps from t = 0.02 s on hold at once, the
    return to the larger dt doubles from the smaller one; the default min_dt follows. A free fall under gravity: the first step starts from a_0 = 0 and ends with
    a_1 = g, u_1 = -g dt_1^2 / 4, v_1 = -g dt_1 / 2; from there the trapezoidal rule
    integrates the constant acceleration exactly, whatever the later dt: u(t) = u_1 + v_1
    (t - dt_1) - g (t - dt_1)^2 / 2, to round-off."""
    block = pfem.Body.rectangle("block", (0.0, 0.0), (0.4, 0.2), 0.1,
                                pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0))
    schedule = lambda t: 0.0025 if 0.02 - 1e-12 <= t < 0.03 - 1e-12 else 0.01   # noqa: E731
    sim = pfem.Simulation(pfem.Scene([block], gravity=(0.0, -9.81)), dt=schedule,
                          progress=False)
    sim.run(0.065)
    assert [round(r.dt, 12) for r in sim.history] == \
        [0.01] * 2 + [0.0025] * 4 + [0.005] + [0.01] * 3
    assert sim.dt == 0.01 and sim.clock.min_dt == 0.01 / 2**4
    drop = sim.displacements("block")[:, 1]
    g, dt1, t = 9.81, 0.01, 0.065
    exact = -g * dt1**2 / 4 - g * dt1 / 2 * (t - dt1) - g * (t - dt1)**2 / 2
    assert np.allclose(drop, exact, rtol=1e-9, atol=0.0)
    # a schedule that gives a bad dt raises at that step, the state as before it
    bad = pfem.Simulation(pfem.Scene([block], gravity=(0.0, -9.81)), progress=False,
                          dt=lambda t: 0.01 if t < 0.015 else -1.0)
    with pytest.raises(ValueError, match="dt must be > 0"):
        bad.run(0.05)
    assert bad.step_index == 2 and abs(bad.time - 0.02) < 1e-12


def test_a_run_with_a_dt_schedule_restarts_exactly(shared_tmp):
    """Restarted at the step where the schedule returns to the larger dt, the run takes
    the uninterrupted run's steps and ends at its particles to 1e-10 of the displacement,
    Newton's relative tolerance (snes_rtol): this smooth scene lags its tangent over steps,
    and a restarted run starts from a fresh one, so the iterates differ at that level
    (measured 1.5e-12)."""
    def simulation():
        block = pfem.Body.rectangle("block", (0.0, 0.0), (0.4, 0.2), 0.1,
                                    pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0))
        block.fix(lambda x: x[:, 0] < 1e-9)
        return pfem.Simulation(pfem.Scene([block], gravity=(0.0, -9.81)), progress=False,
                               dt=lambda t: 0.0025 if 0.02 - 1e-12 <= t < 0.03 - 1e-12 else 0.01)
    whole = simulation()
    whole.run(0.06)
    first = simulation()
    first.run(0.03)
    first.checkpoint(shared_tmp / "schedule")
    resumed = simulation().restart(shared_tmp / "schedule")
    resumed.run(0.06)
    assert [r.dt for r in resumed.history] == [r.dt for r in whole.history]
    scale = np.abs(whole.displacements("block")).max()
    assert scale > 1e-3
    assert np.abs(resumed.positions("block") - whole.positions("block")).max() <= 1e-10 * scale
