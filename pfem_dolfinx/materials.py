"""Material parameter sets (validated, immutable). Units: Pa, kg/m^3."""
import math
import warnings
from dataclasses import dataclass

import numpy as np

from .validation import finite_number, non_negative_number, positive_number


@dataclass(frozen=True)
class LinearElastic:
    """Isotropic linear (hypo)elasticity: Young's modulus E (Pa), Poisson ratio nu,
    mass density rho (kg/m^3). Plane strain."""

    E: float
    nu: float
    rho: float

    def __post_init__(self):
        object.__setattr__(self, "E", positive_number("E (Young's modulus)", self.E, "Pa"))
        nu = finite_number("nu (Poisson ratio)", self.nu)
        if not -1.0 < nu < 0.5:
            raise ValueError(f"nu (Poisson ratio) must lie in (-1, 0.5), got {nu!r}")
        object.__setattr__(self, "nu", nu)
        object.__setattr__(self, "rho", positive_number("rho (mass density)", self.rho, "kg/m^3"))

    @property
    def lame(self) -> tuple[float, float]:
        """(lambda, mu) in Pa: lambda = E nu/((1+nu)(1-2nu)), mu = E/(2(1+nu))."""
        lmbda = self.E * self.nu / ((1.0 + self.nu) * (1.0 - 2.0 * self.nu))
        return lmbda, self.E / (2.0 * (1.0 + self.nu))

    @property
    def dilatational_wave_speed(self) -> float:
        """c_d = sqrt((lambda + 2 mu)/rho) (m/s)."""
        lmbda, mu = self.lame
        return ((lmbda + 2.0 * mu) / self.rho) ** 0.5


def _validate_plastic_common(material):
    """Check and normalise the parameters every plastic law shares: E, nu, rho (as
    LinearElastic does), hardening and viscosity (>= 0), rate exponent (> 0)."""
    base = LinearElastic(material.E, material.nu, material.rho)
    checked = dict(E=base.E, nu=base.nu, rho=base.rho,
                   hardening=non_negative_number("hardening", material.hardening),
                   viscosity=non_negative_number("viscosity", material.viscosity),
                   rate_exponent=positive_number("rate_exponent", material.rate_exponent))
    for name, value in checked.items():
        object.__setattr__(material, name, value)


@dataclass(frozen=True)
class J2Plastic:
    """Von Mises elasto-plasticity with isotropic hardening (metals).

    yield_stress sigma_0 (Pa); hardening H (Pa, linear); optional Voce saturation
    sigma_y = sigma_0 + H ep + (saturation_stress - sigma_0)(1 - exp(-saturation_rate ep));
    optional Peric/Perzyna viscosity: relaxation time `viscosity` (s), `rate_exponent` m.
    """

    E: float
    nu: float
    rho: float
    yield_stress: float
    hardening: float = 0.0
    saturation_stress: float | None = None
    saturation_rate: float | None = None
    viscosity: float = 0.0
    rate_exponent: float = 1.0

    def __post_init__(self):
        _validate_plastic_common(self)
        object.__setattr__(self, "yield_stress",
                           positive_number("yield_stress", self.yield_stress, "Pa"))
        if (self.saturation_stress is None) != (self.saturation_rate is None):
            raise ValueError("give both saturation_stress and saturation_rate (Voce), or neither")
        if self.saturation_stress is not None:
            # the return mapping's own checks, here so that every rank refuses alike
            saturation = finite_number("saturation_stress", self.saturation_stress)
            if saturation < self.yield_stress:
                raise ValueError(f"saturation_stress must be >= yield_stress (no softening), "
                                 f"got {saturation!r} Pa < {self.yield_stress!r} Pa")
            object.__setattr__(self, "saturation_stress", saturation)
            object.__setattr__(self, "saturation_rate",
                               positive_number("saturation_rate", self.saturation_rate))

    lame = LinearElastic.lame
    dilatational_wave_speed = LinearElastic.dilatational_wave_speed

    def return_mapping(self, sigma_trial, eps_p_n, dt):
        """Radial return of trial stresses (n, 4) (Mandel, Pa); see forms.j2."""
        from .forms.j2 import j2_return_mapping

        return j2_return_mapping(
            sigma_trial, np.zeros_like(sigma_trial), eps_p_n, E=self.E, nu=self.nu,
            yield_stress=self.yield_stress, hardening=self.hardening,
            saturation_stress=self.saturation_stress, saturation_rate=self.saturation_rate,
            viscosity=self.viscosity, rate_exponent=self.rate_exponent,
            dt=dt if self.viscosity > 0 else None)


@dataclass(frozen=True)
class DruckerPrager:
    """Drucker-Prager elasto-plasticity (powders, soils), plane-strain match to
    Mohr-Coulomb: cohesion c (Pa), friction and dilatancy angles (degrees), linear
    cohesion hardening (Pa), optional Perzyna-type viscosity (s) and rate exponent.

    Tension: the cone's apex sits at p = c xi/eta (tension positive); with c = 0 it is
    at zero stress, so a cohesionless powder carries no tension and its particles can
    separate (the alpha shape then splits the body).
    """

    E: float
    nu: float
    rho: float
    cohesion: float
    friction_angle: float
    dilatancy_angle: float = 0.0
    hardening: float = 0.0
    viscosity: float = 0.0
    rate_exponent: float = 1.0

    def __post_init__(self):
        _validate_plastic_common(self)
        object.__setattr__(self, "cohesion", non_negative_number("cohesion", self.cohesion))
        phi = finite_number("friction_angle", self.friction_angle)
        psi = finite_number("dilatancy_angle", self.dilatancy_angle)
        if not 0.0 <= phi < 90.0 or not 0.0 <= psi <= phi:
            raise ValueError("need 0 <= dilatancy_angle <= friction_angle < 90 degrees, got "
                             f"friction_angle={phi}, dilatancy_angle={psi}")
        object.__setattr__(self, "friction_angle", phi)
        object.__setattr__(self, "dilatancy_angle", psi)
        for name, angle in (("friction_angle", phi), ("dilatancy_angle", psi)):
            if 0.0 < angle < 1.0:    # an angle in radians given by mistake looks like this
                warnings.warn(f"DruckerPrager {name}={angle} is in degrees: {angle} degrees is "
                              f"almost no friction; if you meant {angle} rad, pass "
                              f"{math.degrees(angle):.4g}", stacklevel=3)
        if self.cohesion == 0.0 and phi == 0.0:
            raise ValueError("a Drucker-Prager material with cohesion = 0 and friction_angle = 0 "
                             "has no strength: give a cohesion or a friction angle")

    lame = LinearElastic.lame
    dilatational_wave_speed = LinearElastic.dilatational_wave_speed

    def return_mapping(self, sigma_trial, eps_p_n, dt):
        """Cone/apex return of trial stresses (n, 4); see forms.drucker_prager."""
        from .forms.drucker_prager import drucker_prager_return_mapping

        return drucker_prager_return_mapping(
            sigma_trial, np.zeros_like(sigma_trial), eps_p_n, E=self.E, nu=self.nu,
            cohesion=self.cohesion, friction_angle=self.friction_angle,
            dilatancy_angle=self.dilatancy_angle, hardening=self.hardening,
            viscosity=self.viscosity, rate_exponent=self.rate_exponent,
            dt=dt if self.viscosity > 0 else None)

    @property
    def dilatancy_slope(self) -> float:
        """eta_bar of the plastic potential sqrt(J2) + eta_bar p (-): the plastic
        volumetric strain per unit multiplier, tr deps_p = eta_bar dgamma (0 for psi = 0)."""
        from .forms.drucker_prager import drucker_prager_constants

        return drucker_prager_constants(self.friction_angle, self.dilatancy_angle)[2]

    def return_mapping_at_pressure(self, sigma_trial, eps_p_n, dt):
        """Return of trial stresses (n, 4) (Mandel, Pa) at their own pressure: the
        deviatoric part of the flow (the psi = 0 cone return, and its tension cut-off
        beyond the apex), for the mixed formulation, whose volumetric constraint takes
        the plastic volume change eta_bar dgamma (`dilatancy_slope`, result.dgamma,
        result.dgamma_tangent; docs/method.md, section 3.3). For psi = 0 it is
        `return_mapping` itself."""
        from .forms.drucker_prager import drucker_prager_return_mapping

        return drucker_prager_return_mapping(
            sigma_trial, np.zeros_like(sigma_trial), eps_p_n, E=self.E, nu=self.nu,
            cohesion=self.cohesion, friction_angle=self.friction_angle,
            dilatancy_angle=0.0, hardening=self.hardening,
            viscosity=self.viscosity, rate_exponent=self.rate_exponent,
            dt=dt if self.viscosity > 0 else None)


@dataclass(frozen=True)
class Rigid:
    """A rigid body or tool: its particles move only as prescribed
    (`body.prescribe(velocity=...)` on all of them) or stay where they are. It has no
    deformation dofs and no mass in the solved system; its boundary enters contact."""

    rho: float = 0.0
    E: float = 0.0
    nu: float = 0.0

    def __post_init__(self):
        # unused by the solve, but a NaN would reach the particles' density and the output
        for name in ("rho", "E", "nu"):
            object.__setattr__(self, name, finite_number(f"Rigid {name}", getattr(self, name)))
        non_negative_number("Rigid rho", self.rho)

    @property
    def lame(self) -> tuple[float, float]:
        return 0.0, 0.0


def is_rigid(material) -> bool:
    return isinstance(material, Rigid)
