"""Input that would run to silent garbage is refused with a ValueError that names what
is wrong and how to fix it, the same on every rank and at once (never a rank waiting in
a collective), or runs with a defined behaviour: float masks, loads on no boundary
segment or on a rigid body, non-integer counts, particles both fixed and prescribed,
component names, a t_end in the past, boundary particles before the first step, a
spacing too small for the cloud, a scene of rigid bodies only. Small scenes: seconds in
all, on 1 and 2 ranks."""
import time

import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx import clouds

from conftest import cantilever_body

COMM = MPI.COMM_WORLD
ELASTIC = pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0)


def raised_everywhere(fn, error=ValueError) -> str:
    """fn() must raise `error` on every rank, the same message, within 10 s: that message."""
    start, message = time.perf_counter(), None
    try:
        fn()
    except error as exc:
        message = str(exc)
    elapsed = COMM.allreduce(time.perf_counter() - start, op=MPI.MAX)
    messages = COMM.allgather(message)
    assert None not in messages, f"not raised on every rank: {messages}"
    assert len(set(messages)) == 1, f"different errors on the ranks: {messages}"
    assert elapsed < 10.0
    return message


def block(name="block", size=(1.0, 0.5), h=0.1):
    return pfem.Body.rectangle(name, (0.0, 0.0), size, h, ELASTIC)


# 1. masks
def test_a_mask_that_is_not_boolean_is_refused():
    beam = cantilever_body()
    message = raised_everywhere(lambda: beam.fix(lambda x: x[:, 0]))
    assert "must return booleans (a comparison such as x[:, 0] < 1e-9), got float64" in message
    message = raised_everywhere(lambda: beam.fix(lambda x: np.flatnonzero(x[:, 0] < 1e-9)))
    assert "one boolean per particle" in message and "np.isin(np.arange(len(x)), idx)" in message
    assert len(beam.supports) == 1                     # the clamp of cantilever_body only


# 2. loads
def test_a_load_on_no_boundary_segment_is_refused_at_simulation():
    beam = cantilever_body()
    beam.traction(lambda x: x[:, 0] > 5.0 - 1e-9, (0.0, -1.0))            # the free end
    beam.pressure(lambda x: np.abs(x[:, 0] - 2.5) < 1e-9, 1e3)            # across the beam
    message = raised_everywhere(lambda: pfem.Simulation(pfem.Scene([beam]), dt=0.01,
                                                        progress=False))
    assert message.startswith("body 'beam': the pressure (load 1 of the body) selects no "
                              "boundary segment")


def test_a_load_on_a_rigid_body_is_refused():
    platen = pfem.Body.rectangle("platen", (0.0, 1.0), (1.0, 0.2), 0.1, pfem.Rigid())
    platen.traction(lambda x: x[:, 1] > 1.2 - 1e-9, (0.0, -1e3))
    message = raised_everywhere(lambda: pfem.Simulation(pfem.Scene([block(), platen]),
                                                        dt=0.01, progress=False))
    assert message.startswith("body 'platen' is rigid: its traction (load 0 of the body) "
                              "would act on nothing")


# 3. counts
@pytest.mark.parametrize("name, value", [
    ("checkpoint_every", 0.5), ("checkpoint_every", -1), ("checkpoint_every", "2"),
    ("checkpoint_every", True), ("max_retries", -1), ("max_retries", 1.5),
    ("max_retries", "4")])
def test_counts_must_be_whole_numbers(name, value, tmp_path):
    scene = pfem.Scene([cantilever_body()])
    message = raised_everywhere(lambda: pfem.Simulation(
        scene, dt=0.01, progress=False, checkpoint_dir=tmp_path, **{name: value}))
    assert message.startswith(f"{name} must be a whole number >= 0 (")
    assert repr(value) in message


def test_whole_counts_given_as_floats_are_taken(tmp_path):
    sim = pfem.Simulation(pfem.Scene([cantilever_body()]), dt=0.01, progress=False,
                          checkpoint_every=2.0, checkpoint_dir=tmp_path, max_retries=0)
    assert sim.checkpoint_every == 2 and isinstance(sim.checkpoint_every, int)
    assert sim.clock.max_retries == 0 and sim.clock.min_dt == 0.01
    assert "needs a checkpoint_dir" in raised_everywhere(lambda: pfem.Simulation(
        pfem.Scene([cantilever_body()]), dt=0.01, progress=False, checkpoint_every=1))


# 4. supports
def test_a_particle_fixed_and_prescribed_is_refused():
    body = block()
    body.fix(lambda x: x[:, 1] < 1e-9)
    body.prescribe(lambda x: x[:, 0] < 1e-9, velocity=lambda t: (0.0, 0.1))   # shares (0, 0)
    message = raised_everywhere(lambda: pfem.Simulation(pfem.Scene([body]), dt=0.01,
                                                        progress=False))
    assert message.startswith("body 'block': 1 particle(s) are both fixed (fix) and "
                              "prescribed (prescribe(velocity=...))")
    twice = block()
    twice.prescribe(lambda x: x[:, 1] < 1e-9, velocity=lambda t: (0.0, 0.1))
    twice.prescribe(lambda x: x[:, 1] < 0.1 + 1e-9, velocity=lambda t: (0.1, 0.0))
    message = raised_everywhere(lambda: pfem.Simulation(pfem.Scene([twice]), dt=0.01,
                                                        progress=False))
    assert message.startswith("body 'block': 11 particle(s) are prescribed by two "
                              "prescribe(velocity=...) calls")


def test_supports_on_other_components_or_fixed_twice_are_taken():
    body = block()
    body.fix(lambda x: x[:, 1] < 1e-9, components="y")
    body.fix(lambda x: x[:, 0] < 1e-9, components="x")
    body.fix(lambda x: x[:, 0] < 1e-9)                         # fixed twice: the same
    pfem.Simulation(pfem.Scene([body]), dt=0.01, progress=False)


# 5. component names
def test_component_names():
    beam = cantilever_body()
    clamp = lambda x: x[:, 0] < 1e-9
    for given, kept in [("x", (0,)), ("y", (1,)), (("x", "y"), (0, 1)), (["y"], (1,))]:
        beam.fix(clamp, components=given)
        assert beam.supports[-1].components == kept
    for wrong in ["z", "xy", "X", ("x", "x")]:
        message = raised_everywhere(lambda: beam.fix(clamp, components=wrong))
        assert ('components must be None (both), (0,) or "x" for x, (1,) or "y" for y, or '
                f'(0, 1) / ("x", "y") for both, got {wrong!r}') in message


# 6. run and boundary_particles
def test_run_to_a_time_before_the_current_one_is_refused():
    sim = pfem.Simulation(pfem.Scene([cantilever_body()], gravity=(0.0, -9.81)), dt=0.01,
                          progress=False)
    sim.run(0.02)
    message = raised_everywhere(lambda: sim.run(0.01))
    assert message.startswith("run(t_end=0.01): t_end is before the current time t=0.02 s")
    assert len(sim.run(0.02)) == 2 and sim.step_index == 2      # at the current time: nothing


def test_boundary_particles_before_the_first_step(shared_tmp):
    """Before the first step: the first alpha shape's boundary (Simulation() made it),
    the one the first step uses; after a restart from a checkpoint written before any
    step (no alpha shape kept), one made for the first step."""
    scene = pfem.Scene([cantilever_body()], gravity=(0.0, -9.81))
    sim = pfem.Simulation(scene, dt=0.01, progress=False)
    before = sim.boundary_particles("beam")
    assert len(before) == 2 * (51 + 11) - 4                     # the 51 x 11 grid's rim
    path = sim.checkpoint(shared_tmp)
    resumed = pfem.Simulation(scene, dt=0.01, progress=False).restart(path)
    np.testing.assert_array_equal(resumed.boundary_particles("beam"), before)
    sim.step()
    np.testing.assert_array_equal(sim.boundary_particles("beam"), before)
    resumed.step()
    np.testing.assert_array_equal(resumed.positions("beam"), sim.positions("beam"))


# 7. spacing too small for the cloud
@pytest.mark.parametrize("remesh", ["always", "auto"])
def test_a_spacing_too_small_for_the_cloud_is_refused(remesh):
    """With "always" the body fell freely, its clamp included; with "auto" it failed only
    at step 2: both are refused at Simulation()."""
    points = clouds.rectangle_cloud((0.0, 0.0), (1.0, 0.5), 0.1)
    body = pfem.Body.from_points("block", points, ELASTIC, spacing=0.02)
    body.fix(lambda x: x[:, 1] < 1e-9)
    message = raised_everywhere(lambda: pfem.Simulation(pfem.Scene([body]), dt=0.01,
                                                        progress=False, remesh=remesh))
    assert message.startswith("body 'block': its first alpha shape has no cell")
    assert ("the spacing is too small for its particles (its declared spacing h = 0.02 m, "
            "the particles' typical (median) nearest-neighbour distance 0.1 m") in message


def test_a_supported_particle_in_no_cell_is_refused():
    points = np.vstack([clouds.rectangle_cloud((0.0, 0.0), (1.0, 0.5), 0.1), [[0.5, -1.0]]])
    body = pfem.Body.from_points("block", points, ELASTIC, spacing=0.1)
    body.fix(lambda x: x[:, 1] < 1e-9)                          # 11 particles and the loose one
    message = raised_everywhere(lambda: pfem.Simulation(pfem.Scene([body]), dt=0.01,
                                                        progress=False))
    assert message.startswith("body 'block': 1 of its 12 supported particle(s) are in no "
                              "cell of its first alpha shape (the first at (0.5, -1))")


def test_the_check_reuses_the_first_alpha_shape(monkeypatch):
    """Simulation() and the first step make one alpha shape per body between them."""
    from pfem_dolfinx.remesh import remesher
    calls = []
    original = remesher.alpha_shape_triangles
    monkeypatch.setattr(remesher, "alpha_shape_triangles",
                        lambda *args: calls.append(1) or original(*args))
    platen = pfem.Body.rectangle("platen", (0.0, 0.6), (1.0, 0.2), 0.1, pfem.Rigid())
    sim = pfem.Simulation(pfem.Scene([block(), platen], gravity=(0.0, -9.81)), dt=0.01,
                          progress=False)
    sim.step()
    assert len(calls) == (2 if COMM.rank == 0 else 0)


# 9. rigid bodies only
def test_a_scene_of_rigid_bodies_only_steps_by_its_prescribed_motion(shared_tmp):
    base = pfem.Body.rectangle("base", (0.0, 0.0), (1.0, 0.2), 0.1, pfem.Rigid(rho=1000.0))
    platen = pfem.Body.rectangle("platen", (0.0, 0.5), (1.0, 0.2), 0.1, pfem.Rigid(rho=1000.0))
    platen.prescribe(velocity=lambda t: (0.5, -1.0))
    sim = pfem.Simulation(pfem.Scene([base, platen], gravity=(0.0, -9.81)), dt=0.01,
                          progress=False)
    out = pfem.Output(shared_tmp / "out")
    out.write(sim)
    history = sim.run(0.05, callback=out)
    out.close()
    assert [r.step for r in history] == [1, 2, 3, 4, 5]
    np.testing.assert_allclose([r.t for r in history], [0.01, 0.02, 0.03, 0.04, 0.05],
                               rtol=0, atol=1e-15)
    assert all(r.newton_iterations == 0 and r.retries == 0 and "solve" in r.times
               for r in history)
    np.testing.assert_allclose(sim.displacements("platen"),
                               np.tile([0.025, -0.05], (len(platen.points), 1)),
                               rtol=0, atol=1e-14)
    np.testing.assert_array_equal(sim.displacements("base"), 0.0)
    np.testing.assert_allclose(history[-1].body_area, [0.2, 0.2], rtol=1e-12)
    frames = COMM.bcast(pfem.read_series(shared_tmp / "out") if COMM.rank == 0 else None)
    assert [round(t, 12) for t, _ in frames] == [0.0, 0.01, 0.02, 0.03, 0.04, 0.05]


def test_a_body_too_soft_for_its_weight_does_not_sink_through_the_floor():
    """A block of E = 10 Pa under gravity (its weight would strain it by rho g H / E ~ 500)
    dropped onto a rigid floor flattens: the run either goes on with every contact at
    most half an interface height deep (deeper attempts are refused and cut,
    contact/augmentation.py) or stops with a StepFailed that names its reason; it never
    sinks through the floor."""
    floor = pfem.Body.rectangle("floor", (-1.0, -0.2), (3.0, 0.2), 0.1, pfem.Rigid())
    block = pfem.Body.rectangle("block", (0.0, 0.0), (1.0, 0.5), 0.1,
                                pfem.LinearElastic(E=10.0, nu=0.3, rho=1000.0))
    sim = pfem.Simulation(pfem.Scene([floor, block], gravity=(0.0, -9.81)), dt=0.01,
                          progress=False)
    try:
        sim.run(0.2)
    except pfem.StepFailed as failed:
        assert "SNES reason" in str(failed)
    assert sim.step_index > 0
    assert max(r.contact_penetration for r in sim.history) <= 0.5
    assert sim.positions("block")[:, 1].min() > -0.5 * 0.1


def test_a_cloud_denser_than_its_declared_spacing_is_refused_where_particles_are_removed():
    """A plastic body (particle removal on by default) whose grid of 0.05 m is declared
    with spacing 0.5 m: the first step would remove its particles down to the declared
    spacing; Simulation() refuses it on every rank, naming the body and both fixes. The
    same cloud declared with its own spacing, or with refine=None, or elastic (not
    refined by default), is accepted."""
    x, y = np.meshgrid(np.arange(11) * 0.05, np.arange(5) * 0.05)
    points = np.column_stack([x.ravel(), y.ravel()])
    plastic = pfem.J2Plastic(E=200e9, nu=0.3, rho=7800.0, yield_stress=2e8)

    def simulation(material, spacing, **options):
        body = pfem.Body.from_points("billet", points, material, spacing=spacing)
        body.fix(lambda p: p[:, 1] < 1e-9)
        return pfem.Simulation(pfem.Scene([body]), dt=1e-3, quasi_static=True,
                               progress=False, **options)

    with pytest.raises(ValueError, match=r"'billet': 55 of its 55 particles.*0\.35 x.*"
                                         r"spacing=array.*refine=None"):
        simulation(plastic, 0.5, alpha=20.0)
    for sim in (simulation(plastic, 0.05), simulation(plastic, 0.5, alpha=20.0, refine=None),
                simulation(ELASTIC, 0.5, alpha=20.0)):
        assert len(sim.particles.x) == len(points)
        sim.close()
