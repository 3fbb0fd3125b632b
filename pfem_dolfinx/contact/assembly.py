"""Contact terms assembled by hand into the SNES residual Vec and Jacobian Mat.

The interface elements (P; Q1, Q2) are also cells of the step's dolfinx mesh (tagged
apart from the bodies' cells and excluded from the bulk integrals). So the partitioner
places each element on one rank together with its three particles (owned or ghost),
and the default sparsity pattern already holds their couplings: the element vectors
and matrices of law.py go in with local indices, no pattern enlargement needed.
"""
from dataclasses import dataclass

import numpy as np
from petsc4py import PETSc

from ..keys import ordered_triple_keys
from .law import contact_response, total_contact_force


@dataclass
class InterfaceData:
    """The step's interface elements with their law parameters (same on every rank)."""

    nodes: np.ndarray          # (E, 3) particles [P, Q1, Q2]
    pair: np.ndarray           # (E, 2) bodies (of P, of Q1-Q2)
    penalty: np.ndarray        # (E,) normal penalty E_p (Pa)
    friction: np.ndarray       # (E,) Coulomb mu
    tangential_penalty: np.ndarray  # (E,) E_t (Pa)
    traction_start: np.ndarray  # (E,) tangential traction carried from the last step (Pa)
    characteristic_length: np.ndarray  # (E,) h_c of the interface strain g / h_c (m)
    tributary_length: np.ndarray  # (E,) length of boundary the element's force acts on (m)

    def __len__(self):
        return len(self.nodes)

    @classmethod
    def empty(cls):
        z = np.zeros(0)
        return cls(np.zeros((0, 3), np.int64), np.zeros((0, 2), np.int64), z, z, z, z, z, z)

    def face_keys(self, n_particles):
        """(slave, Q1, Q2) identity of each element, to carry friction history."""
        return ordered_triple_keys(self.nodes, n_particles)


class ContactAssembler:
    """The interface elements owned by this rank, and their residual/Jacobian terms."""

    def __init__(self, interface: InterfaceData, element_of_cell: np.ndarray,
                 particle_dofs: np.ndarray, x_start: np.ndarray, constrained: np.ndarray):
        """element_of_cell: interface element index of each owned contact cell;
        particle_dofs (N, 2): local unknown dofs of each particle (-1 if not local);
        x_start (N, 2): step-start particle positions; constrained: bool per local dof."""
        self.elements = np.sort(element_of_cell)
        self.interface = interface
        nodes = interface.nodes[self.elements]
        self.dofs = particle_dofs[nodes].reshape(-1, 6).astype(np.int32)
        self.nodes = nodes
        # Element coordinates relative to the slave's step-start position: the law is
        # translation invariant, and x_start + du rounded at |x| ~ the domain size put a
        # floor of eps |x| E_p / h_c under the contact forces that a stiff penalty (1000 E)
        # lifts above the SNES atol; relative to P the rounding is eps * (element size).
        x_start = x_start[nodes].reshape(-1, 6)
        self.x_start = x_start - np.tile(x_start[:, :2], 3)
        free = ~constrained[self.dofs] & (self.dofs >= 0)
        self.rows = np.where(free, self.dofs, -1).astype(np.int32)   # PETSc skips -1
        self.last = None

    def __len__(self):
        return len(self.elements)

    def response(self, du_particles: np.ndarray):
        """Contact law at x_start + du (du per element node, (e, 6))."""
        i = self.elements
        d = self.interface
        self.last = contact_response(
            self.x_start + du_particles, self.x_start, d.penalty[i],
            friction_coefficient=d.friction[i], tangential_penalty=d.tangential_penalty[i],
            tangential_traction_start=d.traction_start[i],
            characteristic_length=d.characteristic_length[i], tributary_length=d.tributary_length[i])
        return self.last

    def add_residual(self, local_array: np.ndarray):
        """Add the element forces into the ghosted local form of the residual Vec."""
        if len(self):
            np.add.at(local_array, self.dofs.ravel(), self.last.residual.ravel())

    def add_jacobian(self, A: PETSc.Mat):
        """Add the element stiffness (rows/cols of constrained dofs dropped) with ADD."""
        if len(self):
            A.setValuesLocalRCV(self.rows, self.rows, self.last.jacobian.reshape(-1, 36),
                                addv=PETSc.InsertMode.ADD_VALUES)

    def energy(self, comm) -> float:
        """Stored normal penalty energy (J/m)."""
        local = float(self.last.normal_energy.sum()) if self.last is not None and len(self) else 0.0
        return comm.allreduce(local)

    def force_between(self, comm, on_body, by_body) -> np.ndarray:
        """Total contact force (N/m) body `by_body` exerts on body `on_body`."""
        local = np.zeros(2)
        if self.last is not None and len(self):
            local = total_contact_force(self.last.residual, self.interface.pair[self.elements],
                                        on_body, by_body)
        return comm.allreduce(local)

    def tangential_tractions(self, comm):
        """(elements, tractions) of all ranks, for the next step's friction history."""
        t = self.last.tangential_traction if self.last is not None and len(self) else np.zeros(0)
        parts = comm.allgather((self.elements, np.asarray(t)))
        return (np.concatenate([p[0] for p in parts]).astype(np.int64),
                np.concatenate([p[1] for p in parts]))
