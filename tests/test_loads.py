"""Boundary loads: a traction on a free edge is carried to the supports."""
import numpy as np
import pytest

import pfem_dolfinx as pfem


def test_uniform_traction_reaches_the_supports():
    """A 1 x 0.5 block, x = 0 on rollers (x fixed) with one pinned corner, pulled by a
    uniform traction t = (1e3, 0) Pa on x = 1 (quasi-static, small strain): the supports
    carry the applied force t * 0.5 m, and the stress is uniform sigma_xx = t (patch
    test of the boundary integral)."""
    material = pfem.LinearElastic(E=1e8, nu=0.3, rho=1.0)
    block = pfem.Body.rectangle("block", (0.0, 0.0), (1.0, 0.5), 0.1, material)
    block.fix(lambda x: x[:, 0] < 1e-9, components=(0,))
    block.fix(lambda x: (x[:, 0] < 1e-9) & (x[:, 1] < 1e-9), components=(1,))
    block.traction(lambda x: x[:, 0] > 1.0 - 1e-9, value=lambda t: (1e3, 0.0))
    sim = pfem.Simulation(pfem.Scene([block]), dt=1.0, quasi_static=True, progress=False)
    sim.step()
    # traction acts per current length: the edge shortens by the Poisson strain
    # (~ nu/(1-nu) * 1e-5), so the force is 500 N/m to within 1e-5 relative
    np.testing.assert_allclose(sim.reaction("block"), [-500.0, 0.0], rtol=1e-5, atol=1e-6)
    stress = sim.field("block", "stress")
    np.testing.assert_allclose(stress[:, 0], 1e3, rtol=1e-3)       # sigma_xx = t
    np.testing.assert_allclose(stress[:, [1, 3]], 0.0, atol=1.0)    # no sigma_yy, shear


def test_reaction_of_one_support_among_several():
    """Squeezed between a fixed base and a pushed top row, a block's two supports carry
    equal and opposite forces: the total reaction is ~0, each one is not."""
    material = pfem.LinearElastic(E=1e6, nu=0.3, rho=1.0)
    block = pfem.Body.rectangle("block", (0.0, 0.0), (1.0, 1.0), 0.1, material)
    block.fix(lambda x: x[:, 1] < 1e-9)
    block.prescribe(lambda x: x[:, 1] > 1.0 - 1e-9, velocity=lambda t: (0.0, -0.01))
    sim = pfem.Simulation(pfem.Scene([block]), dt=1.0, quasi_static=True, progress=False)
    sim.step()
    top = sim.reaction("block", where=lambda x: x[:, 1] > 1.0 - 1e-9)
    base = sim.reaction("block", where=lambda x: x[:, 1] < 1e-9)
    assert top[1] < -1e3                          # the top row pushes the block down
    np.testing.assert_allclose(top + base, sim.reaction("block"), atol=-1e-9 * top[1])
    np.testing.assert_allclose(top + base, 0.0, atol=-1e-9 * top[1])   # quasi-static balance



def test_a_prescribed_velocity_is_the_particles_velocity_from_the_first_step():
    """A block whose left edge is driven at v = 0.1 m/s (dynamic, trapezoidal rule): the
    driven particles move with v at every step (started from rest, v_{n+1} = 2 du/dt - v_n
    would give them 2 v and 0 in turn, and the consistent mass their neighbours
    accelerations of order v/dt)."""
    material = pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0)
    block = pfem.Body.rectangle("block", (0.0, 0.0), (1.0, 0.5), 0.1, material)
    left = lambda x: x[:, 0] < 1e-9
    block.prescribe(left, velocity=lambda t: (0.1, 0.0))
    sim = pfem.Simulation(pfem.Scene([block]), dt=1e-3, progress=False)
    driven = left(block.points)
    for _ in range(4):
        sim.step()
        assert np.allclose(sim.velocities("block")[driven], (0.1, 0.0), rtol=0, atol=1e-12)


def test_an_initial_velocity_moves_a_free_body_rigidly():
    """A free elastic block started at v = (1, -0.5) m/s, no gravity: it translates by v t
    (the trapezoidal rule is exact for a uniform motion), its momentum stays m v; a
    velocity that is not two finite numbers is refused by name."""
    material = pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0)
    block = pfem.Body.rectangle("block", (0.0, 0.0), (1.0, 0.5), 0.1, material)
    block.set_velocity((1.0, -0.5))
    sim = pfem.Simulation(pfem.Scene([block]), dt=0.01, progress=False)
    sim.run(0.05)
    np.testing.assert_allclose(sim.displacements("block"), np.tile((0.05, -0.025),
                               (len(block.points), 1)), rtol=0, atol=1e-12)
    mass = 1000.0 * 0.5
    np.testing.assert_allclose(sim.history[-1].momentum, (mass, -0.5 * mass), rtol=1e-12)
    with pytest.raises(ValueError, match="initial velocity"):
        block.set_velocity((float("nan"), 0.0))
