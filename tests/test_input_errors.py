"""Bad input gets a ValueError that says what is wrong, identically on every rank."""
import numpy as np
import pytest

import pfem_dolfinx as pfem

from conftest import CANTILEVER, cantilever_body

GOOD = pfem.LinearElastic(**CANTILEVER)


@pytest.mark.parametrize("kwargs, word", [
    (dict(E=0.0, nu=0.3, rho=1.0), "E"),
    (dict(E=-1.0, nu=0.3, rho=1.0), "E"),
    (dict(E=np.nan, nu=0.3, rho=1.0), "finite"),
    (dict(E=1.0, nu=0.5, rho=1.0), "nu"),
    (dict(E=1.0, nu=-1.0, rho=1.0), "nu"),
    (dict(E=1.0, nu=0.3, rho=0.0), "rho"),
    (dict(E=1.0, nu=0.3, rho=np.inf), "finite"),
])
def test_material_parameters(kwargs, word):
    with pytest.raises(ValueError, match=word):
        pfem.LinearElastic(**kwargs)


def test_particle_clouds():
    with pytest.raises(ValueError, match="non-finite"):
        pfem.Body.from_points("b", [[0, 0], [1, 0], [np.nan, 1]], GOOD, spacing=0.5)
    with pytest.raises(ValueError, match="at least 3"):
        pfem.Body.from_points("b", [[0, 0], [1, 0]], GOOD, spacing=0.5)
    with pytest.raises(ValueError, match="spacing"):
        pfem.Body.rectangle("b", (0, 0), (1, 1), spacing=0.0, material=GOOD)
    with pytest.raises(ValueError, match="spacing"):
        pfem.Body.rectangle("b", (0, 0), (1, 1), spacing=-0.1, material=GOOD)
    with pytest.raises(ValueError, match="one per particle"):
        pfem.Body.from_points("b", [[0, 0], [1, 0], [0, 1]], GOOD, spacing=[0.5, 0.5])
    graded = pfem.Body.from_points("b", [[0, 0], [1, 0], [0, 1]], GOOD, spacing=[0.5, 0.6, 0.7])
    assert graded.spacing.shape == (3,)
    sim = pfem.Simulation(pfem.Scene([graded]), dt=0.01, progress=False)
    np.testing.assert_array_equal(sim.particles.h, [0.5, 0.6, 0.7])    # per-particle h
    duplicated = pfem.Body.from_points("b", [[0, 0], [1, 0], [0, 1], [1, 0]], GOOD, spacing=1.0)
    with pytest.raises(ValueError, match="duplicate"):
        pfem.Simulation(pfem.Scene([duplicated]), dt=0.01, progress=False)


def test_simulation_parameters():
    scene = pfem.Scene([cantilever_body()])
    for kwargs, word in [(dict(dt=0.0), "dt"), (dict(dt=-1.0), "dt"), (dict(dt=np.nan), "dt"),
                         (dict(dt=0.01, alpha=1.0), "alpha"), (dict(dt=0.01, alpha=0.5), "alpha"),
                         (dict(dt=0.01, remesh="sometimes"), "remesh"),
                         (dict(dt=0.01, beta=0.0), "beta")]:
        with pytest.raises(ValueError, match=word):
            pfem.Simulation(scene, progress=False, **kwargs)
    with pytest.raises(ValueError, match="finite"):
        pfem.Scene([cantilever_body()], gravity=(0.0, np.inf))


def test_names_and_masks():
    beam = cantilever_body()
    with pytest.raises(ValueError, match="unique"):
        pfem.Scene([beam, cantilever_body()])
    sim = pfem.Simulation(pfem.Scene([beam]), dt=0.01, progress=False)
    with pytest.raises(ValueError, match="unknown body 'bar'"):
        sim.positions("bar")
    with pytest.raises(ValueError, match="selects no particle"):
        beam.fix(lambda x: x[:, 0] < -1.0)
    with pytest.raises(ValueError, match="one boolean per particle"):
        beam.fix(lambda x: True)


def test_overlapping_bodies_rejected_touching_allowed():
    a = pfem.Body.rectangle("a", (0.0, 0.0), (1.0, 1.0), 0.1, GOOD)
    overlapping = pfem.Body.rectangle("b", (0.55, 0.55), (1.0, 1.0), 0.1, GOOD)
    with pytest.raises(ValueError, match="overlap"):
        pfem.Simulation(pfem.Scene([a, overlapping]), dt=0.01, progress=False)
    touching = pfem.Body.rectangle("c", (1.0, 0.0), (1.0, 1.0), 0.1, GOOD)   # shares x = 1
    pfem.Simulation(pfem.Scene([a, touching]), dt=0.01, progress=False)


def test_failed_step_is_rolled_back_and_reported():
    """One Newton iteration cannot converge a nonlinear step, even with dt halved: the
    step fails with a message naming step, time and SNES reason, and the particles are
    exactly as before the attempt."""
    beam = cantilever_body()
    sim = pfem.Simulation(pfem.Scene([beam], gravity=(0.0, -9.81)), dt=0.01, progress=False,
                          max_retries=2, petsc_options={"snes_max_it": 1})
    before = sim.particles.copy()
    with pytest.raises(pfem.StepFailed, match=r"step 1 from t=0 s.*SNES reason -5"):
        sim.step()
    for name in ("x", "v", "a", "stress"):
        assert np.array_equal(getattr(sim.particles, name), getattr(before, name))
    assert sim.time == 0.0 and sim.step_index == 0 and not sim.history


def test_halved_step_recovers():
    """The top row of a heavy block is pushed down 1.5 spacings in one step: the first
    row of cells would invert, so the step is retried with dt/2 (0.75 spacing); the run
    then goes on to its end time. After the push the block rings at its highest
    frequencies with cells squashed to a quarter, which trapezoidal Newmark never damps
    (its energy then jumps at remeshes): a dissipative Newmark (gamma 0.6), as one
    would choose for such shock loading, keeps the run meaningful."""
    material = pfem.LinearElastic(E=1e5, nu=0.3, rho=1e4)
    block = pfem.Body.rectangle("block", (0.0, 0.0), (1.0, 0.5), 0.1, material)
    block.fix(lambda x: x[:, 1] < 1e-9)
    block.prescribe(lambda x: x[:, 1] > 0.5 - 1e-9, velocity=lambda t: (0.0, -1.5 if t < 0.1 else 0.0))
    sim = pfem.Simulation(pfem.Scene([block]), dt=0.1, progress=False,
                         gamma=0.6, beta=0.3025)
    first = sim.step()
    assert first.retries >= 1 and first.dt <= 0.05
    assert np.all(sim.problem.end_of_step_cell_areas(np.zeros_like(sim.problem.du())) > 0)
    sim.run(0.6)
    assert abs(sim.time - 0.6) < 1e-12
