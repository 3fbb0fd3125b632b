"""Bad input gets a ValueError that says what is wrong, identically on every rank."""
import numpy as np
import pytest
from mpi4py import MPI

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


@pytest.mark.parametrize("quasi_static", [False, True])
def test_a_failed_step_names_its_reason_and_what_to_change(quasi_static):
    """The SNES reason comes with PETSc's name and its meaning; the advice fits the run:
    a dynamic step may converge with a smaller dt; in a quasi-static run the load
    increment was cut with dt, so the load itself may be beyond the limit load."""
    beam = cantilever_body()
    sim = pfem.Simulation(pfem.Scene([beam], gravity=(0.0, -9.81)), dt=0.01, progress=False,
                          max_retries=1, quasi_static=quasi_static,
                          petsc_options={"snes_max_it": 1})
    with pytest.raises(pfem.StepFailed) as failed:
        sim.step()
    message = str(failed.value)
    assert "SNES reason -5 DIVERGED_MAX_IT: Newton did not reach the tolerance" in message
    if quasi_static:
        assert "below the limit load" in message and "reduce dt" not in message
    else:
        assert "reduce dt" in message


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


J2 = dict(E=2e11, nu=0.3, rho=7800.0, yield_stress=2.5e8)
DP = dict(E=1e6, nu=0.3, rho=1500.0, cohesion=1e3, friction_angle=30.0)


@pytest.mark.parametrize("cls, base, change, word", [
    (pfem.J2Plastic, J2, dict(saturation_stress=3e8, saturation_rate=-1.0), "saturation_rate"),
    (pfem.J2Plastic, J2, dict(saturation_stress=3e8, saturation_rate=0.0), "saturation_rate"),
    (pfem.J2Plastic, J2, dict(saturation_stress=2e8, saturation_rate=10.0),
     "saturation_stress must be >= yield_stress"),
    (pfem.J2Plastic, J2, dict(saturation_stress=np.nan, saturation_rate=10.0),
     "saturation_stress must be finite"),
    (pfem.J2Plastic, J2, dict(saturation_stress=3e8, saturation_rate=np.nan),
     "saturation_rate must be finite"),
    (pfem.J2Plastic, J2, dict(saturation_stress=np.nan), "give both"),
    (pfem.J2Plastic, J2, dict(yield_stress=np.nan), "yield_stress must be finite"),
    (pfem.J2Plastic, J2, dict(hardening=np.nan), "hardening must be finite"),
    (pfem.J2Plastic, J2, dict(hardening=-1.0), "hardening must be >= 0"),
    (pfem.J2Plastic, J2, dict(viscosity=np.nan), "viscosity must be finite"),
    (pfem.J2Plastic, J2, dict(viscosity=1e-3, rate_exponent=0.0), "rate_exponent"),
    (pfem.J2Plastic, J2, dict(nu=np.nan), "nu .* must be finite"),
    (pfem.DruckerPrager, DP, dict(cohesion=np.nan), "cohesion must be finite"),
    (pfem.DruckerPrager, DP, dict(friction_angle=np.nan), "friction_angle must be finite"),
    (pfem.DruckerPrager, DP, dict(dilatancy_angle=40.0), "dilatancy_angle <= friction_angle"),
    (pfem.DruckerPrager, DP, dict(cohesion=0.0, friction_angle=0.0), "no strength"),
    (pfem.DruckerPrager, DP, dict(hardening=-1.0), "hardening must be >= 0"),
    (pfem.Rigid, {}, dict(rho=np.nan), "Rigid rho must be finite"),
    (pfem.Rigid, {}, dict(rho=-1.0), "Rigid rho must be >= 0"),
    (pfem.Rigid, {}, dict(E=np.inf), "Rigid E must be finite"),
])
def test_plastic_and_rigid_parameters(cls, base, change, word):
    """Refused in the constructor, on every rank alike, not in a kernel on the ranks
    that hold plastic cells."""
    with pytest.raises(ValueError, match=word):
        cls(**{**base, **change})


def test_valid_saturation_is_kept():
    voce = pfem.J2Plastic(**J2, saturation_stress=3e8, saturation_rate=20)
    assert (voce.saturation_stress, voce.saturation_rate) == (3e8, 20.0)
    assert isinstance(voce.saturation_rate, float)
    assert pfem.J2Plastic(**J2, saturation_stress=2.5e8, saturation_rate=1.0)   # = yield
    assert pfem.DruckerPrager(**{**DP, "friction_angle": 0.0}).friction_angle == 0.0


def test_masks_must_be_boolean():
    beam = cantilever_body()
    with pytest.raises(ValueError, match="must return booleans .* got float64"):
        beam.fix(lambda x: x[:, 0])
    with pytest.raises(ValueError, match="must return booleans .* got int64"):
        beam.fix(lambda x: (x[:, 0] < 1e-9).astype(np.int64))
    with pytest.raises(ValueError, match="must return booleans"):
        beam.pressure(lambda x: np.where(x[:, 0] > 4.99, 1.0, 0.0), 1.0)


@pytest.mark.parametrize("components", ["z", "xy", 2, (0, 0), (0.5,), (True,), (), (0, 2)])
def test_support_components(components):
    with pytest.raises(ValueError, match=r'components must be None \(both\), \(0,\) or "x" for x'):
        cantilever_body().fix(lambda x: x[:, 0] < 1e-9, components=components)


def test_support_components_accepted():
    beam = cantilever_body()
    for given, kept in [(None, (0, 1)), ((0,), (0,)), ([1], (1,)), (1, (1,)),
                        (np.array([1, 0]), (1, 0)), ("x", (0,)), ("y", (1,)),
                        (("x", "y"), (0, 1))]:
        beam.fix(lambda x: x[:, 0] < 1e-9, components=given)
        assert beam.supports[-1].components == kept


def test_a_load_needs_a_boundary_segment():
    """A load on one particle, or on particles holding no boundary edge of the first alpha
    shape (a line across the body), would act on nothing."""
    from pfem_dolfinx.remesh.alpha_shape import alpha_shape_triangles
    from pfem_dolfinx.scene_checks import check_loads_on_boundary

    beam = cantilever_body()
    with pytest.raises(ValueError, match="selects one particle"):
        beam.traction(lambda x: (x[:, 0] > 5.0 - 1e-9) & (x[:, 1] > 1.0 - 1e-9), (0.0, -1.0))
    beam.traction(lambda x: x[:, 0] > 5.0 - 1e-9, (0.0, -1.0))      # the free end: fine
    scene = pfem.Scene([beam])
    shapes = [(alpha_shape_triangles(beam.points, np.full(len(beam.points), 0.1), 1.3), 0)]
    check_loads_on_boundary(scene, shapes)
    beam.pressure(lambda x: np.abs(x[:, 0] - 2.5) < 1e-9, 1e3)        # across the beam
    with pytest.raises(ValueError, match=r"body 'beam': the pressure \(load 1 of the body\) "
                                         "selects no boundary segment"):
        check_loads_on_boundary(scene, shapes)


def test_numbers_given_as_strings_are_refused():
    """float() would take "1e6"; a material parameter given as a string is a mistake the
    constructor names (on every rank alike: a pure check)."""
    with pytest.raises(ValueError, match=r"E \(Young's modulus\) must be a real number, got '1e6' \(str\)"):
        pfem.LinearElastic(E="1e6", nu=0.3, rho=1000.0)
    with pytest.raises(ValueError, match=r"nu \(Poisson ratio\) must be a real number, got True"):
        pfem.LinearElastic(E=1e6, nu=True, rho=1000.0)


def test_a_friction_angle_that_looks_like_radians_warns():
    """Angles are in degrees: 0.5 (0.5 rad = 28.6 degrees by mistake?) gives a warning
    that names both readings; 30 does not."""
    with pytest.warns(UserWarning, match=r"friction_angle=0.5 is in degrees.*pass 28.65"):
        pfem.DruckerPrager(E=1e6, nu=0.3, rho=1500.0, cohesion=0.0, friction_angle=0.5)
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pfem.DruckerPrager(E=1e6, nu=0.3, rho=1500.0, cohesion=0.0, friction_angle=30.0)


def test_a_misspelled_petsc_option_is_reported(caplog):
    """SNES ignores an option nothing reads (snes_rtoll for snes_rtol); the run warns
    with its name (rank 0), and says nothing of the options it did use."""
    import logging
    beam = cantilever_body()
    with caplog.at_level(logging.WARNING, logger="pfem_dolfinx"):
        sim = pfem.Simulation(pfem.Scene([beam], gravity=(0.0, -9.81)), dt=0.01,
                              progress=False, petsc_options={"snes_rtoll": 1e-3,
                                                             "snes_max_it": 30})
        sim.step()
    reported = [r.getMessage() for r in caplog.records if "did not use" in r.getMessage()]
    if MPI.COMM_WORLD.rank == 0:
        assert len(reported) == 1 and reported[0].endswith(": snes_rtoll"), reported
    else:
        assert not reported


def same_error_on_every_rank(fn, pattern):
    """fn() raises a ValueError matching `pattern`, with the same message on every rank."""
    with pytest.raises(ValueError, match=pattern) as info:
        fn()
    messages = MPI.COMM_WORLD.allgather(str(info.value))
    assert len(set(messages)) == 1, messages
    return str(info.value)


def test_a_material_given_by_name_lists_the_valid_ones():
    """material="steel" (a name, not a material) is refused where the body is made, and
    a body whose material was replaced afterwards where the Simulation is; both messages
    list the materials, Rigid included."""
    valid = r"material must be a pfem material \(LinearElastic, J2Plastic, DruckerPrager, Rigid\)"
    message = same_error_on_every_rank(
        lambda: pfem.Body.rectangle("billet", (0, 0), (1, 1), 0.25, "steel"),
        rf"body 'billet': {valid}, got 'steel'")
    assert "pfem.LinearElastic(" in message
    body = pfem.Body.rectangle("billet", (0, 0), (1, 1), 0.25, GOOD)
    body.material = "steel"
    same_error_on_every_rank(lambda: pfem.Simulation(pfem.Scene([body]), dt=0.01,
                                                     progress=False),
                             rf"body 'billet': {valid}, got 'steel'")


@pytest.mark.parametrize("make, pattern", [
    (lambda: pfem.Scene([cantilever_body()], gravity=("0", "-9.81")),
     r"gravity must be 2 real numbers, got \('0', '-9.81'\); pass the numbers themselves"),
    (lambda: cantilever_body().set_velocity(("1", 0.0)),
     r"initial velocity must be 2 real numbers"),
    (lambda: pfem.Contact(friction="0.3"), r"friction must be a real number, got '0.3' \(str\)"),
    (lambda: pfem.Simulation(pfem.Scene([cantilever_body()]), dt="0.01", progress=False),
     r"dt must be a real number, got '0.01' \(str\)"),
    (lambda: pfem.Body.rectangle("b", (0, 0), (1, 1), "0.25", GOOD),
     r"spacing must be a real number, got '0.25' \(str\)"),
    (lambda: pfem.J2Plastic(**{**J2, "yield_stress": "2.5e8"}),
     r"yield_stress must be a real number, got '2.5e8' \(str\)"),
    (lambda: pfem.DruckerPrager(**{**DP, "friction_angle": "30"}),
     r"friction_angle must be a real number, got '30' \(str\)"),
    (lambda: pfem.Rigid(rho="1000"), r"Rigid rho must be a real number, got '1000' \(str\)"),
], ids=["gravity", "velocity", "friction", "dt", "spacing", "yield_stress", "angle", "rigid"])
def test_other_numbers_given_as_strings_are_refused(make, pattern):
    same_error_on_every_rank(make, pattern)


def test_a_prescribed_velocity_given_as_strings_is_refused():
    """A velocity function returning strings is refused when the Simulation evaluates it
    (at t = 0), naming it."""
    block = pfem.Body.rectangle("block", (0.0, 0.0), (1.0, 0.5), 0.25, GOOD)
    block.fix(lambda x: x[:, 1] < 1e-9)
    block.prescribe(lambda x: x[:, 1] > 0.5 - 1e-9, velocity=lambda t: ("0", "-1"))
    same_error_on_every_rank(lambda: pfem.Simulation(pfem.Scene([block]), dt=0.01,
                                                     progress=False),
                             r"prescribed velocity must be 2 real numbers")


def test_duplicate_points_are_named_by_their_indices():
    body = pfem.Body.from_points("cloud", [[0, 0], [1, 0], [0, 1], [0.5, 0.5], [1, 0]], GOOD,
                                 spacing=1.0)
    same_error_on_every_rank(lambda: pfem.Simulation(pfem.Scene([body]), dt=0.01,
                                                     progress=False),
                             r"body 'cloud': 1 duplicate point\(s\).*indices 1 and 4 at "
                             r"\[1.0, 0.0\]")


def test_a_dilatancy_angle_that_looks_like_radians_warns():
    with pytest.warns(UserWarning, match=r"dilatancy_angle=0.2 is in degrees.*pass 11.46"):
        pfem.DruckerPrager(**{**DP, "dilatancy_angle": 0.2})
