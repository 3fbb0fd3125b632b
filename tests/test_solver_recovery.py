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
