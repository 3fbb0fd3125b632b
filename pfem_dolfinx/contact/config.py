"""Contact laws between bodies: the scene's default and per-pair overrides."""
from dataclasses import dataclass, replace

from ..materials import is_rigid
from ..validation import finite_number, positive_number

DEFAULT_PENALTY_FACTOR = 10.0


def contact_modulus(material_a, material_b) -> float:
    """E* (Pa) of a body pair: 1/E* = sum over its deformable bodies of (1 - nu^2) / E,
    the plane-strain moduli in series (Hertz's contact modulus); a rigid body
    (pfem.Rigid, whose E is for numerics only) adds no compliance, so against it E* is
    the deformable body's E / (1 - nu^2)."""
    compliance = sum((1.0 - m.nu**2) / m.E for m in (material_a, material_b) if not is_rigid(m))
    if compliance <= 0.0:
        raise ValueError("contact between two rigid bodies has no stiffness scale")
    return 1.0 / compliance


@dataclass(frozen=True)
class Contact:
    """Augmented-Lagrangian contact with Coulomb friction through the anticipating
    interface mesh (docs/method.md, section 4.3).

    friction: Coulomb coefficient mu (>= 0; 0 skips all friction work).
    penalty: normal penalty modulus E_p (Pa) of the interface strain g/h_c; None means
        `penalty_factor` times the pair's contact modulus E* (`contact_modulus`:
        E / (1 - nu^2) of the deformable body against a rigid one, the two in series
        for two deformable bodies).
    penalty_factor: E_p / E* when `penalty` is None.
    tangential_ratio: E_t / E_p, the tangential (stick) penalty.
    alpha: alpha of the interface test (how far contact is anticipated, in spacings).
    augmentations: at most this many Uzawa updates of the normal multipliers per step
        (0: pure penalty, t_N = E_p <-g> / h_c).
    penetration_tolerance: the updates stop once the deepest penetration is at most this
        fraction of the interface spacing h_c ...
    multiplier_tolerance: ... and the next update would move no element's gap by more
        than this fraction of h_c: max |t_N - lambda_N| <= tol E_p.
    """

    friction: float = 0.0
    penalty: float | None = None
    penalty_factor: float = DEFAULT_PENALTY_FACTOR
    tangential_ratio: float = 0.1
    alpha: float = 1.4
    augmentations: int = 8
    penetration_tolerance: float = 0.01
    # 1e-2 let the edge of a Hertz contact at penalty_factor 1 move by one spacing,
    # 3e-3 and below did not (benchmarks/results/uzawa_tolerance.md)
    multiplier_tolerance: float = 0.001

    def __post_init__(self):
        friction = finite_number("friction", self.friction)
        if friction < 0.0:
            raise ValueError(f"friction must be >= 0, got {friction}")
        object.__setattr__(self, "friction", friction)
        if self.penalty is not None:
            object.__setattr__(self, "penalty", positive_number("penalty", self.penalty, "Pa"))
        object.__setattr__(self, "penalty_factor",
                           positive_number("penalty_factor", self.penalty_factor))
        object.__setattr__(self, "tangential_ratio",
                           positive_number("tangential_ratio", self.tangential_ratio))
        if finite_number("contact alpha", self.alpha) <= 1.0:
            raise ValueError(f"contact alpha must be > 1, got {self.alpha}")
        n = self.augmentations
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise ValueError(f"augmentations must be an int >= 0, got {n!r}")
        for name in ("penetration_tolerance", "multiplier_tolerance"):
            object.__setattr__(self, name, positive_number(name, getattr(self, name)))

    def with_(self, **changes) -> "Contact":
        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    def normal_penalty(self, material_a, material_b) -> float:
        """E_p (Pa) between bodies of these materials."""
        if self.penalty is not None:
            return self.penalty
        return self.penalty_factor * contact_modulus(material_a, material_b)
