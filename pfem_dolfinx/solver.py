"""One mesh's nonlinear problem: dof maps, supports, PETSc SNES (newtonls, exact Jacobian).

The residual and Jacobian callbacks are free of physics: they assemble the compiled UFL
forms and apply the Dirichlet rows; later work adds custom (contact) terms here.
"""
from dataclasses import dataclass

import numpy as np
from dolfinx import fem, la
from dolfinx import mesh as dmesh
from dolfinx.fem.petsc import (apply_lifting, assemble_matrix, assemble_vector, create_matrix,
                               create_vector, set_bc)
from petsc4py import PETSc

from .compiled_forms import CompiledForms, Fields, Spaces
from .mesh import ParticleMesh, node_to_dof_block

DEFAULT_PETSC_OPTIONS = {
    "snes_type": "newtonls",
    "snes_linesearch_type": "basic",
    "snes_rtol": 1e-10,
    "snes_stol": 0.0,
    "snes_max_it": 25,
    "ksp_type": "preonly",
    "pc_type": "lu",
    "pc_factor_mat_solver_type": "mumps",
}


@dataclass
class SupportDofs:
    """Dirichlet data on this rank: blocks fixed in all components with their values
    (a Function g on V), and component-wise zero supports."""

    blocks_all: np.ndarray                 # local dof blocks, both components prescribed
    particles_all: np.ndarray              # their particle indices
    blocks_by_component: list[np.ndarray]  # [x-only blocks, y-only blocks], value 0


class StepProblem:
    """Spaces, fields, bound forms, Dirichlet conditions and the SNES of one mesh."""

    def __init__(self, forms: CompiledForms, pmesh: ParticleMesh, particle_body: np.ndarray,
                 cell_material: dict, supports, load_selections, n_particles: int,
                 petsc_options: dict, prefix: str):
        self.pmesh = pmesh
        msh = pmesh.mesh
        self.comm = msh.comm
        self.spaces = Spaces.on(msh)
        self.fields = Fields.on(self.spaces)
        V = self.spaces.V
        n2d = node_to_dof_block(msh, V)
        self.n2d = n2d
        self.n_owned_blocks = V.dofmap.index_map.size_local
        self.block_particle = np.empty(len(n2d), np.int64)
        self.block_particle[n2d] = pmesh.node_particle
        self._set_cell_material(cell_material, particle_body)
        self.forms = forms.bind(self.spaces, self.fields,
                                self._load_facets(load_selections))
        self.support_dofs = self._support_dofs(supports, n_particles)
        self.g = fem.Function(V)          # prescribed increments on supported blocks
        self.bcs = self._dirichlet_conditions()
        self.A = create_matrix(self.forms.jacobian)
        self.b = create_vector(V)
        self.x = self.b.duplicate()
        self.snes = self._create_snes(petsc_options, prefix)

    # -- set-up ---------------------------------------------------------------------
    def _set_cell_material(self, cell_material, particle_body):
        """Lame constants and density per cell from the body of the cell's particles."""
        cell_body = particle_body[self.pmesh.cell_particles[:, 0]]
        dofs = self.spaces.DG0.dofmap.list[:, 0]
        self.cell_body = cell_body
        self.particle_body = particle_body
        for name in ("lmbda", "mu", "rho"):
            getattr(self.fields, name).x.array[dofs] = cell_material[name][cell_body]
        self.cell_lame = (cell_material["lmbda"][cell_body], cell_material["mu"][cell_body])
        self.dg0_dofs = dofs
        self.dg4_dofs = self.spaces.DG0_4.dofmap.list[:, 0]

    def _load_facets(self, load_selections):
        """Exterior facets whose two particles are both selected by load k."""
        msh = self.pmesh.mesh
        msh.topology.create_connectivity(1, 2)
        boundary = dmesh.exterior_facet_indices(msh.topology)
        facet_nodes = dmesh.entities_to_geometry(msh, 1, boundary)
        facet_particles = self.pmesh.node_particle[facet_nodes]
        return [boundary[selected[facet_particles].all(axis=1)] for selected in load_selections]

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
        V = self.spaces.V
        bcs = [fem.dirichletbc(self.g, self.support_dofs.blocks_all)]
        for c, blocks in enumerate(self.support_dofs.blocks_by_component):
            bcs.append(fem.dirichletbc(np.float64(0.0), (2 * blocks + c).astype(np.int32), V.sub(c)))
        return bcs

    def _create_snes(self, petsc_options, prefix):
        snes = PETSc.SNES().create(self.comm)
        snes.setOptionsPrefix(prefix)
        options = PETSc.Options()
        for key, value in petsc_options.items():
            options[prefix + key] = value
        snes.setFunction(self._residual, self.b)
        snes.setJacobian(self._jacobian, self.A)
        snes.setFromOptions()
        for key in petsc_options:     # keep the global options table clean for other runs
            options.delValue(prefix + key)
        return snes

    # -- SNES callbacks -------------------------------------------------------------
    def _copy_to_du(self, x):
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        x.copy(self.fields.du.x.petsc_vec)
        self.fields.du.x.scatter_forward()

    def _residual(self, snes, x, b):
        self._copy_to_du(x)
        with b.localForm() as local:
            local.set(0.0)
        assemble_vector(b, self.forms.residual)
        apply_lifting(b, [self.forms.jacobian], bcs=[self.bcs], x0=[x], alpha=-1.0)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        set_bc(b, self.bcs, x, -1.0)

    def _jacobian(self, snes, x, A, P):
        A.zeroEntries()
        assemble_matrix(A, self.forms.jacobian, bcs=self.bcs, diag=1.0)
        A.assemble()

    # -- one solve ------------------------------------------------------------------
    def set_prescribed_increments(self, particle_increments: np.ndarray):
        """g on the fully supported blocks: du = prescribed increment (m), rest 0."""
        g = self.g.x.array.reshape(-1, 2)
        g[:] = 0.0
        g[self.support_dofs.blocks_all] = particle_increments[self.support_dofs.particles_all]

    def solve(self, initial_guess: np.ndarray, absolute_tolerance: float):
        """Newton from the given du (all local blocks). Returns (reason, iterations)."""
        du = self.fields.du
        du.x.array[:] = initial_guess.ravel()
        for bc in self.bcs:
            bc.set(du.x.array)
        du.x.petsc_vec.copy(self.x)
        self.snes.setTolerances(atol=absolute_tolerance)
        self.snes.solve(None, self.x)
        self._copy_to_du(self.x)
        return self.snes.getConvergedReason(), self.snes.getIterationNumber()

    def support_forces(self) -> np.ndarray:
        """Residual at the current du without Dirichlet rows, per owned block (N/m):
        at supported dofs it is the force the supports exert on the body."""
        r = create_vector(self.spaces.V)
        with r.localForm() as local:
            local.set(0.0)
        assemble_vector(r, self.forms.residual)
        r.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        values = r.getArray(readonly=True).reshape(-1, 2).copy()
        r.destroy()
        return values

    # -- end of step ----------------------------------------------------------------
    def _node_values(self, array, bs=2):
        """Per geometry node values of a P1 field stored by dof block."""
        return array.reshape(-1, bs)[self.n2d]

    def end_of_step_cell_areas(self, du_array) -> np.ndarray:
        """Signed cell areas at x_n + du, sign-normalised so that step-start cells are
        positive: a value <= 0 means the increment inverts that cell (m^2)."""
        cells = self.pmesh.mesh.geometry.dofmaps[0]
        x = self.pmesh.mesh.geometry.x[:, :2]
        return _signed_areas(x + self._node_values(du_array), cells) * np.sign(
            _signed_areas(x, cells))

    def _cell_integrals(self, form, bs):
        """Cell-wise integrals of a DG0 linear form (owned + ghost cells)."""
        vec = fem.assemble_vector(form)
        vec.scatter_reverse(la.InsertMode.add)
        vec.scatter_forward()
        dofs = self.dg4_dofs if bs == 4 else self.dg0_dofs
        return vec.array.reshape(-1, bs)[dofs]

    def commit_fields(self, dt, beta, gamma, quasi_static):
        """Newmark a_{n+1}, v_{n+1} at the dofs (kept until `advance`); returns the owned
        (particle ids, du, v_{n+1}, a_{n+1}) for the particle update."""
        du = self.fields.du.x.array.reshape(-1, 2)
        v = self.fields.v_n.x.array.reshape(-1, 2)
        a = self.fields.a_n.x.array.reshape(-1, 2)
        if quasi_static:
            a_new, v_new = np.zeros_like(a), du / dt
        else:
            a_new = (du - dt * v - dt**2 * (0.5 - beta) * a) / (beta * dt**2)
            v_new = v + dt * ((1.0 - gamma) * a + gamma * a_new)
        self._v_new, self._a_new = v_new, a_new
        n = self.n_owned_blocks
        return (self.block_particle[:n].copy(), du[:n].copy(), v_new[:n].copy(), a_new[:n].copy())

    def end_of_step_stress(self):
        """(sigma_{n+1}, dsigma, end-of-step areas) per local cell, Mandel (Pa, m^2)."""
        area_n = self._cell_integrals(self.forms.cell_area, 1).ravel()
        sigma_new = self._cell_integrals(self.forms.stress_times_area, 4) / area_n[:, None]
        dsigma = sigma_new - self.fields.sigma_n.x.array.reshape(-1, 4)
        areas_new = np.abs(self.end_of_step_cell_areas(self.fields.du.x.array))
        return sigma_new, dsigma, areas_new

    def support_forces_by_body(self, n_bodies) -> np.ndarray:
        """(n_bodies, 2) total support force on each body's supported particles (N/m)."""
        forces = self.support_forces()[: self.n_owned_blocks]
        mask = np.zeros(self.n_owned_blocks, bool)
        comp = np.zeros((self.n_owned_blocks, 2), bool)
        blocks = self.support_dofs.blocks_all
        comp[blocks[blocks < self.n_owned_blocks]] = True
        for c, blocks in enumerate(self.support_dofs.blocks_by_component):
            comp[blocks[blocks < self.n_owned_blocks], c] = True
        mask = comp.any(axis=1)
        body = self.particle_body[self.block_particle[: self.n_owned_blocks]]
        out = np.zeros((n_bodies, 2))
        for c in range(2):
            out[:, c] = np.bincount(body[comp[:, c]], weights=forces[comp[:, c], c],
                                    minlength=n_bodies)
        self._support_force_blocks = (comp, forces)
        del mask
        return self.comm.allreduce(out)

    def support_work(self, _forces) -> float:
        """Work of the support forces over the increment, sum F . du (J/m)."""
        if not hasattr(self, "_support_force_blocks"):
            return 0.0
        comp, forces = self._support_force_blocks
        du = self.fields.du.x.array.reshape(-1, 2)[: self.n_owned_blocks]
        return self.comm.allreduce(float(np.sum(np.where(comp, forces * du, 0.0))))

    def gravity_work(self) -> float:
        """int rho g . du over Omega_n (J/m), exact for constant gravity."""
        return self.comm.allreduce(fem.assemble_scalar(self.forms.gravity_work))

    def advance(self, sigma_new):
        """Make the end of step the new step start on this mesh: move the nodes by du,
        v_n, a_n <- v_{n+1}, a_{n+1}, sigma_n <- sigma_{n+1}, du <- 0."""
        x = self.pmesh.mesh.geometry.x
        x[:, :2] += self._node_values(self.fields.du.x.array)
        self.fields.v_n.x.array[:] = self._v_new.ravel()
        self.fields.a_n.x.array[:] = self._a_new.ravel()
        self.fields.sigma_n.x.array[:] = sigma_new.ravel()
        self.fields.du.x.array[:] = 0.0

    def kinetic_energy(self) -> float:
        """int rho v.v / 2 on the current mesh (J/m)."""
        return self.comm.allreduce(fem.assemble_scalar(self.forms.kinetic_energy))

    def mesh_area(self) -> float:
        """Total area of the owned cells over all ranks (m^2)."""
        cells = self.pmesh.mesh.geometry.dofmaps[0][: self.pmesh.n_owned_cells]
        x = self.pmesh.mesh.geometry.x[:, :2]
        return self.comm.allreduce(float(np.abs(_signed_areas(x, cells)).sum()))

    def destroy(self):
        for obj in (self.snes, self.A, self.b, self.x):
            obj.destroy()


def _signed_areas(x, cells):
    """Signed triangle areas (m^2) of cells (M, 3) over coordinates x (N, 2)."""
    p0, p1, p2 = x[cells[:, 0]], x[cells[:, 1]], x[cells[:, 2]]
    return 0.5 * ((p1[:, 0] - p0[:, 0]) * (p2[:, 1] - p0[:, 1])
                  - (p1[:, 1] - p0[:, 1]) * (p2[:, 0] - p0[:, 0]))
