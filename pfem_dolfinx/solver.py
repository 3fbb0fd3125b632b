"""One mesh's nonlinear problem: dof maps, supports, constitutive update, PETSc SNES.

SNES (newtonls, exact Jacobian) calls the residual before the Jacobian at every iterate;
the residual callback first returns the trial stresses of plastic cells to their yield
surfaces (numpy, vectorised per material), so the consistent tangent P_q = D_alg C_el^-1
the Jacobian reads always belongs to the current iterate. A dilatant Drucker-Prager body
in the mixed formulation returns at the pressure of theta and hands its plastic volume
change eta_bar dgamma and g_q = d(eta_bar dgamma)/d sigma_tr to the theta rows
(forms/momentum.py).
"""
import logging
from dataclasses import dataclass

import numpy as np
from dolfinx import fem, la
from dolfinx import mesh as dmesh
from dolfinx.fem.petsc import (apply_lifting, assemble_matrix, assemble_vector, create_matrix,
                               create_vector, set_bc)
from mpi4py import MPI
from petsc4py import PETSc

from .compiled_forms import CompiledForms, Fields, Spaces
from .forms.mandel import elastic_tangent
from .contact.assembly import ContactAssembler, InterfaceData
from .contact.augmentation import augmented_solve
from .mesh import ParticleMesh, node_to_dof_block
from .newton import Newton
from .packing import PackedCoefficients
from .keys import cell_keys, lookup
from .transfer import gauss_values_from_particles
from .remesh.alpha_shape import cell_measures, triangle_areas

# Newton with a secant line search and MUMPS LU. QAMD ordering: every new mesh needs a
# new MUMPS analysis, and QAMD's is several times faster than the automatic choice's for
# factors as fast (benchmarks/results/solver_options.md).
DEFAULT_PETSC_OPTIONS = {
    "snes_type": "newtonls",
    "snes_linesearch_type": "l2",      # secant line search: stick-slip switches and stiff contact need one
    "snes_rtol": 1e-10,
    "snes_stol": 0.0,
    "snes_max_it": 25,
    "ksp_type": "preonly",
    "pc_type": "lu",
    "pc_factor_mat_solver_type": "mumps",
    "mat_mumps_icntl_7": 6,            # QAMD fill-in ordering
}
# Without contact or plasticity the residual is smooth: Newton takes full steps, which
# backtracking accepts at one residual each, and the tangent changes little, so it is
# refreshed every eighth iterate, across steps (benchmarks/results/solver_options.md).
SMOOTH_PROBLEM_OPTIONS = {"snes_linesearch_type": "bt", "snes_lag_jacobian": 8,
                          "snes_lag_jacobian_persists": "true"}
# The smooth displacement tangent, K + M / (beta dt^2), is diagonally dominant and nearly
# symmetric: unscaled LDL^T factors of its symmetric part suffice, the residual staying
# exact (benchmarks/results/solver_options.md; not for u-theta). Double-precision factors:
# with MUMPS's single-precision ones (pc_precision "single", 7-13 % faster steps at
# 1e4-1e5 particles) the resident memory grows by 140 bytes per solve, without end
# (PETSc 3.25's mixed-precision MUMPS; benchmarks/results/faults_audit.md, "Memory").
SMOOTH_DISPLACEMENT_MUMPS = {"mat_mumps_icntl_8": 0, "snes_lag_jacobian": 16,
                             "pc_type": "cholesky"}
# On one rank and up to this many unknowns PETSc's own LU (quotient minimum degree, no
# pivoting: the smooth tangent is dominated by stiffness and mass) factorises faster
# than MUMPS (benchmarks/results/solver_options.md).
SMALL_PROBLEM_UNKNOWNS = 8000
SMALL_PROBLEM_LU = {"pc_factor_mat_solver_type": "petsc", "pc_factor_mat_ordering_type": "qmd"}
# Factorisation options: they go to the factor (and, on rank 0 alone, to the inner PC
# of PCTELESCOPE), not to the outer PC.
log = logging.getLogger("pfem_dolfinx")


@dataclass
class SupportDofs:
    """Dirichlet data on this rank: blocks prescribed in both components (values from
    the Function g on V) and component-wise zero supports."""

    blocks_all: np.ndarray                 # local V dof blocks, both components prescribed
    particles_all: np.ndarray              # their particle indices
    blocks_by_component: list[np.ndarray]  # [x-only blocks, y-only blocks], value 0


@dataclass
class PlasticGroup:
    """The local cells of one plastic body and its material (with return_mapping)."""

    material: object
    cells: np.ndarray
    elastic_compliance: np.ndarray         # C_el^{-1} (4, 4), Mandel
    # eta_bar where the plastic volume change goes to the mixed formulation's
    # volumetric constraint (dilatant Drucker-Prager, mixed), else 0
    volumetric_flow: float = 0.0


@dataclass(frozen=True, eq=False)
class EndOfStep:
    """A converged step on one mesh, this rank's part (StepProblem.end_of_step): what
    Steps II and III, the diagnostics and StepProblem.advance take."""

    du: np.ndarray            # (blocks, 2) displacement increment per local dof block (m)
    v: np.ndarray             # (blocks, 2) v_{n+1} (m/s)
    a: np.ndarray             # (blocks, 2) a_{n+1} (m/s^2)
    particles: np.ndarray     # (blocks,) particle of each block
    n_owned: int              # the first n_owned blocks are this rank's
    sigma: np.ndarray         # (cells, 4) sigma_{n+1} per local cell, Mandel (Pa)
    dsigma: np.ndarray        # (cells, 4) its increment over the step (Pa)
    deps_p: np.ndarray        # (cells,) increment of the equivalent plastic strain
    areas: np.ndarray         # (cells,) end-of-step areas (m^2/m; axisymmetric: volumes,
    #                           m^3; 1 on interface cells)
    density: np.ndarray       # (cells,) rho_{n+1} (kg/m^3; 0 on interface cells)
    # end-of-step support forces (StepProblem.support_forces): (bodies, 2) on each body's
    # supports, all ranks; (n_owned, 2) per owned block, 0 where free (N/m)
    support_force: np.ndarray | None
    particle_support_force: np.ndarray
    work: float               # work of gravity and supports over the step, all ranks (J/m)
    # (cells,) plastic work sigma_{n+1} : deps_p of the step per cell, deps_p =
    # C^-1 (sigma_tr - sigma_{n+1}) (J/m; axisymmetric: J; 0 on elastic and interface cells)
    plastic_work: np.ndarray = None

    def owned(self):
        """(particle ids, du, v_{n+1}, a_{n+1}) of the owned blocks (copies)."""
        n = self.n_owned
        return (self.particles[:n].copy(), self.du[:n].copy(), self.v[:n].copy(),
                self.a[:n].copy())


class StepProblem:
    """Spaces, fields, bound forms, Dirichlet conditions and the SNES of one mesh."""

    def __init__(self, forms: CompiledForms, pmesh: ParticleMesh, particle_body: np.ndarray,
                 materials: list, supports, load_selections, n_particles: int,
                 petsc_options: dict, prefix: str, mixed_bodies: np.ndarray,
                 interface: InterfaceData | None = None, x_start: np.ndarray | None = None,
                 cell_density: np.ndarray | None = None, factor_on_rank0: bool = False):
        self.pmesh, self.comm = pmesh, pmesh.mesh.comm
        self.mixed, self.axisymmetric = forms.mixed, forms.axisymmetric
        self._dt_constant = forms.constants["dt"]
        self._keep_step_start_loads = forms.keep_step_start_loads
        self.spaces = Spaces.on(pmesh.mesh, forms.mixed)
        self.fields = Fields.on(self.spaces)
        V = self.spaces.V
        self.n2d = node_to_dof_block(pmesh.mesh, V)
        self.n_owned_blocks = V.dofmap.index_map.size_local
        self.block_particle = np.empty(len(self.n2d), np.int64)
        self.block_particle[self.n2d] = pmesh.node_particle
        self.particle_body = particle_body
        cell_bodies = particle_body[pmesh.cell_particles]
        self.body_cell = (cell_bodies == cell_bodies[:, :1]).all(axis=1)   # else interface
        n_own = pmesh.n_owned_cells
        self.owned_body_cells = np.flatnonzero(self.body_cell[:n_own]).astype(np.int32)
        self._set_cell_material(materials, mixed_bodies, cell_density)
        self.forms = forms.bind(self.spaces, self.fields, self.owned_body_cells,
                                np.flatnonzero(~self.body_cell[:n_own]).astype(np.int32),
                                self._load_facets(load_selections), dilatant=self.dilatant)
        self.support_dofs = self._support_dofs(supports, n_particles)
        self.g = fem.Function(V)          # prescribed increments on supported blocks
        self.bcs = self._dirichlet_conditions()
        self._bc_dofs = np.unique(np.concatenate(
            [bc.dof_indices()[0] for bc in self.bcs] + [np.zeros(0, np.int32)]))
        self._bc_values = np.zeros(len(self._bc_dofs))
        self.particle_block = np.full(n_particles, -1, np.int64)
        self.particle_block[self.block_particle] = np.arange(len(self.block_particle))
        self.contact = self._contact_assembler(interface, x_start, n_particles)
        # within a solve only the unknown and the returned stress and tangent change
        changing = [self.fields.unknown, self.fields.sigma_q, self.fields.tangent_q]
        if self.dilatant:
            changing += [self.fields.volume_q, self.fields.volume_tangent_q]
        self._residual_coeffs = PackedCoefficients(self.forms.residual, changing)
        self._tangent_coeffs = PackedCoefficients(self.forms.jacobian, changing)
        self.A = create_matrix(self.forms.jacobian)
        self._A_transpose = None     # A^T, for the symmetric part a Cholesky factor takes
        self.b = create_vector(self.spaces.U)
        self._owned_u_dofs = self.spaces.u_dofs[: 2 * self.n_owned_blocks]
        self._last_residual = None
        # ghosted copy of an iterate or a Newton direction for the contact step limit
        self._step_work = None if self.contact is None else self.b.duplicate()
        self.newton = Newton(self.comm, self._residual, self._jacobian, self.b, self.A,
                             petsc_options, prefix, factor_on_rank0,
                             precheck=None if self.contact is None else self._limit_contact_step)
        n_cells = len(pmesh.cell_particles)
        self.eps_p_n = np.zeros(n_cells)          # equivalent plastic strain, step start
        self.eps_p_new = np.zeros(n_cells)
        self._area_n = None
        self._body_cell_nodes = self._orientation = None
        self.transfer_cache = {}     # Step II patches of this mesh (transfer.py)

    # -- set-up ---------------------------------------------------------------------
    def _set_cell_material(self, materials, mixed_bodies, cell_density):
        """Lame constants, density and switches per cell from the body of its particles
        (interface cells: body -1, all zero). cell_density: Lagrangian density per local
        cell (kg/m^3), default the material's."""
        cell_body = np.where(self.body_cell, self.particle_body[self.pmesh.cell_particles[:, 0]], -1)
        self.cell_body = cell_body
        self.dg0_dofs = self.spaces.DG0.dofmap.list[:, 0]
        self.dg4_dofs = self.spaces.DG0_4.dofmap.list[:, 0]
        lame = np.array([m.lame for m in materials])
        plastic = np.array([hasattr(m, "return_mapping") for m in materials])
        values = dict(lmbda=lame[:, 0], mu=lame[:, 1], rho=np.array([m.rho for m in materials]),
                      elastic=(~plastic).astype(float), mixed=mixed_bodies.astype(float))
        for name, per_body in values.items():     # index -1 (interface cells) -> 0
            getattr(self.fields, name).x.array[self.dg0_dofs] = np.append(per_body, 0.0)[cell_body]
        if cell_density is not None:
            self.fields.rho.x.array[self.dg0_dofs] = np.where(self.body_cell, cell_density, 0.0)
        # interface and rigid cells carry no stress: unit moduli keep energies finite
        lame0 = np.vstack([np.where(lame[:, 1:] > 0.0, lame, 1.0), [1.0, 1.0]])
        self.cell_lame = (lame0[cell_body, 0], lame0[cell_body, 1])
        # eta_bar per body where its plastic volume change enters the theta rows; from
        # the materials alone, so that every rank binds the same forms
        volumetric = np.array([getattr(m, "dilatancy_slope", 0.0) if plastic[i] and
                               self.mixed and mixed_bodies[i] else 0.0
                               for i, m in enumerate(materials)])
        self.dilatant = bool((volumetric > 0.0).any())
        self.q1_dofs = self.spaces.Q1.dofmap.list[:, 0]
        self.plastic_groups = [
            PlasticGroup(m, np.flatnonzero(cell_body == i).astype(np.int32),
                         np.linalg.inv(elastic_tangent(m.E, m.nu)), float(volumetric[i]))
            for i, m in enumerate(materials) if plastic[i] and (cell_body == i).any()]
        # collective: a rank without plastic cells (e.g. holding only a rigid tool's cells)
        # must still take part in the trial-stress assembly of the other ranks
        self.any_plastic = self.comm.allreduce(bool(self.plastic_groups), op=MPI.LOR)

    def _load_facets(self, load_selections):
        """Per load: (owned body cell, local facet) pairs, flattened, of the bodies'
        boundary segments whose two particles are both selected. A boundary segment is a
        facet of exactly one body cell (interface cells may share it)."""
        if not load_selections:
            return []
        msh = self.pmesh.mesh
        msh.topology.create_connectivity(1, 2)
        msh.topology.create_connectivity(2, 1)
        c2f = msh.topology.connectivity(2, 1).array.reshape(-1, 3)
        n_facets = msh.topology.index_map(1).size_local + msh.topology.index_map(1).num_ghosts
        body_cells = np.flatnonzero(self.body_cell)
        count = np.bincount(c2f[body_cells].ravel(), minlength=n_facets)
        owned = body_cells[body_cells < self.pmesh.n_owned_cells]
        cell = np.repeat(owned, 3)
        local = np.tile(np.arange(3), len(owned))
        facet = c2f[owned].ravel()
        on_boundary = count[facet] == 1
        cell, local, facet = cell[on_boundary], local[on_boundary], facet[on_boundary]
        facet_particles = self.pmesh.node_particle[
            dmesh.entities_to_geometry(msh, 1, facet.astype(np.int32))]
        out = []
        for selected in load_selections:
            keep = selected[facet_particles].all(axis=1)
            out.append(np.column_stack([cell[keep], local[keep]]).ravel())
        return out

    def _support_dofs(self, supports, n_particles) -> SupportDofs:
        """supports: list of (particle indices, components) over global particle ids."""
        all_mask = np.zeros(n_particles, bool)
        comp_masks = [np.zeros_like(all_mask), np.zeros_like(all_mask)]
        for particles, components in supports:
            if tuple(components) == (0, 1):
                all_mask[particles] = True
            else:
                for c in components:
                    comp_masks[c][particles] = True
        on_block = lambda mask: np.flatnonzero(mask[self.block_particle]).astype(np.int32)
        blocks_all = on_block(all_mask)
        by_component = [np.setdiff1d(on_block(m), blocks_all).astype(np.int32) for m in comp_masks]
        return SupportDofs(blocks_all, self.block_particle[blocks_all], by_component)

    def _dirichlet_conditions(self):
        U, V, u_dofs = self.spaces.U, self.spaces.V, self.spaces.u_dofs
        blocks = self.support_dofs.blocks_all
        if self.mixed:
            v_dofs = np.concatenate([2 * blocks, 2 * blocks + 1]).astype(np.int32)
            bcs = [fem.dirichletbc(self.g, [u_dofs[v_dofs], v_dofs], U.sub(0))]
            component_space = lambda c: U.sub(0).sub(c)
        else:
            bcs = [fem.dirichletbc(self.g, blocks)]
            component_space = lambda c: V.sub(c)
        for c, blocks_c in enumerate(self.support_dofs.blocks_by_component):
            dofs = u_dofs[2 * blocks_c + c].astype(np.int32)
            bcs.append(fem.dirichletbc(np.float64(0.0), dofs, component_space(c)))
        return bcs

    def _contact_assembler(self, interface, x_start, n_particles):
        """Match this rank's owned interface cells to the interface elements."""
        if interface is None or len(interface) == 0:
            return None
        n_own = self.pmesh.n_owned_cells
        contact_cells = np.flatnonzero(~self.body_cell[:n_own])
        element_keys = cell_keys(interface.nodes, n_particles)
        order = np.argsort(element_keys)
        keys = cell_keys(self.pmesh.cell_particles[contact_cells], n_particles)
        elements = order[lookup(element_keys[order], keys)[0]]
        assert np.array_equal(element_keys[elements], keys), "interface cell without element"
        u_dofs = self.spaces.u_dofs.reshape(-1, 2)
        particle_dofs = np.full((n_particles, 2), -1, np.int64)
        particle_dofs[self.block_particle] = u_dofs
        constrained = np.zeros(len(self.fields.unknown.x.array), bool)
        for bc in self.bcs:
            constrained[bc.dof_indices()[0]] = True
        return ContactAssembler(interface, elements, particle_dofs, x_start, constrained)

    def _contact_response(self):
        """Contact law at the current unknown (elements owned by this rank)."""
        nodes = self.contact.nodes
        du = self.du()[self.particle_block[nodes]].reshape(-1, 6)
        return self.contact.response(du)

    # -- constitutive update --------------------------------------------------------
    def _cell_integrals(self, form, bs):
        """Cell-wise integrals of a DG0 linear form (owned + ghost cells)."""
        vec = fem.assemble_vector(form)
        vec.scatter_reverse(la.InsertMode.add)
        vec.scatter_forward()
        dofs = self.dg4_dofs if bs == 4 else self.dg0_dofs
        return vec.array.reshape(-1, bs)[dofs]

    def trial_stress(self) -> np.ndarray:
        """sigma_tr per local cell at the current unknown (Mandel, Pa)."""
        if self._area_n is None:
            area = self._cell_integrals(self.forms.cell_area, 1).ravel()
            self._area_n = np.where(self.body_cell, area, 1.0)     # interface cells: unused
        return self._cell_integrals(self.forms.trial_stress_times_area, 4) / self._area_n[:, None]

    def update_plastic_stress(self, sigma_trial=None):
        """Return the trial stress of plastic cells (sigma_q, P_q, trial eps_p); in a
        body whose plastic volume change goes to the theta rows, the return at the
        trial pressure and that change, eta_bar dgamma (-), with its derivative
        eta_bar d dgamma / d sigma_tr (1/Pa)."""
        if not self.any_plastic:
            return
        sigma_trial = self.trial_stress() if sigma_trial is None else sigma_trial
        sigma_q = self.fields.sigma_q.x.array.reshape(-1, 4)
        tangent_q = self.fields.tangent_q.x.array.reshape(-1, 4, 4)
        for group in self.plastic_groups:
            c = group.cells
            if group.volumetric_flow > 0.0:
                result = group.material.return_mapping_at_pressure(
                    sigma_trial[c], self.eps_p_n[c], self.dt)
                eta_bar = group.volumetric_flow
                self.fields.volume_q.x.array[self.q1_dofs[c]] = eta_bar * result.dgamma
                self.fields.volume_tangent_q.x.array.reshape(-1, 4)[c] = \
                    eta_bar * result.dgamma_tangent @ group.elastic_compliance
            else:
                result = group.material.return_mapping(sigma_trial[c], self.eps_p_n[c],
                                                       self.dt)
            sigma_q[c] = result.stress
            tangent_q[c] = result.tangent @ group.elastic_compliance
            self.eps_p_new[c] = result.eps_p

    # -- SNES callbacks -------------------------------------------------------------
    def _copy_to_unknown(self, x):
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        x.copy(self.fields.unknown.x.petsc_vec)
        self.fields.unknown.x.scatter_forward()

    def _limit_contact_step(self, x, y):
        """SNES line-search pre-check (collective): shorten the Newton direction y (the
        update is x - lambda y) so that no slave goes deeper than
        contact.assembly.STEP_PENETRATION h_c behind its face by the step's linearised
        gap."""
        work, values = self._step_work, []
        for vec, sign in ((x, 1.0), (y, -1.0)):
            vec.copy(work)
            work.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            with work.localForm() as local:
                values.append(sign * local.array[self.contact.dofs].reshape(-1, 6))
        scale = self.contact.step_scale(values[0], values[1], self.comm)
        if scale < 1.0:
            y.scale(scale)

    def _residual(self, snes, x, b):
        self._copy_to_unknown(x)
        self.update_plastic_stress()
        with b.localForm() as local:
            local.set(0.0)
        assemble_vector(b, self.forms.residual, coeffs=self._residual_coeffs.refresh())
        # lifting adds -J[:, bc] (g - x)[bc]: exactly zero while x holds the prescribed
        # values, which Newton keeps (the Dirichlet rows of J are identity rows with zero
        # residual); it is applied only if they have drifted
        if not np.array_equal(self.fields.unknown.x.array[self._bc_dofs], self._bc_values):
            apply_lifting(b, [self.forms.jacobian], bcs=[self.bcs], x0=[x], alpha=-1.0)
        if self.contact is not None:
            self._contact_response()
            with b.localForm() as local:
                self.contact.add_residual(local.array)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        # the residual before its Dirichlet rows are replaced: at the converged iterate
        # (SNES evaluates the residual there last) it gives the support forces
        self._last_residual = (x.array_r.copy(), b.array_r[self._owned_u_dofs].copy())
        set_bc(b, self.bcs, x, -1.0)

    def _jacobian(self, snes, x, A, P, symmetric=False):
        A.zeroEntries()
        assemble_matrix(A, self.forms.jacobian, bcs=self.bcs, diag=1.0,
                        coeffs=self._tangent_coeffs.refresh())
        if self.contact is not None:     # the response of the residual at this iterate
            A.assemblyBegin(PETSc.Mat.AssemblyType.FLUSH)
            A.assemblyEnd(PETSc.Mat.AssemblyType.FLUSH)
            self.contact.add_jacobian(A)
        A.assemble()
        if symmetric:
            self._symmetric_part(A)

    def _symmetric_part(self, A):
        """A <- (A + A^T) / 2 in place: the symmetric part of the slightly unsymmetric
        updated-Lagrangian tangent, the nearest symmetric matrix in the Frobenius norm,
        which a Cholesky (LDL^T) factorisation reads one triangle of. It is one more
        approximate tangent of modified Newton (the residual stays exact); one triangle
        alone would be a far worse one (benchmarks/results/solver_options.md). The
        sparsity is structurally symmetric (one space for test and trial functions):
        A^T has A's nonzero pattern, checked once per matrix."""
        if self._A_transpose is None:
            self._A_transpose = A.transpose(PETSc.Mat())
            rows, cols, _ = A.getValuesCSR()
            rows_t, cols_t, _ = self._A_transpose.getValuesCSR()
            same = np.array_equal(rows, rows_t) and np.array_equal(cols, cols_t)
            if not self.comm.allreduce(same, op=MPI.LAND):
                raise RuntimeError("the tangent's sparsity is not symmetric: a Cholesky "
                                   "factorisation cannot take its symmetric part; use "
                                   'petsc_options={"pc_type": "lu"}')
        else:
            A.transpose(self._A_transpose)
        A.axpy(1.0, self._A_transpose, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
        A.scale(0.5)

    # -- one solve ------------------------------------------------------------------
    def set_prescribed_increments(self, particle_increments: np.ndarray):
        """g on the fully supported blocks: du = prescribed increment (m), rest 0."""
        g = self.g.x.array.reshape(-1, 2)
        g[:] = 0.0
        g[self.support_dofs.blocks_all] = particle_increments[self.support_dofs.particles_all]

    def du(self) -> np.ndarray:
        """The displacement increment per local V dof block (copy), (nblocks, 2)."""
        return self.fields.unknown.x.array[self.spaces.u_dofs].reshape(-1, 2)

    @property
    def recoveries(self) -> list[str]:
        """The recovery variants a failed solve tries, in order (newton.recovery_variants)."""
        return list(self.newton.recoveries)

    @property
    def snes(self):
        """The SNES of this mesh (newton.Newton)."""
        return self.newton.snes

    @property
    def exact_snes(self):
        """Its exact-tangent twin, None until first needed."""
        return self.newton.exact_snes

    @property
    def dt(self) -> float:
        """This step's dt (s): the forms' constant (clock.GeneralizedAlpha.set_step)."""
        return float(self._dt_constant.value)

    def solve(self, initial_du: np.ndarray, absolute_tolerance: float,
              variant: str | None = None):
        """Newton from the given du (all local blocks); variant: None, or a recovery
        variant of newton.Newton ("exact": the tangent of every iterate; "line_search":
        another line search). With contact, the Uzawa loop of the augmented-Lagrangian
        law (contact/augmentation.py): the normal multipliers start from the step-start
        values and each update's Newton starts from the last solution. Returns (reason,
        iterations of all solves)."""
        unknown = self.fields.unknown
        unknown.x.array[:] = 0.0
        unknown.x.array[self.spaces.u_dofs] = initial_du.ravel()
        for bc in self.bcs:
            bc.set(unknown.x.array)
        self._bc_values = unknown.x.array[self._bc_dofs].copy()
        # the step's fields: the first assembly of each form packs them all anew
        self._residual_coeffs.invalidate()
        self._tangent_coeffs.invalidate()

        def newton_solve():
            result = self.newton.solve(unknown.x.petsc_vec, absolute_tolerance, variant)
            self._copy_to_unknown(self.newton.x)
            return result

        if self.contact is None:
            reason, iterations, self.residual_norms = newton_solve()
        else:
            self.contact.start_multipliers()
            reason, iterations, self.residual_norms = augmented_solve(
                self.contact, newton_solve, self._contact_response, self.comm)
        return reason, iterations

    def support_forces(self) -> np.ndarray:
        """End-of-step residual R_{n+1} (forms/momentum.py, with the contact forces) at
        the current unknown without Dirichlet rows, per owned V block (N/m): at supported
        dofs it is the force the supports exert on the body at t_{n+1}. Newmark solves
        R_{n+1} = 0 itself: then it is taken from the last SNES residual evaluation when
        that was at the current unknown; generalized-alpha solves the averaged balance,
        and R_{n+1} is assembled from its own form."""
        end_residual = self.forms.end_residual
        if end_residual is None and self._last_residual is not None and \
                np.array_equal(self._last_residual[0], self.newton.x.array_r):
            return self._last_residual[1].reshape(-1, 2)
        r = create_vector(self.spaces.U)
        with r.localForm() as local:
            local.set(0.0)
        assemble_vector(r, self.forms.residual if end_residual is None else end_residual)
        if self.contact is not None:
            self._contact_response()
            with r.localForm() as local:
                self.contact.add_residual(local.array)
        r.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        with r.localForm() as local:
            values = local.array[self.spaces.u_dofs].reshape(-1, 2)[: self.n_owned_blocks].copy()
        r.destroy()
        return values

    # -- end of step ----------------------------------------------------------------
    def _node_values(self, block_values):
        """Per geometry node values of a field stored per V dof block."""
        return block_values[self.n2d]

    def end_of_step_cell_areas(self, du_blocks) -> np.ndarray:
        """Signed cell areas at x_n + du, sign-normalised so that step-start cells are
        positive: a value <= 0 means the increment inverts that cell (m^2). (The sign of
        a cell's vertex order is that of the mesh's first step: accepted increments
        never invert a cell.)"""
        x = self.pmesh.mesh.geometry.x[:, :2]
        if self._body_cell_nodes is None:
            self._body_cell_nodes = self.pmesh.mesh.geometry.dofmaps[0][self.body_cell]
            self._orientation = np.sign(triangle_areas(x, self._body_cell_nodes, signed=True))
        return triangle_areas(x + self._node_values(du_blocks), self._body_cell_nodes,
                              signed=True) * \
            self._orientation

    # -- the step's start ----------------------------------------------------------
    def cell_history(self):
        """(cells (owned, 3) over particle ids, state (owned, 6): sigma_n (Mandel, Pa),
        eps_p_n, rho_n (kg/m^3)) of this rank's owned body cells."""
        own = self.owned_body_cells
        state = np.column_stack([self.fields.sigma_n.x.array.reshape(-1, 4)[own],
                                 self.eps_p_n[own], self.fields.rho.x.array[self.dg0_dofs][own]])
        return self.pmesh.cell_particles[own], state

    def start_from(self, particles, carried=None, dt=None, density=None):
        """The step-start fields of this new mesh: v, a from the particles at the dofs;
        per body cell sigma, eps_p carried over where `carried` (values (cells, 6) as
        cell_history's, found (cells,)) has the cell, else the P1 interpolant of the
        particles' values at the centroid; rho (kg/m^3) from `density` (per local cell)
        or, if None, carried (every body cell must then be found). Interpolated stresses
        can leave the yield surface: on plastic cells they are returned (a zero strain
        increment over dt, s) before the step."""
        p = particles
        self.fields.v_n.x.array.reshape(-1, 2)[:] = p.v[self.block_particle]
        self.fields.a_n.x.array.reshape(-1, 2)[:] = p.a[self.block_particle]
        cells = self.pmesh.cell_particles
        sigma = self.fields.sigma_n.x.array.reshape(-1, 4)
        rho = np.empty(len(cells))
        found = np.zeros(len(cells), bool)
        if carried is not None:
            kept, found = carried
            found &= self.body_cell
            sigma[found] = kept[found, :4]
            self.eps_p_n[found] = kept[found, 4]
            rho[found] = kept[found, 5]
        new = np.flatnonzero(~found)     # only these take the particles' values
        sigma[new] = gauss_values_from_particles(cells[new], p.stress)
        self.eps_p_n[new] = gauss_values_from_particles(cells[new], p.eps_p)
        if density is not None:
            rho = density
        elif not found[self.body_cell].all():
            raise ValueError("start_from: density=None needs every body cell carried")
        self.fields.rho.x.array[self.dg0_dofs] = np.where(self.body_cell, rho, 0.0)
        for group in self.plastic_groups:
            c = group.cells[~found[group.cells]]
            if len(c):
                result = group.material.return_mapping(sigma[c], self.eps_p_n[c], dt)
                sigma[c] = result.stress
                self.eps_p_n[c] = result.eps_p
        self.eps_p_new[:] = self.eps_p_n

    def end_of_step(self, dt, integrator, n_bodies, with_supports) -> "EndOfStep":
        """The converged step's end (collective): v_{n+1}, a_{n+1} of the time integrator
        (clock.GeneralizedAlpha), the end-of-step support forces (with_supports), the
        work of gravity and
        supports, and per local cell sigma_{n+1}, its increment, the plastic strain
        increment, the end-of-step area and density. Nothing of the mesh changes until
        `advance`."""
        du = self.du()
        v = self.fields.v_n.x.array.reshape(-1, 2)
        a = self.fields.a_n.x.array.reshape(-1, 2)
        a_new, v_new = integrator.rates(du, v, a, dt)
        n = self.n_owned_blocks
        support_force, particle_force, supported_work = None, np.zeros((n, 2)), 0.0
        if with_supports:
            support_force, particle_force, supported_work = self._support_forces(n_bodies, du)
        # gravity's work int rho g . du over Omega_n (exact for constant gravity) and the
        # supports' sum F . du
        work = (self.comm.allreduce(fem.assemble_scalar(self.forms.gravity_work))
                + self.comm.allreduce(supported_work))
        sigma_new = self.trial_stress()
        sigma_trial = sigma_new.copy()
        if self.any_plastic:
            self.update_plastic_stress(sigma_new.copy())
            plastic = self.fields.elastic.x.array[self.dg0_dofs] < 0.5
            sigma_new[plastic] = self.fields.sigma_q.x.array.reshape(-1, 4)[plastic]
        measures_new = np.ones(len(sigma_new))
        measures_new[self.body_cell] = np.abs(self.end_of_step_cell_areas(du))
        measures_n = self._area_n.copy()
        if self.axisymmetric:     # volumes 2 pi r_c A: rings about the axis
            x = self.pmesh.mesh.geometry.x[:, :2]
            cells = self.pmesh.mesh.geometry.dofmaps[0]
            ring = lambda y: 2.0 * np.pi * y[cells, 0].mean(axis=1)
            measures_n *= ring(x)
            measures_new *= ring(x + self._node_values(du))
        # Lagrangian density: rho_{n+1} V_{n+1} = rho_n V_n on every (affine) cell
        rho = self.fields.rho.x.array[self.dg0_dofs]
        plastic_work = np.zeros(len(sigma_new))
        for group in self.plastic_groups:
            c = group.cells
            deps_p = (sigma_trial[c] - sigma_new[c]) @ group.elastic_compliance
            plastic_work[c] = np.einsum("ij,ij->i", sigma_new[c], deps_p) * measures_new[c]
        return EndOfStep(
            du=du, v=v_new, a=a_new, particles=self.block_particle, n_owned=n,
            sigma=sigma_new, dsigma=sigma_new - self.fields.sigma_n.x.array.reshape(-1, 4),
            deps_p=self.eps_p_new - self.eps_p_n, areas=measures_new,
            density=np.where(self.body_cell, rho * measures_n / measures_new, 0.0),
            support_force=support_force, particle_support_force=particle_force, work=work,
            plastic_work=plastic_work)

    def _support_forces(self, n_bodies, du):
        """((n_bodies, 2) total support force on each body's supported particles, all
        ranks; (n_owned, 2) the force on each owned block, 0 where free; this rank's
        work sum F . du), forces in N/m, work in J/m."""
        n = self.n_owned_blocks
        forces = self.support_forces()
        supported = np.zeros((n, 2), bool)
        blocks = self.support_dofs.blocks_all
        supported[blocks[blocks < n]] = True
        for c, blocks_c in enumerate(self.support_dofs.blocks_by_component):
            supported[blocks_c[blocks_c < n], c] = True
        body = self.particle_body[self.block_particle[:n]]
        out = np.zeros((n_bodies, 2))
        for c in range(2):
            out[:, c] = np.bincount(body[supported[:, c]], weights=forces[supported[:, c], c],
                                    minlength=n_bodies)
        work = float(np.sum(np.where(supported, forces * du[:n], 0.0)))
        return self.comm.allreduce(out), np.where(supported, forces, 0.0), work

    def advance(self, end: "EndOfStep"):
        """Make the end of step the new step start on this mesh: move the nodes by du,
        v_n, a_n <- v_{n+1}, a_{n+1}, sigma_n <- sigma_{n+1}, eps_p_n <- eps_p_{n+1},
        rho_n <- rho_{n+1}, and the loads at t_n <- those at t_{n+1} (the forms' constants,
        CompiledForms.keep_step_start_loads)."""
        self._keep_step_start_loads()
        x = self.pmesh.mesh.geometry.x
        x[:, :2] += self._node_values(end.du)
        self.fields.v_n.x.array[:] = end.v.ravel()
        self.fields.a_n.x.array[:] = end.a.ravel()
        self.fields.sigma_n.x.array[:] = end.sigma.ravel()
        self.eps_p_n[:] = self.eps_p_new
        self.fields.rho.x.array[self.dg0_dofs] = end.density
        self.fields.unknown.x.array[:] = 0.0
        self._area_n = None

    def kinetic_energy(self) -> float:
        """int rho v.v / 2 on the current mesh (J/m)."""
        return self.comm.allreduce(fem.assemble_scalar(self.forms.kinetic_energy))

    def body_areas(self, n_bodies: int, volumes: bool = False) -> np.ndarray:
        """(bodies,) area of each body's cells on the current mesh, over all ranks (m^2
        per m; interface cells excluded); volumes: axisymmetric, the volumes of the
        bodies of revolution (m^3)."""
        own = self.owned_body_cells
        cells = self.pmesh.mesh.geometry.dofmaps[0][own]
        areas = cell_measures(self.pmesh.mesh.geometry.x[:, :2], cells, volumes)
        return self.comm.allreduce(np.bincount(self.cell_body[own], weights=areas,
                                               minlength=n_bodies))

    def linear_momentum(self) -> np.ndarray:
        """int rho v dx over the bodies (N s/m)."""
        return np.array([self.comm.allreduce(fem.assemble_scalar(f))
                         for f in (self.forms.momentum_x, self.forms.momentum_y)])

    def renew_solver(self):
        """A fresh SNES, whose first iterate factorises the tangent anew."""
        self.newton.renew()

    def destroy(self):
        self.newton.destroy()
        for obj in (self.A, self._A_transpose, self.b, self._step_work):
            if obj is None:
                continue
            obj.destroy()
