"""Drucker-Prager plasticity: smooth-cone and apex return, linear cohesion hardening,
optional viscoplasticity, consistent tangent. Pure numpy, vectorised over points.

Same calling convention as ``j2``: stress-driven hypoelastic small-increment update with the
step-start stress sigma_n already rotated objectively, Mandel 4-vectors
[xx, yy, zz, sqrt(2) xy], TENSION POSITIVE.

Sign convention. p = tr(sigma)/3 is the mean stress, positive in tension (de Souza Neto,
Peric & Owen 2008, section 8.3; ``mandel.pressure``). Compression (p < 0) strengthens:

    Phi(sigma, eps_p) = sqrt(J2(s)) + eta p - xi c(eps_p),    c(eps_p) = c_0 + H eps_p,
    plastic potential  sqrt(J2(s)) + eta_bar p   (eta_bar = eta: associative).

Constants: plane-strain match to Mohr-Coulomb (docs/method.md, section 3.3),

    eta = 3 tan(phi) / sqrt(9 + 12 tan^2 phi),   xi = 3 / sqrt(9 + 12 tan^2 phi),

and eta_bar from the dilatancy angle psi with the same formula (phi = 0 gives the
cohesion-matched von Mises/Tresca limit sqrt(J2) = c).

Algorithm (Box 8.5). Trial sigma_tr = sigma_n + C_el deps, p_tr, s_tr, sqrt(J2_tr);
elastic if Phi_tr <= 0. Otherwise:

* Cone: s = (1 - G dgamma / sqrt(J2_tr)) s_tr, p = p_tr - K eta_bar dgamma,
  eps_p = eps_p_n + xi dgamma, with dgamma = Phi_tr / (G + K eta eta_bar + xi^2 H).
  Valid while sqrt(J2_tr) - G dgamma >= 0.
* Apex (otherwise): s = 0 and p = p_apex = (xi/eta) c(eps_p), the vertex of the cone.
  With eta_bar > 0 this is de Souza Neto's apex return: volumetric plastic strain
  dev = (p_tr - beta c_n)/(K + alpha beta H), beta = xi/eta, alpha = xi/eta_bar,
  eps_p = eps_p_n + alpha dev (dgamma = dev/eta_bar), tangent K alpha beta H/(K + alpha
  beta H) 1 x 1 (zero for H = 0: a state at the apex has no stiffness).

Tension. The apex is the largest mean stress the material can carry, p_apex = xi c / eta
(for c > 0 some tension is possible). With zero cohesion (and no hardening) p_apex = 0:
a cohesionless granular material cannot carry tension. Any trial state beyond the apex,
e.g. a particle pulled away from its neighbours, returns to the apex, i.e. to exactly zero
stress (s = 0, p = 0 is assigned as xi c/eta = 0, with no round-off) and a zero tangent.
The global solver must get its stiffness for such points from elsewhere (mass matrix,
contact). This is what the momentum residual sees at a free surface that opens up.

``tension_cutoff``. A non-dilatant potential (psi = 0, the default) has no volumetric
plastic flow, so de Souza Neto's apex return does not exist for it: nothing can take a
trial state beyond the apex back to the cone. With ``tension_cutoff=True`` (default) such
points are treated as opening (a tension cut-off at p_apex): the deviatoric plastic
multiplier dgamma = sqrt(J2_tr)/G removes the whole trial deviator (this is the cone formula
with s -> 0, so the map is continuous across the cone/apex boundary), eps_p grows by
xi dgamma, and the opening volumetric strain does not harden the cohesion. The stress is
p_apex(eps_p) 1; the tangent is sqrt(2) beta xi H 1 x N_tr (zero for H = 0). With eta_bar > 0
the flag changes nothing (the textbook apex return applies). ``tension_cutoff=False`` is the
strict textbook model and is refused for psi = 0 (unless phi = 0: then there is no apex). A
tensile strength below p_apex (Plaxis-style cut-off at p = 0 for cohesive soil) is not
modelled.

Viscoplasticity (viscosity eta_v > 0, a time [s]). The Peric form used for J2 (de Souza Neto
section 11.3) with the Drucker-Prager strength written as a friction law, sqrt(J2) <=
S = xi c - eta p:

    eta_v dgamma/dt = (sqrt(J2) / S)^m - 1    for sqrt(J2) > S > 0,

so backward Euler gives sqrt(J2_{n+1}) = S_{n+1} (1 + eta_v dgamma/dt)^(1/m) (solved by
safeguarded Newton on its log form, to 1e-12 relative): the mobilised
strength (friction and cohesion alike) grows with the plastic shear rate, like a mu(I)
rheology; dgamma/dt = sqrt(2 de^p:de^p)/dt is the plastic engineering shear-strain rate
(e^p = dev eps^p). For eta = 0 it has the form of the J2 Peric law with sigma_y = sqrt(3) xi c
(dgamma is sqrt(3) times the J2 equivalent plastic strain increment, so the two eta_v differ
by that factor). Unlike normalising the
overstress Phi by the cohesion, it stays meaningful for c = 0. The cone/apex split is the
rate-independent one (proved for H >= 0: the viscous multiplier is smaller and its
residual is monotone on [max(0, -S_0/S'), dgamma_rate_independent]). At the apex the strength
S is zero, so the viscous overstress is zero too: the apex (tension) return is
rate-independent, and viscosity gives no tensile strength to cohesionless material.

Multiplier derivative (``ReturnMapResult.dgamma_tangent``, d dgamma / d deps): on the cone
(sqrt(2) G N + K eta g 1) / A (A below), at the apex K / (eta_bar (K + alpha beta H)) 1,
at the tension cut-off sqrt(2) N. The mixed formulation returns a dilatant material at
its trial pressure (``dilatancy_angle=0`` here) and puts the plastic volume change
eta_bar dgamma, linearised with it, into its volumetric constraint (docs/method.md,
section 3.1).

Cone tangent (Box 8.6 generalised to the viscous residual; not symmetric if eta != eta_bar):

    C = 2G (1 - G dgamma/sqrt(J2_tr)) I_dev + 2G^2 dgamma/sqrt(J2_tr) N x N + K 1 x 1
        - (1/A) (sqrt(2) G N + K eta_bar 1) x (sqrt(2) G N + K eta g 1),
    A = G + (xi^2 H + K eta eta_bar) g + S g',  N = s_tr/|s_tr|, g = (1 + eta_v dgamma/dt)^(1/m).
"""

import numpy as np
import numpy.typing as npt

from pfem_dolfinx.forms.mandel import (
    I_DEV,
    ONE,
    SQRT2,
    ReturnMapResult,
    as_points,
    check_viscosity,
    bulk_shear_moduli,
    deviatoric,
    elastic_tangent,
    mandel_norm,
    outer,
    pressure,
    solve_decreasing,
    sqrt_j2,
)

__all__ = ["drucker_prager_constants", "drucker_prager_return_mapping", "drucker_prager_yield"]

_ONE_ONE = np.outer(ONE, ONE)


def _plane_strain_match(angle_deg: float) -> tuple[float, float]:
    t = np.tan(np.radians(angle_deg))
    root = np.sqrt(9.0 + 12.0 * t * t)
    return 3.0 * t / root, 3.0 / root


def drucker_prager_constants(
    friction_angle: float, dilatancy_angle: float = 0.0
) -> tuple[float, float, float]:
    """(eta, xi, eta_bar) of the plane-strain Mohr-Coulomb match; angles in degrees."""
    for name, a in (("friction_angle", friction_angle), ("dilatancy_angle", dilatancy_angle)):
        if not 0.0 <= a < 90.0:
            raise ValueError(f"{name} must lie in [0, 90) degrees, got {a}")
    eta, xi = _plane_strain_match(friction_angle)
    eta_bar, _ = _plane_strain_match(dilatancy_angle)
    return eta, xi, eta_bar


def drucker_prager_yield(
    stress: npt.ArrayLike,
    eps_p: npt.ArrayLike,
    *,
    cohesion: float,
    friction_angle: float,
    hardening: float = 0.0,
) -> npt.NDArray[np.float64]:
    """Phi = sqrt(J2) + eta p - xi (c_0 + H eps_p) [Pa], p = tr(sigma)/3 tension positive."""
    eta, xi, _ = drucker_prager_constants(friction_angle)
    c = cohesion + hardening * np.asarray(eps_p, dtype=float)
    return sqrt_j2(stress) + eta * pressure(stress) - xi * c


def drucker_prager_return_mapping(
    sigma_n: npt.ArrayLike,
    deps: npt.ArrayLike,
    eps_p_n: npt.ArrayLike,
    *,
    E: float,
    nu: float,
    cohesion: float,
    friction_angle: float,
    dilatancy_angle: float = 0.0,
    hardening: float = 0.0,
    viscosity: float = 0.0,
    rate_exponent: float = 1.0,
    dt: float | None = None,
    tension_cutoff: bool = True,
) -> ReturnMapResult:
    """Drucker-Prager return mapping (cone + apex), see the module docstring.

    Args:
        sigma_n: (n, 4) step-start Cauchy stress, objectively rotated, tension positive [Pa].
        deps: (n, 4) strain increment, Mandel (zz = 0 in plane strain).
        eps_p_n: (n,) step-start equivalent plastic strain (hardening variable).
        E, nu: Young's modulus [Pa], Poisson's ratio.
        cohesion: c_0 [Pa] (>= 0; 0 for granular material: no tension at all).
        friction_angle: phi [degrees], in [0, 90).
        dilatancy_angle: psi [degrees], in [0, 90); psi = phi is associative.
        hardening: linear cohesion hardening H [Pa], c = c_0 + H eps_p (>= 0).
        viscosity: relaxation time eta_v [s] of the Peric-type overstress law; 0 =
            rate-independent.
        rate_exponent: m in eta_v dgamma/dt = (sqrt(J2)/S)^m - 1 (> 0).
        dt: time step [s]; required when viscosity > 0.
        tension_cutoff: allow the apex (opening) return for non-dilatant flow (psi = 0).

    Returns:
        ReturnMapResult; ``apex`` marks points returned to the apex, ``dgamma`` is the
        plastic multiplier (eps_p = eps_p_n + xi dgamma).
    """
    eta, xi, eta_bar = drucker_prager_constants(friction_angle, dilatancy_angle)
    if cohesion < 0.0:
        raise ValueError(f"cohesion must be >= 0, got {cohesion}")
    if hardening < 0.0:
        raise ValueError(f"softening (hardening < 0) is not supported, got {hardening}")
    check_viscosity(viscosity, rate_exponent, dt)
    if not tension_cutoff and eta > 0.0 and eta_bar == 0.0:
        raise ValueError(
            "non-dilatant Drucker-Prager (dilatancy_angle = 0) has no apex return; "
            "use tension_cutoff=True or a positive dilatancy_angle"
        )
    sigma_n, deps, eps_p_n = as_points(sigma_n, deps, eps_p_n)

    K, G = bulk_shear_moduli(E, nu)
    C_el = elastic_tangent(E, nu)
    n = sigma_n.shape[0]

    sigma_tr = sigma_n + deps @ C_el.T
    p_tr = pressure(sigma_tr)
    s_tr = deviatoric(sigma_tr)
    norm_s = mandel_norm(s_tr)
    j_tr = norm_s / SQRT2
    c_n = cohesion + hardening * eps_p_n
    plastic = j_tr + eta * p_tr - xi * c_n > 0.0

    stress = sigma_tr.copy()
    eps_p = eps_p_n.copy()
    tangent = np.broadcast_to(C_el, (n, 4, 4)).copy()
    dgamma = np.zeros(n)
    dgamma_tangent = np.zeros((n, 4))
    apex = np.zeros(n, dtype=bool)
    idx = np.flatnonzero(plastic)
    if idx.size == 0:
        return ReturnMapResult(stress, eps_p, tangent, plastic, dgamma, apex, dgamma_tangent)

    # --- plastic subset: cone or apex ------------------------------------------------
    s_prime = xi * xi * hardening + K * eta * eta_bar  # dS/d(dgamma), S = xi c - eta p
    S0 = xi * c_n[idx] - eta * p_tr[idx]
    on_cone = S0 + s_prime * j_tr[idx] / G >= 0.0  # S at the multiplier that zeroes s
    ic, ia = idx[on_cone], idx[~on_cone]
    apex[ia] = True
    b = viscosity / dt if viscosity > 0.0 else 0.0
    inv_m = 1.0 / rate_exponent

    def rate_factor(x):
        if b == 0.0:
            return np.ones_like(x), np.zeros_like(x)
        base = 1.0 + b * x
        g = base**inv_m
        return g, b * inv_m * g / base

    if ic.size:
        j, S0c = j_tr[ic], S0[on_cone]
        phi = j - S0c
        dg = phi / (G + s_prime)  # rate-independent, closed form
        if b > 0.0:
            lo = np.maximum(0.0, -S0c / s_prime) if s_prime > 0.0 else np.zeros_like(j)

            def residual(x, sel):
                # log form of sqrt(J2_tr) - G x = S(x) (1 + b x)^(1/m), dimensionless:
                # rho = ln(sqrt(J2_tr) - G x) - ln S(x) - ln(1 + b x)/m, decreasing,
                # +inf where S <= 0 (left of lo), -inf where the deviator would vanish.
                S = S0c[sel] + s_prime * x
                jn = j[sel] - G * x
                with np.errstate(divide="ignore", invalid="ignore"):
                    rho = np.where(S > 0.0, -np.log(S), np.inf) \
                        + np.where(jn > 0.0, np.log(jn), -np.inf) - inv_m * np.log1p(b * x)
                    rho = np.where(np.isnan(rho), np.inf, rho)  # both limits: go right
                    drho = -G / jn - s_prime / S - b * inv_m / (1.0 + b * x)
                return rho, drho

            x0 = phi / (G + s_prime + np.maximum(S0c, 0.0) * b * inv_m)
            dg = solve_decreasing(residual, x0, lo, dg, np.ones_like(j),
                                  what="Drucker-Prager viscoplastic cone multiplier")
        g, dg_dx = rate_factor(dg)
        S = S0c + s_prime * dg
        factor = 1.0 - G * dg / j
        n_hat = s_tr[ic] / norm_s[ic][:, None]
        stress[ic] = factor[:, None] * s_tr[ic] + (p_tr[ic] - K * eta_bar * dg)[:, None] * ONE
        eps_p[ic] = eps_p_n[ic] + xi * dg
        dgamma[ic] = dg
        A = G + s_prime * g + S * dg_dx
        left = SQRT2 * G * n_hat + K * eta_bar * ONE
        right = SQRT2 * G * n_hat + (K * eta * g)[:, None] * ONE
        Cc = outer(n_hat, n_hat)
        Cc *= (2.0 * G**2 * dg / j)[:, None, None]
        Cc += (2.0 * G * factor)[:, None, None] * I_DEV
        Cc += K * _ONE_ONE
        Cc -= outer(left / A[:, None], right)
        tangent[ic] = Cc
        dgamma_tangent[ic] = right / A[:, None]

    if ia.size:  # only reachable with eta > 0
        beta = xi / eta
        if eta_bar > 0.0:  # de Souza Neto apex return
            alpha = xi / eta_bar
            dev = (p_tr[ia] - beta * c_n[ia]) / (K + alpha * beta * hardening)
            dg = dev / eta_bar
            tangent[ia] = (K * alpha * beta * hardening / (K + alpha * beta * hardening)) * _ONE_ONE
            dgamma_tangent[ia] = (K / (eta_bar * (K + alpha * beta * hardening))) * ONE
        else:  # tension cut-off for non-dilatant flow
            dg = j_tr[ia] / G
            with np.errstate(invalid="ignore", divide="ignore"):
                n_hat = np.where(norm_s[ia][:, None] > 0.0, s_tr[ia] / norm_s[ia][:, None], 0.0)
            tangent[ia] = SQRT2 * beta * xi * hardening * outer(np.broadcast_to(ONE, n_hat.shape), n_hat)
            dgamma_tangent[ia] = SQRT2 * n_hat
        eps_p[ia] = eps_p_n[ia] + xi * dg
        dgamma[ia] = dg
        # Apex condition p = beta c(eps_p) evaluated directly: exactly 0 for c = 0.
        stress[ia] = (beta * (cohesion + hardening * eps_p[ia]))[:, None] * ONE
    return ReturnMapResult(stress, eps_p, tangent, plastic, dgamma, apex, dgamma_tangent)
