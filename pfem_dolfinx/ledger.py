"""The run's books: what the committed steps leave behind, kept by one owner.

Simulation writes a Ledger at the end of every step (Steps II-III, simulation.py) and
reads it for its queries (reaction, contact_force, mass_balance); a checkpoint pickles it
whole. Every field is replicated on all ranks.
"""
from dataclasses import dataclass, field

import numpy as np

from .remesh.insertion import remap_keys

__all__ = ["Ledger"]


@dataclass
class Ledger:
    """history: the StepRecords of the committed steps; external_work: the work of
    gravity and supports since t = 0 (J/m; the supports' work sum F . du with their
    end-of-step forces); plastic_work: the plastic work of all bodies since t = 0, sum of
    sigma_{n+1} : deps_p over cells and steps (J/m; axisymmetric scenes: J); reactions (bodies, 2): the last step's total support force on
    each body at its end, t_{n+1} (N/m; the end-of-step balance, also under
    generalized-alpha, StepProblem.support_forces); particle_reactions (N, 2): per
    particle (N/m, 0 where free); contact_forces: per body pair (i, j) the last step's contact force on i
    by j (N/m); friction_history: (sorted interface-face keys, tangential tractions) of
    the last step, which the next interface mesh starts from, or None."""

    history: list = field(default_factory=list)
    external_work: float = 0.0
    plastic_work: float = 0.0
    reactions: np.ndarray = None
    particle_reactions: np.ndarray = None
    contact_forces: dict = field(default_factory=dict)
    friction_history: tuple | None = None

    @classmethod
    def empty(cls, n_bodies: int, n_particles: int) -> "Ledger":
        return cls(reactions=np.zeros((n_bodies, 2)),
                   particle_reactions=np.zeros((n_particles, 2)))

    def renumber(self, old_to_new, n_old: int, n_new: int):
        """Carry the per-particle entries over a refinement (old_to_new (n_old,): new id
        of each old particle, -1 if removed)."""
        kept = old_to_new >= 0
        reactions = np.zeros((n_new, 2))
        reactions[old_to_new[kept]] = self.particle_reactions[kept]
        self.particle_reactions = reactions
        if self.friction_history is not None:
            keys, tractions = self.friction_history
            keys, alive = remap_keys(keys, old_to_new, 3, n_old, n_new)
            order = np.argsort(keys)
            self.friction_history = (keys[order], tractions[alive][order])
