"""Augmented-Lagrangian contact (contact/law.py, contact/augmentation.py, contact/setup.py).

The law with a normal multiplier lambda_N > 0 against finite differences; the Uzawa loop
on a block resting on a rigid floor (penetration, reaction = weight, the multipliers
carried to the next step); the contact modulus of the automatic penalty; the Hertz
half-width and peak pressure under penalty /10 and x10; bad input.
"""
import importlib.util
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.contact.config import contact_modulus
from pfem_dolfinx.contact.law import contact_response

E_P = 2.0e3            # normal penalty [Pa]
H_C = 0.5              # interface spacing [m]


def element(gap, slide=0.0):
    """P above (gap > 0) or below the segment (0,0)-(2,0) rotated a little (E = 1)."""
    angle = 0.2
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    nodes = np.array([[0.7 + slide, gap], [2.0, 0.0], [0.0, 0.0]])    # n = (t_y, -t_x) up
    return (nodes @ rot.T).reshape(1, 6)


def response(x, x_start, lam, **kw):
    return contact_response(x, x_start, E_P, characteristic_length=H_C, tributary_length=0.3,
                            normal_multiplier=lam, **kw)


def fd_jacobian(fun, x, step=1e-7):
    jac = np.empty((6, 6))
    for j in range(6):
        dx = np.zeros((1, 6))
        dx[0, j] = step
        jac[:, j] = (fun(x + dx) - fun(x - dx))[0] / (2 * step)
    return jac


@pytest.mark.parametrize("gap", [-0.02, 0.01])
def test_normal_law_with_multiplier_matches_finite_differences(gap):
    """lambda_N = 60 Pa: penetrated (gap < 0) and open but still pushed (0 < g <
    lambda h_c / E_p = 0.015 m). The residual is the gradient of
    Phi = L_c h_c / (2 E_p) t_N^2 and the Jacobian its symmetric Hessian."""
    lam = 60.0
    x = element(gap)
    r = response(x, x, lam)
    t_expected = max(lam - E_P * gap / H_C, 0.0)
    assert r.active[0] and np.isclose(r.normal_traction[0], t_expected)

    def phi(y):
        t = response(y, x, lam).normal_traction
        return 0.3 * H_C / (2 * E_P) * t**2

    grad = np.array([(phi(x + d) - phi(x - d))[0] / 2e-7 for d in 1e-7 * np.eye(6)[:, None]])
    np.testing.assert_allclose(r.residual[0], grad, rtol=1e-6, atol=1e-9)
    jac = fd_jacobian(lambda y: response(y, x, lam).residual, x)
    np.testing.assert_allclose(r.jacobian[0], jac, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(r.jacobian[0], r.jacobian[0].T, atol=1e-10)
    # lambda = 0 is the pure penalty law
    if gap < 0:
        assert np.isclose(response(x, x, 0.0).normal_traction[0], -E_P * gap / H_C)
    else:
        assert not response(x, x, 0.0).active[0]


def test_released_when_the_gap_exceeds_lambda_h_over_E():
    x = element(0.02)
    r = response(x, x, 60.0)            # lambda h_c / E_p = 0.015 < 0.02
    assert not r.active[0] and r.normal_traction[0] == 0.0
    assert not r.residual.any() and not r.jacobian.any()


@pytest.mark.parametrize("slide, mu", [(0.001, 0.5), (0.05, 0.3)])
def test_friction_with_multiplier_matches_finite_differences(slide, mu):
    """Stick (small slide) and slip (large) with the slip limit mu t_N of the augmented
    traction."""
    lam = 40.0
    x_start = element(-0.01)
    x = element(-0.012, slide)
    kw = dict(friction_coefficient=mu, tangential_penalty=0.5 * E_P,
              tangential_traction_start=np.array([2.0]))
    r = response(x, x_start, lam, **kw)
    t_n = lam + E_P * 0.012 / H_C
    assert np.isclose(r.normal_traction[0], t_n, rtol=1e-9)
    assert r.sticking[0] == (slide < 0.01)
    if not r.sticking[0]:
        assert np.isclose(abs(r.tangential_traction[0]), mu * t_n)
    jac = fd_jacobian(lambda y: response(y, x_start, lam, **kw).residual, x)
    np.testing.assert_allclose(r.jacobian[0], jac, rtol=1e-5, atol=1e-6)


def test_contact_modulus():
    steel = pfem.LinearElastic(E=2e11, nu=0.3, rho=7800.0)
    rubber = pfem.LinearElastic(E=1e6, nu=0.25, rho=1000.0)
    assert np.isclose(contact_modulus(rubber, pfem.Rigid()), 1e6 / (1 - 0.25**2))
    assert np.isclose(contact_modulus(pfem.Rigid(), steel), 2e11 / 0.91)
    # two equal bodies in series: half the plane-strain modulus
    assert np.isclose(contact_modulus(rubber, rubber), 0.5e6 / (1 - 0.25**2))
    # a soft body against a stiff one: nearly the soft one's
    assert np.isclose(contact_modulus(rubber, steel), 1e6 / (1 - 0.25**2), rtol=1e-4)
    assert np.isclose(pfem.Contact().normal_penalty(rubber, pfem.Rigid()), 10.0 * 1e6 / (1 - 0.25**2))
    assert pfem.Contact(penalty=5e7).normal_penalty(rubber, steel) == 5e7
    with pytest.raises(ValueError, match="two rigid"):
        contact_modulus(pfem.Rigid(), pfem.Rigid())


@pytest.mark.parametrize("law, match", [
    (dict(augmentations=-1), "augmentations"), (dict(augmentations=2.0), "augmentations"),
    (dict(augmentations=True), "augmentations"), (dict(penetration_tolerance=0.0), "penetration"),
    (dict(multiplier_tolerance=float("nan")), "multiplier"), (dict(penalty_factor="10"), "penalty")])
def test_bad_contact_input(law, match):
    with pytest.raises(ValueError, match=match):
        pfem.Contact(**law)


RHO, G, SPACING = 1000.0, 9.81, 0.05


def resting_block(steps=2, comm=MPI.COMM_WORLD, **law):
    """A 0.5 x 0.25 m elastic block (E = 1e5 Pa: weight / E* = 2 %) on a rigid floor
    under gravity, quasi-static, x held on its left edge (no rigid sliding)."""
    floor = pfem.Body.rectangle("floor", (-0.2, -0.1), (0.9, 0.1), SPACING, pfem.Rigid())
    block = pfem.Body.rectangle("block", (0.0, 0.0), (0.5, 0.25), SPACING,
                                pfem.LinearElastic(E=1e5, nu=0.3, rho=RHO))
    block.fix(lambda x: x[:, 0] < 1e-9, (0,))
    scene = pfem.Scene([floor, block], gravity=(0.0, -G), contact=pfem.Contact(**law))
    sim = pfem.Simulation(scene, dt=1.0, quasi_static=True, progress=False, comm=comm)
    for _ in range(steps):
        sim.step()
    return sim


def test_default_penalty_on_a_resting_block():
    """With the default penalty 10 E* the weight (2 % of E*) presses the block in by
    ~0.2 % of h_c at lambda_N = 0: one Uzawa update brings the gap change of the next
    below 1e-3 h_c, and the second (identical) step, started from the carried
    multipliers, needs none; the floor carries the weight within 0.5 %."""
    sim = resting_block()
    first, second = sim.history
    weight = RHO * G * 0.5 * 0.25
    assert first.contact_converged and second.contact_converged
    assert first.contact_augmentations <= 1 and second.contact_augmentations == 0
    assert max(first.contact_penetration, second.contact_penetration) < 0.01
    assert abs(abs(sim.reaction("floor")[1]) / weight - 1.0) < 0.005


def test_uzawa_on_a_resting_block():
    """A penalty of E* (penalty_factor 1) alone lets the block sink ~2 % of h_c: the
    Uzawa updates bring the penetration below 1 % of h; the floor carries the weight
    within 0.5 %; the next step starts from the carried multipliers and needs no update."""
    sim = resting_block(penalty_factor=1.0)
    first, second = sim.history
    weight = RHO * G * 0.5 * 0.25
    print(f"augmentations {first.contact_augmentations}, {second.contact_augmentations}; "
          f"penetration / h_c {first.contact_penetration:.2e}, {second.contact_penetration:.2e}; "
          f"Newton {first.newton_iterations}, {second.newton_iterations}; "
          f"floor reaction / weight {sim.reaction('floor')[1] / weight:.6f}")
    assert first.contact_converged and second.contact_converged
    assert 1 <= first.contact_augmentations <= 3
    state = sim.contact_state()
    assert -state["gap"].min() < 0.01 * SPACING
    assert abs(abs(sim.reaction("floor")[1]) / weight - 1.0) < 0.005
    # carried multipliers: the second (identical) step is converged at its first solve
    assert second.contact_augmentations == 0
    assert second.newton_iterations <= first.newton_iterations
    # settled multipliers: a further update would move no gap by more than the
    # multiplier tolerance (1e-3 h_c), |t_N - lambda_N| <= 1e-3 E_p with E_p = E* here
    e_star = 1e5 / (1.0 - 0.3**2)
    change = np.abs(state["normal_multiplier"] - state["normal_traction"])[state["active"]]
    assert change.max() <= pfem.Contact().multiplier_tolerance * e_star


def test_pure_penalty_is_the_zero_augmentation_limit():
    """augmentations=0: the penalty alone, penetration = weight / E_p h_c-scaled, much
    deeper than with the updates."""
    penalty = resting_block(steps=1, augmentations=0, penalty_factor=1.0)
    augmented = resting_block(steps=1, penalty_factor=1.0)
    assert penalty.history[0].contact_augmentations == 0
    assert penalty.history[0].contact_penetration > 10 * augmented.history[0].contact_penetration


def _hertz_module():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "hertz.py"
    spec = importlib.util.spec_from_file_location("hertz_benchmark", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_hertz_independent_of_penalty():
    """Hertz line contact at h = 0.02 (benchmarks/hertz.py): penalty /10 and x10 move
    the contact half-width a_edge and the peak pressure by less than 1 %."""
    hertz = _hertz_module()
    comm = MPI.COMM_WORLD
    cloud = comm.bcast(hertz.half_disk_cloud(0.02) if comm.rank == 0 else None, root=0)
    results = {}
    for factor in (None, 1.0, 100.0):
        law = {} if factor is None else dict(penalty_factor=factor)
        sim = hertz.hertz_simulation(0.02, cloud=cloud, petsc_options=None, **law)
        sim.run(1.0)
        results[factor] = hertz.measure(sim)
        r = results[factor]
        print(f"penalty_factor {factor}: a_edge {r['a_edge']:.6f} (Hertz {r['a_hertz']:.6f}), "
              f"p_max {r['p_max']:.1f}, penetration / h {r['max_penetration_over_h']:.1e}, "
              f"Uzawa {[x.contact_augmentations for x in sim.history]}, "
              f"Newton {r['newton_iterations']}")
        assert r["max_penetration_over_h"] < 0.01
        sim.close()
    base = results[None]
    for factor in (1.0, 100.0):
        for key in ("a_edge", "p_max", "P_measured"):
            assert abs(results[factor][key] / base[key] - 1.0) < 0.01, (factor, key)


def test_an_attempt_whose_contact_stays_too_deep_is_refused():
    """The Uzawa loop ends without reaching its tolerance at a penetration beyond
    REFUSED_PENETRATION h_c: the converged solve is returned as CONTACT_TOO_DEEP, a
    failed attempt (the caller cuts dt), and the reason is named; at a penetration below
    it the attempt stands."""
    from types import SimpleNamespace

    from pfem_dolfinx.contact.assembly import AugmentationState
    from pfem_dolfinx.contact.augmentation import REFUSED_PENETRATION, augmented_solve
    from pfem_dolfinx.newton import CONTACT_TOO_DEEP, reason_text

    def loop(depth):
        state = AugmentationState()

        def measure(comm):
            state.penetration, state.converged = depth, False

        def augment():
            state.augmentations += 1

        assembler = SimpleNamespace(augmentation=state, measure=measure, augment=augment,
                                    interface=SimpleNamespace(max_augmentations=2))
        return augmented_solve(assembler, lambda: (2, 3, np.ones(3)), lambda: None, None)

    reason, iterations, _ = loop(1.5 * REFUSED_PENETRATION)
    assert reason == CONTACT_TOO_DEEP and iterations == 9
    assert "CONTACT_TOO_DEEP" in reason_text(reason)
    assert loop(0.5 * REFUSED_PENETRATION)[0] == 2


def test_newton_step_is_shortened_before_it_carries_a_slave_deep():
    """penetration_step_scale: a slave 0.05 h_c in front of a horizontal face (h_c = 1)
    whose step would carry it 0.45 h_c behind it gets s = (0.05 + 0.1) / 0.5 = 0.3 (it
    ends at STEP_PENETRATION = 0.1 h_c); a step that stays shallower, one moving away,
    and a slave already deeper than the limit are not limited."""
    from pfem_dolfinx.contact.assembly import STEP_PENETRATION, penetration_step_scale

    # the face Q1 = (0, 0) -> Q2 = (1, 0) has the outward normal (t_y, -t_x) = (0, -1):
    # the gap g = n . (P - Q1) = -y_P, so a slave at y < 0 is in front of it
    def element(y):
        return np.array([[0.5, y, 0.0, 0.0, 1.0, 0.0]])

    def step(dy):
        return np.array([[0.0, dy, 0.0, 0.0, 0.0, 0.0]])

    assert STEP_PENETRATION == 0.1
    assert penetration_step_scale(element(-0.05), step(0.5), [1.0]) == pytest.approx(0.3)
    assert penetration_step_scale(element(-0.05), step(0.1), [1.0]) == 1.0
    assert penetration_step_scale(element(-0.05), step(-0.5), [1.0]) == 1.0
    assert penetration_step_scale(element(0.2), step(0.5), [1.0]) == 1.0
    # the smallest scale over the elements: 0.3 against (0.2 + 0.1) / 0.6 = 0.5
    both = np.vstack([element(-0.05), element(-0.2)])
    assert penetration_step_scale(both, np.vstack([step(0.5), step(0.6)]),
                                  [1.0, 1.0]) == pytest.approx(0.3)
