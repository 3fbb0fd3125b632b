"""Return mappings of forms/j2.py and forms/drucker_prager.py (pure numpy, fast).

Tolerances:
* Yield consistency 1e-10 relative: the scalar Newton stops at |r| <= 1e-12 sigma_y and
  then takes one more step, so the only error left is round-off in q = sqrt(3/2)|s|
  (~1e-15 q_tr); 1e-10 leaves room for trial states far outside the surface.
* Tangents 1e-6 relative to a central finite difference with step h = 1e-6 * (typical
  strain increment). Truncation error ~ (h / l)^2 with l >= 1e-2 * |deps| the strain
  distance to the nearest kink (yield onset, cone/apex switch; we assert that no point
  switches branch under the perturbation), i.e. <= 1e-8; round-off ~ 1e-16 |sigma| /
  (h |C|) ~ 1e-10. So 1e-6 is far above both and far below any modelling error (using
  the continuum instead of the consistent tangent is a 1e-2 - 1 relative error).
"""

import numpy as np
import pytest

from pfem_dolfinx.forms import drucker_prager as dp
from pfem_dolfinx.forms import j2, mandel

# Steel-like, SI units.
J2_MAT = dict(E=200e9, nu=0.3, yield_stress=250e6)
LINEAR = dict(hardening=2e9)
VOCE = dict(hardening=5e8, saturation_stress=450e6, saturation_rate=30.0)
VISCO = dict(hardening=1e9, viscosity=1e-3, rate_exponent=3.0, dt=1e-4)
# Sand-like (dense): friction 30 degrees, small cohesion, SI units.
DP_MAT = dict(E=50e6, nu=0.3, cohesion=10e3, friction_angle=30.0)


def _j2_states(rng, n, scale):
    """Step-start stresses inside the elastic range, random plane-strain increments."""
    _, G = mandel.bulk_shear_moduli(J2_MAT["E"], J2_MAT["nu"])
    s_n = rng.normal(size=(n, 4))
    s_n = mandel.deviatoric(s_n)
    s_n *= (rng.uniform(0.0, 0.9, n) * J2_MAT["yield_stress"] / mandel.von_mises(s_n))[:, None]
    sigma_n = s_n + rng.uniform(-300e6, 300e6, n)[:, None] * mandel.ONE
    deps = rng.normal(size=(n, 4)) * (scale * rng.uniform(0.05, 1.0, n) * J2_MAT["yield_stress"] / (2 * G))[:, None]
    deps[:, 2] = 0.0  # plane strain
    eps_p_n = rng.uniform(0.0, 0.05, n)
    return sigma_n, deps, eps_p_n


def _fd_tangent(update, sigma_n, deps, eps_p_n, h):
    """Central-difference d stress / d deps, (n, 4, 4), column by column (4 calls x 2)."""
    base = update(sigma_n, deps, eps_p_n)
    C = np.empty(deps.shape + (4,))
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        plus, minus = update(sigma_n, deps + e, eps_p_n), update(sigma_n, deps - e, eps_p_n)
        for r in (plus, minus):  # a branch switch would invalidate the difference
            assert np.array_equal(r.plastic, base.plastic)
            if base.apex is not None:
                assert np.array_equal(r.apex, base.apex)
        C[:, :, j] = (plus.stress - minus.stress) / (2 * h)
    return base, C


def _rel_tangent_error(C, C_fd):
    return np.max(np.linalg.norm(C - C_fd, axis=(1, 2)) / np.linalg.norm(C, axis=(1, 2)))


# ---------------------------------------------------------------------------------------
# 0. Mandel helpers
# ---------------------------------------------------------------------------------------
def test_mandel_helpers():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(6, 3, 3))
    A[:, 0, 2] = A[:, 2, 0] = A[:, 1, 2] = A[:, 2, 1] = 0.0
    A = 0.5 * (A + A.transpose(0, 2, 1))
    B = rng.normal(size=(6, 3, 3))
    B[:, 0, 2] = B[:, 2, 0] = B[:, 1, 2] = B[:, 2, 1] = 0.0
    B = 0.5 * (B + B.transpose(0, 2, 1))
    a, b = mandel.to_mandel(A), mandel.to_mandel(B)
    np.testing.assert_allclose(mandel.from_mandel(a), A, rtol=0, atol=1e-15)
    np.testing.assert_allclose((a * b).sum(1), np.einsum("nij,nij->n", A, B), rtol=1e-13)
    # Hooke: sigma = lambda tr(eps) I + 2 mu eps
    E, nu = 70e9, 0.3
    lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
    sig = a @ mandel.elastic_tangent(E, nu).T
    ref = lam * np.trace(A, axis1=1, axis2=2)[:, None, None] * np.eye(3) + 2 * mu * A
    np.testing.assert_allclose(sig, mandel.to_mandel(ref), rtol=1e-13, atol=1e-3)
    # uniaxial stress: q = |sigma_xx|, p = sigma_xx / 3 (tension positive)
    s = np.array([[7.0, 0, 0, 0]])
    assert mandel.von_mises(s)[0] == pytest.approx(7.0, rel=1e-15)
    assert mandel.pressure(s)[0] == pytest.approx(7.0 / 3.0, rel=1e-15)


# ---------------------------------------------------------------------------------------
# 1. J2: consistency on the yield surface, elastic points untouched
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("hard", [dict(hardening=0.0), LINEAR, VOCE], ids=["perfect", "linear", "voce"])
def test_j2_on_yield_surface_and_elastic_points_untouched(hard):
    rng = np.random.default_rng(2)
    sigma_n, deps, eps_p_n = _j2_states(rng, 2000, scale=2.0)
    res = j2.j2_return_mapping(sigma_n, deps, eps_p_n, **J2_MAT, **hard)
    C_el = mandel.elastic_tangent(J2_MAT["E"], J2_MAT["nu"])
    trial = sigma_n + deps @ C_el.T
    pl, el = res.plastic, ~res.plastic
    assert 200 < pl.sum() < 1800  # both branches are exercised

    sy, _ = j2.j2_yield_stress(res.eps_p, yield_stress=J2_MAT["yield_stress"], **hard)
    assert np.max(np.abs(mandel.von_mises(res.stress[pl]) - sy[pl]) / sy[pl]) < 1e-10
    assert np.all(res.dgamma[pl] > 0) and np.all(res.eps_p[pl] > eps_p_n[pl])
    # radial return: pressure unchanged, deviator coaxial with the trial deviator
    np.testing.assert_allclose(mandel.pressure(res.stress), mandel.pressure(trial), rtol=1e-12, atol=1e-3)
    s, s_tr = mandel.deviatoric(res.stress[pl]), mandel.deviatoric(trial[pl])
    cos = (s * s_tr).sum(1) / (mandel.mandel_norm(s) * mandel.mandel_norm(s_tr))
    assert np.max(np.abs(cos - 1)) < 1e-12

    assert np.array_equal(res.stress[el], trial[el])
    assert np.array_equal(res.eps_p[el], eps_p_n[el])
    assert np.all(res.dgamma[el] == 0) and np.all(res.tangent[el] == C_el)
    assert np.all(mandel.von_mises(trial[el]) <= j2.j2_yield_stress(eps_p_n[el], yield_stress=J2_MAT["yield_stress"], **hard)[0])


def test_j2_inputs_not_modified_and_empty():
    rng = np.random.default_rng(3)
    sigma_n, deps, eps_p_n = _j2_states(rng, 50, scale=3.0)
    copies = [a.copy() for a in (sigma_n, deps, eps_p_n)]
    j2.j2_return_mapping(sigma_n, deps, eps_p_n, **J2_MAT, **VOCE)
    for a, c in zip((sigma_n, deps, eps_p_n), copies):
        assert np.array_equal(a, c)
    res = j2.j2_return_mapping(np.zeros((0, 4)), np.zeros((0, 4)), np.zeros(0), **J2_MAT)
    assert res.stress.shape == (0, 4) and res.tangent.shape == (0, 4, 4)
    with pytest.raises(ValueError, match="dt"):
        j2.j2_return_mapping(sigma_n, deps, eps_p_n, **J2_MAT, viscosity=1.0)


# ---------------------------------------------------------------------------------------
# 2. Consistent tangent = central finite difference
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("law", [LINEAR, VOCE, VISCO, dict(VOCE, viscosity=2e-4, rate_exponent=0.5, dt=1e-4)],
                         ids=["linear", "voce", "visco_m3", "voce_visco_m05"])
def test_j2_consistent_tangent_matches_fd(law):
    rng = np.random.default_rng(4)
    sigma_n, deps, eps_p_n = _j2_states(rng, 400, scale=2.0)

    def update(s, d, e):
        return j2.j2_return_mapping(s, d, e, **J2_MAT, **law)

    # keep points clear of the yield onset so that +-h cannot switch them
    res0 = update(sigma_n, deps, eps_p_n)
    sy, _ = j2.j2_yield_stress(eps_p_n, yield_stress=J2_MAT["yield_stress"],
                               **{k: v for k, v in law.items() if k in ("hardening", "saturation_stress", "saturation_rate")})
    C_el = mandel.elastic_tangent(J2_MAT["E"], J2_MAT["nu"])
    phi_tr = mandel.von_mises(sigma_n + deps @ C_el.T) - sy
    keep = np.abs(phi_tr) > 1e-2 * sy
    sigma_n, deps, eps_p_n = sigma_n[keep], deps[keep], eps_p_n[keep]
    assert res0.plastic[keep].sum() > 100

    h = 1e-6 * np.abs(deps).max()
    res, C_fd = _fd_tangent(update, sigma_n, deps, eps_p_n, h)
    err = _rel_tangent_error(res.tangent[res.plastic], C_fd[res.plastic])
    assert err < 1e-6, err
    assert np.allclose(res.tangent, res.tangent.transpose(0, 2, 1), rtol=1e-12, atol=1e-12 * J2_MAT["E"])


def _dp_states(rng, n, kind):
    """Confined step-start states (p0 = -50 kPa plus some shear) and increments that are
    shear-dominated ('cone') or strongly dilatational ('apex')."""
    G = DP_MAT["E"] / (2 * (1 + DP_MAT["nu"]))
    sigma_n = rng.uniform(-80e3, -40e3, n)[:, None] * mandel.ONE
    sigma_n[:, 3] += rng.uniform(-5e3, 5e3, n)
    sigma_n[:, 0] += rng.uniform(-5e3, 5e3, n)
    deps = np.zeros((n, 4))
    if kind == "cone":
        gamma = rng.uniform(3.0, 8.0, n) * 30e3 / G  # well beyond the shear strength
        ang = rng.uniform(0, 2 * np.pi, n)
        deps[:, 0], deps[:, 1] = 0.5 * gamma * np.cos(ang), -0.5 * gamma * np.cos(ang)
        deps[:, 3] = np.sqrt(2) * 0.5 * gamma * np.sin(ang)
        deps[:, :2] += rng.uniform(-0.02, 0.02, n)[:, None] * gamma[:, None]  # some volume change
    else:
        ev = rng.uniform(2.0, 5.0, n) * 100e3 / DP_MAT["E"]  # volumetric tension
        deps[:, 0] = deps[:, 1] = 0.5 * ev
        deps[:, 3] = rng.uniform(-0.1, 0.1, n) * ev  # a little shear
        deps[:, 0] += rng.uniform(-0.1, 0.1, n) * ev
    eps_p_n = rng.uniform(0.0, 0.02, n)
    return sigma_n, deps, eps_p_n


DP_CASES = {
    "cone_assoc": (dict(dilatancy_angle=30.0), "cone"),
    "cone_nonassoc_hard": (dict(dilatancy_angle=10.0, hardening=2e5), "cone"),
    "cone_nondilatant": (dict(dilatancy_angle=0.0, hardening=1e5), "cone"),
    "cone_visco": (dict(dilatancy_angle=10.0, hardening=1e5, viscosity=1e-2, rate_exponent=2.0, dt=1e-3), "cone"),
    "apex_dilatant_hard": (dict(dilatancy_angle=10.0, hardening=2e5), "apex"),
    "apex_cutoff_hard": (dict(dilatancy_angle=0.0, hardening=2e5), "apex"),
    "apex_visco": (dict(dilatancy_angle=20.0, hardening=2e5, viscosity=1e-2, dt=1e-3), "apex"),
}


@pytest.mark.parametrize("case", list(DP_CASES))
def test_dp_consistent_tangent_matches_fd(case):
    law, kind = DP_CASES[case]
    rng = np.random.default_rng(5)
    sigma_n, deps, eps_p_n = _dp_states(rng, 300, kind)

    def update(s, d, e):
        return dp.drucker_prager_return_mapping(s, d, e, **DP_MAT, **law)

    h = 1e-6 * np.abs(deps).max()
    res, C_fd = _fd_tangent(update, sigma_n, deps, eps_p_n, h)
    assert res.plastic.all()
    assert np.all(res.apex) if kind == "apex" else not np.any(res.apex)
    err = _rel_tangent_error(res.tangent, C_fd)
    assert err < 1e-6, err


@pytest.mark.parametrize("case", list(DP_CASES))
def test_dp_multiplier_derivative_matches_fd(case):
    """d dgamma / d deps (the mixed formulation's plastic volume change eta_bar dgamma is
    linearised with it) against central differences of dgamma, relative to its largest
    entry, on the cone, at the apex and at the tension cut-off."""
    law, kind = DP_CASES[case]
    rng = np.random.default_rng(6)
    sigma_n, deps, eps_p_n = _dp_states(rng, 300, kind)
    res = dp.drucker_prager_return_mapping(sigma_n, deps, eps_p_n, **DP_MAT, **law)
    h = 1e-6 * np.abs(deps).max()
    fd = np.zeros((len(deps), 4))
    for k in range(4):
        step = np.zeros(4)
        step[k] = h
        up = dp.drucker_prager_return_mapping(sigma_n, deps + step, eps_p_n, **DP_MAT, **law)
        down = dp.drucker_prager_return_mapping(sigma_n, deps - step, eps_p_n, **DP_MAT, **law)
        fd[:, k] = (up.dgamma - down.dgamma) / (2 * h)
    assert res.plastic.all()
    err = np.abs(res.dgamma_tangent - fd).max() / np.abs(fd).max()
    assert err < 1e-6, err


def test_dp_apex_tangent_zero_without_hardening():
    rng = np.random.default_rng(6)
    for psi in (0.0, 20.0):
        sigma_n, deps, eps_p_n = _dp_states(rng, 50, "apex")
        res = dp.drucker_prager_return_mapping(sigma_n, deps, eps_p_n, **DP_MAT, dilatancy_angle=psi)
        assert res.apex.all() and np.all(res.tangent == 0.0)


# ---------------------------------------------------------------------------------------
# 3. Drucker-Prager cone and apex branches, no tension without cohesion
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("psi,hard", [(30.0, 0.0), (10.0, 2e5), (0.0, 2e5)])
def test_dp_apex_return(psi, hard):
    rng = np.random.default_rng(7)
    sigma_n, deps, eps_p_n = _dp_states(rng, 200, "apex")
    res = dp.drucker_prager_return_mapping(sigma_n, deps, eps_p_n, **DP_MAT, dilatancy_angle=psi, hardening=hard)
    assert res.plastic.all() and res.apex.all()
    s = res.stress
    assert np.all(s[:, 3] == 0) and np.all(s[:, 0] == s[:, 1]) and np.all(s[:, 1] == s[:, 2])
    eta, xi, _ = dp.drucker_prager_constants(DP_MAT["friction_angle"])
    c = DP_MAT["cohesion"] + hard * res.eps_p
    np.testing.assert_allclose(mandel.pressure(s), xi * c / eta, rtol=1e-12)  # apex p = xi c / eta > 0
    phi = dp.drucker_prager_yield(s, res.eps_p, cohesion=DP_MAT["cohesion"],
                                  friction_angle=DP_MAT["friction_angle"], hardening=hard)
    assert np.max(np.abs(phi) / (xi * c)) < 1e-10
    assert np.all(res.eps_p >= eps_p_n) and np.all(res.dgamma > 0)


@pytest.mark.parametrize("psi,hard", [(30.0, 0.0), (10.0, 2e5), (0.0, 0.0)])
def test_dp_cone_return(psi, hard):
    rng = np.random.default_rng(8)
    sigma_n, deps, eps_p_n = _dp_states(rng, 500, "cone")
    res = dp.drucker_prager_return_mapping(sigma_n, deps, eps_p_n, **DP_MAT, dilatancy_angle=psi, hardening=hard)
    assert res.plastic.all() and not res.apex.any()
    phi = dp.drucker_prager_yield(res.stress, res.eps_p, cohesion=DP_MAT["cohesion"],
                                  friction_angle=DP_MAT["friction_angle"], hardening=hard)
    eta, xi, eta_bar = dp.drucker_prager_constants(DP_MAT["friction_angle"], psi)
    ref = mandel.sqrt_j2(res.stress) + eta * np.abs(mandel.pressure(res.stress)) + xi * DP_MAT["cohesion"]
    assert np.max(np.abs(phi) / ref) < 1e-10
    # flow rule: plastic volume change K eta_bar dgamma (dilatancy makes p drop)
    K, _ = mandel.bulk_shear_moduli(DP_MAT["E"], DP_MAT["nu"])
    p_tr = mandel.pressure(sigma_n + deps @ mandel.elastic_tangent(DP_MAT["E"], DP_MAT["nu"]).T)
    np.testing.assert_allclose(p_tr - mandel.pressure(res.stress), K * eta_bar * res.dgamma,
                               rtol=1e-10, atol=1e-9 * DP_MAT["cohesion"])


@pytest.mark.parametrize("psi", [0.0, 15.0, 30.0])
def test_dp_cohesionless_carries_no_tension(psi):
    rng = np.random.default_rng(9)
    mat = dict(DP_MAT, cohesion=0.0)
    sigma_n, deps, eps_p_n = _dp_states(rng, 200, "apex")
    res = dp.drucker_prager_return_mapping(sigma_n, deps, eps_p_n, **mat, dilatancy_angle=psi)
    assert res.apex.all() and np.all(res.stress == 0.0) and np.all(res.tangent == 0.0)
    # from a stress-free state, any opening increment leaves it stress-free
    res = dp.drucker_prager_return_mapping(np.zeros_like(deps), deps, eps_p_n, **mat, dilatancy_angle=psi)
    assert np.all(res.stress == 0.0)
    # viscosity does not give tensile strength either
    res = dp.drucker_prager_return_mapping(sigma_n, deps, eps_p_n, **mat, dilatancy_angle=psi,
                                           viscosity=1.0, dt=1e-3)
    assert np.all(res.stress == 0.0)
    # but it still shears frictionally under confinement: Phi = 0 with c = 0
    sigma_n, deps, eps_p_n = _dp_states(rng, 200, "cone")
    res = dp.drucker_prager_return_mapping(sigma_n, deps, eps_p_n, **mat, dilatancy_angle=psi)
    eta, _, _ = dp.drucker_prager_constants(mat["friction_angle"])
    p = mandel.pressure(res.stress)
    assert np.all(p < 0) and not res.apex.any()
    assert np.max(np.abs(mandel.sqrt_j2(res.stress) + eta * p) / (eta * np.abs(p))) < 1e-10


def test_dp_rejects_textbook_model_without_dilatancy():
    z = np.zeros((1, 4))
    with pytest.raises(ValueError, match="tension_cutoff"):
        dp.drucker_prager_return_mapping(z, z, np.zeros(1), **DP_MAT, tension_cutoff=False)
    dp.drucker_prager_return_mapping(z, z, np.zeros(1), **DP_MAT, dilatancy_angle=5.0, tension_cutoff=False)


# ---------------------------------------------------------------------------------------
# 4. Uniaxial strain, J2 with linear hardening: closed form (dolfinx notes section 5)
# ---------------------------------------------------------------------------------------
def test_j2_uniaxial_strain_closed_form():
    E, nu, sig0, H = 70e3, 0.3, 250.0, 1e3
    lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
    K = lam + 2 * mu / 3
    steps = 40
    d = np.array([[0.01 / steps, 0.0, 0.0, 0.0]])
    sigma, ep = np.zeros((1, 4)), np.zeros(1)
    for k in range(1, steps + 1):
        res = j2.j2_return_mapping(sigma, d, ep, E=E, nu=nu, yield_stress=sig0, hardening=H)
        sigma, ep = res.stress, res.eps_p
        eps = k * 0.01 / steps
        if 2 * mu * eps <= sig0:
            ref, p = (lam + 2 * mu) * eps, 0.0
        else:
            p = (2 * mu * eps - sig0) / (3 * mu + H)
            ref = K * eps + 2.0 / 3.0 * (sig0 + H * p)
            assert ep[0] == pytest.approx(p, rel=1e-8)
            assert sigma[0, 1] == pytest.approx(K * eps - (sig0 + H * p) / 3, rel=1e-8)
        assert sigma[0, 0] == pytest.approx(ref, rel=1e-8)
    assert sigma[0, 0] == pytest.approx(752.352, abs=5e-4)  # value quoted in the notes
    assert ep[0] == pytest.approx(3.53e-3, abs=5e-6)


# ---------------------------------------------------------------------------------------
# 5. Perzyna / Peric viscoplasticity
# ---------------------------------------------------------------------------------------
def test_j2_viscoplastic_limit_and_overstress():
    rng = np.random.default_rng(10)
    sigma_n, deps, eps_p_n = _j2_states(rng, 500, scale=2.0)
    law = dict(**J2_MAT, **VOCE)
    ref = j2.j2_return_mapping(sigma_n, deps, eps_p_n, **law)
    pl = ref.plastic
    dt, m = 1e-3, 2.0
    errs = []
    for eta_v in (1e-1, 1e-3, 1e-5, 1e-7, 1e-9):
        res = j2.j2_return_mapping(sigma_n, deps, eps_p_n, **law, viscosity=eta_v, rate_exponent=m, dt=dt)
        assert np.array_equal(res.plastic, pl)
        sy, _ = j2.j2_yield_stress(res.eps_p, yield_stress=J2_MAT["yield_stress"], **VOCE)
        q = mandel.von_mises(res.stress)
        assert np.all(q[pl] > sy[pl])  # positive overstress
        assert np.all(res.dgamma[pl] < ref.dgamma[pl])  # viscosity slows plastic flow
        # the discrete Peric law q = sigma_y (1 + eta_v dgamma/dt)^(1/m)
        np.testing.assert_allclose(q[pl], sy[pl] * (1 + eta_v * res.dgamma[pl] / dt) ** (1 / m), rtol=1e-10)
        errs.append(np.max(mandel.mandel_norm(res.stress - ref.stress)) / J2_MAT["yield_stress"])
    errs = np.array(errs)
    assert np.all(np.diff(errs) < 0) and errs[-1] < 1e-8
    # first-order convergence as eta_v -> 0 (overstress ~ sigma_y eta_v dgamma / (m dt))
    assert np.all(errs[2:] / errs[1:-1] < 0.02)


def test_dp_viscoplastic_limit_and_overstress():
    rng = np.random.default_rng(11)
    sigma_n, deps, eps_p_n = _dp_states(rng, 300, "cone")
    law = dict(**DP_MAT, dilatancy_angle=10.0, hardening=1e5)
    ref = dp.drucker_prager_return_mapping(sigma_n, deps, eps_p_n, **law)
    eta, xi, _ = dp.drucker_prager_constants(30.0, 10.0)
    dt, m = 1e-3, 1.0
    errs = []
    for eta_v in (1e-1, 1e-3, 1e-5, 1e-7, 1e-9):
        res = dp.drucker_prager_return_mapping(sigma_n, deps, eps_p_n, **law, viscosity=eta_v, rate_exponent=m, dt=dt)
        assert res.plastic.all() and not res.apex.any()
        phi = dp.drucker_prager_yield(res.stress, res.eps_p, cohesion=law["cohesion"],
                                      friction_angle=30.0, hardening=law["hardening"])
        assert np.all(phi > 0)  # positive overstress
        S = xi * (law["cohesion"] + law["hardening"] * res.eps_p) - eta * mandel.pressure(res.stress)
        np.testing.assert_allclose(mandel.sqrt_j2(res.stress), S * (1 + eta_v * res.dgamma / dt) ** (1 / m), rtol=1e-10)
        errs.append(np.max(mandel.mandel_norm(res.stress - ref.stress) / mandel.mandel_norm(ref.stress)))
    errs = np.array(errs)
    # first-order convergence to the rate-independent map (overstress ~ S eta_v dgamma / (m dt))
    assert np.all(errs[2:] / errs[1:-1] < 0.02) and errs[-1] < 1e-8
