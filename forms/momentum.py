"""Momentum balance of one updated-Lagrangian step, generalized-alpha in time.

Unknown: the displacement increment du (m) on the step-start mesh Omega_n, and in the
mixed formulation also theta, the volumetric strain increment (a P1 field). Newmark
(beta, gamma) gives the end-of-step acceleration and velocity from du:

    a_{n+1} = (du - dt v_n - dt^2 (1/2 - beta) a_n) / (beta dt^2)              (m/s^2)
    v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1})                        (m/s)

End-of-step weak form on Omega_n (plane strain, per unit thickness, N/m), for all test
functions w:

    R_{n+1}(du; w) = inertia * int_{Omega_n} rho a_{n+1} . w + F_{n+1}(du; w) - int_{Omega_n} rho g . w
    F_{n+1}(du; w) = int_{Omega_n} sigma_{n+1} : (grad_n(w) f^{-1}) det(f)     (= int_{Omega_{n+1}} sigma : grad w)
                   - sum_k int_{Gamma_k} t_k(t_{n+1}) . w |cof(f) N| ds_n       (traction per current length)
                   + sum_k int_{Gamma_k} p_k(t_{n+1}) cof(f) N . w ds_n          (follower pressure)
    R_theta(theta; q) = int (theta + eta_bar dgamma - tr deps) q                 (mixed only)

with cof(f) = det(f) f^{-T} (Nanson), N the outward normal of Omega_n. Axisymmetric forms
(NewmarkCoefficients.radius = x[0], the radius r of Omega_n) integrate over the whole body
of revolution, dV = 2 pi r dA: the internal work becomes
2 pi det(f) ((r + du_r) sigma : (grad_n(w) f^{-1}) + sigma_zz w_r) (the hoop term
sigma_zz w_r / r_{n+1} times 2 pi r_{n+1}, so no 1/r), every mass-rule term (inertia,
gravity, theta) carries 2 pi r and every load 2 pi r_{n+1}; the units become N, J, m^3. Newmark's method
(alpha_m = alpha_f = 0) solves R_{n+1} = 0. Generalized-alpha (clock.GeneralizedAlpha;
Chung and Hulbert 1993) solves the balance at the intermediate times, with the forces
averaged rather than evaluated at an intermediate configuration (a path-dependent
stress cannot be returned there):

    R_alpha(du; w) = inertia * int_{Omega_n} rho ((1 - alpha_m) a_{n+1} + alpha_m a_n) . w
                   + (1 - alpha_f) F_{n+1}(du; w) + alpha_f F_n(w) - int_{Omega_n} rho g . w
    F_n(w) = int_{Omega_n} sigma_n : grad_n w - sum_k int_{Gamma_k} t_k(t_n) . w ds_n
           + sum_k int_{Gamma_k} p_k(t_n) N . w ds_n                             (step start)

(gravity is constant: its two weights sum to 1). The contact forces (added by hand,
contact/assembly.py) enter both R_{n+1} and R_alpha at t_{n+1}, unscaled: the contact
constraint is enforced at the end of the step, the contact force acting as the
constraint's reaction over the step (at rest the two balances agree, so a body resting
or sticking on another feels the full weight it carries). The alpha_m, alpha_f weights
are fem.Constants. R_{n+1} at the converged du gives the end-of-step support forces.

The stress is sigma_{n+1} = e sigma_tr(du) + (1 - e) sigma_q: e = 1 on elastic cells
(UFL expression, exact Jacobian by differentiation); e = 0 on plastic cells, where
sigma_q is the return map of sigma_tr computed at the quadrature points, and its
linearisation is d sigma = P_q d sigma_tr with P_q = D_alg C_el^{-1} (consistent
tangent). Mass density rho is held per material (mass conserved up to the volumetric
strain of the step).

theta is the elastic volumetric strain increment (the pressure is p_n + K theta). Where
the flow changes volume (dilatant Drucker-Prager in the mixed formulation) the cell
returns at that pressure and its plastic volume change eta_bar dgamma, a quadrature
field (`volume_q`, 0 elsewhere: J2, psi = 0, and eta_bar dgamma = 0 on elastic cells),
enters R_theta; its linearisation is d(eta_bar dgamma) = g_q . d sigma_tr with
g_q = eta_bar d dgamma / d sigma_tr (`volume_tangent_q`, 1/Pa). Without such cells the
forms have no volume_q term at all.
"""
import math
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
    alpha_m: object = None        # generalized-alpha inertia weight, Constant (None: 0)
    alpha_f: object = None        # generalized-alpha force weight, Constant (None: 0)
    theta: object = None          # volumetric strain increment (P1), mixed formulation only
    mixed: object = 1.0           # cell-wise 1: use theta in the stress, 0: pure displacement
    elastic: object = 1.0         # cell-wise 1: sigma = sigma_tr, 0: sigma = sigma_q
    sigma_q: object = None        # returned stress at quadrature points (plastic cells)
    tangent_q: object = None      # P_q = d sigma / d sigma_tr (4 x 4 quadrature)
    volume_q: object = None       # plastic volume change eta_bar dgamma (scalar quadrature)
    volume_tangent_q: object = None   # d(eta_bar dgamma) / d sigma_tr (1/Pa, 4-vector quadrature)
    radius: object = None         # axisymmetric: r = x[0] on Omega_n (m); None: plane strain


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
    deps = elastic.modified_strain_increment(c.du, c.theta, c.mixed, c.radius)
    return elastic.trial_stress(c.du, c.sigma_n, c.lmbda, c.mu, deps)


def end_of_step_stress(c: NewmarkCoefficients):
    """sigma_{n+1}: the trial stress on elastic cells, sigma_q on plastic ones."""
    if c.sigma_q is None:
        return trial_stress(c)
    return c.elastic * trial_stress(c) + (1.0 - c.elastic) * c.sigma_q


def volume_weight(radius):
    """dV / dA on Omega_n: 1 (plane strain, per unit thickness) or 2 pi r (axisymmetric,
    the whole body of revolution)."""
    return 1.0 if radius is None else 2.0 * math.pi * radius


def internal_virtual_work(stress_mandel, du, w, dx, radius=None):
    """int_{Omega_{n+1}} sigma : grad_{n+1} w dV, pulled back to Omega_n. Axisymmetric
    (radius given): dV_{n+1} = 2 pi r_{n+1} det(f) dA_n and the hoop term
    sigma_zz w_r / r_{n+1}, so that the integrand
    2 pi det(f) ((r + du_r) sigma : (grad_n(w) f^{-1}) + sigma_zz w_r) has no 1/r."""
    f = kinematics.incremental_deformation_gradient(du)
    sigma = elastic.tensor_from_mandel(stress_mandel)
    in_plane = ufl.inner(sigma, ufl.grad(w) * ufl.inv(f))
    if radius is None:
        return in_plane * ufl.det(f) * dx
    return 2.0 * math.pi * ((radius + du[0]) * in_plane + stress_mandel[2] * w[0]) * \
        ufl.det(f) * dx


def residual(c: NewmarkCoefficients, w, dx_stress, dx_mass, loads=(), q=None, dynamic=True,
             loads_n=None):
    """The step's residual (N/m): R_{n+1}(du; w) (+ R_theta(theta; q) if mixed), or with
    loads_n given the generalized-alpha R_alpha(du; w) (+ R_theta) with c.alpha_m,
    c.alpha_f (module docstring).

    dx_stress: measure whose rule matches the stress quadrature space; dx_mass: a rule
    exact for the consistent mass (degree 2 for P1). loads: iterable of
    (kind, value, ds) with kind "traction" (value a vector Constant, N/m^2) or
    "pressure" (value a scalar Constant, Pa), ds the measure restricted to its segments,
    the values at t_{n+1}; loads_n: the same at t_n. dynamic=False leaves the inertia term
    out (quasi-static).
    """
    if loads_n is None:
        return _end_of_step_residual(c, w, dx_stress, dx_mass, loads, q, dynamic)
    weight = volume_weight(c.radius)
    R = (1.0 - c.alpha_f) * (
        internal_virtual_work(end_of_step_stress(c), c.du, w, dx_stress, c.radius)
        - load_virtual_work(c.du, w, dx_mass, loads, c.radius))
    R += c.alpha_f * (step_start_internal_virtual_work(c.sigma_n, w, dx_stress, c.radius)
                      - load_virtual_work(None, w, dx_mass, loads_n, c.radius))
    if dynamic:
        R += c.inertia * c.rho * ufl.dot((1.0 - c.alpha_m) * newmark_acceleration(c)
                                         + c.alpha_m * c.a_n, w) * weight * dx_mass
    R -= c.rho * ufl.dot(c.gravity, w) * weight * dx_mass
    if c.theta is not None:
        R += volumetric_constraint(c, q, dx_stress, dx_mass)
    return R


def volumetric_constraint(c: NewmarkCoefficients, q, dx_stress, dx_mass):
    """R_theta(theta; q) = int (theta - tr deps) q (+ int eta_bar dgamma q where the
    forms carry the plastic volume change), per unit thickness (m^2/m), or over the
    body of revolution (m^3) in axisymmetric forms."""
    _, trace = elastic.strain_increment(c.du, c.radius)
    weight = volume_weight(c.radius)
    R = c.theta * q * weight * dx_mass - trace * q * weight * dx_stress
    if c.volume_q is not None:
        R += c.volume_q * q * weight * dx_stress
    return R


def _end_of_step_residual(c: NewmarkCoefficients, w, dx_stress, dx_mass, loads, q, dynamic):
    """R_{n+1}(du; w) (+ R_theta(theta; q) if mixed) (N/m)."""
    weight = volume_weight(c.radius)
    R = internal_virtual_work(end_of_step_stress(c), c.du, w, dx_stress, c.radius)
    if dynamic:     # a quasi-static run compiles no inertia term at all
        R += c.inertia * c.rho * ufl.dot(newmark_acceleration(c), w) * weight * dx_mass
    R -= c.rho * ufl.dot(c.gravity, w) * weight * dx_mass
    R -= load_virtual_work(c.du, w, dx_mass, loads, c.radius)
    if c.theta is not None:
        R += volumetric_constraint(c, q, dx_stress, dx_mass)
    return R


def step_start_internal_virtual_work(sigma_n, w, dx, radius=None):
    """F_int,n: int_{Omega_n} sigma_n : grad_n w dV (N/m; axisymmetric: N, with the hoop
    term sigma_zz w_r / r), sigma_n a Mandel 4-vector (Pa)."""
    in_plane = ufl.inner(elastic.tensor_from_mandel(sigma_n), ufl.grad(w))
    if radius is None:
        return in_plane * dx
    return 2.0 * math.pi * (radius * in_plane + sigma_n[2] * w[0]) * dx


def load_virtual_work(du, w, dx_mass, loads, radius=None):
    """Virtual work of the surface loads (N/m; axisymmetric: N) on Omega_{n+1} (du
    given, pulled back to Omega_n) or on Omega_n (du None): sum_k int t_k . w |cof(f) N| ds_n
    - sum_k int p_k cof(f) N . w ds_n, cof(f) = I when du is None; axisymmetric, each
    segment's area element is 2 pi r_{n+1} ds (Nanson's formula of the 3D gradient)."""
    N = ufl.FacetNormal(dx_mass.ufl_domain())
    if du is None:
        cofactor = ufl.Identity(2)
        weight = volume_weight(radius)
    else:
        f = kinematics.incremental_deformation_gradient(du)
        cofactor = ufl.det(f) * ufl.inv(f).T
        weight = volume_weight(None if radius is None else radius + du[0])
    W = 0
    for kind, value, ds in loads:
        if kind == "traction":
            W += ufl.dot(value, w) * ufl.sqrt(ufl.dot(cofactor * N, cofactor * N)) * \
                weight * ds
        elif kind == "pressure":
            W -= value * ufl.dot(cofactor * N, w) * weight * ds
        else:
            raise ValueError(f"unknown load kind {kind!r}: use 'traction' or 'pressure'")
    return W


def jacobian(R, c: NewmarkCoefficients, unknown, w, dx_stress, averaged=False, q=None):
    """dR/d(unknown): UFL differentiation with sigma_q (and eta_bar dgamma) held fixed,
    plus the plastic cells' consistent linearisation (1 - e) P_q d sigma_tr of the
    returned stress (weighted by 1 - alpha_f in the generalized-alpha residual,
    averaged=True) and, where the forms carry the plastic volume change, its
    linearisation int (g_q . d sigma_tr) q in the theta rows (q: theta's test function)."""
    trial = ufl.TrialFunction(unknown.function_space)
    J = ufl.derivative(R, unknown, trial)
    if c.sigma_q is not None:
        dsigma_tr = ufl.derivative(trial_stress(c), unknown, trial)
        dsigma = ufl.dot(c.tangent_q, dsigma_tr)
        if averaged:
            dsigma = (1.0 - c.alpha_f) * dsigma
        J += internal_virtual_work((1.0 - c.elastic) * dsigma, c.du, w, dx_stress, c.radius)
        if c.volume_tangent_q is not None:
            J += ufl.dot(c.volume_tangent_q, dsigma_tr) * q * volume_weight(c.radius) * \
                dx_stress
    return J


def kinetic_energy(rho, v, dx_mass, radius=None):
    """T = int rho v.v / 2 dV (J/m; axisymmetric: J)."""
    return 0.5 * rho * ufl.dot(v, v) * volume_weight(radius) * dx_mass


def gravity_work_increment(rho, gravity, du, dx_mass, radius=None):
    """Work of the (constant) body force over the increment, int rho g.du dV (J/m;
    axisymmetric: J)."""
    return rho * ufl.dot(gravity, du) * volume_weight(radius) * dx_mass
