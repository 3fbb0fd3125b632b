"""The SNES solvers of one mesh: Newton with the configured options and, made when first
needed, its recovery variants (the exact tangent, another line search) that a failed
step tries before its dt is cut, with the PETSc options MUMPS reads only at its first
factorisation.

The residual and the Jacobian are the problem's (solver.StepProblem); this module knows
PETSc's SNES, KSP and factor options and nothing of the physics.
"""
import logging
from contextlib import contextmanager
from functools import partial

import numpy as np
from petsc4py import PETSc

__all__ = ["FACTOR_OPTION_PREFIXES", "REASON_ADVICE", "SNES_CALLBACK_FAILED", "Newton",
           "factor_on_rank0_options", "is_mumps_factor", "reason_name", "reason_text",
           "recovery_variants"]

log = logging.getLogger("pfem_dolfinx")

FACTOR_OPTION_PREFIXES = ("pc_factor_", "pc_precision", "mat_mumps_")
SNES_CALLBACK_FAILED = -100   # our reason code: a residual or Jacobian callback raised
CONTACT_TOO_DEEP = -101       # ours: converged, but a contact penetrates too deep (contact/augmentation.py)


def reason_name(reason: int) -> str:
    """PETSc's name of an SNES converged reason (DIVERGED_MAX_IT for -5), ours for
    SNES_CALLBACK_FAILED."""
    if reason == SNES_CALLBACK_FAILED:
        return "CALLBACK_FAILED"
    if reason == CONTACT_TOO_DEEP:
        return "CONTACT_TOO_DEEP"
    names = {value: name for name, value in vars(PETSc.SNES.ConvergedReason).items()
             if name.isupper() and name != "ITERATING"}
    return names.get(int(reason), f"UNKNOWN_{int(reason)}")


# what each way of failing asks of the user (StepFailed's message)
REASON_ADVICE = {
    "DIVERGED_MAX_IT": "Newton did not reach the tolerance in snes_max_it iterations",
    "DIVERGED_LINE_SEARCH": "the line search found no decrease of the residual, nor did "
                            "the recovery variants (the exact tangent, another line "
                            "search)",
    "DIVERGED_FUNCTION_NANORINF": "the residual is not finite",
    "DIVERGED_DTOL": "the residual grew beyond snes_divergence_tolerance",
    "DIVERGED_LINEAR_SOLVE": "the linear solve failed (a singular tangent: is every body "
                             "held against rigid motion?)",
    "CALLBACK_FAILED": "a constitutive update or an assembly raised (see the log)",
    "CONTACT_TOO_DEEP": "Newton converged, but a contact still penetrates more than half "
                        "its interface height after the Uzawa updates (a body too soft for "
                        "its load flattens into the surface it rests on)",
}


def reason_text(reason: int) -> str:
    """A failed solve's SNES reason with its name and what it means ("-5
    DIVERGED_MAX_IT: ..."); a positive one: SNES converged, but the step's increment was
    refused."""
    name = reason_name(reason)
    if reason > 0:
        return f"{reason} {name}: converged, but the increment inverts a cell or is not finite"
    advice = REASON_ADVICE.get(name)
    return f"{reason} {name}" + (f": {advice}" if advice else "")


# The line search a failed solve tries next. Full Newton steps ("basic") rescue a smooth
# residual that backtracking crawls on (a quasi-static cantilever bent 3 % of its span in
# one load step: "bt" 19 iterations, "basic" 4); backtracking rescues a full step that
# overshoots, also after the secant search ("l2", stick-slip and plasticity) diverged
# (the die filling: full steps diverged after every one of its 69 failed l2 solves).
ALTERNATE_LINE_SEARCH = {"basic": "bt", "bt": "basic", "l2": "bt", "cp": "bt"}
# the exact tangent: assembled at every iterate and factorised in double precision, by LU
# (the tangent's symmetric part, LDL^T, is not its exact linearisation)
EXACT_TANGENT = {"snes_lag_jacobian": 1, "pc_precision": "double", "pc_type": "lu"}


def recovery_variants(petsc_options: dict) -> dict:
    """{name: option overrides} tried in this order when the SNES of `petsc_options`
    fails on a step, before the step's dt is cut: "exact" (the tangent of every iterate,
    when the options lag or approximate it), then "line_search" (another line search,
    with the exact tangent)."""
    variants = {}
    approximate = (int(petsc_options.get("snes_lag_jacobian", 1)) > 1
                   or petsc_options.get("pc_precision") == "single"
                   or petsc_options.get("pc_type") == "cholesky")
    if approximate:
        variants["exact"] = dict(EXACT_TANGENT)
    line_search = petsc_options.get("snes_linesearch_type", "bt")
    if line_search in ALTERNATE_LINE_SEARCH:
        variants["line_search"] = {
            **(EXACT_TANGENT if approximate else {}),
            "snes_linesearch_type": ALTERNATE_LINE_SEARCH[line_search]}
    return variants


def is_mumps_factor(petsc_options) -> bool:
    return (petsc_options.get("pc_type") in ("lu", "cholesky")
            and petsc_options.get("pc_factor_mat_solver_type") == "mumps")


def factor_on_rank0_options(petsc_options: dict, size: int) -> tuple[dict, dict]:
    """(outer, inner) options that run the factorisation and the triangular solves of
    `petsc_options` (a direct solve, ksp_type preonly) on rank 0 alone, by PCTELESCOPE
    (the matrix and vectors gathered there, the solution scattered back). MUMPS on
    several ranks assembles the contribution blocks of the other ranks in the order
    their messages arrive: its solution varies at round-off from run to run, and a
    chaotic flow amplifies that into a different result. On one rank it is
    deterministic. `inner` goes under the SNES prefix into the options table for the
    first solve, where PCTELESCOPE sets up its inner solver."""
    outer = {k: v for k, v in petsc_options.items() if not k.startswith(FACTOR_OPTION_PREFIXES)}
    outer.update(pc_type="telescope", pc_telescope_reduction_factor=size)
    inner = {"telescope_" + k: v for k, v in petsc_options.items()
             if k.startswith(FACTOR_OPTION_PREFIXES)}
    inner.update(telescope_ksp_type="preonly", telescope_pc_type=petsc_options["pc_type"])
    return outer, inner


def _set_mumps_controls(snes, A, petsc_options) -> dict:
    """Apply the mat_mumps_icntl_<i> options on the factor matrix itself: MUMPS reads
    them from the options table only when the factor is first set up, after
    Newton._create has removed them again. pc_precision ("single" or "double"), which
    MUMPS also reads then, and only from the table, is returned as {key: value} under
    the factor's prefix, for the first solve to put there."""
    controls = {int(key.rsplit("_", 1)[1]): int(value) for key, value in petsc_options.items()
                if key.startswith("mat_mumps_icntl_")}
    precision = petsc_options.get("pc_precision")
    pc = snes.getKSP().getPC()
    if ((not controls and precision is None) or pc.getType() not in ("lu", "cholesky")
            or pc.getFactorSolverType() != "mumps"):
        return {}
    snes.getKSP().setOperators(A)
    pc.setFactorSetUpSolverType()
    factor = pc.getFactorMatrix()
    for index, value in controls.items():
        factor.setMumpsIcntl(index, value)
    if precision is None:
        return {}
    return {(factor.getOptionsPrefix() or "") + "pc_precision": precision}


_REPORTED = set()   # (the run's prefix, option) already reported


def _report_unused(options, prefix, petsc_options, report: bool):
    """Warn (on rank 0 if `report`, once per run and name) of the options SNES, KSP and
    PC did not read at set-up: a misspelled one (snes_rtoll) would otherwise do nothing
    without a word. The factorisation's options are read later, at the first
    factorisation, and are not judged here."""
    run = prefix.split("_")[0]      # one run's SNES prefixes share it (exact_ ones too)
    unused = sorted(key for key in petsc_options
                    if not key.startswith(FACTOR_OPTION_PREFIXES + ("telescope_",))
                    and not options.used(prefix + key) and (run, key) not in _REPORTED)
    _REPORTED.update((run, key) for key in unused)
    if unused and report:
        log.warning("PETSc options that SNES did not use (misspelled, or not for this "
                    "solver?): %s", ", ".join(unused))


class Newton:
    """SNES on the residual b = F(x) and Jacobian A of one mesh.

    residual(snes, x, b) and jacobian(snes, x, A, P, symmetric) are the callbacks
    (symmetric: factorise the symmetric part, decided from the options, the same on
    every rank); precheck(x, y), if given, may shorten the Newton direction y in place
    before every line search (collective); petsc_options under `prefix`;
    factor_on_rank0: a MUMPS factorisation runs on rank 0 alone
    (factor_on_rank0_options). `x` is the solution vector."""

    def __init__(self, comm, residual, jacobian, b, A, petsc_options: dict, prefix: str,
                 factor_on_rank0: bool = False, precheck=None):
        self.comm, self._residual, self._jacobian = comm, residual, jacobian
        self._precheck = precheck
        self.b, self.A = b, A
        self.x = b.duplicate()
        self._options, self._prefix = petsc_options, prefix
        self._factor_on_rank0 = factor_on_rank0 and comm.size > 1
        self._factor_options = []   # (snes, key, value) MUMPS reads at its first factorisation
        self.snes = self._create(petsc_options, prefix)
        self.recoveries = recovery_variants(petsc_options)
        self._variant_snes = {}      # name -> SNES of a recovery variant, made when first needed

    def _create(self, petsc_options, prefix):
        snes = PETSc.SNES().create(self.comm)
        snes.setOptionsPrefix(prefix)
        symmetric = petsc_options.get("pc_type") == "cholesky"
        first_solve = {}
        if self._factor_on_rank0 and is_mumps_factor(petsc_options):
            petsc_options, first_solve = factor_on_rank0_options(petsc_options, self.comm.size)
        options = PETSc.Options()
        for key, value in petsc_options.items():
            options[prefix + key] = value
        snes.setFunction(self._residual, self.b)
        snes.setJacobian(partial(self._jacobian, symmetric=symmetric), self.A)
        snes.setFromOptions()
        if self._precheck is not None:
            snes.setLineSearchPreCheck(self._precheck)
        _report_unused(options, prefix, petsc_options, self.comm.rank == 0)
        snes.setConvergenceHistory(reset=True)   # one history per solve
        for key in petsc_options:     # keep the global options table clean for other runs
            options.delValue(prefix + key)
        # PCTELESCOPE makes its inner solver at its first set-up, in the first solve
        self._factor_options += [(snes, prefix + key, value) for key, value in first_solve.items()]
        self._factor_options += [(snes, key, value) for key, value in
                                 _set_mumps_controls(snes, self.A, petsc_options).items()]
        return snes

    @property
    def exact_snes(self):
        """The exact-tangent variant's SNES, None until first used."""
        return self._variant_snes.get("exact")

    def _snes_of(self, variant):
        if variant is None or variant not in self.recoveries:
            return self.snes
        if variant not in self._variant_snes:
            self._variant_snes[variant] = self._create(
                {**self._options, **self.recoveries[variant]}, f"{self._prefix}{variant}_")
        return self._variant_snes[variant]

    def solve(self, start, absolute_tolerance: float, variant: str | None = None):
        """Newton from the vector `start` (copied into x), with the configured SNES or
        (variant: a key of `recoveries`; another one means the configured SNES) a
        recovery variant. Returns (reason, iterations, residual norm at each iterate)."""
        snes = self._snes_of(variant)
        start.copy(self.x)
        snes.setTolerances(atol=absolute_tolerance)
        try:
            with self._first_factor_options(snes):
                snes.solve(None, self.x)
            reason = snes.getConvergedReason()
        except (PETSc.Error, RuntimeError, FloatingPointError) as exc:
            log.info("SNES solve raised %s: %s", type(exc).__name__, exc)
            reason = SNES_CALLBACK_FAILED
            # an interrupted SNESSolve leaves its vectors locked: start the retry afresh
            self.x.destroy()
            self.x = self.b.duplicate()
            start.copy(self.x)
        return reason, snes.getIterationNumber(), np.array(snes.getConvergenceHistory()[0])

    @contextmanager
    def _first_factor_options(self, snes):
        """The options MUMPS reads from the table when it first factorises (for this
        SNES: its first solve) are in the table during that solve only."""
        pending = [(key, value) for s, key, value in self._factor_options if s is snes]
        options = PETSc.Options()
        for key, value in pending:
            options[key] = value
        try:
            yield
        finally:
            for key, _ in pending:
                options.delValue(key)
            self._factor_options = [t for t in self._factor_options if t[0] is not snes]

    def renew(self):
        """Replace the SNES (and the exact-tangent one) by a fresh one, whose first
        iterate factorises the tangent anew."""
        for snes in (self.snes, *self._variant_snes.values()):
            snes.destroy()
        self._variant_snes, self._factor_options = {}, []
        self.snes = self._create(self._options, self._prefix)

    def destroy(self):
        """Free the PETSc objects (collective) and drop the callbacks: they are the
        problem's bound methods, and a cycle left to Python's cycle collector would free
        the problem's PETSc vectors at a different moment on each rank."""
        for obj in (self.snes, *self._variant_snes.values(), self.x):
            obj.destroy()
        self._variant_snes = {}
        self._residual = self._jacobian = self._precheck = None
