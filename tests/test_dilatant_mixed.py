"""Dilatant Drucker-Prager in the mixed formulation: theta the elastic volumetric strain
increment, the cell return at the pressure of theta and the plastic volume change
eta_bar dgamma in the volumetric constraint. The consistent tangent of that residual at a
dilatant plastic state (finite differences), Newton's convergence order, the automatic
choice of formulation, and a coarse associated strip footing (Prandtl: p = c N_c) with
defaults."""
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
    """"auto": the mixed formulation for Drucker-Prager whatever its dilatancy (psi = 0:
    isochoric cone; psi > 0: with the plastic volume change in the constraint);
    "displacement" still forces P1 alone."""
    for psi, formulation, mixed in ((0.0, "auto", True), (PHI, "auto", True),
                                    (PHI, "displacement", False), (5.0, "auto", True)):
        sim = pfem.Simulation(layer_scene(psi), dt=1e-3, quasi_static=True, remesh="never",
                              formulation=formulation, progress=False)
        assert bool(sim.mixed_formulation("layer")) == mixed


def _fd_errors(sim, prob, x, rels=(1e-6, 1e-7, 1e-8)):
    """Relative errors |J dx - (R(x + h dx) - R(x - h dx)) / 2h| / |FD| per h = rel |x|_inf
    (dx random, zero on the Dirichlet rows), of the momentum rows and of the theta rows
    apart (their residuals differ in units and size by 1e7), and the number of cells that
    changed branch."""
    owned = x.getLocalSize()
    rows = np.zeros(owned, bool)
    rows[prob._owned_u_dofs] = True             # the momentum rows; the rest: theta

    def block_norm(v, mask):
        return np.sqrt(sim.comm.allreduce(float(np.sum(v.array[mask] ** 2))))

    def states():
        st = prob.trial_stress()
        out = []
        for g in prob.plastic_groups:
            r = g.material.return_mapping_at_pressure(st[g.cells], prob.eps_p_n[g.cells],
                                                      prob.dt)
            out.append(np.where(r.apex, 2, r.plastic.astype(int)))
        return np.concatenate(out) if out else np.zeros(0, int)

    b = x.duplicate()
    prob._residual(None, x, b)
    state = states()
    J = create_matrix(prob.forms.jacobian)
    prob._jacobian(None, x, J, J)
    dx = x.duplicate()
    dx.array[:] = np.random.default_rng(1 + sim.comm.rank).normal(size=owned)
    bc = prob._bc_dofs[prob._bc_dofs < owned]
    dx.array[bc] = 0.0                   # the Dirichlet rows are identity rows
    Jdx = x.duplicate()
    J.mult(dx, Jdx)
    scale = x.norm(3)                    # PETSc NormType.INFINITY = 3
    errors, switched = [], 0
    for rel in rels:
        h = rel * scale
        bp, bm = x.duplicate(), x.duplicate()
        xp, xm = x.copy(), x.copy()
        xp.axpy(h, dx)
        xm.axpy(-h, dx)
        prob._residual(None, xp, bp)
        sp = states()
        prob._residual(None, xm, bm)
        sm = states()
        switched += sim.comm.allreduce(int((sp != sm).sum()))
        fd = bp.copy()
        fd.axpy(-1.0, bm)
        fd.scale(1.0 / (2.0 * h))
        fd_norms = [block_norm(fd, m) for m in (rows, ~rows)]
        fd.axpy(-1.0, Jdx)
        errors.append([block_norm(fd, m) / n for m, n in zip((rows, ~rows), fd_norms)])
    prob._residual(None, x, b)           # the fields back at x
    return np.array(errors), switched, state


def test_mixed_tangent_matches_finite_differences_at_dilatant_plastic_state(monkeypatch):
    """J dx against the central difference of the mixed residual (N/m per unit
    direction) at the converged state of the second settlement step of an associated
    (psi = phi) layer, where a quarter of the cells flow on the cone and change volume
    by eta_bar dgamma > 0. The Jacobian holds d sigma_q / d(u, theta) =
    P_q d sigma_tr / d(u, theta) in the momentum rows and
    d(eta_bar dgamma) = g_q . d sigma_tr / d(u, theta) in the theta rows. No cell changes
    branch between x - h dx and x + h dx and the error does not depend on h
    (1e-5..1e-7 of |x|), so truncation is not what is measured: ~1e-4, the floor of J2 in
    the displacement formulation too; the same tangent without the theta rows' plastic
    term is off by O(1e-2..1)."""
    saved = {}
    advance = solver_module.StepProblem.advance

    def keep_unknown(self, end):
        saved["x"] = self.fields.unknown.x.array.copy()
        advance(self, end)

    monkeypatch.setattr(solver_module.StepProblem, "advance", keep_unknown)
    sim = pfem.Simulation(layer_scene(PHI), dt=0.0025, quasi_static=True, remesh="never",
                          progress=False)
    assert sim.mixed_formulation("layer")
    sim.step()
    sim.step()
    prob = sim.problem
    assert prob.dilatant and prob.plastic_groups[0].volumetric_flow > 0.0
    prob.fields.unknown.x.array[:] = saved["x"]
    x = prob.fields.unknown.x.petsc_vec.copy()
    prob._bc_values = prob.fields.unknown.x.array[prob._bc_dofs].copy()
    errors, switched, state = _fd_errors(sim, prob, x)
    n_plastic = sim.comm.allreduce(int((state == 1).sum()))
    n_cells = sim.comm.allreduce(sum(len(g.cells) for g in prob.plastic_groups))  # + ghosts
    volume = prob.fields.volume_q.x.array[prob.q1_dofs[prob.plastic_groups[0].cells]]
    n_dilating = sim.comm.allreduce(int((volume > 0.0).sum()))
    # the same check with the plastic volume change's derivative left out of the tangent
    g_q = prob.fields.volume_tangent_q.x.array
    kept = g_q.copy()
    original = solver_module.StepProblem.update_plastic_stress

    def without_volume_tangent(self, sigma_trial=None):
        original(self, sigma_trial)
        self.fields.volume_tangent_q.x.array[:] = 0.0

    monkeypatch.setattr(solver_module.StepProblem, "update_plastic_stress",
                        without_volume_tangent)
    incomplete, _, _ = _fd_errors(sim, prob, x, rels=(1e-6,))
    monkeypatch.setattr(solver_module.StepProblem, "update_plastic_stress", original)
    assert np.abs(kept).max() > 0.0
    print(f"plastic cells {n_plastic} of ~{n_cells}, dilating {n_dilating}; relative FD "
          f"errors {errors}; without the volume tangent {incomplete}")
    assert n_plastic > 20 and n_dilating >= n_plastic // 2
    assert switched == 0
    assert errors.max() < 1e-3
    spread = errors.max(axis=0) - errors.min(axis=0)
    assert (spread < 0.1 * errors.max(axis=0) + 1e-9).all()      # independent of h
    assert incomplete[0, 1] > 100 * errors[:, 1].max()


def test_newton_converges_superlinearly_on_dilatant_flow():
    """Residual norms of the settlement steps 2-8 of the associated layer (a/4), plastic
    from step 1: at the end of each solve the local order
    log(r_k+1 / r_k) / log(r_k / r_k-1) of the last three iterates above the round-off
    floor is > 1.3 (1.4-1.8 measured; linear convergence gives ~1), and no step takes
    more than 8 iterates."""
    sim = pfem.Simulation(layer_scene(PHI), dt=0.0025, quasi_static=True, remesh="never",
                          progress=False)
    sim.step()
    orders, counts = [], []
    for _ in range(7):
        sim.step()
        r = np.asarray(sim.problem.residual_norms)
        counts.append(len(r) - 1)
        r = r[r > 1e-12 * r[0]]
        if len(r) >= 3:
            orders.append(np.log(r[-1] / r[-2]) / np.log(r[-2] / r[-3]))
    print(f"Newton iterates {counts}, local orders {np.round(orders, 2).tolist()}")
    assert max(counts) <= 8
    assert np.median(orders) > 1.3


@pytest.mark.parametrize("psi", [PHI, 0.0])
def test_coarse_footing_reaches_collapse_with_defaults(psi):
    """Settlement 0.05a in 20 steps at a/4 with formulation="auto" (mixed for both):
    every step converges without a dt cut, median Newton iterations <= 6, and the
    pressure levels off near c N_c. Associated flow: 1.10 <= p/cNc <= 1.22. A non-locking
    formulation leaves only the discretisation error of the spacing, which the finer
    footings of benchmarks/results/footing_drucker_prager.md show shrinking in
    proportion to h (+15.7 % measured here at a/4, +10.1 % at a/8, +6.6 % at a/16); the
    displacement formulation, which locks, gives 1.39 here, so the upper bound tells the
    two apart, and the lower one catches a formulation that lost strength (a too soft
    volumetric response). psi = 0: 1.0 <= p/cNc <= 1.1 (1.06 measured here, 0.99 at
    a/8)."""
    sim = pfem.Simulation(layer_scene(psi), dt=0.0025, quasi_static=True, remesh="never",
                          progress=False)
    assert sim.mixed_formulation("layer")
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
        assert 1.10 <= limit <= 1.22
    else:
        assert 1.0 <= limit <= 1.1


def granular_column(dilatancy):
    """A cohesionless column 0.1 m square (h = L0 / 6) on two fixed particle rows
    against the wall x = 0, under gravity (the granular collapse demo's --quick scene)."""
    material = pfem.DruckerPrager(E=1e6, nu=0.3, rho=1500.0, cohesion=0.0,
                                  friction_angle=30.0, dilatancy_angle=dilatancy)
    width, h = 0.1, 0.1 / 6
    grid = pfem.Body.rectangle("g", (0.0, 0.0), (width, width), h, material).points
    rows = pfem.Body.rectangle("f", (0.0, -2.0 * h), (4 * width, h), h, material).points
    column = pfem.Body.from_points("column", np.vstack([grid, rows]), material, spacing=h)
    column.fix(lambda x: x[:, 1] < -0.5 * h)
    column.fix(lambda x: (x[:, 0] < 1e-9) & (x[:, 1] > -0.5 * h), components="x")
    return pfem.Scene([column], gravity=(0.0, -9.81))


def test_dilatant_granular_collapse_reaches_the_apex():
    """A cohesionless dilatant (psi = 10 deg) column collapsing under gravity with
    defaults (mixed, dynamic, remesh "auto"), 60 steps of 2 ms: cells beyond the apex
    return to exactly zero stress (the tension cut-off at the pressure of theta, p_apex
    = 0 for c = 0), and every step converges without a dt cut."""
    sim = pfem.Simulation(granular_column(10.0), dt=2e-3, progress=False)
    assert sim.mixed_formulation("column")
    at_apex, retries = 0, 0
    for _ in range(60):
        record = sim.step()
        retries += record.retries
        prob = sim.problem
        cells = prob.plastic_groups[0].cells if prob.plastic_groups else np.zeros(0, int)
        own = cells[cells < prob.pmesh.n_owned_cells]
        sigma = prob.fields.sigma_n.x.array.reshape(-1, 4)[own]
        at_apex += sim.comm.allreduce(int((np.abs(sigma).max(axis=1) == 0.0).sum()))
    print(f"cell-steps at the apex {at_apex}, dt cuts {retries}")
    assert retries == 0
    assert at_apex > 0


def test_dilatant_mixed_with_generalized_alpha():
    """The dilatant mixed forms in the generalized-alpha residual (rho_inf = 0.5: the
    averaged balance with the step-start internal force, and the end-of-step residual
    for the support forces): 20 steps of the collapsing dilatant column converge without
    a dt cut, and the floor carries the column (reaction > 0 upwards, N/m)."""
    sim = pfem.Simulation(granular_column(10.0), dt=2e-3, progress=False, rho_inf=0.5)
    records = [sim.step() for _ in range(20)]
    assert sim.problem.dilatant and sim.problem.forms.end_residual is not None
    assert sum(r.retries for r in records) == 0
    assert max(r.newton_iterations for r in records) <= 10
    assert sim.reaction("column")[1] > 0.0
