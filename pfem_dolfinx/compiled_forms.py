"""The run's UFL forms, compiled once and bound to each new particle mesh.

Forms are written on a one-triangle template mesh and compiled with `fem.compile_form`;
each new mesh only calls `fem.create_form` with its own functions (no JIT in the loop).
Every changing number (dt, the time integrator's parameters, load values) is a
`fem.Constant`, so it never enters a form signature. Switches fix the form set of a run:
`mixed` (the u-theta formulation), `plastic` (stress returned at quadrature points),
`dynamic` (an inertia term) and `averaged` (the generalized-alpha residual, with the
step-start internal force and loads, and the end-of-step residual beside it for the
support forces; without it the residual is the end-of-step one). A mesh with a dilatant
Drucker-Prager body in the mixed formulation binds the residual and Jacobian with the
plastic volume change in the theta rows (forms/momentum.py), compiled when first needed;
every other run compiles and binds the forms without it.
"""
import logging
import time
from dataclasses import dataclass
from dataclasses import fields as dataclass_fields

import basix.ufl
import numpy as np
import ufl
from dolfinx import fem, jit

log = logging.getLogger("pfem_dolfinx")

from . import mesh as pmesh
from .forms import momentum

STRESS_QUADRATURE_DEGREE = 1   # one point per P1 triangle: grad(du) is cell-wise constant
MASS_QUADRATURE_DEGREE = 2     # exact consistent mass for P1
BODY_CELLS, CONTACT_CELLS = 1, 2   # cell subdomain ids: bodies' triangles, interface elements
# Axisymmetric forms integrate their mass-rule terms over the bodies' cells under an id of
# their own: in one kernel with the one-point stress rule, FFCx 0.11 reuses values it
# hoisted at that point (2 pi x[0], theta) inside the mass rule's loop, which made the
# residual's theta rows a one-point mass against the Jacobian's exact one (linear Newton).
BODY_MASS_CELLS = 3
_COMPILED_FORM_SETS = set()        # the form sets this process has compiled


def compile_forms(comm, ufl_forms: dict, jit_options, form_set: tuple) -> dict:
    """fem.compile_form of each UFL form. The first compilation of `form_set` (a key
    of the switches that fix the forms) in this process is announced at INFO with its
    wall time (s): FFCx compiles C code on a cache miss, seconds to a minute, silent
    otherwise; later ones load from the cache."""
    say = log.debug if form_set in _COMPILED_FORM_SETS else log.info
    name = ", ".join(map(str, form_set)) or "quasi-static elastic"
    say("JIT-compiling the forms (%s; on an empty cache, %s, this takes seconds to a "
        "minute)", name, jit.get_options(jit_options)["cache_dir"])
    start = time.perf_counter()
    compiled = {key: fem.compile_form(comm, form, jit_options=jit_options)
                for key, form in ufl_forms.items()}
    _COMPILED_FORM_SETS.add(form_set)
    say("forms (%s) compiled in %.1f s", name, time.perf_counter() - start)
    return compiled


def quadrature_measures(msh, subdomain=None, axisymmetric=False):
    """(dx_stress, dx_mass); restricted to a cell subdomain id if given. Axisymmetric
    mass integrands carry the radius: one degree more keeps them exact."""
    dx_stress = ufl.Measure("dx", domain=msh, metadata={
        "quadrature_degree": STRESS_QUADRATURE_DEGREE, "quadrature_scheme": "default"})
    dx_mass = ufl.Measure("dx", domain=msh, metadata={
        "quadrature_degree": MASS_QUADRATURE_DEGREE + int(bool(axisymmetric))})
    if subdomain is None:
        return dx_stress, dx_mass
    mass_subdomain = BODY_MASS_CELLS if axisymmetric and subdomain == BODY_CELLS else subdomain
    return dx_stress(subdomain), dx_mass(mass_subdomain)


@dataclass
class Spaces:
    """The function spaces of one mesh."""

    V: fem.FunctionSpace        # P1 vector: displacement increment, velocity, acceleration
    U: fem.FunctionSpace        # the unknown's space: V, or P1 vector x P1 (u-theta)
    Q: fem.FunctionSpace        # quadrature 4-vector: stress (Mandel)
    Q1: fem.FunctionSpace       # quadrature scalar: plastic volume change
    Q44: fem.FunctionSpace      # quadrature 4 x 4: consistent tangent P_q
    DG0: fem.FunctionSpace      # cell-wise scalars: material parameters, cell area
    DG0_4: fem.FunctionSpace    # cell-wise 4-vectors: projected trial stress
    u_dofs: np.ndarray          # U dof of each (unrolled) V dof

    @classmethod
    def on(cls, msh, mixed: bool) -> "Spaces":
        cell = msh.basix_cell()
        P1v = basix.ufl.element("Lagrange", cell.name, 1, shape=(2,))
        if mixed:
            U = fem.functionspace(msh, basix.ufl.mixed_element(
                [P1v, basix.ufl.element("Lagrange", cell.name, 1)]))
            V, u_dofs = U.sub(0).collapse()
            u_dofs = np.asarray(u_dofs).ravel().astype(np.int32)
        else:
            U = V = fem.functionspace(msh, P1v)
            u_dofs = np.arange(V.dofmap.index_map.size_local * 2
                               + V.dofmap.index_map.num_ghosts * 2, dtype=np.int32)
        quad = lambda shape: basix.ufl.quadrature_element(
            cell, value_shape=shape, degree=STRESS_QUADRATURE_DEGREE)
        return cls(V=V, U=U, Q=fem.functionspace(msh, quad((4,))),
                   Q1=fem.functionspace(msh, quad(())),
                   Q44=fem.functionspace(msh, quad((4, 4))),
                   DG0=fem.functionspace(msh, ("DG", 0)),
                   DG0_4=fem.functionspace(msh, ("DG", 0, (4,))), u_dofs=u_dofs)


@dataclass
class Fields:
    """The Functions a step's forms read (one set per mesh)."""

    unknown: fem.Function   # SNES unknown: du, or (du, theta)
    v_n: fem.Function
    a_n: fem.Function
    sigma_n: fem.Function
    sigma_q: fem.Function   # returned stress (plastic cells)
    tangent_q: fem.Function
    lmbda: fem.Function
    mu: fem.Function
    rho: fem.Function
    elastic: fem.Function   # 1 on elastic cells, 0 on plastic cells
    mixed: fem.Function     # 1 where the u-theta volumetric field is used
    volume_q: fem.Function          # plastic volume change eta_bar dgamma (-), mixed dilatant cells
    volume_tangent_q: fem.Function  # its derivative by sigma_tr (1/Pa)

    @classmethod
    def on(cls, spaces: Spaces) -> "Fields":
        f = fem.Function
        return cls(f(spaces.U, name="unknown"), f(spaces.V, name="v"), f(spaces.V, name="a"),
                   f(spaces.Q, name="stress"), f(spaces.Q), f(spaces.Q44),
                   f(spaces.DG0), f(spaces.DG0), f(spaces.DG0), f(spaces.DG0), f(spaces.DG0),
                   f(spaces.Q1), f(spaces.Q))


def coefficients(fields: Fields, constants: dict, mixed: bool, plastic: bool,
                 dilatant: bool = False, axisymmetric: bool = False):
    """NewmarkCoefficients of a field set (du, theta split from the mixed unknown);
    dilatant: with the plastic volume change in the theta rows (mixed and plastic);
    axisymmetric: x[0] of the fields' mesh is the radius."""
    if mixed:
        du, theta = ufl.split(fields.unknown)
    else:
        du, theta = fields.unknown, None
    return momentum.NewmarkCoefficients(
        du, fields.v_n, fields.a_n, fields.sigma_n, fields.lmbda, fields.mu, fields.rho,
        theta=theta, mixed=fields.mixed, elastic=fields.elastic,
        sigma_q=fields.sigma_q if plastic else None,
        tangent_q=fields.tangent_q if plastic else None,
        volume_q=fields.volume_q if dilatant else None,
        volume_tangent_q=fields.volume_tangent_q if dilatant else None,
        radius=ufl.SpatialCoordinate(fields.unknown.function_space.mesh)[0]
        if axisymmetric else None, **constants)


@dataclass
class BoundForms:
    residual: fem.Form
    jacobian: fem.Form
    trial_stress_times_area: fem.Form   # int sigma_tr . q dx, q in DG0_4 (1-point rule)
    cell_area: fem.Form                 # int q dx, q in DG0
    kinetic_energy: fem.Form
    gravity_work: fem.Form
    momentum_x: fem.Form                # int rho v dx: linear momentum (N s/m)
    momentum_y: fem.Form
    end_residual: fem.Form = None       # R_{n+1} when `residual` is R_alpha (averaged)


class CompiledForms:
    """Compile the run's forms once; `bind` them to the Fields of a new mesh."""

    def __init__(self, comm, load_kinds: list[str], mixed=False, plastic=False, dynamic=True,
                 averaged=False, jit_options=None, axisymmetric=False):
        self.mixed, self.plastic, self.dynamic = bool(mixed), bool(plastic), bool(dynamic)
        self.averaged, self.axisymmetric = bool(averaged), bool(axisymmetric)
        template = pmesh.create_particle_mesh(
            comm, pmesh.ufl_domain(), np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
            np.array([[0, 1, 2]])).mesh
        self.spaces = Spaces.on(template, self.mixed)
        self.fields = Fields.on(self.spaces)
        self.constants = dict(
            dt=fem.Constant(template, 1.0), beta=fem.Constant(template, 0.25),
            gamma=fem.Constant(template, 0.5), inertia=fem.Constant(template, 1.0),
            gravity=fem.Constant(template, np.zeros(2)), alpha_m=fem.Constant(template, 0.0),
            alpha_f=fem.Constant(template, 0.0))
        self.load_kinds = list(load_kinds)
        zero_load = lambda kind: fem.Constant(template, np.zeros(2) if kind == "traction"
                                              else 0.0)
        self.load_values = [zero_load(kind) for kind in self.load_kinds]     # at t_{n+1}
        self.load_values_n = [zero_load(kind) for kind in self.load_kinds]   # at t_n
        f = self.fields
        c = coefficients(f, self.constants, self.mixed, self.plastic,
                         axisymmetric=self.axisymmetric)
        # Bulk integrals run over the bodies' cells only: interface elements are cells of
        # the mesh too (for partitioning and sparsity) but may be flat (touching bodies).
        dx_stress, dx_mass = quadrature_measures(template, BODY_CELLS, self.axisymmetric)
        weight = momentum.volume_weight(c.radius)
        self.zero = fem.Constant(template, 0.0)
        self._comm, self._jit_options, self._template = comm, jit_options, template
        q4, q0 = ufl.TestFunction(self.spaces.DG0_4), ufl.TestFunction(self.spaces.DG0)
        ufl_forms = dict(
            **self._momentum_forms(dilatant=False),
            trial_stress_times_area=ufl.dot(momentum.trial_stress(c), q4) * dx_stress,
            cell_area=q0 * dx_stress,
            kinetic_energy=momentum.kinetic_energy(f.rho, f.v_n, dx_mass, c.radius),
            gravity_work=momentum.gravity_work_increment(f.rho, c.gravity, c.du, dx_mass,
                                                         c.radius),
            momentum_x=f.rho * f.v_n[0] * weight * dx_mass,
            momentum_y=f.rho * f.v_n[1] * weight * dx_mass)
        self.compiled = compile_forms(comm, ufl_forms, jit_options, self._form_set())
        self._compiled_dilatant = None
        self.arguments = dict(residual=["U"], jacobian=["U", "U"],
                              trial_stress_times_area=["DG0_4"], cell_area=["DG0"],
                              kinetic_energy=[], gravity_work=[], momentum_x=[], momentum_y=[],
                              end_residual=["U"])

    def _form_set(self) -> tuple:
        """The switches and load kinds that fix the compiled forms."""
        switches = ("mixed", "plastic", "dynamic", "averaged", "axisymmetric")
        return (*(name for name in switches if getattr(self, name)), *self.load_kinds)

    def _momentum_forms(self, dilatant: bool) -> dict:
        """The UFL residual, Jacobian (and, averaged, the end-of-step residual) on the
        template; dilatant: with the plastic volume change in the theta rows."""
        template = self._template
        c = coefficients(self.fields, self.constants, self.mixed, self.plastic, dilatant,
                         self.axisymmetric)
        dx_stress, dx_mass = quadrature_measures(template, BODY_CELLS, self.axisymmetric)
        ds = ufl.Measure("ds", domain=template)
        loads, loads_n = ([(kind, value, ds(k + 1))
                           for k, (kind, value) in enumerate(zip(self.load_kinds, values))]
                          for values in (self.load_values, self.load_values_n))
        test = ufl.TestFunction(self.spaces.U)
        w, q = ufl.split(test) if self.mixed else (test, None)
        R_end = momentum.residual(c, w, dx_stress, dx_mass, loads, q, dynamic=self.dynamic)
        if self.averaged:
            R = momentum.residual(c, w, dx_stress, dx_mass, loads, q, dynamic=self.dynamic,
                                  loads_n=loads_n)
        else:
            R = R_end
        J = momentum.jacobian(R, c, self.fields.unknown, w, dx_stress, averaged=self.averaged,
                              q=q)
        # couplings of the interface elements in the sparsity pattern (assembles to 0;
        # the contact terms themselves are added by hand, contact/assembly.py)
        J += self.zero * ufl.inner(ufl.TrialFunction(self.spaces.U), test) * \
            quadrature_measures(template, CONTACT_CELLS)[1]
        forms = dict(residual=R, jacobian=J)
        if self.averaged:
            forms["end_residual"] = R_end
        return forms

    def _dilatant_forms(self) -> dict:
        """The compiled momentum forms with the plastic volume change (collective: every
        rank asks at the same mesh)."""
        if self._compiled_dilatant is None:
            if not (self.mixed and self.plastic):
                raise ValueError("the plastic volume change needs the mixed plastic forms")
            self._compiled_dilatant = compile_forms(
                self._comm, self._momentum_forms(dilatant=True), self._jit_options,
                (*self._form_set(), "dilatant"))
        return self._compiled_dilatant

    def keep_step_start_loads(self):
        """The load values at t_{n+1} become the next step's values at t_n (at the end of
        a committed step, and at t = 0 once the loads are set there)."""
        for value_n, value in zip(self.load_values_n, self.load_values):
            value_n.value = value.value.copy()

    def bind(self, spaces: Spaces, target: Fields, body_cells: np.ndarray,
             contact_cells: np.ndarray, load_facets: list[np.ndarray],
             dilatant: bool = False) -> BoundForms:
        """Forms on a new mesh. body_cells / contact_cells: owned cells of each kind;
        load_facets[k]: (cell, local facet) pairs, flattened, of load k's segments;
        dilatant (the same on every rank): the momentum forms with the plastic volume
        change in the theta rows."""
        msh = spaces.V.mesh
        coefficient_map = {getattr(self.fields, fl.name): getattr(target, fl.name)
                           for fl in dataclass_fields(Fields)}
        constant_map = {c: c for c in list(self.constants.values()) + self.load_values
                        + self.load_values_n + [self.zero]}
        subdomains = {fem.IntegralType.cell: [(BODY_CELLS, body_cells.astype(np.int32)),
                                              (CONTACT_CELLS, contact_cells.astype(np.int32)),
                                              (BODY_MASS_CELLS, body_cells.astype(np.int32))]}
        if load_facets:
            subdomains[fem.IntegralType.exterior_facet] = [
                (k + 1, entities.astype(np.int32)) for k, entities in enumerate(load_facets)]
        bound = {}
        compiled_forms = dict(self.compiled)
        if dilatant:
            compiled_forms.update(self._dilatant_forms())
        for name, compiled in compiled_forms.items():
            args = [getattr(spaces, s) for s in self.arguments[name]]
            ids = {t: [(i, e) for i, e in pairs if i in compiled_ids(compiled, t)]
                   for t, pairs in subdomains.items()}
            bound[name] = fem.create_form(compiled, args, msh, ids, coefficient_map, constant_map)
        return BoundForms(**bound)


def compiled_ids(compiled, integral_type):
    """Subdomain ids of one integral type that a compiled form integrates over."""
    kind = {fem.IntegralType.cell: "cell", fem.IntegralType.exterior_facet: "exterior_facet"}
    return {i.subdomain_id() for i in compiled.ufl_form.integrals_by_type(kind[integral_type])}
