"""Augmented-Lagrangian contact law with Coulomb friction on node-to-segment elements (2D).

docs/method.md, section 4.3. Element e = (P; Q1, Q2) from interface.py; its six dofs
are ordered [P_x, P_y, Q1_x, Q1_y, Q2_x, Q2_y] (global dofs 2i, 2i+1 of particle i). All
functions are vectorised over the E elements; units: lengths [m], penalties and tractions
[Pa], energies [J/m] and forces [N/m] per unit thickness (plane strain).

Kinematics at the current (trial) positions x (E, 6):

    d = x_Q2 - x_Q1,   L = |d|,   t = d / L,   n = (t_y, -t_x)        (outward normal)
    g_N(x) = n . (x_P - x_Q1)                                         (signed gap, m)
    xi = t . (x_P - x_Q1) / L,   c = (1, -(1 - xi), -xi)              (current weights)

Exact derivatives (block i = P, Q1, Q2; e = (0, -1, 1) so that d = sum_i e_i x_i):

    dg_N/dx_i = c_i n
    d2g_N/dx_i dx_j = -(c_i e_j t (x) n + e_i c_j n (x) t) / L - e_i e_j g_N n (x) n / L^2

The second line is the rotation of the segment normal (dn/dd = -t (x) n / L) and the
sliding of the projection point; it is symmetric.

Characteristic lengths, held fixed within the step (from the step-start positions x_n):

    h_c = |x_Q2 - x_Q1|_n        interface "height" of the strain-like gap eps_N = g_N / h_c
    L_c = h_c / 2                integration (tributary) length of the element

L_c = L/2 (the default here) comes from the contact-domain picture: the strip between two
facing boundaries is tiled by interface triangles whose master faces alternate between
the two bodies, so each face length is counted twice; half of it per element makes
sum_e L_c equal to the contact length and t_N a contact pressure (both passes together
carry the load once). The simulation passes instead the slave's tributary length in the
merged particles of both faces (tributary.py), which also sums to the contact length and
makes a uniform t_N give every face particle its consistent force (the patch test).

Normal part: augmented Lagrangian. Each element carries a normal multiplier lambda_N
[Pa] (a traction, held fixed within one Newton solve; Uzawa updates it between solves,
solver.py / contact/augmentation.py). With the trial traction

    t_tr = lambda_N + E_p (-g_N) / h_c                                    (Pa)

the normal traction is the Macaulay bracket t_N = <t_tr> >= 0, and for fixed lambda_N
it derives from the potential (so the tangent is exactly symmetric)

    Phi_N = L_c h_c / (2 E_p) <t_tr>^2                                    (J/m)
    r_N = dPhi_N/dx = -t_N L_c dg_N/dx                                    (N/m)
    K_N = d2Phi_N/dx2 = E_p (L_c / h_c) H(t_tr) dg_N (x) dg_N - t_N L_c d2g_N/dx2

with <a> = max(a, 0) and H the Heaviside step. Active (closed): t_tr >= 0, i.e.
g_N <= lambda_N h_c / E_p. lambda_N = 0 is the pure penalty law t_N = E_p <-g_N> / h_c
= E_p <-eps_N>, active for g_N <= 0. The Uzawa update lambda_N <- t_N after a converged
solve leaves the force unchanged and lowers the penetration the next solve needs by the
factor ~ k_b / (k_b + E_p / h_c) (k_b the bodies' own stiffness at the interface); at the
fixed point t_N = lambda_N and g_N = 0 where active: the exact contact constraint,
whatever E_p. The reported energy is that of the interface spring, secant in t_N,

    W_N = 1/2 t_N <-g_N> L_c                                              (J/m)

(= 1/2 E_p (L_c / h_c) <-g_N>^2 at lambda_N = 0; it vanishes as the penetration does).

Coulomb friction (incremental, return mapping; skipped entirely when mu = 0):

    Delta = (x_P - x_P,n) - w1_n (x_Q1 - x_Q1,n) - w2_n (x_Q2 - x_Q2,n)
    g_T = t . Delta                  (tangential slip increment of the step, m)

with (w1_n, w2_n) the projection weights at step start (frozen: Delta is the motion of P
relative to the material point of the face it faced at step start) and t the current
tangent. With c_T = (1, -w1_n, -w2_n) and beta = n . Delta:

    dg_T/dx_i = c_T,i t + e_i (beta / L) n
    d2g_T/dx_i dx_j = (c_T,i e_j + e_i c_T,j) n (x) n / L
                      - e_i e_j [g_T n (x) n + beta (n (x) t + t (x) n)] / L^2

Trial traction t_T,tr = t_T,n + E_t g_T / h_c (Pa), t_T,n the step-start traction (or
the tangential multiplier lambda_T of the last Uzawa update, which starts from it); the
slip limit mu t_N takes the augmented normal traction t_N, dt_N/dx = -H(t_tr) (E_p / h_c)
dg_N/dx.

    stick (|t_T,tr| <= mu t_N):  t_T = t_T,tr
        K_T = L_c [(E_t / h_c) dg_T (x) dg_T + t_T d2g_T]                (symmetric)
    slip:                        t_T = mu t_N s,   s = sign(t_T,tr)
        K_T = L_c [-mu s (E_p / h_c) dg_T (x) dg_N + t_T d2g_T]      (non-symmetric)
    r_T = L_c t_T dg_T/dx

The force on P, -r_T,P = -L_c t_T t, opposes the slip. Linear momentum: sum_i r_i = 0 for
both parts (c and c_T sum to 0, e sums to 0). Angular momentum: the normal forces have
zero moment about any point (they are a potential of the rigid-motion invariant g_N); the
friction forces have moment -L_c t_T g_N,n (n . n_n), zero when P is on the face at step
start.

The residual r and Jacobian K = dr/dx enter the global residual as internal forces
(F = f_int - f_ext + r_contact = 0); x = X + u, so d/du = d/dx.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = [
    "ContactResponse",
    "segment_lengths",
    "contact_response",
    "normal_gap",
    "normal_gap_derivatives",
    "normal_gap_gradient",
    "tangential_slip_derivatives",
    "total_contact_force",
]

# d = x_Q2 - x_Q1 = sum_i SEGMENT[i] x_i over the element nodes (P, Q1, Q2).
SEGMENT = np.array([0.0, -1.0, 1.0])


@dataclass(frozen=True, eq=False)
class ContactResponse:
    """Element contributions of the contact law. E elements, dof order
    [P_x, P_y, Q1_x, Q1_y, Q2_x, Q2_y].

    Attributes:
        residual: (E, 6) r = dW/dx (normal) + friction forces [N/m]; zero rows where
            inactive.
        jacobian: (E, 6, 6) dr/dx [N/m^2]; symmetric without friction or in stick.
        normal_gap: (E,) current g_N [m].
        normal_traction: (E,) t_N = <lambda_N + E_p (-g_N) / h_c> >= 0 [Pa].
        normal_energy: (E,) W_N = 1/2 t_N <-g_N> L_c [J/m].
        tangential_slip: (E,) g_T of the step [m] (zeros when frictionless).
        tangential_traction: (E,) t_T [Pa]: the history value for the next step (zeros
            when frictionless).
        active: (E,) bool, lambda_N + E_p (-g_N) / h_c >= 0 (g_N <= 0 at lambda_N = 0).
        sticking: (E,) bool, active and in stick (all False when frictionless).
    """

    residual: npt.NDArray[np.float64]
    jacobian: npt.NDArray[np.float64]
    normal_gap: npt.NDArray[np.float64]
    normal_traction: npt.NDArray[np.float64]
    normal_energy: npt.NDArray[np.float64]
    tangential_slip: npt.NDArray[np.float64]
    tangential_traction: npt.NDArray[np.float64]
    active: npt.NDArray[np.bool_]
    sticking: npt.NDArray[np.bool_]


def _segment_frame(x: npt.NDArray[np.float64]):
    """(nodes (E,3,2), L (E,), t (E,2), n (E,2)) of positions x (E, 6)."""
    nodes = x.reshape(-1, 3, 2)
    d = nodes[:, 2] - nodes[:, 1]
    length = np.linalg.norm(d, axis=1)
    if (length <= 0.0).any():
        raise ValueError("a master segment Q1-Q2 has zero length (coincident Q1 and Q2)")
    t = d / length[:, None]
    n = np.column_stack([t[:, 1], -t[:, 0]])
    return nodes, length, t, n


def segment_lengths(x_start: npt.ArrayLike):
    """(h_c, L_c) from step-start positions (E, 6): h_c = |x_Q2 - x_Q1|_n, L_c = h_c / 2 [m]."""
    _, length, _, _ = _segment_frame(np.asarray(x_start, dtype=np.float64))
    return length, 0.5 * length


def normal_gap(x: npt.ArrayLike):
    """(g_N (E,), xi (E,)) at positions x (E, 6): g_N = n . (x_P - x_Q1) [m] and the
    projection parameter xi = t . (x_P - x_Q1) / L (weights w1 = 1 - xi, w2 = xi)."""
    nodes, length, t, n = _segment_frame(np.asarray(x, dtype=np.float64))
    relative = nodes[:, 0] - nodes[:, 1]
    return np.einsum("ed,ed->e", n, relative), np.einsum("ed,ed->e", t, relative) / length


def _gap_and_gradient(x):
    nodes, length, t, n = _segment_frame(x)
    relative = nodes[:, 0] - nodes[:, 1]
    gap = np.einsum("ed,ed->e", n, relative)
    xi = np.einsum("ed,ed->e", t, relative) / length
    c = np.column_stack([np.ones_like(xi), xi - 1.0, -xi])
    gradient = np.einsum("ei,ea->eia", c, n).reshape(-1, 6)
    return gap, gradient, (length, t, n, c)


def normal_gap_gradient(x: npt.ArrayLike):
    """(g_N (E,) in m, dg_N/dx (E, 6)) at positions x (E, 6), without the Hessian."""
    gap, gradient, _ = _gap_and_gradient(np.asarray(x, dtype=np.float64))
    return gap, gradient


def normal_gap_derivatives(x: npt.ArrayLike):
    """(g_N (E,), dg_N/dx (E, 6), d2g_N/dx2 (E, 6, 6)) at positions x (E, 6); see the
    module docstring for the formulas."""
    gap, gradient, (length, t, n, c) = _gap_and_gradient(np.asarray(x, dtype=np.float64))
    ce = np.einsum("ei,j->eij", c, SEGMENT)  # c_i e_j
    tn = np.einsum("ea,eb->eab", t, n)  # t (x) n
    nn = np.einsum("ea,eb->eab", n, n)
    hessian = (
        -np.einsum("eij,eab->eiajb", ce, tn)  # -c_i e_j t (x) n
        - np.einsum("eji,eba->eiajb", ce, tn)  # -e_i c_j n (x) t
        - np.einsum("ij,e,eab->eiajb", np.outer(SEGMENT, SEGMENT), gap / length, nn)
    ) / length[:, None, None, None, None]
    return gap, gradient, hessian.reshape(-1, 6, 6)


def tangential_slip_derivatives(x: npt.ArrayLike, x_start: npt.ArrayLike):
    """(g_T (E,), dg_T/dx (E, 6), d2g_T/dx2 (E, 6, 6)) of the step slip increment
    g_T = t(x) . Delta, with step-start weights; see the module docstring."""
    x = np.asarray(x, dtype=np.float64)
    x_start = np.asarray(x_start, dtype=np.float64)
    nodes, length, t, n = _segment_frame(x)
    _, xi_start = normal_gap(x_start)
    c = np.column_stack([np.ones_like(xi_start), xi_start - 1.0, -xi_start])
    delta = np.einsum("ei,eia->ea", c, nodes - x_start.reshape(-1, 3, 2))
    slip = np.einsum("ea,ea->e", t, delta)
    beta = np.einsum("ea,ea->e", n, delta)
    gradient = (
        np.einsum("ei,ea->eia", c, t)
        + np.einsum("i,e,ea->eia", SEGMENT, beta / length, n)
    ).reshape(-1, 6)
    ce = np.einsum("ei,j->eij", c, SEGMENT)  # c_T,i e_j
    nn = np.einsum("ea,eb->eab", n, n)
    nt = np.einsum("ea,eb->eab", n, t)
    inv_length = 1.0 / length
    rotation_part = (
        slip[:, None, None] * nn + beta[:, None, None] * (nt + nt.transpose(0, 2, 1))
    ) * (inv_length**2)[:, None, None]
    hessian = np.einsum(
        "eij,e,eab->eiajb", ce + ce.transpose(0, 2, 1), inv_length, nn
    ) - np.einsum("ij,eab->eiajb", np.outer(SEGMENT, SEGMENT), rotation_part)
    return slip, gradient, hessian.reshape(-1, 6, 6)


def contact_response(
    x: npt.ArrayLike,
    x_start: npt.ArrayLike,
    normal_penalty: float | npt.ArrayLike,
    *,
    friction_coefficient: float | npt.ArrayLike = 0.0,
    tangential_penalty: float | npt.ArrayLike | None = None,
    tangential_traction_start: npt.ArrayLike | None = None,
    characteristic_length: npt.ArrayLike | None = None,
    tributary_length: npt.ArrayLike | None = None,
    normal_multiplier: npt.ArrayLike | None = None,
) -> ContactResponse:
    """Residual and consistent Jacobian of the augmented-Lagrangian contact law with
    Coulomb friction (module docstring).

    Args:
        x: (E, 6) current (trial) positions [P_x, P_y, Q1_x, Q1_y, Q2_x, Q2_y] [m]
            (``InterfaceMesh.positions(points)``).
        x_start: (E, 6) the same at step start [m] (where the interface mesh was built).
        normal_penalty: E_p [Pa], scalar or (E,) (e.g. 1/2 * 1000 * min(E_A, E_B) in the
            Kratos penalty version, or a multiple of the bulk modulus).
        friction_coefficient: Coulomb mu >= 0, scalar or (E,); 0 = frictionless, and no
            friction work is done.
        tangential_penalty: E_t [Pa]; None = E_p.
        tangential_traction_start: (E,) t_T at step start [Pa] (the ``tangential_traction``
            of the previous step's response, carried along the same faces), or the
            tangential multiplier lambda_T of the last Uzawa update; None = 0.
        characteristic_length: (E,) h_c [m]; None = step-start segment length.
        tributary_length: (E,) L_c [m]; None = h_c / 2.
        normal_multiplier: (E,) lambda_N >= 0 [Pa], the normal traction of the last Uzawa
            update; None = 0 (pure penalty).

    Returns:
        ContactResponse; inactive elements (t_tr < 0) have zero residual and Jacobian.
    """
    x = np.asarray(x, dtype=np.float64).reshape(-1, 6)
    x_start = np.asarray(x_start, dtype=np.float64).reshape(-1, 6)
    n_elements = x.shape[0]
    if x_start.shape != x.shape:
        raise ValueError(f"x_start {x_start.shape} must match x {x.shape}")
    h_start, l_start = segment_lengths(x_start) if n_elements else (np.zeros(0),) * 2
    h_c = h_start if characteristic_length is None else characteristic_length
    l_c = l_start if tributary_length is None else tributary_length
    h_c = np.broadcast_to(np.asarray(h_c, dtype=np.float64), (n_elements,))
    l_c = np.broadcast_to(np.asarray(l_c, dtype=np.float64), (n_elements,))
    e_p = np.broadcast_to(np.asarray(normal_penalty, dtype=np.float64), (n_elements,))
    mu = np.broadcast_to(np.asarray(friction_coefficient, dtype=np.float64), (n_elements,))
    lam = np.zeros(n_elements) if normal_multiplier is None else np.broadcast_to(
        np.asarray(normal_multiplier, dtype=np.float64), (n_elements,))
    if (mu < 0.0).any() or (e_p < 0.0).any() or (lam < 0.0).any():
        raise ValueError("normal_penalty, friction_coefficient and normal_multiplier must "
                         "be >= 0")

    if n_elements == 0:
        zero = np.zeros(0)
        return ContactResponse(
            np.zeros((0, 6)), np.zeros((0, 6, 6)), zero, zero, zero, zero, zero,
            np.zeros(0, bool), np.zeros(0, bool),
        )

    gap, grad_n, hess_n = normal_gap_derivatives(x)
    # t_tr = 0 (g = 0 at lambda = 0) counts as closed: touching bodies get the penalty
    # stiffness at once (a quasi-static body held only by contact would otherwise be
    # singular)
    trial_normal = lam - e_p * gap / h_c
    active = trial_normal >= 0.0
    t_n = np.where(active, trial_normal, 0.0)
    stiffness = e_p * l_c / h_c  # d2Phi_N/dg_N^2 where active [Pa]
    residual = -(t_n * l_c)[:, None] * grad_n
    jacobian = (np.where(active, stiffness, 0.0))[:, None, None] * np.einsum(
        "ei,ej->eij", grad_n, grad_n
    ) - (t_n * l_c)[:, None, None] * hess_n
    energy = 0.5 * t_n * np.maximum(-gap, 0.0) * l_c

    slip = np.zeros(n_elements)
    t_t = np.zeros(n_elements)
    sticking = np.zeros(n_elements, bool)
    if (mu > 0.0).any():
        e_t = e_p if tangential_penalty is None else np.broadcast_to(
            np.asarray(tangential_penalty, dtype=np.float64), (n_elements,)
        )
        t_t_start = (
            np.zeros(n_elements)
            if tangential_traction_start is None
            else np.broadcast_to(np.asarray(tangential_traction_start, np.float64), (n_elements,))
        )
        slip, grad_t, hess_t = tangential_slip_derivatives(x, x_start)
        trial = t_t_start + e_t * slip / h_c
        limit = mu * t_n
        sticking = active & (np.abs(trial) <= limit)
        sliding = active & ~sticking
        sign = np.sign(trial)
        t_t = np.where(sticking, trial, np.where(sliding, limit * sign, 0.0))
        residual = residual + (t_t * l_c)[:, None] * grad_t
        stick_factor = np.where(sticking, l_c * e_t / h_c, 0.0)
        slip_factor = np.where(sliding, -l_c * mu * sign * e_p / h_c, 0.0)
        jacobian = (
            jacobian
            + stick_factor[:, None, None] * np.einsum("ei,ej->eij", grad_t, grad_t)
            + slip_factor[:, None, None] * np.einsum("ei,ej->eij", grad_t, grad_n)
            + (t_t * l_c)[:, None, None] * hess_t
        )

    return ContactResponse(
        residual=residual,
        jacobian=jacobian,
        normal_gap=gap,
        normal_traction=t_n,
        normal_energy=energy,
        tangential_slip=slip,
        tangential_traction=t_t,
        active=active,
        sticking=sticking,
    )


def total_contact_force(
    residual: npt.ArrayLike, pair: npt.ArrayLike, on_body: int, by_body: int
) -> npt.NDArray[np.float64]:
    """Total contact force (2,) [N/m] exerted by body ``by_body`` on body ``on_body``.

    F = -sum (residual rows of the nodes of ``on_body``) over the elements joining the two
    bodies: the P rows of elements with pair = (on_body, by_body) and the Q1 + Q2 rows of
    elements with pair = (by_body, on_body). By Newton's third law it is the opposite of
    the force on ``by_body``.

    Args:
        residual: (E, 6) ``ContactResponse.residual``.
        pair: (E, 2) ``InterfaceMesh.pair`` (body of P, body of Q1-Q2).
    """
    forces = -np.asarray(residual, dtype=np.float64).reshape(-1, 3, 2)
    pair = np.asarray(pair).reshape(-1, 2)
    as_slave = (pair[:, 0] == on_body) & (pair[:, 1] == by_body)
    as_master = (pair[:, 1] == on_body) & (pair[:, 0] == by_body)
    return forces[as_slave, 0].sum(axis=0) + forces[as_master, 1:].sum(axis=(0, 1))
