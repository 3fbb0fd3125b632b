"""Material parameter sets (validated, immutable). Units: Pa, kg/m^3."""
from dataclasses import dataclass

from .validation import finite_number, positive_number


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
