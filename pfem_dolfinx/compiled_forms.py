"""The run's UFL forms, compiled once and bound to each new particle mesh.

Forms are written on a one-triangle template mesh and compiled with `fem.compile_form`;
each new mesh only calls `fem.create_form` with its own functions (no JIT in the loop).
Every changing number (dt, Newmark parameters, load values) is a `fem.Constant`, so it
never enters a form signature.
"""
from dataclasses import dataclass
from dataclasses import fields as dataclass_fields

import basix.ufl
import numpy as np
import ufl
from dolfinx import fem

from . import mesh as pmesh
from .forms import momentum

STRESS_QUADRATURE_DEGREE = 1   # one point per P1 triangle: grad(du) is cell-wise constant
MASS_QUADRATURE_DEGREE = 2     # exact consistent mass for P1


def quadrature_measures(msh):
    dx_stress = ufl.Measure("dx", domain=msh, metadata={
        "quadrature_degree": STRESS_QUADRATURE_DEGREE, "quadrature_scheme": "default"})
    dx_mass = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": MASS_QUADRATURE_DEGREE})
    return dx_stress, dx_mass


@dataclass
class Spaces:
    """The function spaces of one mesh."""

    V: fem.FunctionSpace        # P1 vector: displacement increment, velocity, acceleration
    Q: fem.FunctionSpace        # quadrature 4-vector: stress (Mandel)
    DG0: fem.FunctionSpace      # cell-wise scalars: material parameters, cell area
    DG0_4: fem.FunctionSpace    # cell-wise 4-vectors: projected end-of-step stress

    @classmethod
    def on(cls, msh) -> "Spaces":
        cell = msh.basix_cell()
        return cls(
            V=fem.functionspace(msh, ("Lagrange", 1, (2,))),
            Q=fem.functionspace(msh, basix.ufl.quadrature_element(
                cell, value_shape=(4,), degree=STRESS_QUADRATURE_DEGREE)),
            DG0=fem.functionspace(msh, ("DG", 0)),
            DG0_4=fem.functionspace(msh, ("DG", 0, (4,))),
        )


@dataclass
class Fields:
    """The Functions a step's forms read (one set per mesh)."""

    du: fem.Function
    v_n: fem.Function
    a_n: fem.Function
    sigma_n: fem.Function
    lmbda: fem.Function
    mu: fem.Function
    rho: fem.Function

    @classmethod
    def on(cls, spaces: Spaces) -> "Fields":
        return cls(fem.Function(spaces.V, name="du"), fem.Function(spaces.V, name="v"),
                   fem.Function(spaces.V, name="a"), fem.Function(spaces.Q, name="stress"),
                   fem.Function(spaces.DG0), fem.Function(spaces.DG0),
                   fem.Function(spaces.DG0))


@dataclass
class BoundForms:
    residual: fem.Form
    jacobian: fem.Form
    stress_times_area: fem.Form      # int sigma_{n+1} . q dx, q in DG0_4 (1-point rule)
    cell_area: fem.Form              # int q dx, q in DG0
    kinetic_energy: fem.Form
    gravity_work: fem.Form


class CompiledForms:
    """Compile the run's forms once; `bind` them to the Fields of a new mesh."""

    def __init__(self, comm, load_kinds: list[str], jit_options=None):
        template = pmesh.create_particle_mesh(
            comm, pmesh.ufl_domain(), np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
            np.array([[0, 1, 2]])).mesh
        self.spaces = Spaces.on(template)
        self.fields = Fields.on(self.spaces)
        self.constants = dict(
            dt=fem.Constant(template, 1.0), beta=fem.Constant(template, 0.25),
            gamma=fem.Constant(template, 0.5), inertia=fem.Constant(template, 1.0),
            gravity=fem.Constant(template, np.zeros(2)))
        self.load_kinds = list(load_kinds)
        self.load_values = [fem.Constant(template, np.zeros(2) if kind == "traction" else 0.0)
                            for kind in self.load_kinds]
        f = self.fields
        c = momentum.NewmarkCoefficients(f.du, f.v_n, f.a_n, f.sigma_n, f.lmbda, f.mu, f.rho,
                                         **self.constants)
        dx_stress, dx_mass = quadrature_measures(template)
        ds = ufl.Measure("ds", domain=template)
        loads = [(kind, value, ds(k + 1))
                 for k, (kind, value) in enumerate(zip(self.load_kinds, self.load_values))]
        w = ufl.TestFunction(self.spaces.V)
        R = momentum.residual(c, w, dx_stress, dx_mass, loads)
        J = ufl.derivative(R, f.du, ufl.TrialFunction(self.spaces.V))
        q4, q0 = ufl.TestFunction(self.spaces.DG0_4), ufl.TestFunction(self.spaces.DG0)
        ufl_forms = dict(
            residual=R, jacobian=J,
            stress_times_area=ufl.dot(momentum.end_of_step_stress(c), q4) * dx_stress,
            cell_area=q0 * dx_stress,
            kinetic_energy=momentum.kinetic_energy(f.rho, f.v_n, dx_mass),
            gravity_work=momentum.gravity_work_increment(f.rho, c.gravity, f.du, dx_mass))
        self.compiled = {name: fem.compile_form(comm, form, jit_options=jit_options)
                         for name, form in ufl_forms.items()}
        self.arguments = dict(residual=["V"], jacobian=["V", "V"], stress_times_area=["DG0_4"],
                              cell_area=["DG0"], kinetic_energy=[], gravity_work=[])

    def bind(self, spaces: Spaces, target: Fields, load_facets: list[np.ndarray]) -> BoundForms:
        """Forms on a new mesh; load_facets[k]: exterior facets (local indices) of load k."""
        msh = spaces.V.mesh
        coefficient_map = {getattr(self.fields, fl.name): getattr(target, fl.name)
                           for fl in dataclass_fields(Fields)}
        constant_map = {c: c for c in list(self.constants.values()) + self.load_values}
        msh.topology.create_connectivity(1, 2)
        facet_domains = [(k + 1, fem.compute_integration_domains(
            fem.IntegralType.exterior_facet, msh.topology, facets.astype(np.int32)))
            for k, facets in enumerate(load_facets)]
        subdomains = {fem.IntegralType.exterior_facet: facet_domains} if facet_domains else {}
        bound = {}
        for name, compiled in self.compiled.items():
            args = [getattr(spaces, s) for s in self.arguments[name]]
            has_ds = name in ("residual", "jacobian")
            bound[name] = fem.create_form(compiled, args, msh, subdomains if has_ds else {},
                                          coefficient_map, constant_map)
        return BoundForms(**bound)
