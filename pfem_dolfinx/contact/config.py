"""Contact laws between bodies: the scene's default and per-pair overrides."""
from dataclasses import dataclass, replace

from ..validation import finite_number, positive_number


@dataclass(frozen=True)
class Contact:
    """Penalty contact with Coulomb friction through the anticipating interface mesh.

    friction: Coulomb coefficient mu (>= 0; 0 skips all friction work).
    penalty: normal penalty modulus E_p (Pa) of the interface strain g/h_c; None means
        `penalty_factor` times the larger Young's modulus of the two (deformable) bodies.
    tangential_ratio: E_t / E_p, the tangential (stick) penalty.
    alpha: alpha of the interface test (how far contact is anticipated, in spacings).
    """

    friction: float = 0.0
    penalty: float | None = None
    penalty_factor: float = 100.0
    tangential_ratio: float = 0.1
    alpha: float = 1.4

    def __post_init__(self):
        friction = finite_number("friction", self.friction)
        if friction < 0.0:
            raise ValueError(f"friction must be >= 0, got {friction}")
        object.__setattr__(self, "friction", friction)
        if self.penalty is not None:
            object.__setattr__(self, "penalty", positive_number("penalty", self.penalty, "Pa"))
        positive_number("penalty_factor", self.penalty_factor)
        positive_number("tangential_ratio", self.tangential_ratio)
        if finite_number("contact alpha", self.alpha) <= 1.0:
            raise ValueError(f"contact alpha must be > 1, got {self.alpha}")

    def with_(self, **changes) -> "Contact":
        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    def normal_penalty(self, E_a: float, E_b: float) -> float:
        return self.penalty if self.penalty is not None else self.penalty_factor * max(E_a, E_b)
