"""J2 (von Mises) plasticity: radial return with isotropic hardening, optional Perzyna/Peric
viscoplasticity, and the consistent tangent. Pure numpy, vectorised over points.

Stress-driven hypoelastic small-increment update (docs/method.md, sections 3.1, 3.3): the
caller passes the step-start stress sigma_n already rotated objectively, the strain
increment deps and the step-start equivalent plastic strain eps_p_n. Mandel 4-vectors
[xx, yy, zz, sqrt(2) xy] (see ``mandel``), tension positive.

Rate-independent algorithm (de Souza Neto, Peric & Owen 2008, Boxes 7.3-7.4):

    sigma_tr = sigma_n + C_el deps,   s_tr = dev sigma_tr,   q_tr = sqrt(3/2) |s_tr|
    Phi_tr   = q_tr - sigma_y(eps_p_n)              (elastic if Phi_tr <= 0)
    r(dgamma) = q_tr - 3 G dgamma - sigma_y(eps_p_n + dgamma) = 0
    sigma    = sigma_tr - (3 G dgamma / q_tr) s_tr,  eps_p = eps_p_n + dgamma

Hardening: sigma_y(e) = sigma_0 + H e + (sigma_sat - sigma_0)(1 - exp(-delta e)) (linear plus
Voce saturation; the Voce term is absent unless saturation_stress and saturation_rate are
given). Linear hardening without viscosity has the closed form dgamma = Phi_tr/(3G + H);
otherwise a vectorised safeguarded Newton solves r = 0 to 1e-12 relative to sigma_y.

Viscoplasticity (viscosity eta_v > 0, a time [s]): the Peric (1993) form of the Perzyna
overstress model, de Souza Neto et al. 2008, section 11.3 (their mu = eta_v, their
epsilon = 1/m):

    eta_v d(eps_p)/dt = (q / sigma_y)^m - 1     for q > sigma_y (else 0),

integrated by backward Euler over dt, i.e. q_{n+1} = sigma_y(eps_p_{n+1}) (1 + eta_v dgamma/dt)^(1/m),
so the residual becomes r = q_tr - 3G dgamma - sigma_y (1 + eta_v dgamma/dt)^(1/m); Newton
solves its log form ln(q_tr - 3G dgamma) - ln sigma_y - ln(1 + eta_v dgamma/dt)/m = 0 (same
root, dimensionless, well scaled even for m << 1) to 1e-12. For m = 1
this is the classical linear Perzyna law eta_v d(eps_p)/dt = (q - sigma_y)/sigma_y = Phi/sigma_y.
eta_v -> 0 or m -> infinity recovers the rate-independent model; the overstress q - sigma_y
is positive at every viscoplastic point. Peric's form is preferred to Perzyna's
(Phi/sigma_y)^m because its backward-Euler residual stays smooth at dgamma = 0 for any m.

Consistent tangent (Box 7.4, with H replaced by the slope of the converged residual):

    C = C_el - 2 G beta I_dev + 6 G^2 (dgamma/q_tr - 1/(3G + H_eff)) N x N,
    beta = 3 G dgamma / q_tr,  N = s_tr/|s_tr|,
    H_eff = H'(eps_p) g + sigma_y(eps_p) g',   g = (1 + eta_v dgamma/dt)^(1/m),

with H' = d sigma_y / d eps_p at the converged eps_p (g = 1, g' = 0 rate-independent).
"""

import numpy as np
import numpy.typing as npt

from pfem_dolfinx.forms.mandel import (
    I_DEV,
    ReturnMapResult,
    as_points,
    check_viscosity,
    bulk_shear_moduli,
    deviatoric,
    elastic_tangent,
    mandel_norm,
    outer,
    solve_decreasing,
)

__all__ = ["j2_return_mapping", "j2_yield_stress"]

_SQRT32 = np.sqrt(1.5)


def j2_yield_stress(
    eps_p: npt.ArrayLike,
    *,
    yield_stress: float,
    hardening: float = 0.0,
    saturation_stress: float | None = None,
    saturation_rate: float | None = None,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Flow stress sigma_y(eps_p) and its slope H' = d sigma_y / d eps_p (both (n,), Pa).

    sigma_y = sigma_0 + H eps_p [+ (sigma_sat - sigma_0)(1 - exp(-delta eps_p))].
    """
    e = np.asarray(eps_p, dtype=float)
    sy = yield_stress + hardening * e
    dsy = np.full_like(e, float(hardening))
    if saturation_stress is not None:
        decay = np.exp(-saturation_rate * e)
        sy = sy + (saturation_stress - yield_stress) * (1.0 - decay)
        dsy = dsy + (saturation_stress - yield_stress) * saturation_rate * decay
    return sy, dsy


def _check(yield_stress, hardening, saturation_stress, saturation_rate, viscosity,
           rate_exponent, dt) -> None:
    if not yield_stress > 0.0:
        raise ValueError(f"yield_stress must be positive, got {yield_stress}")
    if hardening < 0.0:
        raise ValueError(f"softening (hardening < 0) is not supported, got {hardening}")
    if (saturation_stress is None) != (saturation_rate is None):
        raise ValueError("give both saturation_stress and saturation_rate (Voce), or neither")
    if saturation_stress is not None:
        if saturation_stress < yield_stress:
            raise ValueError("saturation_stress must be >= yield_stress (no softening)")
        if not saturation_rate > 0.0:
            raise ValueError(f"saturation_rate must be positive, got {saturation_rate}")
    check_viscosity(viscosity, rate_exponent, dt)




def j2_return_mapping(
    sigma_n: npt.ArrayLike,
    deps: npt.ArrayLike,
    eps_p_n: npt.ArrayLike,
    *,
    E: float,
    nu: float,
    yield_stress: float,
    hardening: float = 0.0,
    saturation_stress: float | None = None,
    saturation_rate: float | None = None,
    viscosity: float = 0.0,
    rate_exponent: float = 1.0,
    dt: float | None = None,
) -> ReturnMapResult:
    """Von Mises return mapping with isotropic hardening and optional viscoplasticity.

    Args:
        sigma_n: (n, 4) step-start Cauchy stress, already objectively rotated [Pa].
        deps: (n, 4) strain increment, Mandel (tensor shear times sqrt 2; zz = 0 in plane
            strain).
        eps_p_n: (n,) step-start equivalent plastic strain.
        E, nu: Young's modulus [Pa], Poisson's ratio.
        yield_stress: initial yield stress sigma_0 [Pa] (> 0).
        hardening: linear isotropic hardening modulus H [Pa] (>= 0).
        saturation_stress, saturation_rate: Voce saturation sigma_sat [Pa] (>= sigma_0) and
            rate delta [-]; both or neither.
        viscosity: Perzyna/Peric relaxation time eta_v [s]; 0 = rate-independent.
        rate_exponent: m in eta_v d(eps_p)/dt = (q/sigma_y)^m - 1 (> 0; m = 1 is linear
            Perzyna, m -> infinity rate-independent).
        dt: time step [s]; required when viscosity > 0.

    Returns:
        ReturnMapResult with stress, eps_p, tangent (consistent, symmetric), plastic mask,
        dgamma (= eps_p - eps_p_n).

    Raises:
        ValueError: bad shapes or parameters. RuntimeError: the scalar Newton failed.
    """
    _check(yield_stress, hardening, saturation_stress, saturation_rate, viscosity,
           rate_exponent, dt)
    sigma_n, deps, eps_p_n = as_points(sigma_n, deps, eps_p_n)
    hard = dict(yield_stress=yield_stress, hardening=hardening,
                saturation_stress=saturation_stress, saturation_rate=saturation_rate)
    _, G = bulk_shear_moduli(E, nu)
    C_el = elastic_tangent(E, nu)

    sigma_tr = sigma_n + deps @ C_el.T
    s_tr = deviatoric(sigma_tr)
    q_tr = _SQRT32 * mandel_norm(s_tr)
    sy_n, _ = j2_yield_stress(eps_p_n, **hard)
    plastic = q_tr - sy_n > 0.0

    stress = sigma_tr.copy()
    eps_p = eps_p_n.copy()
    tangent = np.broadcast_to(C_el, (sigma_n.shape[0], 4, 4)).copy()
    dgamma = np.zeros_like(eps_p_n)
    idx = np.flatnonzero(plastic)
    if idx.size == 0:
        return ReturnMapResult(stress, eps_p, tangent, plastic, dgamma)

    # --- plastic subset only ---------------------------------------------------------
    q = q_tr[idx]
    e_n = eps_p_n[idx]
    phi = q - sy_n[idx]
    b = viscosity / dt if viscosity > 0.0 else 0.0  # eta_v / dt
    inv_m = 1.0 / rate_exponent

    def rate_factor(dg):
        """g = (1 + b dgamma)^(1/m) and dg/d(dgamma)."""
        if b == 0.0:
            return np.ones_like(dg), np.zeros_like(dg)
        base = 1.0 + b * dg
        g = base**inv_m
        return g, b * inv_m * g / base

    _, dsy_n = j2_yield_stress(e_n, **hard)
    x0 = phi / (3.0 * G + dsy_n + sy_n[idx] * b * inv_m)  # first Newton step from 0
    if saturation_stress is None and b == 0.0:
        dg = x0  # closed form, linear hardening: phi / (3G + H)
    elif b == 0.0:
        def residual(x, sel):  # r = q_tr - 3G x - sigma_y(e_n + x), [Pa]
            sy, dsy = j2_yield_stress(e_n[sel] + x, **hard)
            return q[sel] - 3.0 * G * x - sy, -3.0 * G - dsy

        dg = solve_decreasing(residual, x0, np.zeros_like(q), q / (3.0 * G), sy_n[idx],
                              what="J2 equivalent plastic strain increment")
    else:
        def residual(x, sel):
            # Peric law in log form, rho = ln(q_tr - 3G x) - ln(sigma_y) - ln(1 + b x)/m:
            # dimensionless, and free of the huge powers (1 + b x)^(1/m) for m << 1.
            sy, dsy = j2_yield_stress(e_n[sel] + x, **hard)
            q_new = q[sel] - 3.0 * G * x
            with np.errstate(divide="ignore", invalid="ignore"):
                rho = np.where(q_new > 0.0, np.log(q_new), -np.inf) - np.log(sy) \
                    - inv_m * np.log1p(b * x)
                drho = -3.0 * G / q_new - dsy / sy - b * inv_m / (1.0 + b * x)
            return rho, drho

        dg = solve_decreasing(residual, x0, np.zeros_like(q), q / (3.0 * G), np.ones_like(q),
                              what="J2 viscoplastic equivalent plastic strain increment")

    sy, dsy = j2_yield_stress(e_n + dg, **hard)
    g, dg_dx = rate_factor(dg)
    h_eff = dsy * g + sy * dg_dx
    beta = 3.0 * G * dg / q
    s = s_tr[idx]
    stress[idx] = sigma_tr[idx] - beta[:, None] * s
    eps_p[idx] = e_n + dg
    dgamma[idx] = dg
    n_hat = s / mandel_norm(s)[:, None]
    tangent[idx] = (
        C_el
        - (2.0 * G * beta)[:, None, None] * I_DEV
        + (6.0 * G**2 * (dg / q - 1.0 / (3.0 * G + h_eff)))[:, None, None] * outer(n_hat, n_hat)
    )
    return ReturnMapResult(stress, eps_p, tangent, plastic, dgamma)
