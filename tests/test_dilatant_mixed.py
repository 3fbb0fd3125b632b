"""Dilatant Drucker-Prager and the u-theta formulation: the consistent tangent of the
mixed residual at a dilatant plastic state, the automatic choice of formulation, and a
coarse associated strip footing (Prandtl: p = c N_c) with defaults."""
import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx import solver as solver_module
from dolfinx.fem.petsc import create_matrix

A, WIDTH, DEPTH, H = 1.0, 8.0, 4.0, 0.25          # m: footing half-width, layer, spacing
E, NU, COHESION, PHI = 100e6, 0.3, 20e3, 20.0     # Pa, -, Pa, degrees
NC = (np.exp(np.pi * np.tan(np.radians(PHI))) * np.tan(np.radians(45 + PHI / 2)) ** 2 - 1) \
    / np.tan(np.radians(PHI))                     # Prandtl's N_c = 14.835


def layer_scene(dilatancy):
    """Half model of a rough footing on a weightless layer: a grid of spacing H, jittered
    by 5 % of H (a square grid is Delaunay-degenerate) with a fixed seed."""
    nx, ny = int(round(WIDTH / H)) + 1, int(round(DEPTH / H)) + 1
    X, Y = np.meshgrid(np.linspace(0.0, WIDTH, nx), np.linspace(-DEPTH, 0.0, ny))
    points = np.column_stack([X.ravel(), Y.ravel()])
    inner = (points[:, 0] > 1e-9) & (points[:, 0] < WIDTH - 1e-9) & \
        (points[:, 1] > -DEPTH + 1e-9) & (points[:, 1] < -1e-9)
    points[inner] += np.random.default_rng(7).uniform(-0.05, 0.05, (inner.sum(), 2)) * H
    material = pfem.DruckerPrager(E=E, nu=NU, rho=2000.0, cohesion=COHESION,
                                  friction_angle=PHI, dilatancy_angle=dilatancy)
    layer = pfem.Body.from_points("layer", points, material, spacing=H)
    tol = 1e-9
    under = lambda x: (x[:, 1] > -tol) & (x[:, 0] < A + tol)
    base = lambda x: x[:, 1] < -DEPTH + tol
    layer.fix(lambda x: (x[:, 0] < tol) & ~under(x) & ~base(x), components=(0,))
    layer.fix(lambda x: (x[:, 0] > WIDTH - tol) & ~base(x), components=(0,))
    layer.fix(base)
    layer.prescribe(under, velocity=lambda t: (0.0, -1.0))
    return pfem.Scene([layer])


def test_auto_formulation_for_drucker_prager():
    """"auto": u-theta for psi = 0 (isochoric cone), displacement for dilatant flow;
    "mixed" still forces the u-theta formulation."""
    for psi, formulation, mixed in ((0.0, "auto", True), (PHI, "auto", False),
                                    (PHI, "mixed", True), (5.0, "auto", False)):
        sim = pfem.Simulation(layer_scene(psi), dt=1e-3, quasi_static=True, remesh="never",
                              formulation=formulation, progress=False)
        assert bool(sim.mixed_formulation("layer")) == mixed


def test_mixed_tangent_matches_finite_differences_at_dilatant_plastic_state(monkeypatch):
    """J dx against the central difference of the u-theta residual (N/m per unit
    direction) at the converged state of the second settlement step of an associated
    (psi = phi) layer, where a quarter of the cells are plastic (cone). The Jacobian
    holds d sigma_q / d(u, theta) = P_q d sigma_tr / d(u, theta) and the theta rows.
    The relative error does not depend on h (1e-5..1e-7 of |x|) and no cell changes
    branch between x - h dx and x + h dx, so truncation is not what is measured; it is
    ~1e-4 (the same floor as for J2 in the displacement formulation, where Newton
    converges quadratically), against O(1) for a tangent that missed the plastic
    volume change."""
    saved = {}
    advance = solver_module.StepProblem.advance

    def keep_unknown(self, end):
        saved["x"] = self.fields.unknown.x.array.copy()
        advance(self, end)

    monkeypatch.setattr(solver_module.StepProblem, "advance", keep_unknown)
    sim = pfem.Simulation(layer_scene(PHI), dt=0.0025, quasi_static=True, remesh="never",
                          formulation="mixed", progress=False)
    sim.step()
    sim.step()
    prob = sim.problem
    prob.fields.unknown.x.array[:] = saved["x"]
    x = prob.fields.unknown.x.petsc_vec.copy()
    owned = x.getLocalSize()
    prob._bc_values = prob.fields.unknown.x.array[prob._bc_dofs].copy()

    def states():
        st = prob.trial_stress()
        out = []
        for g in prob.plastic_groups:
            r = g.material.return_mapping(st[g.cells], prob.eps_p_n[g.cells], prob.dt)
            out.append(np.where(r.apex, 2, r.plastic.astype(int)))
        return np.concatenate(out) if out else np.zeros(0, int)

    b = x.duplicate()
    prob._residual(None, x, b)
    n_plastic = sim.comm.allreduce(int((states() == 1).sum()))
    n_cells = sim.comm.allreduce(sum(len(g.cells) for g in prob.plastic_groups))  # + ghosts
    J = create_matrix(prob.forms.jacobian)
    prob._jacobian(None, x, J, J)
    dx = x.duplicate()
    dx.array[:] = np.random.default_rng(1 + sim.comm.rank).normal(size=owned)
    bc = prob._bc_dofs[prob._bc_dofs < owned]
    dx.array[bc] = 0.0                   # the Dirichlet rows are identity rows
    Jdx = x.duplicate()
    J.mult(dx, Jdx)
    scale = x.norm(3)                    # PETSc NormType.INFINITY = 3
    errors = []
    for rel in (1e-5, 1e-6, 1e-7):
        h = rel * scale
        bp, bm = x.duplicate(), x.duplicate()
        xp, xm = x.copy(), x.copy()
        xp.axpy(h, dx)
        xm.axpy(-h, dx)
        prob._residual(None, xp, bp)
        sp = states()
        prob._residual(None, xm, bm)
        sm = states()
        assert sim.comm.allreduce(int((sp != sm).sum())) == 0      # no branch switch
        fd = bp.copy()
        fd.axpy(-1.0, bm)
        fd.scale(1.0 / (2.0 * h))
        fd_norm = fd.norm()
        fd.axpy(-1.0, Jdx)
        errors.append(fd.norm() / fd_norm)
    print(f"plastic cells {n_plastic} of ~{n_cells}; relative FD errors {errors}")
    assert n_plastic > 20
    assert max(errors) < 1e-3
    assert max(errors) - min(errors) < 0.1 * max(errors) + 1e-9       # independent of h


@pytest.mark.parametrize("psi", [PHI, 0.0])
def test_coarse_footing_reaches_collapse_with_defaults(psi):
    """Settlement 0.05a in 20 steps at a/4 with formulation="auto": every step converges
    without a dt cut, median Newton iterations <= 6, and the pressure levels off near
    c N_c. Associated flow (displacement formulation): 1.0 <= p/cNc <= 1.45: P1
    triangles lock under dilatant flow: +39 % at this spacing, +24 % at a/8
    (benchmarks/results/footing_drucker_prager.md); psi = 0 (u-theta):
    0.8 <= p/cNc <= 1.1 (1.06 measured at this spacing, 0.99 at a/8)."""
    sim = pfem.Simulation(layer_scene(psi), dt=0.0025, quasi_static=True, remesh="never",
                          progress=False)
    work, curve = [0.0], []

    def pressure(sim, record):
        force = (record.external_work - work[0]) / record.dt     # v = 1 m/s
        work[0] = record.external_work
        curve.append((force / A / (COHESION * NC), record.newton_iterations, record.retries))

    sim.run(0.05, callback=pressure)
    curve = np.array(curve)
    limit = curve[-4:, 0].mean()
    print(f"psi={psi}: p/cNc {np.round(curve[:, 0], 3).tolist()}, Newton "
          f"{curve[:, 1].astype(int).tolist()}, limit {limit:.3f}")
    assert curve[:, 2].sum() == 0
    assert np.median(curve[:, 1]) <= 6
    assert abs(curve[-1, 0] - curve[-5, 0]) < 0.05 * limit         # levelled off
    if psi > 0:
        assert 1.0 <= limit <= 1.45
    else:
        assert 0.8 <= limit <= 1.1
