"""Particle state: the Lagrangian material points that carry the solution between meshes.

Every rank holds the whole state (replicated numpy arrays, creation order of the bodies):
remeshing runs on rank 0 from it, and users read it on any rank without communication.
The particle count may change (insertion and removal, remesh/insertion.py): each body's
particles stay contiguous, and the supports and loads are per-particle tags that the
inserted particles inherit.
"""
from dataclasses import dataclass, field

import numpy as np


@dataclass
class ParticleState:
    """Arrays over all N particles of all bodies (SI units).

    x0: initial positions (m); x: current positions (m); v: velocities (m/s);
    a: accelerations (m/s^2); stress: Cauchy stress, Mandel [xx, yy, zz, sqrt2 xy] (Pa);
    body: body index of each particle; h: nominal spacing (m) for the alpha-shape test;
    eps_p: equivalent plastic strain; rho: the particle's mass density m / V on its last
    mesh (kg/m^3; V its tributary area, pfem_dolfinx/mass.py); mass: the particle's mass
    (kg per m of thickness), fixed from the first mesh on (None before it) and moved, not
    interpolated, by insertion and removal;
    support_mask (N, S) bool: particle in the k-th support of the scene (bodies in order,
    each body's supports in order); load_mask (N, L) bool: particle selected by the k-th
    boundary load; offsets (n_bodies + 1,): each body's rows are offsets[i]:offsets[i+1].
    """

    x0: np.ndarray
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    stress: np.ndarray
    body: np.ndarray
    h: np.ndarray
    eps_p: np.ndarray = None
    rho: np.ndarray = None
    mass: np.ndarray = None
    support_mask: np.ndarray = None
    load_mask: np.ndarray = None
    offsets: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int64))

    @classmethod
    def from_bodies(cls, bodies) -> "ParticleState":
        points = [b.points for b in bodies]
        counts = np.array([len(p) for p in points], dtype=np.int64)
        x0 = np.concatenate(points)
        n = len(x0)
        return cls(
            x0=x0, x=x0.copy(),
            v=np.concatenate([np.zeros((len(b.points), 2)) if b.velocity is None
                              else b.velocity for b in bodies]),
            a=np.zeros((n, 2)),
            stress=np.zeros((n, 4)),
            body=np.repeat(np.arange(len(bodies)), counts),
            h=np.concatenate([np.broadcast_to(np.asarray(b.spacing, np.float64), (len(b.points),))
                              for b in bodies]),
            eps_p=np.zeros(n),
            rho=np.repeat([b.material.rho for b in bodies], counts).astype(np.float64),
            support_mask=_membership(bodies, counts, lambda b: [s.particles for s in b.supports]),
            load_mask=_membership(bodies, counts,
                                  lambda b: [np.flatnonzero(load.selected) for load in b.loads]),
            offsets=np.concatenate([[0], np.cumsum(counts)]),
        )

    def body_slice(self, index: int) -> slice:
        return slice(int(self.offsets[index]), int(self.offsets[index + 1]))

    def protected(self) -> np.ndarray:
        """(N,) bool: supported or loaded (never removed by a refinement)."""
        return self.support_mask.any(axis=1) | self.load_mask.any(axis=1)

    def refined(self, removed, edges, n_bodies, shares, receivers):
        """(the state with the particles `removed` (global ids) dropped and one inserted
        at the midpoint of each of `edges` (E, 2), every field its P1 interpolant but the
        masses, which are moved (shares (E, 2) of the ends' masses to the midpoints,
        each removed particle's to its receiver (R,)); old_to_new (N,) new id of each old
        particle, -1 if removed; the new ids of the midpoints); remesh/insertion.py
        refined_arrays and refined_masses."""
        from .remesh.insertion import refined_arrays, refined_masses
        arrays = {k: v for k, v in self.__dict__.items()
                  if k not in ("body", "offsets", "mass")}
        new, body, old_to_new, midpoints = refined_arrays(arrays, self.body, removed, edges)
        if self.mass is not None:
            new["mass"] = refined_masses(self.mass, edges, shares, removed, receivers,
                                         old_to_new, midpoints)
        counts = np.bincount(body, minlength=n_bodies)
        state = ParticleState(**new, body=body, offsets=np.concatenate([[0], np.cumsum(counts)]))
        return state, old_to_new, midpoints

    def copy(self) -> "ParticleState":
        return ParticleState(**{k: None if v is None else np.copy(v)
                                for k, v in self.__dict__.items()})


def _membership(bodies, counts, sets_of):
    """(N, K) bool: column k marks the particles of the k-th set over all bodies (sets_of
    gives each body's sets as arrays of its local particle indices)."""
    offsets = np.concatenate([[0], np.cumsum(counts)])
    columns = [offset + ids for body, offset in zip(bodies, offsets) for ids in sets_of(body)]
    mask = np.zeros((int(offsets[-1]), len(columns)), bool)
    for k, ids in enumerate(columns):
        mask[ids, k] = True
    return mask
