"""Particle insertion and removal between steps, as one small object with its own state.

The rules are insertion.py's (a Refinement's insertion and removal, and the coincidence
rule); this is their driver: rank 0 plans on the alpha shape of the current cloud, every
rank applies the same plan to its replicated ParticleState, and the renumbering is kept
until the next mesh has carried the cells' history over it.
"""
import logging
from dataclasses import dataclass

import numpy as np

from ..parallel import on_rank0
from .insertion import (Refinement, close_pairs, coincident_removals, mass_receivers,
                        refinement_plan, renumbered_cell_state)

__all__ = ["Renumbering", "Refiner"]

log = logging.getLogger("pfem_dolfinx")


@dataclass(frozen=True)
class Renumbering:
    """What a refinement did to the particle ids: old_to_new (N_old,) the new id of each
    old particle (-1: removed); edges (E, 2) the split edges over old ids; midpoints (E,)
    the new ids of their midpoints."""

    old_to_new: np.ndarray
    edges: np.ndarray
    midpoints: np.ndarray

    @property
    def n_old(self) -> int:
        return len(self.old_to_new)

    def cell_state(self, cells, values):
        """An old mesh's body cells (M, 3) and their state (M, k) over the new ids: the
        surviving cells and the two halves of each bisected one (insertion.py)."""
        return renumbered_cell_state(cells, values, self.old_to_new, self.edges,
                                     self.midpoints)


class Refiner:
    """Insertion and removal (rule: a Refinement or None) on the bodies `refined`
    ((bodies,) bool; default: all the deformable ones) and the coincidence rule
    (coincident_distance, spacings; 0: off) on the deformable bodies (deformable
    (bodies,) bool). `renumbering` holds the last refinement's Renumbering until the
    next mesh takes it (take())."""

    def __init__(self, comm, rule: Refinement | None, coincident_distance: float,
                 deformable: np.ndarray, refined: np.ndarray | None = None):
        self.comm, self.rule = comm, rule
        self.coincident_distance = coincident_distance
        self.deformable = np.asarray(deformable, bool)
        self.refined = (self.deformable if refined is None
                        else np.asarray(refined, bool) & self.deformable)
        if rule is not None and not self.refined.any():
            self.rule = None          # no body to refine: the plain coincidence rule
        self.renumbering: Renumbering | None = None

    @property
    def active(self) -> bool:
        return self.rule is not None or self.coincident_distance > 0.0

    def take(self) -> Renumbering | None:
        """The pending renumbering, handed over once (the new mesh carries it)."""
        renumbering, self.renumbering = self.renumbering, None
        return renumbering

    def _coincident_pairs(self, p) -> dict:
        """Collective, on more than one rank: each deformable body's close pairs for the
        coincidence rule, searched by all ranks (each its slab of the cloud)."""
        if self.coincident_distance == 0.0 or self.comm.size == 1:
            return {}
        return {i: close_pairs(p.x[p.body_slice(i)], p.h[p.body_slice(i)],
                               self.coincident_distance, self.comm)
                for i in np.flatnonzero(self.deformable)}

    def _plan(self, p, remesher, step, pairs):
        """Rank 0: (edges, removed, mass shares, mass receivers, coincident count) or
        None. Leaves remesher.pending the triangulation Step I may take (None if the
        cloud changes)."""
        coincident = coincident_removals(p, self.deformable, self.coincident_distance, pairs)
        if self.rule is None:
            if len(coincident) == 0:
                return None
            remesher.pending = None      # the cloud changes
            return (np.zeros((0, 2), np.int64), coincident, np.zeros((0, 2)),
                    mass_receivers(p.x, p.body, coincident), len(coincident))
        # the initial overlap check's, on the first step (the cloud has not moved)
        triangulation = remesher.pending or remesher.triangulate(p, step=step)
        found = refinement_plan(p, triangulation, self.refined, self.rule, coincident)
        # nothing to do: Step I takes this triangulation rather than redo it
        remesher.pending = triangulation if found is None else None
        if found is None:
            return None
        return (*found, mass_receivers(p.x, p.body, found[1]), len(coincident))

    def refine(self, p, remesher, step, n_bodies):
        """Collective, before Step I of step `step`: (the refined ParticleState, the
        refined bodies) or None if nothing changes. The renumbering is kept (take())."""
        if not self.active:
            return None
        pairs = self._coincident_pairs(p)
        found = on_rank0(self.comm, lambda: self._plan(p, remesher, step, pairs))
        if found is None:
            return None
        edges, removed, shares, receivers, n_coincident = found
        if n_coincident:
            log.info("step %d: %d near-coincident particle(s) removed (closer than %g h)",
                     step, n_coincident, self.coincident_distance)
        refined, old_to_new, midpoints = p.refined(removed, edges, n_bodies, shares, receivers)
        if self.rule is not None:
            log.info("step %d: %d particle(s) inserted, %d removed (now %d)",
                     step, len(edges), len(removed), len(refined.x))
        self.renumbering = Renumbering(old_to_new, edges, midpoints)
        return refined, np.unique(p.body[np.concatenate([edges.ravel(), removed])])

    def due(self, p, shapes) -> bool:
        """Rank 0: whether the insertion and removal rule would change the cloud."""
        if self.rule is None:
            return False
        coincident = coincident_removals(p, self.deformable, self.coincident_distance)
        return refinement_plan(p, shapes, self.refined, self.rule, coincident) is not None
