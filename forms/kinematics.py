"""Updated-Lagrangian incremental kinematics on the step-start configuration.

The mesh of a step is the particle cloud at t_n (configuration Omega_n); the unknown is
the displacement increment du = x_{n+1} - x_n (m). With G = grad_n(du):

    f      = I + G                      incremental deformation gradient dx_{n+1}/dx_n
    f_mid  = I + G/2                    gradient to the mid-step configuration
    L      = G f_mid^{-1}               increment gradient on Omega_{n+1/2}
    deps   = sym(L),  dW = skew(L)      strain and spin increments (dimensionless)
    Q      = (I - dW/2)^{-1} (I + dW/2) Hughes-Winget (1980) incremental rotation

Q is orthogonal for any skew dW, so Q sigma_n Q^T is an objective (Jaumann-consistent)
update of the step-start stress, second-order accurate in the rotation increment.
"""
import ufl


def incremental_deformation_gradient(du):
    """f = I + grad_n(du) (dimensionless)."""
    return ufl.Identity(2) + ufl.grad(du)


def midpoint_increment_gradient(du):
    """L = grad_{n+1/2}(du) = grad_n(du) (I + grad_n(du)/2)^{-1}."""
    grad_du = ufl.grad(du)
    return grad_du * ufl.inv(ufl.Identity(2) + 0.5 * grad_du)


def strain_and_spin_increments(du):
    """(deps, dW): symmetric and skew parts of the midpoint increment gradient."""
    L = midpoint_increment_gradient(du)
    return ufl.sym(L), ufl.skew(L)


def hughes_winget_rotation(spin_increment):
    """Q = (I - dW/2)^{-1}(I + dW/2), exactly orthogonal for skew dW."""
    identity = ufl.Identity(2)
    return ufl.inv(identity - 0.5 * spin_increment) * (identity + 0.5 * spin_increment)
