"""Contact through the anticipating interface mesh: a block on a rigid incline.

The incline is a rigid floor with gravity tilted by 30 degrees (the same mechanics in
the floor's frame). The block starts at rest, touching, and gravity comes on at once: it
sets the stiff penalty spring ringing, and trapezoidal Newmark keeps that ringing for
ever, so the chattering normal force biases the friction. Newmark gamma = 0.9,
beta = (gamma + 1/2)^2 / 4 damps it within a few steps; a uniform (rigid-body)
acceleration is still integrated exactly for any (beta, gamma). Measured: with gamma =
0.6 the mu = 0.7 block slides 3.5 mm (7 % of the spacing) while it settles, 0.8 mm at
0.7, 0.4 mm at 0.9.

Default contact law (augmented Lagrangian, E_p = 10 E / (1 - nu^2)); measured at mu = 0.3:
1-2 Uzawa updates and 4-7 Newton iterations per step, deepest penetration 4e-6 h_c;
a = 2.35644 m/s^2 with the default penalty, 2.35649 with penalty_factor 1 and 2.35643
with 100 (x10 and /10: 2e-5 relative).
"""
import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem

G, THETA = 9.81, np.radians(30.0)
SPACING = 0.05


def incline(friction, steps=50, comm=MPI.COMM_WORLD, **law):
    floor = pfem.Body.rectangle("floor", (-0.5, -0.2), (4.0, 0.2), 0.1, pfem.Rigid())
    block = pfem.Body.rectangle("block", (0.0, 0.0), (0.5, 0.25), SPACING,
                                pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0))
    scene = pfem.Scene([floor, block], gravity=(G * np.sin(THETA), -G * np.cos(THETA)),
                       contact=pfem.Contact(friction=friction, **law))
    sim = pfem.Simulation(scene, dt=0.01, gamma=0.9, beta=0.49, progress=False, comm=comm)
    bottom = np.flatnonzero(block.points[:, 1] < 1e-9)
    t, x = [0.0], [block.points[bottom, 0].mean()]
    for _ in range(steps):
        sim.step()
        t.append(sim.time)
        x.append(sim.positions("block")[bottom, 0].mean())
    return sim, np.array(t), np.array(x) - x[0]


def fitted_acceleration(t, x, skip=5):
    """a from a least-squares parabola x = x0 + v0 t + a t^2 / 2 after the first steps."""
    return 2.0 * np.polyfit(t[skip:], x[skip:], 2)[0]


@pytest.mark.parametrize("friction", [0.0, 0.3])
def test_sliding_block_acceleration(friction):
    """a = g (sin 30 - mu cos 30): 4.905 m/s^2 frictionless, 2.356 m/s^2 at mu = 0.3."""
    sim, t, x = incline(friction)
    a = fitted_acceleration(t, x)
    expected = G * (np.sin(THETA) - friction * np.cos(THETA))
    print(f"mu = {friction}: a = {a:.4f} m/s^2, expected {expected:.4f}")
    assert abs(a / expected - 1.0) < 0.03
    # Newton's third law across the interface: the floor's support force balances the
    # contact force the block exerts on it
    np.testing.assert_allclose(sim.reaction("floor"), -sim.contact_force("floor", "block"),
                               rtol=1e-8, atol=1e-8 * np.abs(sim.reaction("floor")).max())


def test_acceleration_independent_of_penalty():
    """Penalty /10 and x10 change the sliding acceleration by less than 1 %."""
    base = fitted_acceleration(*incline(0.3)[1:])
    for factor in (1.0, 100.0):
        a = fitted_acceleration(*incline(0.3, penalty_factor=factor)[1:])
        print(f"a(default penalty) = {base:.5f}, a(penalty_factor {factor:g}) = {a:.5f}")
        assert abs(a / base - 1.0) < 0.01


def test_penetration_below_one_percent_of_the_spacing():
    """After every step the deepest penetration is below 1 % of the spacing, in at most
    3 Uzawa updates per step once the block slides."""
    sim, _, _ = incline(0.3, steps=20)
    history = sim.history
    assert all(r.contact_converged for r in history)
    assert max(r.contact_penetration for r in history) < 0.01
    assert max(r.contact_augmentations for r in history[3:]) <= 3
    state = sim.contact_state()
    assert -state["gap"].min() < 0.01 * SPACING


def test_block_sticks_at_high_friction():
    """mu = 0.7 > tan 30: the block sticks. Its bottom slips while the sudden gravity
    settles (1.2 % of the spacing with the default law), then not at all: less than
    0.1 % of the spacing over the last 0.25 s."""
    sim, t, x = incline(0.7)
    slip, late = abs(x[-1]), abs(x[-1] - x[len(x) // 2])
    print(f"slip after 0.5 s: {slip:.2e} m = {slip / SPACING:.2%} of the spacing, "
          f"{late / SPACING:.3%} over the last 0.25 s")
    assert slip < 0.02 * SPACING
    assert late < 0.001 * SPACING


@pytest.mark.mpi(min_size=2)
def test_contact_two_ranks_agree_with_one():
    world, _, _ = incline(0.3, steps=20)
    single, _, _ = incline(0.3, steps=20, comm=MPI.COMM_SELF)
    x_w, x_s = world.positions("block"), single.positions("block")
    rel = np.abs(x_w - x_s).max() / np.abs(x_s - world.particles.x0[world.particles.body == 1]).max()
    print(f"contact, 1 vs 2 ranks: max position difference / max |u| = {rel:.2e}")
    assert rel < 1e-8
