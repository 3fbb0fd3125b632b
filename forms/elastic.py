"""Hypoelastic isotropic linear elasticity, plane strain, in Mandel 4-vector notation.

Stress and strain are stored at quadrature points as [xx, yy, zz, sqrt(2) xy] so that the
double contraction a:b is a plain dot product of the 4-vectors. Plane strain: the strain
increment has zz = 0, the stress keeps sigma_zz.

Update (objective, Hughes-Winget, see kinematics.py), with Lame constants lmbda, mu (Pa):

    sigma_{n+1} = Q sigma_n Q^T + lmbda tr(deps) I + 2 mu deps          (in-plane 2x2)
    sigma_zz,{n+1} = sigma_zz,n + lmbda tr(deps)
"""
import math

import ufl

from . import kinematics

SQRT2 = math.sqrt(2.0)


def tensor_from_mandel(s):
    """In-plane 2x2 tensor from a Mandel 4-vector [xx, yy, zz, sqrt2 xy]."""
    return ufl.as_matrix([[s[0], s[3] / SQRT2], [s[3] / SQRT2, s[1]]])


def mandel_from_tensor(t, zz):
    """Mandel 4-vector from an in-plane 2x2 tensor and its zz component."""
    return ufl.as_vector([t[0, 0], t[1, 1], zz, SQRT2 * t[0, 1]])


def hypoelastic_stress(du, sigma_n, lmbda, mu):
    """sigma_{n+1} as a Mandel 4-vector UFL expression of the increment du (Pa).

    sigma_n: step-start stress (Mandel 4-vector coefficient, quadrature space);
    lmbda, mu: Lame constants (Pa), cell-wise coefficients.
    """
    deps, spin = kinematics.strain_and_spin_increments(du)
    rotation = kinematics.hughes_winget_rotation(spin)
    rotated = rotation * tensor_from_mandel(sigma_n) * rotation.T
    trace = ufl.tr(deps)
    in_plane = rotated + lmbda * trace * ufl.Identity(2) + 2.0 * mu * deps
    return mandel_from_tensor(in_plane, sigma_n[2] + lmbda * trace)


def complementary_energy_density(sigma, lmbda, mu):
    """psi = sigma:C^{-1}:sigma / 2 (J/m^3) for 3D isotropic elasticity, Mandel sigma.

    C^{-1} = I/(2 mu) - lmbda/(2 mu (3 lmbda + 2 mu)) 1 x 1, so with s = sigma:
    psi = (s.s)/(4 mu) - lmbda tr(s)^2 / (4 mu (3 lmbda + 2 mu)).
    sigma: numpy array of shape (..., 4).
    """
    dot = sigma[..., 0] ** 2 + sigma[..., 1] ** 2 + sigma[..., 2] ** 2 + sigma[..., 3] ** 2
    trace = sigma[..., 0] + sigma[..., 1] + sigma[..., 2]
    return dot / (4.0 * mu) - lmbda * trace**2 / (4.0 * mu * (3.0 * lmbda + 2.0 * mu))
