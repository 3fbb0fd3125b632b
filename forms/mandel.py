"""Mandel-notation helpers shared by the return mappings (plane strain, pure numpy).

A symmetric tensor with the plane-strain structure (no xz, yz components) is stored as the
Mandel 4-vector

    v = [v_xx, v_yy, v_zz, sqrt(2) v_xy].

The sqrt(2) makes the Euclidean dot product of two 4-vectors equal the tensor double
contraction, a . b = A : B, and |v| = |A| (Frobenius). So "deviator norm", "von Mises",
work rates and the fourth-order tangents (4, 4) need no Voigt factors: dsigma = C @ deps,
with the strain given the same way, [eps_xx, eps_yy, eps_zz, sqrt(2) eps_xy] (tensor shear,
not engineering gamma_xy = 2 eps_xy). In plane strain deps_zz = 0, but the functions here
do not assume it; sigma_zz is a full component of the stress.

Sign convention (used by every law in ``pfem_dolfinx.forms``): tension positive, and

    p = pressure(sigma) = tr(sigma) / 3        (mean stress; p > 0 in TENSION)

as in de Souza Neto, Peric & Owen (2008) and docs/method.md, section 3
(p_tr = K tr eps_tr). The physical, compression-positive pressure is -p.

Arrays: n points, stress/strain (n, 4), tangents (n, 4, 4), scalars (n,). Every function
also accepts a single (4,) vector where that is meaningful.
"""

from dataclasses import dataclass
from typing import Callable

import numpy as np
import numpy.typing as npt

__all__ = [
    "I4",
    "I_DEV",
    "I_VOL",
    "ONE",
    "SQRT2",
    "ReturnMapResult",
    "bulk_shear_moduli",
    "deviatoric",
    "elastic_tangent",
    "from_mandel",
    "mandel_norm",
    "outer",
    "pressure",
    "solve_decreasing",
    "sqrt_j2",
    "to_mandel",
    "trace",
    "von_mises",
]

SQRT2 = np.sqrt(2.0)
ONE = np.array([1.0, 1.0, 1.0, 0.0])  # second-order identity (Mandel)
I4 = np.eye(4)  # fourth-order symmetric identity restricted to the 4 components
I_VOL = np.outer(ONE, ONE) / 3.0  # volumetric projector: I_VOL @ v = (tr v / 3) 1
I_DEV = I4 - I_VOL  # deviatoric projector: I_DEV @ v = dev v

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ReturnMapResult:
    """Output of a return mapping over n points.

    Attributes:
        stress: (n, 4) updated Cauchy stress, Mandel, tension positive [Pa].
        eps_p: (n,) updated equivalent plastic strain (the hardening variable) [-].
        tangent: (n, 4, 4) consistent (algorithmic) tangent d stress / d deps, Mandel [Pa];
            the elastic tangent at elastic points. Not symmetric for non-associative
            Drucker-Prager.
        plastic: (n,) bool, True where the trial state violated the yield condition.
        dgamma: (n,) plastic multiplier increment (0 at elastic points). J2: the
            equivalent plastic strain increment. Drucker-Prager: eps_p increment / xi.
        apex: (n,) bool, Drucker-Prager points returned to the apex; None for J2.
        dgamma_tangent: (n, 4) d dgamma / d deps, Mandel [-] (0 at elastic points);
            Drucker-Prager only (None for J2). The mixed formulation's volumetric
            constraint reads the plastic volume change eta_bar dgamma and this
            derivative (docs/method.md, section 3.3).
    """

    stress: FloatArray
    eps_p: FloatArray
    tangent: FloatArray
    plastic: npt.NDArray[np.bool_]
    dgamma: FloatArray
    apex: npt.NDArray[np.bool_] | None = None
    dgamma_tangent: FloatArray | None = None


def bulk_shear_moduli(E: float, nu: float) -> tuple[float, float]:
    """(K, G) from Young's modulus E [Pa] and Poisson's ratio nu (-1 < nu < 1/2)."""
    if not E > 0.0:
        raise ValueError(f"Young's modulus must be positive, got E={E}")
    if not -1.0 < nu < 0.5:
        raise ValueError(f"Poisson's ratio must lie in (-1, 0.5), got nu={nu}")
    return E / (3.0 * (1.0 - 2.0 * nu)), E / (2.0 * (1.0 + nu))


def elastic_tangent(E: float, nu: float) -> FloatArray:
    """Isotropic elastic tangent C = 3K I_vol + 2G I_dev (4, 4), Mandel, so sigma = C @ eps.

    For the plane-strain 4-vector this is exactly the 3-D Hooke law restricted to the
    components xx, yy, zz, xy; the zz column multiplies deps_zz (= 0 in plane strain) and
    the zz row gives sigma_zz = lambda (eps_xx + eps_yy).
    """
    K, G = bulk_shear_moduli(E, nu)
    return 3.0 * K * I_VOL + 2.0 * G * I_DEV


def trace(v: npt.ArrayLike) -> FloatArray:
    """tr v = v_xx + v_yy + v_zz, shape (...)."""
    v = np.asarray(v, dtype=float)
    return v[..., 0] + v[..., 1] + v[..., 2]


def pressure(stress: npt.ArrayLike) -> FloatArray:
    """Mean stress p = tr(sigma)/3, TENSION POSITIVE (de Souza Neto's p), shape (...).

    This is the p of the Drucker-Prager yield function sqrt(J2) + eta p - xi c. The
    compression-positive (hydrostatic, fluid-like) pressure is -pressure(stress).
    """
    return trace(stress) / 3.0


def deviatoric(v: npt.ArrayLike) -> FloatArray:
    """dev v = v - (tr v / 3) 1, same shape as v."""
    v = np.asarray(v, dtype=float)
    return v - (trace(v) / 3.0)[..., None] * ONE


def mandel_norm(v: npt.ArrayLike) -> FloatArray:
    """Frobenius norm of the tensor, |V| = sqrt(V:V) = Euclidean norm of the 4-vector."""
    return np.linalg.norm(np.asarray(v, dtype=float), axis=-1)


def sqrt_j2(stress: npt.ArrayLike) -> FloatArray:
    """sqrt(J2) = sqrt(s:s / 2) = |dev sigma| / sqrt(2) [Pa]."""
    return mandel_norm(deviatoric(stress)) / SQRT2


def von_mises(stress: npt.ArrayLike) -> FloatArray:
    """Von Mises equivalent stress q = sqrt(3/2 s:s) = sqrt(3 J2) [Pa]."""
    return np.sqrt(1.5) * mandel_norm(deviatoric(stress))


def outer(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """Point-wise outer product (n, 4), (n, 4) -> (n, 4, 4): out[k] = a[k] b[k]^T."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a[:, :, None] * b[:, None, :]


def to_mandel(tensor: npt.ArrayLike) -> FloatArray:
    """(..., 3, 3) symmetric tensors, or (..., 2, 2) in-plane ones (zz = 0), to (..., 4)."""
    t = np.asarray(tensor, dtype=float)
    zz = t[..., 2, 2] if t.shape[-1] == 3 else np.zeros(t.shape[:-2])
    return np.stack(
        [t[..., 0, 0], t[..., 1, 1], zz, 0.5 * SQRT2 * (t[..., 0, 1] + t[..., 1, 0])], axis=-1
    )


def from_mandel(v: npt.ArrayLike) -> FloatArray:
    """(..., 4) Mandel vectors to (..., 3, 3) symmetric tensors (xz = yz = 0)."""
    v = np.asarray(v, dtype=float)
    t = np.zeros(v.shape[:-1] + (3, 3))
    t[..., 0, 0], t[..., 1, 1], t[..., 2, 2] = v[..., 0], v[..., 1], v[..., 2]
    t[..., 0, 1] = t[..., 1, 0] = v[..., 3] / SQRT2
    return t


def solve_decreasing(
    residual: Callable[[FloatArray, npt.NDArray[np.intp]], tuple[FloatArray, FloatArray]],
    x0: npt.ArrayLike,
    lo: npt.ArrayLike,
    hi: npt.ArrayLike,
    scale: npt.ArrayLike,
    *,
    rtol: float = 1e-12,
    maxiter: int = 100,
    what: str = "plastic multiplier",
) -> FloatArray:
    """Vectorised safeguarded Newton for m independent scalar equations r_k(x_k) = 0.

    Each residual is assumed decreasing, with r_k(lo_k) >= 0 >= r_k(hi_k) (the return
    mappings guarantee this bracket). As in Numerical Recipes' ``rtsafe``, a Newton step
    is replaced by bisection of the current bracket when it would leave the bracket, meets
    a non-negative slope, or is not at least half the step before last. So the iteration
    never diverges and converges at least linearly, quadratically near the root.

    ``residual(x, sel)`` returns (r, dr/dx) for the still-active equations ``sel`` (an
    index array into 0..m-1) evaluated at ``x`` (shape of sel). A point is converged when
    |r| <= rtol * scale, or when its Newton step or its bracket is at round-off level
    (the best a float can do, e.g. for extreme rate sensitivity); the Newton step
    computed from that last evaluation is still applied (when inside the bracket), so the
    returned root is accurate to round-off, which keeps finite-difference checks of the
    tangent clean.

    Raises:
        RuntimeError: if some equations have not converged after maxiter iterations.
    """
    x = np.array(x0, dtype=float)
    lo = np.array(lo, dtype=float)
    hi = np.array(hi, dtype=float)
    scale = np.asarray(scale, dtype=float)
    x = np.clip(x, lo, hi)
    dx_old = np.abs(hi - lo)  # step before last (rtsafe's dxold)
    dx = dx_old.copy()  # last step
    active = np.arange(x.size)
    tiny = 4.0 * np.finfo(float).eps
    for _ in range(maxiter):
        if active.size == 0:
            return x
        xa = x[active]
        r, dr = residual(xa, active)
        right = r > 0.0  # decreasing residual: the root lies to the right of xa
        lo[active[right]] = xa[right]
        hi[active[~right]] = xa[~right]
        lo_a, hi_a = lo[active], hi[active]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            step = r / dr
            xn = xa - step
            bad = (
                ~np.isfinite(xn) | (dr >= 0.0) | (xn < lo_a) | (xn > hi_a)
                | (np.abs(step) > 0.5 * dx_old[active])
            )
        xn = np.where(bad, 0.5 * (lo_a + hi_a), xn)
        converged = (
            (np.abs(r) <= rtol * scale[active])
            | (~bad & (np.abs(xn - xa) <= tiny * np.abs(xa)))  # step at round-off level
            | (hi_a - lo_a <= tiny * np.abs(xa))  # bracket collapsed to round-off
        )
        x[active] = np.where(converged & bad, xa, xn)
        dx_old[active] = dx[active]
        dx[active] = np.abs(xn - xa)
        active = active[~converged]
    if active.size == 0:
        return x
    r, _ = residual(x[active], active)
    raise RuntimeError(
        f"return mapping: Newton for the {what} did not converge at {active.size} of "
        f"{x.size} plastic points after {maxiter} iterations "
        f"(max |r|/scale = {np.max(np.abs(r) / scale[active]):.3e}, rtol = {rtol:g})"
    )


def as_points(sigma_n, deps, eps_p_n):
    """Validated float arrays (n, 4), (n, 4), (n,) of a return mapping's inputs."""
    sigma_n = np.asarray(sigma_n, dtype=float)
    deps = np.asarray(deps, dtype=float)
    eps_p_n = np.asarray(eps_p_n, dtype=float)
    if sigma_n.ndim != 2 or sigma_n.shape[1] != 4 or deps.shape != sigma_n.shape:
        raise ValueError(
            f"sigma_n and deps must both be (n, 4) Mandel arrays, got {sigma_n.shape}, {deps.shape}"
        )
    if eps_p_n.shape != (sigma_n.shape[0],):
        raise ValueError(f"eps_p_n must be ({sigma_n.shape[0]},), got {eps_p_n.shape}")
    return sigma_n, deps, eps_p_n


def check_viscosity(viscosity, rate_exponent, dt):
    """Raise a clear ValueError for an unusable viscoplastic regularisation."""
    if viscosity < 0.0:
        raise ValueError(f"viscosity must be >= 0, got {viscosity}")
    if viscosity > 0.0:
        if dt is None or not dt > 0.0:
            raise ValueError("viscoplastic update (viscosity > 0) needs a time step dt > 0")
        if not rate_exponent > 0.0:
            raise ValueError(f"rate_exponent must be positive, got {rate_exponent}")
