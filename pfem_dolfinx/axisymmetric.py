"""Axisymmetric scenes: the (r, z) half-plane, x the radius r >= 0, y the axis.

The forms (forms/momentum.py, forms/elastic.py) weight every volume integral by 2 pi r and
carry the hoop strain du_r / r; here are the checks of the bodies' section and the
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
    """Raise a ValueError if a body has particles at r < 0, or if the scene has more
    than one body: contact and rigid tools are not yet axisymmetric (their interface
    elements are not weighted by the radius), and a wrong contact force is worse than
    none. A pure check of replicated data."""
    for body in bodies:
        r_min = float(np.min(body.points[:, 0]))
        if r_min < -_axis_tolerance(body):
            raise ValueError(
                f"body {body.name!r}: an axisymmetric scene needs x (the radius) >= 0, but "
                f"the body reaches x = {r_min!r} m; give the (r, z) section of the body of "
                "revolution, its axis on x = 0")
    if len(bodies) > 1:
        raise ValueError(
            f"an axisymmetric scene takes one deformable body (got {len(bodies)}: "
            f"{[b.name for b in bodies]}): contact between bodies and rigid tools are plane "
            "strain only; hold the body with fix/prescribe instead of a tool")
    if any(is_rigid(b.material) for b in bodies):
        raise ValueError("an axisymmetric scene's body must be deformable, not pfem.Rigid()")


def hold_the_axis(bodies):
    """Add a support u_r = 0 to the particles of each deformable body on the axis
    (r = 0 within AXIS_TOLERANCE of its spacing), except those whose radial motion is
    already prescribed or fixed. Returns the number of particles held, per body."""
    held = []
    for body in bodies:
        if is_rigid(body.material):
            held.append(0)
            continue
        on_axis = np.abs(body.points[:, 0]) <= _axis_tolerance(body)
        for support in body.supports:
            if 0 in support.components:
                on_axis[support.particles] = False
        particles = np.flatnonzero(on_axis)
        if len(particles):
            body.supports.append(Support(particles, (0,)))
        held.append(len(particles))
    return held
