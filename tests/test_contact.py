"""Contact through the anticipating interface mesh: a block on a rigid incline.

The incline is a rigid floor with gravity tilted by 30 degrees (the same mechanics in
the floor's frame). The block starts at rest, touching, and gravity comes on at once: it
sets the stiff penalty spring ringing, and trapezoidal Newmark keeps that ringing for
ever, so the chattering normal force biases the friction. Newmark gamma = 0.9,
beta = (gamma + 1/2)^2 / 4 damps it within a few steps; a uniform (rigid-body)
acceleration is still integrated exactly for any (beta, gamma). Measured: with gamma =
0.6 the mu = 0.7 block slides 3.5 mm (7 % of the spacing) while it settles, 0.8 mm at
0.7, 0.4 mm at 0.9.
"""
import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem

G, THETA = 9.81, np.radians(30.0)
SPACING = 0.05


def incline(friction, penalty_factor=100.0, steps=50, comm=MPI.COMM_WORLD):
    floor = pfem.Body.rectangle("floor", (-0.5, -0.2), (4.0, 0.2), 0.1, pfem.Rigid())
    block = pfem.Body.rectangle("block", (0.0, 0.0), (0.5, 0.25), SPACING,
                                pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0))
    scene = pfem.Scene([floor, block], gravity=(G * np.sin(THETA), -G * np.cos(THETA)),
                       contact=pfem.Contact(friction=friction, penalty_factor=penalty_factor))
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
    """A ten times stiffer penalty changes the sliding acceleration by less than 2 %."""
    a = [fitted_acceleration(*incline(0.3, factor)[1:]) for factor in (100.0, 1000.0)]
    print(f"a(penalty x100 E) = {a[0]:.4f}, a(penalty x1000 E) = {a[1]:.4f}")
    assert abs(a[1] / a[0] - 1.0) < 0.02


def test_block_sticks_at_high_friction():
    """mu = 0.7 > tan 30: the block sticks; its bottom has slipped less than 1 % of the
    spacing after 0.5 s."""
    sim, t, x = incline(0.7)
    slip = abs(x[-1])
    print(f"slip after 0.5 s: {slip:.2e} m = {slip / SPACING:.2%} of the spacing")
    assert slip < 0.01 * SPACING


@pytest.mark.mpi(min_size=2)
def test_contact_two_ranks_agree_with_one():
    world, _, _ = incline(0.3, steps=20)
    single, _, _ = incline(0.3, steps=20, comm=MPI.COMM_SELF)
    x_w, x_s = world.positions("block"), single.positions("block")
    rel = np.abs(x_w - x_s).max() / np.abs(x_s - world.particles.x0[world.particles.body == 1]).max()
    print(f"contact, 1 vs 2 ranks: max position difference / max |u| = {rel:.2e}")
    assert rel < 1e-8
