"""Hypoelastic isotropic linear elasticity, plane strain or axisymmetric, in Mandel
4-vector notation.

Stress and strain are stored at quadrature points as [xx, yy, zz, sqrt(2) xy] so that the
double contraction a:b is a plain dot product of the 4-vectors. Plane strain: the strain
increment from the displacement has zz = 0. Axisymmetric: x is the radius r, y the axis,
and zz the hoop component (strain increment du_r / r). The mixed (u-theta) formulation adds a
volumetric correction that gives it a zz part (see `modified_strain_increment`).

Trial (objective, Hughes-Winget, see kinematics.py), Lame constants lmbda, mu (Pa):

    sigma_tr = Q sigma_n Q^T + lmbda tr(deps) 1 + 2 mu deps     (Mandel, with zz)

For an elastic material sigma_{n+1} = sigma_tr; a plastic one returns sigma_tr to its
yield surface (j2.py, drucker_prager.py).
"""
import math

import ufl

from . import kinematics

SQRT2 = math.sqrt(2.0)
ONE = ufl.as_vector([1.0, 1.0, 1.0, 0.0])   # the identity tensor as a Mandel vector


def tensor_from_mandel(s):
    """In-plane 2x2 tensor from a Mandel 4-vector [xx, yy, zz, sqrt2 xy]."""
    return ufl.as_matrix([[s[0], s[3] / SQRT2], [s[3] / SQRT2, s[1]]])


def mandel_from_tensor(t, zz):
    """Mandel 4-vector from an in-plane 2x2 tensor and its zz component."""
    return ufl.as_vector([t[0, 0], t[1, 1], zz, SQRT2 * t[0, 1]])


def strain_increment(du, radius=None):
    """deps (Mandel) and its trace from the midpoint increment gradient. Plane strain:
    zz = 0. Axisymmetric (radius: r = x[0] on Omega_n, m): zz is the hoop increment
    du_r / r_{n+1/2}, r_{n+1/2} = r + du_r / 2 (the midpoint rule of the in-plane part;
    evaluated at interior quadrature points only, where r > 0)."""
    deps, _ = kinematics.strain_and_spin_increments(du)
    if radius is None:
        return mandel_from_tensor(deps, 0.0), ufl.tr(deps)
    hoop = du[0] / (radius + 0.5 * du[0])
    return mandel_from_tensor(deps, hoop), ufl.tr(deps) + hoop


def modified_strain_increment(du, theta, mixed, radius=None):
    """deps_bar = deps + mixed (theta - tr deps)/3 1: the volumetric part of the strain
    increment replaced by the independent field theta, the elastic volumetric strain
    increment, where `mixed` = 1 (u-theta formulation, free of volumetric locking; the
    trial pressure is p_n + K theta); deps itself where `mixed` = 0. radius: as in
    `strain_increment` (axisymmetric scenes)."""
    deps, trace = strain_increment(du, radius)
    if theta is None:
        return deps
    return deps + mixed * (theta - trace) / 3.0 * ONE


def rotated_stress(du, sigma_n):
    """Q sigma_n Q^T (in-plane; zz unchanged), Mandel."""
    _, spin = kinematics.strain_and_spin_increments(du)
    rotation = kinematics.hughes_winget_rotation(spin)
    rotated = rotation * tensor_from_mandel(sigma_n) * rotation.T
    return mandel_from_tensor(rotated, sigma_n[2])


def trial_stress(du, sigma_n, lmbda, mu, deps):
    """sigma_tr = Q sigma_n Q^T + lmbda tr(deps) 1 + 2 mu deps (Mandel, Pa)."""
    trace = deps[0] + deps[1] + deps[2]
    return rotated_stress(du, sigma_n) + lmbda * trace * ONE + 2.0 * mu * deps


def complementary_energy_density(sigma, lmbda, mu):
    """psi = sigma:C^{-1}:sigma / 2 (J/m^3) for 3D isotropic elasticity, Mandel sigma.

    C^{-1} = I/(2 mu) - lmbda/(2 mu (3 lmbda + 2 mu)) 1 x 1, so with s = sigma:
    psi = (s.s)/(4 mu) - lmbda tr(s)^2 / (4 mu (3 lmbda + 2 mu)).
    sigma: numpy array of shape (..., 4).
    """
    dot = sigma[..., 0] ** 2 + sigma[..., 1] ** 2 + sigma[..., 2] ** 2 + sigma[..., 3] ** 2
    trace = sigma[..., 0] + sigma[..., 1] + sigma[..., 2]
    return dot / (4.0 * mu) - lmbda * trace**2 / (4.0 * mu * (3.0 * lmbda + 2.0 * mu))
