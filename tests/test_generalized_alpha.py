"""Generalized-alpha time integration (clock.GeneralizedAlpha, forms/momentum.py).

The single-dof tests step the linear oscillator u'' + omega^2 u = 0 with the
integrator's own rates() (the Newmark relations the PFEM step uses) and the
force-averaged balance (1 - alpha_m) a_{n+1} + alpha_m a_n + omega^2 ((1 - alpha_f)
u_{n+1} + alpha_f u_n) = 0; the PFEM tests run small scenes on COMM_WORLD.
"""
import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.clock import DISSIPATIVE_RHO_INF, GeneralizedAlpha

from conftest import cantilever_body, tip_index

G = 9.81


def sdof_step(integrator, state, omega, dt):
    """(u, v, a) after one step of the oscillator (the balance is affine in du)."""
    u, v, a = state
    am, af = integrator.alpha_m, integrator.alpha_f

    def residual(du):
        a_new = integrator.rates(du, v, a, dt)[0]
        return (1 - am) * a_new + am * a + omega**2 * ((1 - af) * (u + du) + af * u)

    r0 = residual(0.0)
    du = -r0 / (residual(1.0) - r0)
    a_new, v_new = integrator.rates(du, v, a, dt)
    return np.array([u + du, v_new, a_new])


def spectral_radius(integrator, omega_dt):
    A = np.column_stack([sdof_step(integrator, e, omega_dt, 1.0) for e in np.eye(3)])
    return float(np.abs(np.linalg.eigvals(A)).max())


INTEGRATORS = {f"rho_inf={rho}": GeneralizedAlpha.from_rho_inf(rho) for rho in (1.0, 0.9, 0.8, 0.5, 0.0)}
INTEGRATORS.update({"HHT 0.6": GeneralizedAlpha.hht(0.6), "Bossak 0.6": GeneralizedAlpha.bossak(0.6)})
RHO = {"rho_inf=1.0": 1.0, "rho_inf=0.9": 0.9, "rho_inf=0.8": 0.8, "rho_inf=0.5": 0.5,
       "rho_inf=0.0": 0.0, "HHT 0.6": 0.6, "Bossak 0.6": 0.6}


@pytest.mark.parametrize("name", list(INTEGRATORS))
def test_spectral_radius_at_large_omega_dt_is_rho_inf(name):
    """The amplification matrix's spectral radius tends to rho_inf as omega dt -> infinity
    and never exceeds 1 (unconditional stability)."""
    integrator = INTEGRATORS[name]
    rho = spectral_radius(integrator, 1e6)
    print(f"{name}: {integrator}, spectral radius at omega dt = 1e6: {rho:.6f}")
    assert abs(rho - RHO[name]) < 1e-3
    assert max(spectral_radius(integrator, w) for w in np.logspace(-2, 4, 61)) <= 1.0 + 1e-12


@pytest.mark.parametrize("name", list(INTEGRATORS))
def test_second_order_single_dof(name):
    """(u, v / omega) at t = 1.3 s of the oscillator with omega = 2 pi from u = 1 at rest
    (a_0 = -omega^2): the error falls four-fold per halving of dt."""
    integrator, omega = INTEGRATORS[name], 2.0 * np.pi
    errors = []
    for n in (40, 80, 160):
        state = np.array([1.0, 0.0, -omega**2])
        for _ in range(n):
            state = sdof_step(integrator, state, omega, 1.3 / n)
        errors.append(np.hypot(state[0] - np.cos(1.3 * omega),
                               state[1] / omega + np.sin(1.3 * omega)))
    orders = np.log2(np.array(errors[:-1]) / errors[1:])
    print(f"{name}: errors {errors}, orders {orders}")
    assert np.all(np.abs(orders - 2.0) < 0.1)


def test_chung_hulbert_parameters():
    g = GeneralizedAlpha.from_rho_inf(0.8)
    assert np.isclose(g.alpha_m, 0.6 / 1.8) and np.isclose(g.alpha_f, 0.8 / 1.8)
    assert np.isclose(g.gamma, 0.5 - g.alpha_m + g.alpha_f)
    assert np.isclose(g.beta, (1.0 - g.alpha_m + g.alpha_f) ** 2 / 4)
    assert GeneralizedAlpha.from_rho_inf(1.0) == GeneralizedAlpha(0.0, 0.0, 0.25, 0.5)
    assert GeneralizedAlpha.hht(0.6).alpha_m == 0.0 and GeneralizedAlpha.bossak(0.6).alpha_f == 0.0


def beam_scene():
    return pfem.Scene([cantilever_body(0.25)], gravity=(0.0, -G))


def test_no_contact_default_is_the_trapezoidal_rule_bit_for_bit():
    """Without contact the default (rho_inf None -> 1) is Newmark beta = 1/4, gamma = 1/2
    with the forms of Newmark: the same particles, bit for bit."""
    runs = []
    for kwargs in ({}, dict(rho_inf=1.0), dict(beta=0.25, gamma=0.5)):
        sim = pfem.Simulation(beam_scene(), dt=0.01, progress=False, **kwargs)
        assert sim.integrator == GeneralizedAlpha(0.0, 0.0, 0.25, 0.5)
        for _ in range(10):
            sim.step()
        runs.append((sim.positions("beam"), sim.velocities("beam"), sim.stresses("beam"),
                     sim.reaction("beam"), sim.history[-1].total_energy))
        sim.close()
    for other in runs[1:]:
        for a, b in zip(runs[0], other):
            assert np.array_equal(a, b)


@pytest.mark.parametrize("rho_inf", [1.0, 0.9, 0.8])
def test_second_order_pfem_cantilever(rho_inf):
    """The cantilever (h 0.25, no gravity) released with a smooth velocity v_y = 0.1 (x/5)^2
    m/s (a_0 = 0 is then consistent): the low-pass average int_0^T sin^2(pi t / T) u_y dt
    of the tip (T = 0.48 s; the under-resolved high modes the release sets off average
    out) against dt = 2.5 ms; observed order 2 between dt = 40, 20 and 10 ms."""
    def averaged_tip_uy(dt, T=0.48):
        beam = cantilever_body(0.25)
        sim = pfem.Simulation(pfem.Scene([beam]), dt=dt, rho_inf=rho_inf, remesh="never",
                              progress=False)
        sim.particles.v[:, 1] = 0.1 * (sim.particles.x[:, 0] / 5.0) ** 2
        total = 0.0
        while sim.time < T - 1e-12:
            sim.step()
            total += dt * np.sin(np.pi * sim.time / T) ** 2 * \
                sim.displacements("beam")[tip_index(beam), 1]
        sim.close()
        return total
    reference = averaged_tip_uy(0.0025)
    errors = [abs(averaged_tip_uy(dt) - reference) for dt in (0.04, 0.02, 0.01)]
    orders = np.log2(np.array(errors[:-1]) / errors[1:])
    print(f"rho_inf {rho_inf}: average {reference:.6e} m s, errors {errors}, orders {orders}")
    assert np.all(np.abs(orders - 2.0) < 0.2)


def test_input_errors():
    scene = beam_scene()
    with pytest.raises(ValueError, match=r"rho_inf must be in \[0, 1\]"):
        pfem.Simulation(scene, dt=0.01, rho_inf=1.5, progress=False)
    with pytest.raises(ValueError, match="rho_inf must be a real number"):
        pfem.Simulation(scene, dt=0.01, rho_inf="0.5", progress=False)
    with pytest.raises(ValueError, match="drop beta and gamma"):
        pfem.Simulation(scene, dt=0.01, rho_inf=0.8, gamma=0.6, progress=False)
    with pytest.raises(ValueError, match="quasi-static"):
        pfem.Simulation(scene, dt=0.01, rho_inf=0.8, quasi_static=True, progress=False)
    with pytest.raises(ValueError, match="unconditionally stable"):
        GeneralizedAlpha(0.0, 0.3, 0.25, 0.5)


def incline(theta_deg=25.0, friction=0.7, gap=0.01, t_end=0.75, dt=0.01, **kwargs):
    """The block 1 m x 0.5 m (h 0.1, E 1e7 Pa) released `gap` (m) above a rigid incline
    (gravity tilted by theta); (sim, t, mean x of the bottom particles (m), normal force
    on the block (N/m))."""
    theta = np.radians(theta_deg)
    floor = pfem.Body.rectangle("floor", (-1.0, -0.2), (4.0, 0.2), 0.1, pfem.Rigid())
    block = pfem.Body.rectangle("block", (0.0, gap), (1.0, 0.5), 0.1,
                                pfem.LinearElastic(E=1e7, nu=0.3, rho=1000.0))
    scene = pfem.Scene([floor, block], gravity=(G * np.sin(theta), -G * np.cos(theta)),
                       contact=pfem.Contact(friction=friction))
    sim = pfem.Simulation(scene, dt=dt, progress=False, **kwargs)
    bottom = np.flatnonzero(block.points[:, 1] < gap + 1e-9)
    t, x, normal = [], [], []
    while sim.time < t_end - 1e-12:
        sim.step()
        t.append(sim.time)
        x.append(sim.positions("block")[bottom, 0].mean())
        normal.append(sim.contact_force("block", "floor")[1])
    return sim, np.array(t), np.array(x), np.array(normal)


def test_landing_block_sticks_on_incline_with_defaults():
    """mu = 0.7 > tan 25: the block lands (after 0.05 s) with the tangential speed of its
    fall, stops and stays: its bottom slips less than 1 % of the spacing between 0.2 s and
    0.7 s after the landing. The floor's
    support force balances the contact force (both end-of-step forces)."""
    sim, t, x, normal = incline()
    assert sim.integrator == GeneralizedAlpha.from_rho_inf(DISSIPATIVE_RHO_INF)
    land = t[np.flatnonzero(normal > 0.0)[0]]
    window = (t >= land + 0.2 - 1e-9) & (t <= land + 0.7 + 1e-9)
    slip = np.ptp(x[window])
    print(f"landing at t = {land:.3f} s; slip over the next 0.2-0.7 s: {slip:.2e} m")
    assert slip < 0.01 * 0.1
    np.testing.assert_allclose(sim.reaction("floor"), -sim.contact_force("floor", "block"),
                               rtol=1e-8, atol=1e-8 * np.abs(sim.reaction("floor")).max())


def test_dropped_disk_gains_no_energy_with_defaults():
    """An elastic disk (radius 0.3 m, h 0.1, E 1e6 Pa) dropped from 0.1 m onto a rigid
    floor: K + U + contact energy - W (W: the work of gravity) never rises above its
    initial 0 by more than round-off of m g h over its impacts."""
    floor = pfem.Body.rectangle("floor", (-1.0, -0.2), (2.0, 0.2), 0.1, pfem.Rigid())
    radius, height = 0.3, 0.1
    disk = pfem.Body.disk("disk", (0.0, radius + height), radius, 0.1,
                          pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0))
    sim = pfem.Simulation(pfem.Scene([floor, disk], gravity=(0.0, -G), contact=pfem.Contact()),
                          dt=0.005, progress=False)
    assert sim.integrator == GeneralizedAlpha.from_rho_inf(DISSIPATIVE_RHO_INF)
    sim.run(0.5)
    mgh = sim.history[0].body_mass[1] * G * height
    total = np.array([r.total_energy for r in sim.history]) / mgh
    contact = np.array([r.contact_energy for r in sim.history])
    print(f"(K + U + U_c - W) / m g h: max {total.max():+.3e}, end {total[-1]:+.3e}; "
          f"steps in contact {np.count_nonzero(contact)}")
    assert np.count_nonzero(contact) > 0
    assert total.max() < 1e-8
