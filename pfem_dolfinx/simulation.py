"""Scene and Simulation: the PFEM time loop (Oliver et al. 2007, Steps I-III).

Each step: (I) triangulate every body's particles (Delaunay + alpha shape, rank 0) and
build one dolfinx mesh of them; solve the Newmark step with SNES; (II) smooth the
Gauss-point increments back to the particles; (III) move the particles.
"""
import dataclasses
import logging
import time
from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI

from . import mesh as pmesh
from .axisymmetric import check_axisymmetric_bodies, hold_the_axis
from .bodies import Body, Support, particle_mask
from .contact.assembly import InterfaceData
from .contact.config import Contact
from .contact.free_flight import stop_at_rigid_surfaces
from .contact.setup import interface_data
from .clock import Clock, time_integrator
from .gather import allgather_rows
from .parallel import on_rank0
from .materials import is_rigid
from .compiled_forms import CompiledForms
from .ledger import Ledger
from .loading import LoadRamp, load_values
from .newton import reason_name, reason_text
from .particles import ParticleState
from .remesh.remesher import RemeshShortcuts, Remesher
from .remesh.insertion import AUTO_REFINEMENT, Refinement
from .remesh.refiner import Refiner
from .scene_checks import (check_alpha_shapes, check_boundary_conditions,
                           check_identical_on_ranks, check_loads_on_boundary,
                           check_refinement_keeps_the_cloud, overlapping_bodies)
from .solver import (DEFAULT_PETSC_OPTIONS, SMALL_PROBLEM_LU, SMALL_PROBLEM_UNKNOWNS,
                     SMOOTH_DISPLACEMENT_MUMPS, SMOOTH_PROBLEM_OPTIONS, StepProblem)
from .keys import cell_keys, key_digits
from .mass import (densities_from_masses, initial_masses, lumped_masses, particle_densities,
                   tributary_areas)
from .remesh.alpha_shape import cell_measures
from .transfer import (carried_over_values, gauss_values_from_particles,
                       patch_recovered_increments, smoothed_increments)
from .validation import finite_number, finite_vector, non_negative_integer, positive_number
from .forms import mandel
from .forms.elastic import complementary_energy_density

log = logging.getLogger("pfem_dolfinx")
TRANSFERS = ("persist", "particles")
FORMULATIONS = ("auto", "displacement", "mixed")


# Without inertia the tangent is the stiffness alone, and a load applied in one step bends
# a slender body far from the start: backtracking then crawls (a cantilever bent 3 % of
# its span: 19 iterations, full steps 4) and a tangent lagged over iterates converges
# linearly (22 iterations, 4 with the tangent of every iterate).
QUASI_STATIC_SMOOTH_OPTIONS = {"snes_linesearch_type": "basic", "snes_lag_jacobian": 1}


def _is_plastic(material) -> bool:
    return hasattr(material, "return_mapping")
SMOOTHINGS = ("auto", "patch", "lumped")


@dataclass
class Scene:
    """The bodies of a simulation and the gravity acceleration (m/s^2). axisymmetric:
    x is the radius r >= 0 and y the axis; the bodies are the (r, z) sections of bodies
    of revolution, and forces (N), energies (J) and masses (kg) are of the whole body
    (dV = 2 pi r dA)."""

    bodies: list[Body]
    gravity: tuple = (0.0, 0.0)
    contact: Contact = field(default_factory=Contact)
    axisymmetric: bool = False
    pair_contacts: dict = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.contact, Contact):
            raise ValueError(f"contact must be a pfem.Contact, got {self.contact!r}")
        self.bodies = list(self.bodies)
        if not self.bodies or not all(isinstance(b, Body) for b in self.bodies):
            raise ValueError("Scene needs a non-empty list of pfem.Body objects")
        names = [b.name for b in self.bodies]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"body names must be unique; repeated: {duplicates}")
        self.gravity = tuple(finite_vector("gravity", self.gravity))
        if not isinstance(self.axisymmetric, bool):
            raise ValueError(f"axisymmetric must be True or False, got {self.axisymmetric!r}")
        if self.axisymmetric:
            check_axisymmetric_bodies(self.bodies)

    def contact_between(self, a: str, b: str, **law):
        """Override the contact law of one pair of bodies (friction=, penalty=, ...)."""
        i, j = sorted((self.body_index(a), self.body_index(b)))
        if i == j:
            raise ValueError(f"contact_between needs two different bodies, got {a!r} twice")
        self.pair_contacts[(i, j)] = self.contact.with_(**law)
        return self

    def contact_law(self, i: int, j: int) -> Contact:
        return self.pair_contacts.get(tuple(sorted((int(i), int(j)))), self.contact)

    def body_index(self, name: str) -> int:
        for i, body in enumerate(self.bodies):
            if body.name == name:
                return i
        raise ValueError(f"unknown body {name!r}; the scene has {[b.name for b in self.bodies]}")


@dataclass
class StepRecord:
    """What one committed step did (energies in J/m, times in s)."""

    step: int
    t: float
    dt: float
    kinetic_energy: float
    strain_energy: float
    external_work: float
    newton_iterations: int            # of all its attempts, failed ones and dt cuts included
    remeshed: bool
    retries: int
    times: dict = field(default_factory=dict)
    residual_norms: np.ndarray = None    # SNES residual norm at each Newton iterate (N/m)
    contact_energy: float = 0.0           # stored penalty energy of the interface (J/m)
    momentum: np.ndarray = None           # total linear momentum int rho v (N s/m)
    body_area: np.ndarray = None          # per body: area of its cells at the step's end (m^2/m)
    body_mass: np.ndarray = None          # per body: int rho dA over its cells (kg/m)
    # per body: the mass its particles carry, meshed or in free flight (kg/m; mass.py)
    body_particle_mass: np.ndarray = None
    body_density_range: np.ndarray = None  # per body: (lowest, highest) cell rho (kg/m^3)
    # per body name, where this step's alpha shape came from: "kept" (the previous shape,
    # remesh/reuse.py; "kept, split test" when every rank tested its share), "flipped"
    # (remesh/repair.py) or "delaunay" (a fresh Delaunay + alpha shape); None: no Step I
    alpha_shapes: dict = None
    # contact: Uzawa updates of the normal multipliers, the deepest penetration / h_c after
    # them, and whether the multiplier change met the tolerance (contact/augmentation.py)
    contact_augmentations: int = 0
    contact_penetration: float = 0.0
    contact_converged: bool = True
    # plastic work of all bodies since t = 0, sum of sigma_{n+1} : deps_p (J/m; axisymmetric: J)
    plastic_work: float = 0.0

    @property
    def total_energy(self) -> float:
        """Kinetic + strain + contact energy - work done on the system (conserved if
        nothing dissipates)."""
        return (self.kinetic_energy + self.strain_energy + self.contact_energy
                - self.external_work)


def _body_totals(prob, end, n_bodies, comm):
    """Per body, over all ranks: (area (m^2/m), mass int rho dA (kg/m), (lowest, highest)
    density (kg/m^3; nan for a body without cells)) of its cells at the end of the step
    `end` (an EndOfStep)."""
    own = prob.owned_body_cells
    body = prob.particle_body[prob.pmesh.cell_particles[own, 0]]
    area = np.bincount(body, weights=end.areas[own], minlength=n_bodies)
    mass = np.bincount(body, weights=end.density[own] * end.areas[own], minlength=n_bodies)
    low, high = np.full(n_bodies, np.inf), np.full(n_bodies, -np.inf)
    np.minimum.at(low, body, end.density[own])
    np.maximum.at(high, body, end.density[own])
    comm.Allreduce(MPI.IN_PLACE, low, op=MPI.MIN)
    comm.Allreduce(MPI.IN_PLACE, high, op=MPI.MAX)
    density_range = np.where(np.isfinite(low), [low, high], np.nan).T
    return comm.allreduce(area), comm.allreduce(mass), density_range


class StepFailed(RuntimeError):
    """A step did not converge even after the allowed number of dt halvings."""


class Simulation:
    """The PFEM time loop for a Scene.

    dt (s): time step, or a function dt(t) of the time t (s) at the start of each step
    (small steps through an impact, larger after; a larger dt is reached by doubling from
    the smaller one); rho_inf: generalized-alpha time integration (Chung-Hulbert,
    clock.GeneralizedAlpha), rho_inf in [0, 1] the spectral radius at omega dt ->
    infinity (1: none of the numerical dissipation; second order for every value),
    default None: 1 (the trapezoidal rule, Newmark beta = 1/4, gamma = 1/2) for elastic
    bodies without contact and clock.DISSIPATIVE_RHO_INF = 0 for a scene with bodies that
    can touch or a plastic body; beta, gamma: Newmark's method with these instead
    (alpha_m = alpha_f = 0; the one
    not given 1/4 or 1/2; not with rho_inf); alpha: alpha-shape parameter
    (> 1); remesh: "auto" (default: when the moved mesh is no longer the alpha shape
    Step I would build - an inverted or poor cell, a cell failing the alpha test, a
    surface about to close, bodies within contact range - or every `remesh_interval`
    steps; otherwise the connectivity is kept and moved), "always" (the method: every
    step) or "never" (the first mesh moves with the particles);
    checkpoint_every, checkpoint_dir: write a restartable checkpoint every N steps
    (`Simulation.restart(path)` resumes);
    quasi_static: drop inertia; petsc_options: SNES/KSP options (override the defaults:
    newtonls, MUMPS LU, "l2" line search; "bt" and the tangent of every eighth iterate
    without contact and plasticity, then also PETSc's LU on one rank up to 8000
    unknowns, else MUMPS factors of every 16th, LDL^T of the tangent's
    symmetric part where no surface load is applied); max_retries, min_dt:
    a step that does not converge is retried with dt/2 up to max_retries times, never
    below min_dt (default dt / 2**max_retries);
    transfer: "particles" re-initialises every Gauss point from the
    particles at each remesh (the method's Step II alone), "persist" (default) keeps the
    Gauss history of triangles that survive the remesh unchanged; smoothing: how Step II
    maps Gauss increments to particles, "lumped" (the paper's lumped L2 projection),
    "patch" (linearly exact least-squares patch recovery) or "auto" (default: patch on
    elastic bodies, lumped on plastic ones, whose increments jump at yield fronts, where
    the patch's planes overshoot and feed energy into the flow; docs/method.md, section 5);
    refine: "auto" (default: pfem.Refinement(max_edge=2.2, min_distance=0.35) on the
    plastic bodies, J2Plastic and DruckerPrager, whose flow stretches the cloud, none on
    elastic ones; remesh/insertion.py, AUTO_REFINEMENT), None (the
    particles are the bodies' initial ones throughout) or a pfem.Refinement (on every
    deformable body): at every remesh, particles are inserted at the midpoints of cell
    edges longer than refine.max_edge h and removed where two come closer than
    refine.min_distance h (remesh/insertion.py); the particle count then changes;
    coincident_distance (spacings, default 0.05; 0 switches it off): at every remesh,
    with or without refine, of two particles of the same deformable body closer than
    coincident_distance h the younger (higher index) is dropped, boundary particles
    included, unless it is supported or loaded (remesh/insertion.py,
    coincident_particles: such a pair makes needle cells that pass the alpha test and
    stall Newton). 0.05: a removal moves the boundary by at most 0.05 h and changes the
    area by at most 0.025 h l (l: the next boundary edge, about h), and a pair at 0.05 h
    is 95 % compressed, never met in an ordinary cloud; the stalling pairs met were at
    5e-4 to 4e-3 h.
    reproducible (default True): on more than one rank the sparse factorisation and
    triangular solves (MUMPS) run on rank 0 alone, so that a run gives bit-identical
    particles every time it is repeated on the same rank count; MUMPS spread over the
    ranks (False) is faster on large meshes, but its result varies at round-off from run
    to run, which a flow that branches (granular, contact) amplifies.
    conserve_mass (default True): the particles carry the mass (pfem_dolfinx/mass.py)
    and every new mesh takes its cells' masses from them, so that remeshing conserves
    each body's mass to round-off and what the alpha shape adds is area at a lower
    density; False: the cells a remesh creates take the particles' density
    rho_0 exp(-p / K), so what the alpha shape adds in area it adds in mass
    (`mass_balance` reports it; docs/method.md, section 5.1).
    """

    def __init__(self, scene: Scene, dt, *, beta=None, gamma=None, rho_inf=None,
                 alpha=1.3,
                 remesh="auto", remesh_interval=10, quasi_static=False, petsc_options=None,
                 transfer="persist", smoothing="auto", formulation="auto", max_retries=4,
                 min_dt=None, checkpoint_every=0, checkpoint_dir=None, progress=True,
                 refine="auto", coincident_distance=0.05, reproducible=True, conserve_mass=True,
                 shortcuts=RemeshShortcuts(), comm=MPI.COMM_WORLD):
        if not isinstance(scene, Scene):
            raise ValueError(f"scene must be a pfem.Scene([bodies], gravity=...), got a "
                             f"{type(scene).__name__}")
        self.scene, self.comm = scene, comm
        check_identical_on_ranks(comm, scene)   # before any other collective
        self._dt_of_t = dt if callable(dt) else None
        dt = positive_number("dt", dt(0.0) if callable(dt) else dt, "s")
        contact = len(scene.bodies) > 1 and not all(is_rigid(b.material) for b in scene.bodies)
        self.integrator = time_integrator(
            beta, gamma, rho_inf, quasi_static,
            dissipative=contact or any(_is_plastic(b.material) for b in scene.bodies))
        self.alpha = finite_number("alpha", alpha)
        if self.alpha <= 1.0:
            raise ValueError(f"alpha must be > 1 (typically 1.2-1.5), got {self.alpha}")
        if transfer not in TRANSFERS:
            raise ValueError(f"transfer must be one of {TRANSFERS}, got {transfer!r}")
        self.transfer = transfer
        if smoothing not in SMOOTHINGS:
            raise ValueError(f"smoothing must be one of {SMOOTHINGS}, got {smoothing!r}")
        self.smoothing = smoothing
        if not (refine is None or isinstance(refine, Refinement)
                or (isinstance(refine, str) and refine == "auto")):
            raise ValueError(f"refine must be None or a pfem.Refinement(max_edge=..., "
                             f"min_distance=...) or \"auto\", got {refine!r}")
        coincident_distance = finite_number("coincident_distance", coincident_distance)
        if not 0.0 <= coincident_distance <= 0.25:
            raise ValueError(f"coincident_distance must be in [0, 0.25] spacings (0: off; a "
                             f"larger one removes particles of ordinary clouds: use "
                             f"refine=pfem.Refinement(min_distance=...) for that), got "
                             f"{coincident_distance!r}")
        self.progress = bool(progress)
        self.reproducible = bool(reproducible)
        self.conserve_mass = bool(conserve_mass)
        self.checkpoint_every = non_negative_integer(
            "checkpoint_every", checkpoint_every, " (steps between checkpoints; 0: none)")
        if self.checkpoint_every and checkpoint_dir is None:
            raise ValueError("checkpoint_every > 0 needs a checkpoint_dir")
        self.checkpoint_dir = checkpoint_dir
        self._restart_gauss = None
        # 0 or less would remesh at every step, a fraction would be cut to a whole number
        remesh_interval = non_negative_integer("remesh_interval", remesh_interval,
                                               " (steps between forced remeshes)")
        if remesh_interval < 1:
            raise ValueError("remesh_interval must be a whole number >= 1 (steps between "
                             "forced remeshes; remesh=\"always\" remeshes at every step), got 0")
        max_retries = non_negative_integer("max_retries", max_retries,
                                           " (dt halvings after a failed step; 0: none)")
        self._min_dt_follows_dt = min_dt is None
        self.clock = Clock(dt, dt * 0.5**max_retries if min_dt is None
                           else positive_number("min_dt", min_dt, "s"), max_retries)
        for body in scene.bodies:
            if not hasattr(body.material, "lame"):
                raise ValueError(f"body {body.name!r}: material must be a pfem material "
                                 "(LinearElastic, J2Plastic, DruckerPrager, Rigid), got "
                                 f"{body.material!r}")
        self._hold_rigid_bodies()      # adds the rigid bodies' supports: before the tags
        if scene.axisymmetric:
            hold_the_axis(scene.bodies)
        check_boundary_conditions(scene)
        self.particles = ParticleState.from_bodies(scene.bodies)
        self._materials = [b.material for b in scene.bodies]
        self._mixed_bodies = self._choose_formulation(formulation)
        self.petsc_options = {**self._default_petsc_options(), **(petsc_options or {})}
        self._supports = self._global_supports()
        self._start_prescribed_motion()
        self._particle_density_constants = self._density_constants()
        self._loads = [(i, load) for i, b in enumerate(scene.bodies) for load in b.loads]
        load_values(self._loads, 0.0)      # a load function that gives no number: refused now
        # quasi-static: loads ramped over each step from what the last step applied
        self.load_ramp = (LoadRamp.unloaded(self._loads, self.scene.gravity)
                          if self.integrator.quasi_static else None)
        self._attempt_loads = None
        self.forms = CompiledForms(comm, [load.kind for _, load in self._loads],
                                   mixed=self._mixed_bodies.any(),
                                   plastic=any(map(_is_plastic, self._materials)),
                                   dynamic=not self.integrator.quasi_static,
                                   averaged=self.integrator.averages,
                                   axisymmetric=scene.axisymmetric)
        self.integrator.set_constants(self.forms.constants)
        if self.integrator.averages:     # the first step's loads at t_n = 0
            self._set_loads(0.0)
            self.forms.keep_step_start_loads()
        self.forms.constants["gravity"].value[:] = self.scene.gravity
        self.ledger = Ledger.empty(len(scene.bodies), len(self.particles.x))
        self._problem: StepProblem | None = None
        self.remesher = Remesher(comm, [b.name for b in scene.bodies],
                                 [is_rigid(m) for m in self._materials], self._contact_pairs(),
                                 self.alpha, scene.contact.alpha, transfer == "persist",
                                 shortcuts, remesh, remesh_interval)
        # "auto": a plastic flow stretches the cloud (the upset billet's side cells pass
        # the alpha test's limit from 44 % on); an elastic body's stays near its own
        plastic = np.array([_is_plastic(m) for m in self._materials])
        self.refiner = Refiner(comm, AUTO_REFINEMENT if refine == "auto" else refine,
                               coincident_distance, ~self.remesher.rigid,
                               plastic if refine == "auto" else None)
        if self.refiner.rule is not None:
            check_refinement_keeps_the_cloud(scene, self.refiner.refined,
                                             self.refiner.rule.min_distance,
                                             coincident_distance)
        self._mesh_keys = None
        self._check_initial_overlap()

    # -- set-up ---------------------------------------------------------------------
    def _hold_rigid_bodies(self):
        """A rigid body moves as a whole as prescribed, or not at all."""
        for body in self.scene.bodies:
            if not is_rigid(body.material):
                continue
            moving = [s for s in body.supports if s.velocity is not None]
            if any(len(s.particles) != len(body.points) for s in moving) or len(moving) > 1:
                raise ValueError(f"rigid body {body.name!r}: prescribe one velocity for all its "
                                 "particles, body.prescribe(velocity=lambda t: (vx, vy))")
            if not moving:
                body.supports[:] = [Support(np.arange(len(body.points)), (0, 1))]

    def _default_petsc_options(self) -> dict:
        """DEFAULT_PETSC_OPTIONS ("l2" line search, for stick-slip switches and stiff
        contact); a scene with no contact pair and no plastic body has a smooth residual
        and takes the cheaper backtracking line search and a tangent refreshed every eighth
        iterate; in the displacement formulation, on one rank with few unknowns PETSc's
        own LU instead of MUMPS, else MUMPS factors without scaling,
        refreshed every 16th iterate, of the tangent's symmetric part (LDL^T) where no
        surface load makes it unsymmetric (solver.py); quasi-static and smooth: full Newton
        steps on the tangent of every iterate (QUASI_STATIC_SMOOTH_OPTIONS)."""
        smooth = not len(self._contact_pairs()) and not any(map(_is_plastic, self._materials))
        options = dict(DEFAULT_PETSC_OPTIONS)
        small = 2 * len(self.particles.x) <= SMALL_PROBLEM_UNKNOWNS
        if smooth:
            options.update(SMOOTH_PROBLEM_OPTIONS)
            if not self._mixed_bodies.any():
                options.update(SMALL_PROBLEM_LU if small and self.comm.size == 1
                               else SMOOTH_DISPLACEMENT_MUMPS)
                if any(body.loads for body in self.scene.bodies):
                    options["pc_type"] = "lu"
            if self.integrator.quasi_static:
                options.update(QUASI_STATIC_SMOOTH_OPTIONS)
        return options

    def contact_pairs(self) -> list[tuple[str, str]]:
        """The pairs of bodies that take part in contact (two rigid bodies never do)."""
        names = [b.name for b in self.scene.bodies]
        return [(names[i], names[j]) for i, j in self._contact_pairs()]

    def _contact_pairs(self) -> np.ndarray:
        """Body pairs that take part in contact (two rigid bodies never do)."""
        n = len(self.scene.bodies)
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n)
                 if not (is_rigid(self._materials[i]) and is_rigid(self._materials[j]))]
        return np.array(pairs, np.int64).reshape(-1, 2)

    def _choose_formulation(self, formulation):
        """Per body: True where the u-theta (mixed) formulation is used. "auto" picks it
        for plastic and near-incompressible (nu > 0.45) bodies, where P1 locks; a
        dilatant Drucker-Prager body (dilatancy_angle > 0) returns there at the pressure
        of theta, its plastic volume change eta_bar dgamma entering the volumetric
        constraint (docs/method.md, section 3.1)."""
        if formulation not in FORMULATIONS:
            raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
        if formulation == "displacement":
            return np.zeros(len(self._materials), bool)
        if formulation == "mixed":
            return np.ones(len(self._materials), bool)
        return np.array([_is_plastic(m) or (not is_rigid(m) and m.nu > 0.45)
                         for m in self._materials])

    def _density_constants(self):
        """Per particle: the material's density rho_0 (kg/m^3) and bulk modulus
        K = lambda + 2 mu / 3 (Pa; 0 for rigid bodies)."""
        rho_0 = np.array([m.rho for m in self._materials], dtype=np.float64)
        bulk = np.array([0.0 if is_rigid(m) else m.lame[0] + 2.0 * m.lame[1] / 3.0
                         for m in self._materials])
        return rho_0[self.particles.body], bulk[self.particles.body]

    def _global_supports(self):
        """(global particle ids, components, velocity fn, body index) of every support
        (its particles: the tagged ones, inserted ones included)."""
        supports = [(s, i) for i, body in enumerate(self.scene.bodies) for s in body.supports]
        mask = self.particles.support_mask
        return [(np.flatnonzero(mask[:, k]), s.components, s.velocity, i)
                for k, (s, i) in enumerate(supports)]

    def _start_prescribed_motion(self):
        """Particles moved by a prescribed velocity start with it (m/s). From rest the
        trapezoidal rule would give them 2 v and 0 in turn (v_{n+1} = 2 du/dt - v_n with
        du = v dt), and the consistent mass would pass the matching accelerations, of
        order v/dt, to their free neighbours."""
        for ids, _, velocity, _ in self._supports:
            if velocity is not None:
                self.particles.v[ids] = finite_vector("prescribed velocity", velocity(0.0))

    def on_rank0(self, fn):
        """fn() on rank 0, its result on every rank, or its error raised on every rank
        (collective; parallel.on_rank0)."""
        return on_rank0(self.comm, fn)

    def _check_initial_overlap(self):
        """Bodies must not overlap at t = 0 (and every body's cloud must triangulate:
        duplicates, collinear clouds raise here). The alpha shapes this needs are the
        first Step I's (the cloud has not moved yet), so they are kept for it: a second
        triangulation of the initial cloud would cost as much again (2 s of Qhull on
        a 1e5-particle grid, whose cocircular points are its slow case)."""
        def check():
            tris = self.remesher.pending = self.remesher.triangulate(self.particles, step=1)
            check_alpha_shapes(self.scene, tris, self.alpha)
            hit = overlapping_bodies(self.particles.x, self.particles.body, tris,
                                     [b.name for b in self.scene.bodies])
            if hit:
                raise ValueError(f"bodies {hit[0]!r} and {hit[1]!r} overlap at the start: "
                                 f"{hit[2]} particle(s) of {hit[1]!r} lie inside {hit[0]!r}; "
                                 "move them apart (touching is allowed)")
            check_loads_on_boundary(self.scene, tris)
        self.on_rank0(check)

    # -- Step I: mesh ---------------------------------------------------------------
    def _build_problem(self, times):
        """Step I: triangulate (rank 0) and build the step's mesh and problem. When the
        new triangulation has exactly the cells of the current mesh (no interface
        elements, history kept per cell), the current mesh, forms and matrix already are
        that mesh: they are kept (the usual case between element flips)."""
        t0 = time.perf_counter()
        remesher = self.remesher
        remesher.flip_hints = {}
        self._refine_particles()
        tested = remesher.kept_shapes(self.particles)
        cells, interface, unchanged, shapes = None, None, False, None
        if self.comm.rank == 0:
            previous = remesher.shapes
            remesher.shapes = remesher.pending or remesher.triangulate(
                self.particles, tested, self.step_index + 1)
            remesher.pending = None
            shapes = remesher.shapes_to_share()
            cells = np.concatenate([t.cells + off for t, off in remesher.shapes])
            t_interface = time.perf_counter()
            interface = self._interface_elements()
            times["interface_elements"] = time.perf_counter() - t_interface
            cells = np.concatenate([cells, interface.nodes])
            # every body kept its cells (reuse.py) and no interface now or before: same keys
            kept = (previous is not None and self._mesh_keys is not None
                    and len(interface) == 0 and len(self._mesh_keys) == len(cells)
                    and all(new.cells is old.cells
                            for (new, _), (old, _) in zip(remesher.shapes, previous)))
            keys = self._mesh_keys if kept else np.sort(cell_keys(cells, len(self.particles.x)))
            unchanged = (self._problem is not None and self.transfer == "persist"
                         and remesher.shortcuts.kept_mesh
                         and len(interface) == 0 and self._problem.contact is None
                         and np.array_equal(keys, self._mesh_keys))
            self._mesh_keys = keys
        unchanged, interface, shapes, remesher.sources = self.comm.bcast(
            (unchanged, None if unchanged else interface, shapes, remesher.sources), root=0)
        remesher.receive(shapes)
        times["delaunay_alpha"] = time.perf_counter() - t0
        remesher.steps_since_remesh = 0
        if unchanged:
            return
        t0 = time.perf_counter()
        old_gauss = self.cell_history()
        refined = self.refiner.take() is not None
        self._restart_gauss = None
        if self._problem is not None:
            self._problem.destroy()
        mesh = pmesh.create_particle_mesh(self.comm, pmesh.ufl_domain(), self.particles.x, cells)
        times["mesh_creation"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        supports = [(ids, comps) for ids, comps, _, _ in self._supports]
        selections = list(self.particles.load_mask.T)
        self._problem = StepProblem(self.forms, mesh, self.particles.body, self._materials,
                                    supports, selections, len(self.particles.x),
                                    self.petsc_options, prefix=f"pfem{id(self)}_",
                                    mixed_bodies=self._mixed_bodies, interface=interface,
                                    x_start=self.particles.x,
                                    factor_on_rank0=self.reproducible)
        carried = (None if old_gauss is None else carried_over_values(
            self.comm, *old_gauss, cell_keys(mesh.cell_particles, len(self.particles.x))))
        density = self._cell_densities(carried, 0 if old_gauss is None else len(old_gauss[0]),
                                       refined)
        # a transferred state returns to the yield surface with the next step's dt
        self._problem.start_from(self.particles, carried, self.clock.dt_next, density)
        self._particle_masses_from_mesh()
        times["form_creation"] = time.perf_counter() - t0

    def _cell_densities(self, carried, n_old, refined):
        """rho per local cell of the new mesh (kg/m^3), or None: each body cell keeps its
        carried rho (found in `carried`) and the others take the particles' density
        (conserve_mass=False), or, with conserve_mass, every cell takes its mass from the
        particles' masses (mass.py) unless the body cells are exactly the last mesh's
        (carried: all found, none dropped of the n_old this rank held) and no refinement
        (`refined`) moved masses (None: each keeps its rho, as on a step that keeps the
        mesh). The particles' masses are set here on the first mesh."""
        prob, p = self._problem, self.particles
        body = prob.body_cell
        cells = prob.pmesh.cell_particles
        own = cells[prob.owned_body_cells]
        tributary = None
        if p.mass is None or self.conserve_mass:
            tributary = tributary_areas(self.comm, own,
                                        cell_measures(p.x, own, self.scene.axisymmetric),
                                        len(p.x))
        if p.mass is None:
            p.mass = initial_masses(p.rho, tributary, p.body, p.h)
        if not self.conserve_mass:
            density = np.zeros(len(cells))
            found = np.zeros(len(cells), bool)
            if carried is not None:
                found = carried[1] & body
                density[found] = carried[0][found, 5]
            new = body & ~found      # only these take the particles' density
            density[new] = gauss_values_from_particles(cells[new], p.rho)
            return density
        if carried is not None and not refined:
            counts = self.comm.allreduce(np.array([
                n_old, np.count_nonzero(carried[1][prob.owned_body_cells]), len(own)]))
            if counts[0] == counts[1] == counts[2]:
                return None
        density = np.zeros(len(cells))
        density[body] = densities_from_masses(cells[body], p.mass, tributary)
        return density

    def _interface_elements(self) -> InterfaceData:
        """Rank 0: the interface elements of this step (contact/setup.py)."""
        p = self.particles
        return interface_data(p.x, p.body, p.h, self.remesher.shapes, self._contact_pairs(),
                              self.scene, self._materials, self.ledger.friction_history)

    def cell_history(self):
        """(keys, state) of this rank's owned body cells of the current mesh, over the
        current particle ids (keys.cell_keys; state per cell: sigma_n (4, Mandel, Pa),
        eps_p_n, rho_n (kg/m^3)): the history a remesh carries over cell by cell, and
        that a checkpoint stores (after a restart, until the first mesh: the
        checkpoint's, on rank 0). None with transfer="particles"."""
        prob = self._problem
        if prob is None and self._restart_gauss is not None:
            keys, values = self._restart_gauss
            if self.comm.rank != 0:
                keys, values = keys[:0], values[:0]
            renumbering = self.refiner.renumbering
            if renumbering is None:
                return keys, values
            # the first step after the restart refined (no interface element has a split
            # edge: split edges are interior)
            cells = key_digits(keys, renumbering.n_old)
        elif prob is None or self.transfer != "persist":
            return None
        else:
            cells, values = prob.cell_history()
        if self.refiner.renumbering is not None:
            # particles inserted or removed since this mesh: the cells over the new ids
            cells, values = self.refiner.renumbering.cell_state(cells, values)
        return cell_keys(cells, len(self.particles.x)), values

    # -- particle insertion and removal (remesh/insertion.py) ---------------------------
    def _refine_particles(self):
        """Collective, before Step I: the coincidence rule and, when refine is on,
        insertion and removal (remesh/refiner.py); what is keyed by particle ids
        follows."""
        p = self.particles
        refined = self.refiner.refine(p, self.remesher, self.step_index + 1,
                                      len(self.scene.bodies))
        if refined is not None:
            self.particles, bodies = refined
            self._renumber(self.refiner.renumbering.old_to_new, len(p.x), bodies)

    def _renumber(self, old_to_new, n_old, refined_bodies):
        """Carry everything keyed by particle ids over a refinement (old_to_new: new id
        of each old particle, -1 if removed)."""
        p, n_new = self.particles, len(self.particles.x)
        self._supports = self._global_supports()
        self._particle_density_constants = self._density_constants()
        self.ledger.renumber(old_to_new, n_old, n_new)
        self._mesh_keys = None
        self.remesher.renumber(old_to_new, p.offsets, refined_bodies)

    @property
    def flip_tolerance(self) -> float:
        """rad: a previous diagonal this close to Delaunay is kept (remesh/hysteresis.py;
        negative: never)."""
        return self.remesher.flip_tolerance

    @flip_tolerance.setter
    def flip_tolerance(self, value):
        self.remesher.flip_tolerance = float(value)

    # -- the step -------------------------------------------------------------------
    def _prescribed_increments(self, t, dt):
        """du on supports: 0 for fixed, int_t^{t+dt} v dt (midpoint rule) for moving."""
        inc = np.zeros_like(self.particles.x)
        for ids, _, velocity, _ in self._supports:
            if velocity is not None:
                inc[ids] = dt * finite_vector("prescribed velocity", velocity(t + 0.5 * dt))
        return inc

    def _set_loads(self, dt, dt_nominal=None):
        """The forms' load values at the end of an attempt of dt (s) at this step, whose
        nominal dt is dt_nominal (s; default dt): the loads' values at t + dt, or in a
        quasi-static run their ramp to t + dt_nominal (loading.py), gravity included."""
        dt_nominal = dt if dt_nominal is None else dt_nominal
        if self.load_ramp is None:
            values = load_values(self._loads, self.time + dt)
        else:
            targets = load_values(self._loads, self.time + dt_nominal) + [
                np.asarray(self.scene.gravity, dtype=float)]
            values = self.load_ramp.over_step(targets, dt / dt_nominal if dt_nominal else 1.0)
            self.forms.constants["gravity"].value[:] = values.pop()
        for constant, value, (_, load) in zip(self.forms.load_values, values, self._loads):
            if load.kind == "traction":
                constant.value[:] = value
            else:
                constant.value = float(value)
        self._attempt_loads = values

    def absolute_tolerance(self):
        """SNES atol (N/m): 1e-12 of the force E*h of a unit strain over one spacing;
        axisymmetric (N), over the ring 2 pi r_max of the outermost particle."""
        E = max(b.material.E for b in self.scene.bodies)
        h = float(self.particles.h.min())
        ring = 2.0 * np.pi * max(float(np.abs(self.particles.x[:, 0]).max()), h) \
            if self.scene.axisymmetric else 1.0
        return 1e-12 * E * h * ring

    def step(self, t_max=None) -> StepRecord:
        """One PFEM step (docs/method.md, section 1), never past t_max (s; the step is
        shortened to land on it): Step I, the mesh of the particles (when the remesh
        policy says so); the Newmark step solved on it, dt halved on failure; Steps II
        and III at its end. The state is never half-updated: a step that fails raises
        StepFailed with everything as before it."""
        if self._dt_of_t is not None:
            self._follow_dt_of_t()
        if t_max is not None:
            self.clock.land_on(finite_number("t_max", t_max))
        times = {}
        remeshed = self.remesher.due(self.particles, self._problem is not None,
                                     lambda: self.refiner.due(self.particles,
                                                              self.remesher.shapes))
        if remeshed:
            self._build_problem(times)                                   # Step I
        dt, iterations, retries, remeshed = self._solve(times, remeshed)
        record = self._commit(dt, iterations, remeshed, retries, times)  # Steps II, III
        if self.checkpoint_every and self.step_index % self.checkpoint_every == 0:
            self.checkpoint(self.checkpoint_dir)
        return record

    def _solve(self, times, remeshed):
        """The step's nonlinear solve from clock.dt_next: a failure on a moved mesh
        (remesh="auto") rebuilds the mesh first, then dt is halved up to max_retries
        times. Returns (dt, Newton iterations of all attempts, halvings, remeshed); raises
        StepFailed. A scene of rigid bodies only has no unknown: its step is the
        prescribed motion (every rigid particle is moved or fixed), set without a solve."""
        dt, ok, retry, reason, iterations = self.clock.dt_next, False, 0, 0, 0
        if self.remesher.rigid.all():
            prob = self.problem
            self.integrator.set_step(self.forms.constants, dt)
            self._set_loads(dt, dt)
            prob.set_prescribed_increments(self._prescribed_increments(self.time, dt))
            unknown = prob.fields.unknown
            unknown.x.array[:] = 0.0
            for bc in prob.bcs:
                bc.set(unknown.x.array)
            prob.residual_norms = np.zeros(0)
            times["solve"] = 0.0
            return dt, 0, 0, remeshed
        while not ok and self.clock.may_retry(retry, dt):
            t0 = time.perf_counter()
            reason, attempt_iterations, ok = self._try_step(dt, self.clock.dt_next)
            iterations += attempt_iterations
            times["solve"] = times.get("solve", 0.0) + time.perf_counter() - t0
            if not ok and not remeshed and self.remesher.policy == "auto":
                # the moved mesh may be what failed: rebuild it before cutting dt
                log.info("step %d at t=%.6g: SNES reason %d %s on the moved mesh; remeshing",
                         self.step_index + 1, self.time, reason, reason_name(reason))
                remeshed = True
                self._build_problem(times)
                continue
            if not ok:
                log.info("step %d at t=%.6g: SNES reason %d %s with dt=%.3g; halving dt",
                         self.step_index + 1, self.time, reason, reason_name(reason), dt)
                dt *= 0.5
                retry += 1
        if not ok:
            raise StepFailed(
                f"step {self.step_index + 1} from t={self.time:.6g} s did not converge after "
                f"{retry} dt halvings (last dt={2 * dt:.3g} s, min_dt={self.clock.min_dt:.3g} s, "
                f"SNES reason {reason_text(reason)}); {self._failure_advice()}")
        return dt, iterations, retry, remeshed

    def _failure_advice(self) -> str:
        """What to change after a step failed every retry."""
        if self.integrator.quasi_static:
            # each halving of dt halved the load increment (loading.py)
            return ("the load increment was halved with dt each time: check the load is below "
                    "the limit load of the structure and the body is held against rigid "
                    "motion, or raise max_retries to cut it further")
        return ("reduce dt, check supports and loads (a load above the limit load of the "
                "structure has no solution), or raise max_retries")

    def close(self):
        """Collective: free the PETSc objects of the current mesh's problem (matrix,
        vectors, SNES and the MUMPS factors) on every rank now. Left to Python's cycle
        collector, which runs when each rank's own allocations say, a MUMPS factor would
        be freed on one rank while the other is in another collective; call it when a
        simulation is done but its process goes on (the next step would rebuild them)."""
        if self._problem is not None:
            self._problem.destroy()
        self._problem, self._mesh_keys = None, None

    def checkpoint(self, folder):
        """Write the restartable state to folder/checkpoint.pkl, atomically (collective).
        The next step then starts with a fresh SNES, as a run resumed from the checkpoint
        does: a tangent lagged over steps (smooth scenes) would otherwise be older in
        this run than in the resumed one, and the two would differ at Newton's tolerance
        instead of not at all (one more factorisation per checkpoint)."""
        from . import checkpoint
        path = checkpoint.write(self, folder)
        if self._problem is not None:
            self._problem.renew_solver()
        return path

    def restart(self, path):
        """Continue from a checkpoint (file or folder) of a simulation of the same scene:
        the run then goes on exactly as the one that wrote it."""
        from . import checkpoint
        state = checkpoint.read(self, path)
        self.particles = state.pop("particles")
        self._restart_gauss = state.pop("gauss")
        # the last alpha shapes (rank 0) seed the next Step I's kept diagonals
        self.remesher.reset(state.pop("triangulation"), state.pop("steps_since_remesh"))
        for key in ("format", "bodies", "particle_count"):
            state.pop(key)
        # where the run was in time; the time step settings are this Simulation's own
        saved = state.pop("clock")
        self.clock = dataclasses.replace(self.clock, t=saved.t, step=saved.step,
                                         dt_next=saved.dt_next)
        if self._dt_of_t is not None:     # a dt(t) schedule's state: its last nominal dt
            self.clock = dataclasses.replace(
                self.clock, dt=saved.dt,
                min_dt=saved.min_dt if self._min_dt_follows_dt else self.clock.min_dt)
        if self.integrator.averages:     # the next step's loads at t_n: those at t
            self._set_loads(0.0)
            self.forms.keep_step_start_loads()
        self.ledger = state.pop("ledger")
        ramp = state.pop("load_ramp")
        if (ramp is None) != (self.load_ramp is None):
            kind = "dynamic" if ramp is None else "quasi-static"
            raise ValueError(f"checkpoint {path} is of a {kind} run: restart it in a "
                             f"Simulation with quasi_static={ramp is not None}")
        self.load_ramp = ramp
        if state:
            raise ValueError(f"checkpoint {path}: unknown entries {sorted(state)}")
        # the particle count may differ from the scene's (refine): the per-particle
        # tables follow the checkpoint's particles
        self._supports = self._global_supports()
        self._particle_density_constants = self._density_constants()
        self.refiner.renumbering = None
        if self._problem is not None:
            self._problem.destroy()
        self._problem, self._mesh_keys = None, None
        return self

    def _try_step(self, dt, dt_nominal):
        prob = self.problem
        self.integrator.set_step(self.forms.constants, dt)
        self._set_loads(dt, dt_nominal)
        prob.set_prescribed_increments(self._prescribed_increments(self.time, dt))
        # Predictor du = dt v_n. (Adding dt^2 a_n / 2 is worse: the trapezoidal rule keeps
        # high-frequency noise in a_n, which raised the first residual 60-fold and the
        # Newton count from 3 to 7 on the fine cantilever.)
        guess = dt * prob.fields.v_n.x.array.reshape(-1, 2)
        # a solve that fails is tried again with the same dt by the recovery variants
        # (the exact tangent, another line search) before the caller cuts dt
        variants = (None, *prob.recoveries)
        total = 0
        for k, variant in enumerate(variants):
            reason, iterations = prob.solve(guess, self.absolute_tolerance(), variant)
            total += iterations
            du = prob.du()
            ok = reason > 0 and np.isfinite(du).all() and not self._inverts_cells(prob, du)
            ok = bool(self.comm.allreduce(ok, op=MPI.LAND))
            if ok or k + 1 == len(variants):
                break
            log.info("step %d at t=%.6g, dt=%.3g: SNES reason %d %s with %s; retrying with "
                     "the %s variant", self.step_index + 1, self.time, dt, reason,
                     reason_name(reason), variant or "the configured options", variants[k + 1])
        return reason, total, ok

    @staticmethod
    def _inverts_cells(prob, du):
        return (prob.end_of_step_cell_areas(du) <= 0.0).any()

    @property
    def time(self) -> float:
        """t (s) at the end of the last committed step."""
        return self.clock.t

    @property
    def step_index(self) -> int:
        """The number of committed steps."""
        return self.clock.step

    @property
    def dt(self) -> float:
        """The nominal time step (s): the constructor's dt, or dt(t) at the last step."""
        return self.clock.dt

    def _follow_dt_of_t(self):
        """A dt(t) schedule: the nominal dt (and a default min_dt, dt / 2**max_retries)
        of the step starting at t. A smaller dt holds from this step on; a larger one is
        reached by doubling from the old one. The schedule is a function of t alone, so
        a restarted run steps as the uninterrupted one."""
        c = self.clock
        dt = positive_number("dt", self._dt_of_t(c.t), f"s (dt(t) at t = {c.t:.6g} s)")
        if dt != c.dt:
            min_dt = dt * 0.5**c.max_retries if self._min_dt_follows_dt else c.min_dt
            # from the old nominal dt the larger one doubles at once; after a cut, or to a
            # smaller dt, the step takes the smaller of the two
            grow = dt > c.dt and c.dt_next >= c.dt
            self.clock = dataclasses.replace(
                c, dt=dt, min_dt=min_dt, dt_next=min(dt, 2.0 * c.dt) if grow else min(c.dt_next, dt))

    @property
    def problem(self) -> StepProblem:
        return self._problem

    def _commit(self, dt, iterations, remeshed, retries, times):
        """The converged step's end: Step II (Gauss-point increments to the particles),
        the contact bookkeeping, Step III (the particles move), then the step's record."""
        t0 = time.perf_counter()
        prob = self._problem
        end = prob.end_of_step(dt, self.integrator, len(self.scene.bodies),
                               with_supports=bool(self._supports))
        # owned (particle, du, v_{n+1}, a_{n+1}) of every rank, gathered once
        gathered = [allgather_rows(self.comm, part) for part in end.owned()]
        t_smooth = time.perf_counter()
        self._smooth_to_particles(end, gathered)
        times["smoothing"] = time.perf_counter() - t_smooth     # Step II alone
        if not self.conserve_mass:
            self._update_particle_density(gathered[0])
        contact_energy = self._keep_contact_state(prob)
        self._update_particles(gathered, dt)                     # Step III
        prob.advance(end)
        self._keep_reactions(end)
        self.ledger.external_work += end.work
        self.ledger.plastic_work += self.comm.allreduce(
            float(end.plastic_work[prob.owned_body_cells].sum()))
        if self.load_ramp is not None:
            self.load_ramp.applied = [*self._attempt_loads,
                                      self.forms.constants["gravity"].value.copy()]
        self.clock.advance(dt, cut=retries > 0)
        self.remesher.steps_since_remesh += 1
        record = self._step_record(prob, end, dt, iterations, remeshed, retries, times,
                                   contact_energy)
        times["transfer"] = time.perf_counter() - t0     # Steps II-III and the record
        self.remesher.sources = None
        self.ledger.history.append(record)
        return record

    def _smooth_to_particles(self, end, gathered):
        """Step II: the body cells' increments of stress and eps_p onto the particles."""
        prob, p = self._problem, self.particles
        own = prob.owned_body_cells
        increments, lumped = self._smooth(prob.pmesh.cell_particles[own],
                                          np.column_stack([end.dsigma, end.deps_p])[own],
                                          end.areas[own], gathered)
        p.stress += increments[:, :4]
        # the equivalent plastic strain only grows: its increments take the lumped
        # projection (a positive average), as the linear patch fit can undershoot zero
        p.eps_p += lumped[:, 4]

    def _particle_masses_from_mesh(self):
        """The new mesh's particles' masses m_I: their lumped shares of its cells' masses
        rho A (mass.py), which the cells keep until the next mesh; with conserve_mass
        their densities m_I / V_I too. Particles in no cell keep theirs (collective)."""
        prob, p = self._problem, self.particles
        own = prob.owned_body_cells
        cells = prob.pmesh.cell_particles[own]
        areas = cell_measures(p.x, cells, self.scene.axisymmetric)
        rho = prob.fields.rho.x.array[prob.dg0_dofs][own]
        sums = lumped_masses(self.comm, cells, np.column_stack([rho * areas, areas]), len(p.x))
        p.mass = np.where(sums[:, 1] > 0.0, sums[:, 0], p.mass)
        if self.conserve_mass:
            p.rho = particle_densities(p.mass, sums[:, 1], p.rho)

    def _update_particle_density(self, meshed_ids):
        """rho_I = rho_0 exp(-p_I / K) on the meshed particles of deformable bodies: the
        density of the particle's elastic state, which seeds the cells a remesh creates
        with conserve_mass=False (docs/method.md, section 5.1). Particles in no cell keep
        theirs."""
        p = self.particles
        meshed = np.zeros(len(p.x), bool)
        meshed[meshed_ids] = True
        rho_0, bulk = self._particle_density_constants
        deformable = meshed & (bulk > 0.0)
        p.rho[deformable] = rho_0[deformable] * np.exp(
            -mandel.pressure(p.stress[deformable]) / bulk[deformable])

    def _keep_contact_state(self, prob) -> float:
        """The step's contact forces per body pair and the friction history and normal
        multipliers the next interface mesh starts from; returns the stored contact
        energy (J/m)."""
        if prob.contact is None:
            self.ledger.contact_forces, self.ledger.friction_history = {}, None
            return 0.0
        contact_energy = prob.contact.energy(self.comm)
        self.ledger.contact_forces = self._pair_forces(prob)
        elements, tractions = prob.contact.tractions(self.comm)     # t_T, t_N (Pa)
        keys = prob.contact.interface.face_keys(len(self.particles.x))[elements]
        order = np.argsort(keys)
        self.ledger.friction_history = (keys[order], tractions[order])
        return contact_energy

    def _keep_reactions(self, end):
        """The support forces of the step, per body and per particle (all ranks)."""
        if end.support_force is None:
            return
        self.ledger.reactions = end.support_force
        n = end.n_owned
        ids, forces = (allgather_rows(self.comm, part)
                       for part in (end.particles[:n], end.particle_support_force))
        self.ledger.particle_reactions = np.zeros_like(self.particles.x)
        self.ledger.particle_reactions[ids] = forces

    def _step_record(self, prob, end, dt, iterations, remeshed, retries, times,
                     contact_energy) -> StepRecord:
        """The committed step's energies, momentum, mass balance and solver figures."""
        own = prob.owned_body_cells
        lmbda, mu = prob.cell_lame
        strain_energy = self.comm.allreduce(float(np.sum(
            complementary_energy_density(end.sigma[own], lmbda[own], mu[own])
            * end.areas[own])))
        kinetic = prob.kinetic_energy()
        momentum = prob.linear_momentum()
        n_bodies = len(self.scene.bodies)
        body_area, body_mass, density_range = _body_totals(prob, end, n_bodies, self.comm)
        particle_mass = np.bincount(self.particles.body, weights=self.particles.mass,
                                    minlength=n_bodies)
        a = prob.contact.augmentation if prob.contact is not None else None
        augmentation = {} if a is None else dict(
            contact_augmentations=a.augmentations, contact_penetration=a.penetration,
            contact_converged=a.converged)
        return StepRecord(self.step_index, self.time, dt, kinetic, strain_energy,
                          self.ledger.external_work, int(iterations), remeshed, retries, times,
                          prob.residual_norms.copy(), contact_energy, momentum,
                          body_area, body_mass, particle_mass, density_range,
                          self.remesher.sources, plastic_work=self.ledger.plastic_work,
                          **augmentation)

    def mixed_formulation(self, name) -> bool:
        """Whether the body is solved in the u-theta (mixed) formulation."""
        return bool(self._mixed_bodies[self.scene.body_index(name)])

    def mass_balance(self, name) -> float:
        """Relative change of the mass the body's particles carry (kg/m; meshed and in
        free flight, pfem_dolfinx/mass.py) since the first step: round-off with
        conserve_mass=True; otherwise what the cells a remesh creates (gaps filled,
        surfaces closing) added at the particles' density, less what dropped cells held;
        0.0 before the first step."""
        if not self.history:
            return 0.0
        i = self.scene.body_index(name)
        first = self.history[0].body_particle_mass[i]
        return float(self.history[-1].body_particle_mass[i] / first - 1.0) if first > 0.0 else 0.0

    def meshed_mass_fraction(self, name) -> float:
        """The body's meshed mass int rho dA over the mass its particles carry, at the
        last step: 1 but for the particles in free flight (1.0 before the first step)."""
        if not self.history:
            return 1.0
        i = self.scene.body_index(name)
        last = self.history[-1]
        total = last.body_particle_mass[i]
        return float(last.body_mass[i] / total) if total > 0.0 else 1.0

    def _smooth(self, cell_particles, increments, areas, gathered):
        """Gauss-point increments -> particles (Step II): (smoothed, lumped), where
        smoothed is the lumped projection or the patch recovery (smoothing="auto": the
        lumped projection on the particles of plastic bodies)."""
        n = len(self.particles.x)
        lumped_rows = np.zeros(n, bool)
        if self.smoothing == "auto":
            plastic = np.array([_is_plastic(m) for m in self._materials])
            deformable = np.array([not is_rigid(m) for m in self._materials])
            lumped_rows = plastic[self.particles.body]
            if not (deformable & ~plastic).any():
                lumped_rows[:] = True        # no elastic body: no patch fit at all
        if self.smoothing == "lumped" or lumped_rows.all():
            lumped = smoothed_increments(self.comm, cell_particles, increments, areas, n)[0]
            return lumped, lumped
        pid, du = gathered[:2]
        x_end = self.particles.x.copy()
        x_end[pid] += du
        # the stress components are fitted; eps_p takes the lumped projection
        smoothed, lumped = patch_recovered_increments(
            self.comm, cell_particles, increments, areas, x_end, self.particles.h, n,
            cache=self._problem.transfer_cache, fitted=4)
        smoothed[lumped_rows] = lumped[lumped_rows]
        return smoothed, lumped

    def _update_particles(self, gathered, dt):
        """The gathered (particle, du, v, a) of all ranks into the replicated state.
        Particles in no cell (cut loose by the alpha shape) fly under gravity."""
        pid, du, v, a = gathered
        p = self.particles
        in_mesh = np.zeros(len(p.x), bool)
        in_mesh[pid] = True
        free = np.flatnonzero(~in_mesh)
        p.x[pid] += du
        p.v[pid] = v
        p.a[pid] = a
        g = np.asarray(self.scene.gravity)
        x_start = p.x[free].copy()
        p.x[free] += dt * p.v[free] + 0.5 * dt**2 * g
        p.v[free] += dt * g
        p.a[free] = g
        if free.size:
            self._stop_free_particles_at_rigid_bodies(free, x_start)

    def _stop_free_particles_at_rigid_bodies(self, free, x_start):
        """A free flight whose straight path x_n -> x_{n+1} enters a rigid body (ending
        inside it or beyond it: a fast particle crossing a thin wall in one step) stops
        where it first crosses the body's surface, with the velocity's normal part
        removed (contact/free_flight.py): a free particle has no interface element."""
        rigid = [i for i, m in enumerate(self._materials) if is_rigid(m)]
        if not rigid:
            return
        p = self.particles

        def catch():
            if self.remesher.shapes is None:       # no alpha shape yet: nothing to stop at
                return free[:0], np.zeros((0, 2)), np.zeros((0, 2))
            parts = [self.remesher.shapes[i] for i in rigid]
            cells = np.concatenate([t.cells + off for t, off in parts])
            edges = np.concatenate([t.boundary_edges + off for t, off in parts])
            boundary = np.concatenate([t.boundary_particles + off for t, off in parts])
            caught, x, v = stop_at_rigid_surfaces(x_start, p.x[free], p.v[free], p.x, cells,
                                                  edges, boundary, 1e-3 * p.h[free].min())
            return free[caught], x, v

        rows, x, v = self.on_rank0(catch)
        p.x[rows], p.v[rows] = x, v

    # -- the loop and queries -------------------------------------------------------
    def run(self, t_end: float, callback=None):
        """Step until t_end (s); the last step is shortened to land on it.
        callback(sim, record), if given, runs after every step (output, monitoring).
        t_end at the current time steps nothing; a t_end before it raises a ValueError
        (time does not run backwards: a t_end in other units, or after a restart)."""
        t_end = finite_number("t_end", t_end)
        if t_end < self.time - 1e-12 * max(1.0, abs(self.time)):
            raise ValueError(f"run(t_end={t_end!r}): t_end is before the current time "
                             f"t={self.time:.12g} s (step {self.step_index}); give the end "
                             "time of the run, not a duration (run(sim.time + duration))")
        bar = None
        if self.progress and self.comm.rank == 0:
            from tqdm import tqdm
            # disable=None: no bar unless stderr is a terminal (a redirected log would
            # fill with carriage-return updates)
            bar = tqdm(total=t_end, initial=self.time, unit="s", desc="pfem", leave=False,
                       disable=None,
                       bar_format="{l_bar}{bar}| t={n:.4g}/{total:.4g} s [{elapsed}<{remaining}{postfix}]")
        while self.time < t_end - 1e-12 * max(1.0, t_end):
            record = self.step(t_max=t_end)
            contact = self._problem.contact if self._problem is not None else None
            log.info("step %d: t=%.6g s, dt=%.3g s, %d Newton iterations, %s, %d contact "
                     "elements, total energy %.6g J/m", record.step, record.t, record.dt,
                     record.newton_iterations, "remeshed" if record.remeshed else "mesh kept",
                     0 if contact is None else len(contact.interface.nodes),
                     record.total_energy)
            if callback is not None:
                callback(self, record)
            if bar is not None:
                bar.update(record.dt)
                bar.set_postfix(step=record.step, dt=f"{record.dt:.3g}",
                                newton=record.newton_iterations)
        if bar is not None:
            bar.close()
        return self.history

    @property
    def history(self) -> list:
        """The StepRecords of the committed steps (the ledger's)."""
        return self.ledger.history

    def _body_rows(self, name):
        return self.particles.body_slice(self.scene.body_index(name))

    def positions(self, name) -> np.ndarray:
        """(N, 2) current particle positions of a body (m), creation order."""
        return self.particles.x[self._body_rows(name)].copy()

    def velocities(self, name) -> np.ndarray:
        """(N, 2) particle velocities (m/s)."""
        return self.particles.v[self._body_rows(name)].copy()

    def initial_positions(self, name) -> np.ndarray:
        """(N, 2) the particles' initial positions X (m): body.points while the particles
        are the initial ones, interpolated for inserted particles."""
        return self.particles.x0[self._body_rows(name)].copy()

    def displacements(self, name) -> np.ndarray:
        """(N, 2) total displacement x - X (m)."""
        rows = self._body_rows(name)
        return self.particles.x[rows] - self.particles.x0[rows]

    def stresses(self, name) -> np.ndarray:
        """(N, 4) particle Cauchy stress, Mandel [xx, yy, zz, sqrt2 xy] (Pa)."""
        return self.particles.stress[self._body_rows(name)].copy()

    FIELDS = ("stress", "von_mises", "pressure", "eps_p", "displacement", "velocity",
              "density", "mass")

    def field(self, name, field) -> np.ndarray:
        """Per-particle values of a body: "stress" (N, 4) Mandel (Pa), "von_mises" (Pa),
        "pressure" (-tr sigma / 3, Pa, positive in compression), "eps_p" (equivalent
        plastic strain), "displacement" (m), "velocity" (m/s), "mass" (the mass the
        particle carries, kg per m of thickness; pfem_dolfinx/mass.py), "density" (that
        mass over the particle's tributary area on the last mesh, kg/m^3). Before the
        first step "mass" is not yet set (the first mesh sets it)."""
        rows = self._body_rows(name)
        stress = self.particles.stress[rows]
        values = {"stress": lambda: stress.copy(), "von_mises": lambda: mandel.von_mises(stress),
                  "pressure": lambda: -mandel.pressure(stress),
                  "eps_p": lambda: self.particles.eps_p[rows].copy(),
                  "displacement": lambda: self.displacements(name),
                  "velocity": lambda: self.velocities(name),
                  "density": lambda: self.particles.rho[rows].copy(),
                  "mass": lambda: self._particle_masses(rows)}
        if field not in values:
            raise ValueError(f"unknown field {field!r}; available: {self.FIELDS}")
        return values[field]()

    def _particle_masses(self, rows):
        if self.particles.mass is None:
            raise ValueError('field "mass": the particles\' masses are set by the first '
                             'mesh; call step() or run() first')
        return self.particles.mass[rows].copy()

    def reaction(self, name, where=None) -> np.ndarray:
        """Total force (N/m) the supports exert on the body's supported particles at the
        end of the last step; `where(x)`, a mask over the body's initial positions, keeps
        only some of them (one platen of two, the punch but not the base)."""
        index = self.scene.body_index(name)
        if where is None:
            return self.ledger.reactions[index].copy()
        rows = self.particles.body_slice(index)
        # the material points' initial positions (the interpolated ones of inserted
        # particles): body.points itself while the particles are the initial ones
        mask = particle_mask(name, where, self.particles.x0[rows], "reaction")
        return self.ledger.particle_reactions[rows][mask].sum(axis=0)

    def supported(self, name) -> np.ndarray:
        """(N, 2) bool over the body's current particles: the component is prescribed
        (fixed or moving; inserted particles inherit the support of their edge)."""
        index = self.scene.body_index(name)
        rows = self.particles.body_slice(index)
        out = np.zeros((rows.stop - rows.start, 2), bool)
        for ids, components, _, body in self._supports:
            if body == index:
                out[np.ix_(ids - rows.start, components)] = True
        return out

    def _pair_forces(self, prob) -> dict:
        """Contact force on body i from body j for every pair (N/m), all ranks."""
        n = len(self.scene.bodies)
        return {(i, j): prob.contact.force_between(self.comm, i, j)
                for i in range(n) for j in range(n) if i != j}

    def contact_state(self) -> dict:
        """The last step's interface elements (all ranks): slave particle, master face,
        body pair, normal gap (m), normal and tangential traction (Pa), active mask, the
        normal multiplier of the last solve (Pa), h_c (m), and the contact force on every
        particle (N, 2) (N/m); augmentations: the step's Uzawa updates."""
        prob = self._problem
        c = prob.contact if prob is not None else None
        if c is None or c.last is None:
            return {k: np.zeros(0) for k in ("slave", "gap", "normal_traction")}
        parts = self.comm.allgather((c.elements, c.last.normal_gap, c.last.normal_traction,
                                     c.last.tangential_traction, c.last.active, c.last.residual,
                                     c.multiplier))
        cols = [np.concatenate([part[k] for part in parts]) for k in range(7)]
        nodes = c.interface.nodes[cols[0]]
        forces = np.zeros_like(self.particles.x)        # contact force on each particle
        np.add.at(forces, nodes.ravel(), -cols[5].reshape(-1, 2))
        return dict(slave=nodes[:, 0], master_edge=nodes[:, 1:], pair=c.interface.pair[cols[0]],
                    gap=cols[1], normal_traction=cols[2], tangential_traction=cols[3],
                    active=cols[4].astype(bool), particle_forces=forces,
                    normal_multiplier=cols[6],
                    characteristic_length=c.interface.characteristic_length[cols[0]],
                    augmentations=c.augmentation.augmentations)

    def contact_force(self, on: str, by: str) -> np.ndarray:
        """Total contact force (N/m) that body `by` exerts on body `on` in the last step."""
        i, j = self.scene.body_index(on), self.scene.body_index(by)
        return self.ledger.contact_forces.get((i, j), np.zeros(2)).copy()

    def mesh_area(self, name=None) -> float:
        """Area of the current mesh's cells of body `name` (m^2 per m of thickness), or
        with name=None of all bodies, rigid ones included (the contact interface elements
        never count); 0.0 before the first step. Collective."""
        if self._problem is None:
            return 0.0
        areas = self._problem.body_areas(len(self.scene.bodies))
        return float(areas.sum() if name is None else areas[self.scene.body_index(name)])

    def mesh_volume(self, name=None) -> float:
        """Axisymmetric scenes: the volume (m^3) the current mesh's cells of body `name`
        (None: all bodies) sweep about the axis, sum of 2 pi r_c A; 0.0 before the first
        step. Collective."""
        if not self.scene.axisymmetric:
            raise ValueError("mesh_volume is for axisymmetric scenes; a plane-strain "
                             "scene has mesh_area (m^2 per m of thickness)")
        if self._problem is None:
            return 0.0
        volumes = self._problem.body_areas(len(self.scene.bodies), volumes=True)
        return float(volumes.sum() if name is None else volumes[self.scene.body_index(name)])

    def current_cells(self) -> np.ndarray:
        """(M, 3) triangles of the last alpha shape over global particle ids (rank 0;
        before the first step, the initial cloud's)."""
        return np.concatenate([t.cells + off for t, off in self._alpha_shapes()])

    def alpha_shape(self, name):
        """Rank 0: the body's last alpha shape, a remesh.alpha_shape.Triangulation over the
        body's own particle indices (cells, boundary edges and their outward normals,
        boundary particles, particles in no cell); before the first step, the initial
        cloud's, which the first step starts from. None on the other ranks."""
        if self.comm.rank != 0:
            return None
        return self._alpha_shapes()[self.scene.body_index(name)][0]

    def cell_topology(self, name):
        """(shape, adjacency) that the body's next kept-shape test starts from: its last
        alpha shape as this rank holds it (rank 0 its own, the others the replica they
        test their share of) and its remesh/reuse.py CellTopology, kept from step to
        step (made here if it is not yet)."""
        i = self.scene.body_index(name)
        rows = self.particles.body_slice(i)
        return self.remesher.previous_topology(i, rows.stop - rows.start)

    def _alpha_shapes(self):
        return self.remesher.shapes or self.remesher.pending

    def boundary_particles(self, name) -> np.ndarray:
        """Body-local indices of the body's boundary particles in the last alpha shape
        (collective; every rank gets them). Before the first step, those of the alpha
        shape the first step starts from: the one Simulation() made, or (after a restart
        from a checkpoint written before any step) one made here and kept for that step."""
        index = self.scene.body_index(name)

        def boundary():
            if self._alpha_shapes() is None:
                self.remesher.pending = self.remesher.triangulate(self.particles,
                                                                  step=self.step_index + 1)
            return self._alpha_shapes()[index][0].boundary_particles.copy()
        return self.on_rank0(boundary)
