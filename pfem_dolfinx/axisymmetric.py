"""Axisymmetric scenes: the (r, z) half-plane, x the radius r >= 0, y the axis.

The forms (forms/momentum.py, forms/elastic.py) weight every volume integral by 2 pi r and
carry the hoop strain du_r / r, and the contact elements act on the areas their
tributaries sweep (contact/setup.py); here are the check of the bodies' sections and the
symmetry condition on the axis, u_r = 0, which a user would otherwise have to add by hand
to every particle at r = 0.
"""
import numpy as np

from .bodies import Support
from .materials import is_rigid

# a particle this close to r = 0, relative to its body's spacing, is on the axis
AXIS_TOLERANCE = 1e-6


def _axis_tolerance(body) -> float:
    """Distance from r = 0 below which a particle of `body` is on the axis (m)."""
    return AXIS_TOLERANCE * float(np.min(body.spacing))


def check_axisymmetric_bodies(bodies):
    """Raise a ValueError if a body (a rigid tool too) has particles at r < 0: the
    section of a body of revolution lies in r >= 0. A pure check of replicated data."""
    for body in bodies:
        r_min = float(np.min(body.points[:, 0]))
        if r_min < -_axis_tolerance(body):
            raise ValueError(
                f"body {body.name!r}: an axisymmetric scene needs x (the radius) >= 0, but "
                f"the body reaches x = {r_min!r} m; give the (r, z) section of the body of "
                "revolution, its axis on x = 0")


def hold_the_axis(bodies):
    """Add a support u_r = 0 to the particles of each deformable body on the axis
    (r = 0 within AXIS_TOLERANCE of its spacing), except those whose radial motion is
    already prescribed or fixed."""
    for body in bodies:
        if is_rigid(body.material):
            continue
        on_axis = np.abs(body.points[:, 0]) <= _axis_tolerance(body)
        for support in body.supports:
            if 0 in support.components:
                on_axis[support.particles] = False
        if on_axis.any():
            body.supports.append(Support(np.flatnonzero(on_axis), (0,)))
