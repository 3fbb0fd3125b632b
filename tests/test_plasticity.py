"""Elasto-plasticity in the PFEM loop: limit load of a thick cylinder (J2, plane strain)."""
import numpy as np
import pytest

import pfem_dolfinx as pfem

RI, RE, E, NU, SIGMA_Y = 1.0, 1.3, 70e3, 0.3, 250.0
# Perfectly plastic thick cylinder, plane strain, small strain (Hill 1950):
LIMIT_PRESSURE = 2.0 / np.sqrt(3.0) * SIGMA_Y * np.log(RE / RI)     # = 75.74


def quarter_ring(n_radial):
    """Polar grid of particles on the quarter ring RI <= r <= RE, 0 <= phi <= pi/2."""
    spacing = (RE - RI) / n_radial
    r = np.linspace(RI, RE, n_radial + 1)
    phi = np.linspace(0.0, np.pi / 2, int(round(np.pi / 2 * 1.15 / spacing)) + 1)
    R, PHI = np.meshgrid(r, phi)
    return np.column_stack([(R * np.cos(PHI)).ravel(), (R * np.sin(PHI)).ravel()]), spacing


def run_cylinder(n_radial, formulation="auto"):
    points, spacing = quarter_ring(n_radial)
    ring = pfem.Body.from_points("ring", points, pfem.J2Plastic(E=E, nu=NU, rho=1.0,
                                                                 yield_stress=SIGMA_Y), spacing)
    ring.fix(lambda x: x[:, 0] < 1e-9, components=(0,))       # symmetry planes
    ring.fix(lambda x: x[:, 1] < 1e-9, components=(1,))
    ring.pressure(lambda x: np.hypot(x[:, 0], x[:, 1]) < RI + 1e-9,
                  value=lambda t: LIMIT_PRESSURE * t)           # t = load factor
    sim = pfem.Simulation(pfem.Scene([ring]), dt=0.05, quasi_static=True, remesh="never",
                          formulation=formulation, max_retries=8, progress=False)
    inner = int(np.argmin(np.linalg.norm(points - [RI, 0.0], axis=1)))
    curve = []
    with pytest.raises(pfem.StepFailed, match="did not converge"):
        while sim.time < 1.5:
            sim.step()
            curve.append((sim.time * LIMIT_PRESSURE, sim.displacements("ring")[inner, 0]))
    return np.array(curve), sim


def test_thick_cylinder_limit_pressure():
    """The pressure-expansion curve flattens at the limit pressure: the last pressure
    the ring carries (dt halved down to 1/256 of a 5 % load step) is within 2 % of
    75.74, and beyond it no equilibrium exists. The curve's slope over its last steps is
    below 5 % of the elastic slope: a plateau, not a stiff branch that merely stopped."""
    curve, sim = run_cylinder(n_radial=4)
    p_last, u_last = curve[-1]
    elastic_slope = curve[0, 0] / curve[0, 1]                      # dp/du, elastic
    final_slope = (curve[-1, 0] - curve[-4, 0]) / (curve[-1, 1] - curve[-4, 1])
    print(f"last carried pressure {p_last:.2f} ({p_last / LIMIT_PRESSURE:.4f} of 75.74), "
          f"expansion {u_last:.3e}, final/elastic slope {final_slope / elastic_slope:.2e}")
    assert abs(p_last / LIMIT_PRESSURE - 1.0) < 0.02
    assert final_slope < 0.05 * elastic_slope
    assert (sim.particles.eps_p > 0).mean() > 0.9          # the whole wall has yielded


def test_newton_converges_quadratically_with_consistent_tangent():
    """In plastic steps the residual falls quadratically once close: some iterate has
    r_{k+1} <= 10 r_k^2 / r_0 with r_k/r_0 < 1e-3 (the tangent is the algorithmic one)."""
    curve, sim = run_cylinder(n_radial=4)
    plastic_steps = [r for r in sim.history if r.t * LIMIT_PRESSURE > 65.0]
    quadratic = 0
    for record in plastic_steps:
        r = record.residual_norms / record.residual_norms[0]
        quadratic += any(r[k] < 1e-3 and r[k + 1] <= 10 * r[k] ** 2 for k in range(len(r) - 1))
    print("residual histories:", [np.round(np.log10(r.residual_norms / r.residual_norms[0]), 1)
                                  .tolist() for r in plastic_steps[:3]])
    assert quadratic >= 0.8 * len(plastic_steps)
