"""Axisymmetric scenes (x the radius, y the axis, dV = 2 pi r dA): closed-form checks of
the r-weighted balance, the hoop strain and the support on the axis."""
import numpy as np
import pytest

import pfem_dolfinx as pfem


def tube(n, material, inner_motion=None):
    """The (r, z) section of a tube a = 1 m, b = 2 m, four spacings high, its ends held
    in z (the plane-strain condition of a long tube): the corner particles of the inner
    face take that face's support when it moves."""
    a, b = 1.0, 2.0
    h = (b - a) / n
    body = pfem.Body.rectangle("tube", (a, 0.0), (b - a, 4 * h), h, material)
    inner = lambda x: x[:, 0] < a + 1e-9
    ends = lambda x: (x[:, 1] < 1e-9) | (x[:, 1] > 4 * h - 1e-9)
    if inner_motion is None:
        body.fix(ends, components="y")
    else:
        body.fix(lambda x: ends(x) & ~inner(x), components="y")
        body.prescribe(inner, velocity=inner_motion)
    return body, inner, 4 * h


def test_thick_tube_under_internal_pressure_is_lame():
    """Elastic tube, internal pressure p = 1 Pa (strains ~1e-5: geometrically linear),
    against Lame's plane-strain radial displacement
    u(r) = (1 + nu) p a^2 / (E (b^2 - a^2)) ((1 - 2 nu) r + b^2 / r). P1 triangles at
    h = (b - a)/8 give 0.18 % (0.05 % at h/16: second order); the bound is 0.5 %."""
    E, nu, p = 200e3, 0.3, 1.0
    body, inner, _ = tube(8, pfem.LinearElastic(E=E, nu=nu, rho=1.0))
    body.pressure(inner, lambda t: p * t)
    sim = pfem.Simulation(pfem.Scene([body], axisymmetric=True), dt=1.0, quasi_static=True,
                          progress=False)
    sim.run(1.0)
    r = body.points[:, 0]
    lame = (1 + nu) * p / (E * 3.0) * ((1 - 2 * nu) * r + 4.0 / r)
    u = sim.displacements("tube")
    assert np.abs(u[:, 0] - lame).max() < 5e-3 * lame.max()
    assert np.abs(u[:, 1]).max() < 1e-6 * lame.max()     # no axial motion: ends held


def test_thick_tube_limit_pressure():
    """J2 tube (sigma_y = 200 Pa, perfectly plastic) expanded from inside by 2 % of a in
    20 steps (library defaults, u-theta): the inner face's pressure, its radial reaction
    over 2 pi a H, reaches the plane-strain limit (2/sqrt3) sigma_y ln(b/a) at the
    current radii; measured 1.0012 of it at h/8 (the bound is 2 %). The tangent is the
    residual's exact derivative, so Newton is quadratic: 2 iterations a step (median),
    8 when the compiled residual's theta rows used a one-point mass (the bound is 3)."""
    material = pfem.J2Plastic(E=200e3, nu=0.3, rho=1.0, yield_stress=200.0)
    body, inner, H = tube(8, material, inner_motion=lambda t: (0.02, 0.0))
    sim = pfem.Simulation(pfem.Scene([body], axisymmetric=True), dt=0.05, quasi_static=True,
                          progress=False, remesh="never")
    sim.run(1.0)
    x = sim.positions("tube")
    a, b = x[:, 0].min(), x[:, 0].max()
    pressure = sim.reaction("tube", inner)[0] / (2 * np.pi * a * H)
    limit = 2 / np.sqrt(3) * 200.0 * np.log(b / a)
    assert abs(pressure / limit - 1.0) < 0.02
    assert np.median([r.newton_iterations for r in sim.history]) <= 3


def test_solid_cylinder_in_compression():
    """An elastic cylinder R = 0.5 m, H = 1 m on a frictionless base (held in z) under an
    axial traction sigma = -100 Pa on its top face is in uniaxial stress: u_r = -nu eps r
    (eps = sigma / E = -1e-4) with its axis held by the library (u_r = 0 at r = 0, no
    support given), the base carries sigma pi R^2 (N, the whole cylinder), and the
    volume is pi R^2 H (1 + eps)(1 - nu eps)^2. P1 represents these linear fields
    exactly; the bounds 1e-3 are the geometric nonlinearity of a 1e-4 strain."""
    E, nu, R, H, sigma = 1e6, 0.3, 0.5, 1.0, -100.0
    eps = sigma / E
    body = pfem.Body.rectangle("cylinder", (0.0, 0.0), (R, H), 0.1,
                               pfem.LinearElastic(E=E, nu=nu, rho=1.0))
    body.fix(lambda x: x[:, 1] < 1e-9, components="y")
    body.traction(lambda x: x[:, 1] > H - 1e-9, lambda t: (0.0, sigma * t))
    sim = pfem.Simulation(pfem.Scene([body], axisymmetric=True), dt=1.0, quasi_static=True,
                          progress=False)
    assert sim.mesh_volume() == 0.0
    sim.run(1.0)
    u, r = sim.displacements("cylinder"), body.points[:, 0]
    on_axis = r < 1e-9
    assert on_axis.sum() == 11 and np.all(u[on_axis, 0] == 0.0)
    np.testing.assert_allclose(u[:, 0], -nu * eps * r, atol=1e-3 * nu * abs(eps) * R)
    np.testing.assert_allclose(u[:, 1], eps * body.points[:, 1], atol=1e-3 * abs(eps) * H)
    np.testing.assert_allclose(sim.reaction("cylinder")[1], -sigma * np.pi * R**2, rtol=1e-3)
    np.testing.assert_allclose(sim.mesh_volume("cylinder"),
                               np.pi * R**2 * H * (1 + eps) * (1 - nu * eps) ** 2, rtol=1e-6)


def test_frictionless_cylinder_upsetting_is_uniform():
    """J2 cylinder R = 1 mm, H = 3 mm (H/D = 1.5, sigma_y = 200 MPa) upset to 50 %
    between two pfem.Rigid() platens with frictionless contact (library defaults,
    h = R/8): the flow stays uniform, so the platen force is sigma_y times the current
    cross-section V / H(t) (measured within 1e-4; the bound is 2 %), the radius is the
    same in every row (measured spread 0; bound 1 %) and the volume stays (bound 1e-3:
    the contact penetration and the elastic volume change). The plastic work is the
    platen's, int F dH = sigma_y V ln(H0 / H), less the stored elastic energy
    (sigma_y^2 / 2E V, 7e-4 of it here): within 1 %."""
    R, H, h, sy = 1.0, 3.0, 1.0 / 8, 200.0
    billet = pfem.Body.rectangle("billet", (0.0, 0.0), (R, H), h,
                                 pfem.J2Plastic(E=200e3, nu=0.3, rho=7.85e-9, yield_stress=sy))
    width = np.ceil(2.5 * R / h) * h
    bottom = pfem.Body.rectangle("bottom", (0.0, -h), (width, h), h, pfem.Rigid())
    top = pfem.Body.rectangle("top", (0.0, H), (width, h), h, pfem.Rigid())
    top.prescribe(velocity=lambda t: (0.0, -H))
    scene = pfem.Scene([billet, bottom, top], axisymmetric=True)
    sim = pfem.Simulation(scene, dt=0.01, quasi_static=True, progress=False)
    forces = []
    def record(sim, r):
        if sim.time >= 0.05:
            section = sim.mesh_volume("billet") / (H * (1.0 - sim.time))
            forces.append(-sim.contact_force("billet", "top")[1] / (sy * section))
    sim.run(0.5, callback=record)
    assert np.abs(np.array(forces) - 1.0).max() < 0.02
    x, x0 = sim.positions("billet"), sim.initial_positions("billet")
    rows = np.round(x0[:, 1] / h).astype(int)
    radii = np.array([x[rows == i, 0].max() for i in np.unique(rows)])
    assert np.ptp(radii) < 0.01 * radii.mean()
    np.testing.assert_allclose(sim.mesh_volume("billet"), np.pi * R**2 * H, rtol=1e-3)
    np.testing.assert_allclose(sim.history[-1].plastic_work,
                               sy * np.pi * R**2 * H * np.log(2.0), rtol=0.01)


def test_hertz_sphere_on_a_rigid_flat():
    """An elastic sphere R = 1 m (E = 1 MPa, nu = 0.3; its lower half, held by the
    contact alone) pressed by a uniform pressure on its equator plane onto a pfem.Rigid()
    flat, 4 quasi-static load steps, library defaults, h = 0.02 R. Hertz:
    a = (3 P R / (4 E*))^(1/3) = 0.120 R and p0 = 3 P / (2 pi a^2) for the measured load
    P. Measured: a (from the second moment of the nodal forces, 2/5 a^2 for Hertz) -0.6 %,
    the largest pressure (nodal force over its shape function's ring area) +2.1 %; the
    bounds are 5 % and 10 %."""
    R, E, nu, h = 1.0, 1e6, 0.3, 0.02
    e_star = E / (1 - nu**2)
    q = 4 * e_star * (0.12 * R) ** 3 / (3 * R) / (np.pi * R**2)
    arc = np.linspace(-0.5 * np.pi, 0.0, 160)
    section = np.vstack([[0.0, R], np.column_stack([R * np.cos(arc), R + R * np.sin(arc)])])
    sphere = pfem.Body.polygon("sphere", section, h, pfem.LinearElastic(E=E, nu=nu, rho=1.0))
    sphere.pressure(lambda x: x[:, 1] > R - 1e-9, lambda t: q * min(t, 1.0))
    floor = pfem.Body.rectangle("floor", (0.0, -0.05), (0.4, 0.05), h, pfem.Rigid())
    sim = pfem.Simulation(pfem.Scene([floor, sphere], axisymmetric=True), dt=0.25,
                          quasi_static=True, progress=False)
    sim.run(1.0)
    P = abs(sim.contact_force("floor", "sphere")[1])
    a, p0 = (3 * P * R / (4 * e_star)) ** (1 / 3), 3 * P / (2 * np.pi * (3 * P * R / (4 * e_star)) ** (2 / 3))
    x, force = sim.positions("sphere"), sim.contact_state()["particle_forces"]
    force = force[sim.particles.body_slice(sim.scene.body_index("sphere")), 1]
    bottom = sim.boundary_particles("sphere")
    bottom = bottom[(x[bottom, 1] < 0.3 * R) & ((x[bottom, 0] > 1e-9) | (x[bottom, 1] < 0.5 * h))]
    bottom = bottom[np.argsort(x[bottom, 0])]
    r, f = x[bottom, 0], force[bottom]
    left, right = np.r_[0.0, np.diff(r)], np.r_[np.diff(r), 0.0]
    ring = np.pi * (left * (r - left / 3) + right * (r + right / 3))
    on = f > 1e-9 * f.max()
    a_moment = np.sqrt(2.5 * (f[on] * r[on] ** 2).sum() / f[on].sum())
    assert abs(a_moment / a - 1.0) < 0.05, a_moment / a
    assert abs((f / ring).max() / p0 - 1.0) < 0.10, (f / ring).max() / p0


@pytest.mark.parametrize("material", [pfem.LinearElastic(E=1e6, nu=0.3, rho=1.0), pfem.Rigid()])
def test_a_section_across_the_axis_is_refused(material):
    bodies = [pfem.Body.rectangle("b", (-0.5, 0.0), (1.0, 1.0), 0.25, material)]
    with pytest.raises(ValueError, match="needs x \\(the radius\\) >= 0"):
        pfem.Scene(bodies, axisymmetric=True)


def test_mesh_volume_is_for_axisymmetric_scenes():
    material = pfem.LinearElastic(E=1e6, nu=0.3, rho=1.0)
    body = pfem.Body.rectangle("b", (0.0, 0.0), (1.0, 1.0), 0.25, material)
    body.fix(lambda x: x[:, 1] < 1e-9)
    sim = pfem.Simulation(pfem.Scene([body]), dt=1.0, quasi_static=True, progress=False)
    with pytest.raises(ValueError, match="mesh_volume is for axisymmetric scenes"):
        sim.mesh_volume()
