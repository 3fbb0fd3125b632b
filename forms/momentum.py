"""Momentum balance of one updated-Lagrangian step with Newmark time integration.

Unknown: the displacement increment du (m) on the step-start mesh Omega_n, and in the
mixed formulation also theta, the volumetric strain increment (a P1 field). Newmark
(beta, gamma) gives the end-of-step acceleration and velocity from du:

    a_{n+1} = (du - dt v_n - dt^2 (1/2 - beta) a_n) / (beta dt^2)              (m/s^2)
    v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1})                        (m/s)

Weak form on Omega_n (plane strain, per unit thickness, N/m), for all test functions w:

    R(du; w) = inertia * int_{Omega_n} rho a_{n+1} . w
             + int_{Omega_n} sigma_{n+1} : (grad_n(w) f^{-1}) det(f)            (= int_{Omega_{n+1}} sigma : grad w)
             - int_{Omega_n} rho g . w
             - sum_k int_{Gamma_k} t_k . w |cof(f) N| ds_n                       (traction per current length)
             + sum_k int_{Gamma_k} p_k cof(f) N . w ds_n                          (follower pressure)
    R_theta(theta; q) = int (theta - tr deps) q                                  (mixed only)

with cof(f) = det(f) f^{-T} (Nanson), N the outward normal of Omega_n. The stress is
sigma_{n+1} = e sigma_tr(du) + (1 - e) sigma_q: e = 1 on elastic cells (UFL expression,
exact Jacobian by differentiation); e = 0 on plastic cells, where sigma_q is the return
map of sigma_tr computed at the quadrature points, and its linearisation is
d sigma = P_q d sigma_tr with P_q = D_alg C_el^{-1} (consistent tangent). Mass density
rho is held per material (mass conserved up to the volumetric strain of the step).
"""
from dataclasses import dataclass

import ufl

from . import elastic, kinematics


@dataclass
class NewmarkCoefficients:
    """UFL coefficients and constants of one step (all defined on the same mesh)."""

    du: object          # displacement increment (P1 vector), the unknown (or its part)
    v_n: object         # step-start velocity (P1 vector)
    a_n: object         # step-start acceleration (P1 vector)
    sigma_n: object     # step-start stress, Mandel 4-vector (quadrature Function)
    lmbda: object       # Lame lambda (Pa), cell-wise
    mu: object          # shear modulus (Pa), cell-wise
    rho: object         # mass density (kg/m^3), cell-wise
    dt: object          # time step (s), Constant
    beta: object        # Newmark beta, Constant
    gamma: object       # Newmark gamma, Constant
    inertia: object     # 1.0 dynamic, 0.0 quasi-static, Constant
    gravity: object     # body acceleration (m/s^2), vector Constant
    theta: object = None          # volumetric strain increment (P1), mixed formulation only
    mixed: object = 1.0           # cell-wise 1: use theta in the stress, 0: pure displacement
    elastic: object = 1.0         # cell-wise 1: sigma = sigma_tr, 0: sigma = sigma_q
    sigma_q: object = None        # returned stress at quadrature points (plastic cells)
    tangent_q: object = None      # P_q = d sigma / d sigma_tr (4 x 4 quadrature)


def newmark_rates(du, v_n, a_n, dt, beta, gamma):
    """(a_{n+1} (m/s^2), v_{n+1} (m/s)) from the increment du (m): the Newmark
    displacement update solved for a, then the velocity update. The one implementation
    of both, for UFL expressions (the residual) and numpy arrays (the end of a step)."""
    a_new = (du - dt * v_n - dt**2 * (0.5 - beta) * a_n) / (beta * dt**2)
    return a_new, v_n + dt * ((1.0 - gamma) * a_n + gamma * a_new)


def newmark_acceleration(c: NewmarkCoefficients):
    """a_{n+1} from the increment (UFL)."""
    return newmark_rates(c.du, c.v_n, c.a_n, c.dt, c.beta, c.gamma)[0]


def newmark_velocity(c: NewmarkCoefficients):
    """v_{n+1} from the increment (UFL)."""
    return newmark_rates(c.du, c.v_n, c.a_n, c.dt, c.beta, c.gamma)[1]


def trial_stress(c: NewmarkCoefficients):
    """sigma_tr(du[, theta]), Mandel 4-vector (Pa)."""
    deps = elastic.modified_strain_increment(c.du, c.theta, c.mixed)
    return elastic.trial_stress(c.du, c.sigma_n, c.lmbda, c.mu, deps)


def end_of_step_stress(c: NewmarkCoefficients):
    """sigma_{n+1}: the trial stress on elastic cells, sigma_q on plastic ones."""
    if c.sigma_q is None:
        return trial_stress(c)
    return c.elastic * trial_stress(c) + (1.0 - c.elastic) * c.sigma_q


def internal_virtual_work(stress_mandel, du, w, dx):
    """int_{Omega_{n+1}} sigma : grad_{n+1} w, pulled back to Omega_n."""
    f = kinematics.incremental_deformation_gradient(du)
    sigma = elastic.tensor_from_mandel(stress_mandel)
    return ufl.inner(sigma, ufl.grad(w) * ufl.inv(f)) * ufl.det(f) * dx


def residual(c: NewmarkCoefficients, w, dx_stress, dx_mass, loads=(), q=None, dynamic=True):
    """Newmark residual R(du; w) (+ R_theta(theta; q) if mixed) (N/m).

    dx_stress: measure whose rule matches the stress quadrature space; dx_mass: a rule
    exact for the consistent mass (degree 2 for P1). loads: iterable of
    (kind, value, ds) with kind "traction" (value a vector Constant, N/m^2) or
    "pressure" (value a scalar Constant, Pa), ds the measure restricted to its segments.
    dynamic=False leaves the inertia term out (quasi-static).
    """
    R = internal_virtual_work(end_of_step_stress(c), c.du, w, dx_stress)
    if dynamic:     # a quasi-static run compiles no inertia term at all
        R += c.inertia * c.rho * ufl.dot(newmark_acceleration(c), w) * dx_mass
    R -= c.rho * ufl.dot(c.gravity, w) * dx_mass
    f = kinematics.incremental_deformation_gradient(c.du)
    cofactor = ufl.det(f) * ufl.inv(f).T
    N = ufl.FacetNormal(dx_mass.ufl_domain())
    for kind, value, ds in loads:
        if kind == "traction":
            R -= ufl.dot(value, w) * ufl.sqrt(ufl.dot(cofactor * N, cofactor * N)) * ds
        elif kind == "pressure":
            R += value * ufl.dot(cofactor * N, w) * ds
        else:
            raise ValueError(f"unknown load kind {kind!r}: use 'traction' or 'pressure'")
    if c.theta is not None:
        _, trace = elastic.strain_increment(c.du)
        R += c.theta * q * dx_mass - trace * q * dx_stress
    return R


def jacobian(R, c: NewmarkCoefficients, unknown, w, dx_stress):
    """dR/d(unknown): UFL differentiation with sigma_q held fixed, plus the plastic
    cells' consistent linearisation (1 - e) P_q d sigma_tr of the returned stress."""
    trial = ufl.TrialFunction(unknown.function_space)
    J = ufl.derivative(R, unknown, trial)
    if c.sigma_q is not None:
        dsigma = ufl.dot(c.tangent_q, ufl.derivative(trial_stress(c), unknown, trial))
        J += internal_virtual_work((1.0 - c.elastic) * dsigma, c.du, w, dx_stress)
    return J


def kinetic_energy(rho, v, dx_mass):
    """T = int rho v.v / 2 (J/m)."""
    return 0.5 * rho * ufl.dot(v, v) * dx_mass


def gravity_work_increment(rho, gravity, du, dx_mass):
    """Work of the (constant) body force over the increment, int rho g.du (J/m)."""
    return rho * ufl.dot(gravity, du) * dx_mass
