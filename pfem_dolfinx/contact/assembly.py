"""Contact terms assembled by hand into the SNES residual Vec and Jacobian Mat.

The interface elements (P; Q1, Q2) are also cells of the step's dolfinx mesh (tagged
apart from the bodies' cells and excluded from the bulk integrals). So the partitioner
places each element on one rank together with its three particles (owned or ghost),
and the default sparsity pattern already holds their couplings: the element vectors
and matrices of law.py go in with local indices, no pattern enlargement needed.
"""
from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from ..keys import ordered_triple_keys
from .law import contact_response, normal_gap_gradient, total_contact_force

# A Newton iterate may press a slave at most this far behind a face (times h_c): an
# element open at the iterate adds no stiffness to its linearisation, so the full step
# can carry its slave deep behind the face; the next iterate then pushes it back out
# with the penalty force of that depth, and the contact set cycles
# (benchmarks/results/contact_step_limit.md)
STEP_PENETRATION = 0.1
MIN_STEP_SCALE = 0.05      # a step is never cut below this fraction (no stalled Newton)


def penetration_step_scale(x: np.ndarray, step: np.ndarray, h_c: np.ndarray) -> float:
    """The largest s in (0, 1] with which the step x -> x + s step (element positions
    and their change, (E, 6), m) carries no slave, by its linearised gap
    g + s dg/dx . step, deeper than STEP_PENETRATION h_c (m) behind a face it is in
    front of, or shallower behind, at x; 1 when no element is so limited."""
    gap, gradient = normal_gap_gradient(x)
    change = np.einsum("ei,ei->e", gradient, step)
    limit = -STEP_PENETRATION * np.asarray(h_c, dtype=np.float64)
    limited = (gap > limit) & (gap + change < limit)
    if not limited.any():
        return 1.0
    return float(np.min((gap[limited] - limit[limited]) / -change[limited]))


@dataclass
class InterfaceData:
    """The step's interface elements with their law parameters (same on every rank)."""

    nodes: np.ndarray          # (E, 3) particles [P, Q1, Q2]
    pair: np.ndarray           # (E, 2) bodies (of P, of Q1-Q2)
    penalty: np.ndarray        # (E,) normal penalty E_p (Pa)
    friction: np.ndarray       # (E,) Coulomb mu
    tangential_penalty: np.ndarray  # (E,) E_t (Pa)
    # (E,) tangential multiplier lambda_T the step starts from: last step's t_T (Pa)
    traction_start: np.ndarray
    characteristic_length: np.ndarray  # (E,) h_c of the interface strain g / h_c (m)
    # (E,) length of boundary the element's force acts on (m; axisymmetric: the area it
    # sweeps about the axis, m^2, so that forces are in N)
    tributary_length: np.ndarray
    # (E,) normal multiplier lambda_N the step starts from (Pa): last step's t_N
    multiplier_start: np.ndarray = None
    # (E,) Uzawa tolerance on the deepest penetration <-g_N> / h_c
    penetration_tolerance: np.ndarray = None
    # Uzawa tolerance on max |t - lambda| / penalty over the interface, normal and
    # tangential (the gap or stick-slip change of the next update, per h_c)
    multiplier_tolerance: float = 0.001
    max_augmentations: int = 0    # Uzawa updates per step at most (0: pure penalty)

    def __post_init__(self):
        n = len(self.nodes)
        if self.multiplier_start is None:
            self.multiplier_start = np.zeros(n)
        if self.penetration_tolerance is None:
            self.penetration_tolerance = np.full(n, 0.01)

    def __len__(self):
        return len(self.nodes)

    @classmethod
    def empty(cls):
        z = np.zeros(0)
        return cls(np.zeros((0, 3), np.int64), np.zeros((0, 2), np.int64), z, z, z, z, z, z)

    def face_keys(self, n_particles):
        """(slave, Q1, Q2) identity of each element, to carry friction and multiplier
        history."""
        return ordered_triple_keys(self.nodes, n_particles)


@dataclass
class AugmentationState:
    """The Uzawa loop of one step (all ranks): augmentations done; at the last converged
    solve the deepest penetration max <-g_N> / h_c, the multiplier change
    max |t - lambda| / penalty (normal and tangential: the gap or stick slip the next
    update would make, per h_c), and whether both met their tolerances; the Newton
    iterations of each solve."""

    augmentations: int = 0
    penetration: float = 0.0
    multiplier_change: float = 0.0
    converged: bool = True
    newton_iterations: list = field(default_factory=list)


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
        self.start_multipliers()

    def start_multipliers(self):
        """lambda_N and lambda_T of the owned elements <- the step-start values (Pa)."""
        self.multiplier = self.interface.multiplier_start[self.elements].copy()
        self.tangential_multiplier = self.interface.traction_start[self.elements].copy()
        self.augmentation = AugmentationState()

    def augment(self):
        """The Uzawa update lambda_N <- t_N, lambda_T <- t_T of the last response (Pa)."""
        self.multiplier = self.last.normal_traction.copy()
        self.tangential_multiplier = self.last.tangential_traction.copy()
        self.augmentation.augmentations += 1

    def measure(self, comm) -> AugmentationState:
        """Collective: record in `augmentation` the deepest penetration <-g_N> / h_c and
        the multiplier change max(|t_N - lambda_N| / E_p, |t_T - lambda_T| / E_t) of the
        last response, and whether they meet the tolerances."""
        i, r = self.elements, self.last
        local = np.zeros(3)    # penetration / tolerance, multiplier change, penetration
        if r is not None and len(self):
            d = self.interface
            depth = np.maximum(-r.normal_gap, 0.0) / d.characteristic_length[i]
            # the next update lambda_N <- t_N moves the element's gap by at most
            # |t_N - lambda_N| h_c / E_p (the interface spring in series with the bodies)
            change = np.abs(r.normal_traction - self.multiplier) / d.penalty[i]
            if d.friction[i].any():     # likewise the stick slip of the step, per h_c
                change = np.maximum(change, np.abs(
                    r.tangential_traction - self.tangential_multiplier) / d.tangential_penalty[i])
            local[:] = (depth / d.penetration_tolerance[i]).max(), change.max(), depth.max()
        comm.Allreduce(MPI.IN_PLACE, local, op=MPI.MAX)
        ratio, change, penetration = (float(v) for v in local)
        state = self.augmentation
        state.penetration = penetration
        state.multiplier_change = change
        state.converged = bool(ratio <= 1.0 and change <= self.interface.multiplier_tolerance)
        return state

    def __len__(self):
        return len(self.elements)

    def step_scale(self, du_particles: np.ndarray, step_particles: np.ndarray,
                   comm) -> float:
        """Collective: penetration_step_scale of the Newton step du -> du + step (per
        element node, (e, 6), m) over every rank's elements, at least MIN_STEP_SCALE."""
        scale = 1.0
        if len(self):
            scale = penetration_step_scale(
                self.x_start + du_particles, step_particles,
                self.interface.characteristic_length[self.elements])
        return max(comm.allreduce(scale, op=MPI.MIN), MIN_STEP_SCALE)

    def response(self, du_particles: np.ndarray):
        """Contact law at x_start + du (du per element node, (e, 6))."""
        i = self.elements
        d = self.interface
        self.last = contact_response(
            self.x_start + du_particles, self.x_start, d.penalty[i],
            friction_coefficient=d.friction[i], tangential_penalty=d.tangential_penalty[i],
            tangential_traction_start=self.tangential_multiplier,
            characteristic_length=d.characteristic_length[i], tributary_length=d.tributary_length[i],
            normal_multiplier=self.multiplier)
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

    def tractions(self, comm):
        """(elements (K,), tractions (K, 2): t_T and t_N (Pa)) of all ranks, the next
        step's friction history and starting multipliers."""
        t = (np.column_stack([self.last.tangential_traction, self.last.normal_traction])
             if self.last is not None and len(self) else np.zeros((0, 2)))
        parts = comm.allgather((self.elements, t))
        return (np.concatenate([p[0] for p in parts]).astype(np.int64),
                np.concatenate([p[1] for p in parts]).reshape(-1, 2))
