"""Material parameter identification: the parameters of a scene that make its computed
response match a measured one, in the weighted least-squares sense.

    minimise  0.5 sum_i (w_i (y_i(p) - d_i))^2  over  p in [low, high]

y(p) the response `observe(sim)` returns for the scene `make_scene(p)` builds, d the
measured data, w the weights (1 / the measurement's standard deviation, in the units of
1 / y). Two stages, both in scaled parameters z in [0, 1] (z = (p - low) / (high - low),
or the same in ln p for the parameters named in `log_scale`):

1. global: `scipy.optimize.differential_evolution`, a small population (`popsize` 5 per
   parameter), no polishing. A forward run costs a PFEM simulation, so the search only
   has to land in the basin of the least-squares minimum, not converge in it; DE is
   derivative-free, keeps to the bounds, is deterministic for a seed and evaluates a
   whole generation at once (`updating="deferred"`), which is what runs in parallel.
2. local: `scipy.optimize.least_squares`, trust-region reflective (bounds), from the
   global stage's best; its Jacobian by forward differences in z (step `fd_step`),
   the columns computed here, as one batch of forward runs.

Parallel: the ranks of `comm` are split (`MPI.Comm.Split`) into groups of
`ranks_per_run`; each group runs its share of a batch (a generation, the Jacobian's
columns) on its own communicator, one candidate after the other, and the responses are
gathered on every rank (allgather), so that every rank takes the same decisions. With
`ranks_per_run=1` each forward run is the serial run, bit for bit (the library repeats a
scene exactly on one rank): the identification is then the same on any number of ranks.

A forward run that fails (`pfem.StepFailed`, a `ValueError` the library raises for a
parameter combination it refuses, a PETSc, floating-point or linear-algebra error, or a
non-finite response) counts as a large misfit (`FAILED_MISFIT_FACTOR` times the misfit
of a zero response) and is logged with its reason on the "pfem_dolfinx" logger. Any
other exception (an error in `make_scene` or `observe`) is gathered too and raised, as a
RuntimeError naming it, on every rank after the batch: no group is left waiting.

Statistics at the optimum (the linearised model): J the Jacobian of the weighted
residual in the physical parameters, s^2 = |r|^2 / (m - n) the residual variance,
covariance C = s^2 (J^T J)^-1, standard errors sqrt(diag C), and 95 % confidence
intervals p +- t(0.975, m - n) sqrt(C_kk) (Student's t); for a log-scaled parameter the
interval is taken in ln p, p exp(+- t sqrt(C_kk) / p).
"""
import logging
import time
from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from .simulation import Simulation, StepFailed

log = logging.getLogger("pfem_dolfinx")

# Errors that make a forward run a failed one (a large misfit), not an error of the
# identification: the library's step failure, its refusal of a parameter combination
# (ValueError; numpy's LinAlgError is one), PETSc's and floating-point errors.
FAILURES = (StepFailed, ValueError, ArithmeticError, PETSc.Error)
# A failed run's misfit: this many times the misfit of the zero response, far above any
# candidate that runs (a model at least as good as "nothing" has a misfit at most 1x).
FAILED_MISFIT_FACTOR = 1e3


@dataclass
class Result:
    """The identification: parameters (name -> value, physical units), the weighted
    residual w (y - d) at them and its cost 0.5 |r|^2, the model's response y there,
    the covariance (n x n, the parameters' units squared), standard errors and 95 %
    confidence intervals (name -> (low, high)), the weighted residual's Jacobian in the
    physical parameters (m x n), the history of forward runs (a dict per run: stage,
    batch (its number), group (the rank group that ran it), parameters, cost, ok,
    reason, wall_s, response), the forward runs per stage, the global
    stage's best (name -> value) and the total wall time (s, the slowest rank's)."""

    parameters: dict
    residual: np.ndarray
    cost: float
    response: np.ndarray
    covariance: np.ndarray
    standard_errors: dict
    confidence_intervals: dict
    jacobian: np.ndarray
    history: list = field(repr=False)
    runs: dict = None
    global_best: dict = None
    wall_time: float = 0.0
    message: str = ""


class _Parameters:
    """The map between physical parameters p and scaled ones z in [0, 1]."""

    def __init__(self, bounds, log_scale):
        if not isinstance(bounds, dict) or not bounds:
            raise ValueError("bounds must be a non-empty dict {name: (low, high)}, e.g. "
                             "{'yield_stress': (150.0, 350.0)}")
        self.names = list(bounds)
        log_scale = [log_scale] if isinstance(log_scale, str) else list(log_scale)
        unknown = [name for name in log_scale if name not in bounds]
        if unknown:
            raise ValueError(f"log_scale names {unknown}, which are not in bounds "
                             f"{self.names}: give names of bounds")
        low, high = [], []
        for name, pair in bounds.items():
            try:
                lo, hi = (float(v) for v in pair)
            except (TypeError, ValueError):
                raise ValueError(f"bounds[{name!r}] = {pair!r}: give two numbers "
                                 "(low, high)") from None
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise ValueError(f"bounds[{name!r}] = {pair!r}: need finite low < high")
            if name in log_scale and lo <= 0.0:
                raise ValueError(f"bounds[{name!r}] = {pair!r}: a log-scaled parameter "
                                 "needs low > 0 (or leave it out of log_scale)")
            low.append(lo)
            high.append(hi)
        self.log = np.array([name in log_scale for name in self.names])
        self.low = np.where(self.log, np.log(np.maximum(low, 1e-300)), low)
        self.span = np.where(self.log, np.log(np.maximum(high, 1e-300)), high) - self.low

    def physical(self, z) -> np.ndarray:
        q = self.low + np.asarray(z, dtype=float) * self.span
        q[self.log] = np.exp(q[self.log])      # not exp of the linear ones: it may overflow
        return q

    def scaled(self, p) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        return (np.where(self.log, np.log(np.where(self.log, p, 1.0)), p) - self.low) / self.span

    def dp_dz(self, p) -> np.ndarray:
        """d p / d z at p: (high - low), or p ln(high / low) for a log-scaled one."""
        return np.where(self.log, np.asarray(p) * self.span, self.span)

    def as_dict(self, p) -> dict:
        return {name: float(v) for name, v in zip(self.names, p)}


class _Runner:
    """Forward runs in batches over the rank groups, the results on every rank."""

    def __init__(self, comm, ranks_per_run, observe, data, weights, parameters):
        self.comm, self.observe, self.data, self.weights = comm, observe, data, weights
        self.parameters = parameters
        self.color = comm.rank // ranks_per_run
        self.groups = comm.size // ranks_per_run
        self.group = comm.Split(self.color, comm.rank)
        zero_cost = 0.5 * float(np.sum((weights * data) ** 2))
        self.failed_cost = FAILED_MISFIT_FACTOR * max(zero_cost, 0.5 * len(data))
        # every entry alike: its cost is failed_cost
        self.failed_residual = np.full(len(data), np.sqrt(2.0 * self.failed_cost / len(data)))
        self.history = []
        self.batches = 0

    def close(self):
        self.group.Free()

    def _run_one(self, factory, p):
        """One forward run on this group: (status, response or reason, wall s); status
        "ok", "failed" (counts as a large misfit) or "error" (raised after the batch)."""
        start = time.perf_counter()
        status, value = "ok", None
        try:
            scene, options = factory(self.parameters.as_dict(p))
            options = dict(options or {})
            if "comm" in options:
                raise TypeError("make_scene's options must not set comm: the identification "
                                "runs each candidate on its own group of ranks")
            options.setdefault("progress", False)
            sim = Simulation(scene, comm=self.group, **options)
            try:
                value = np.asarray(self.observe(sim), dtype=float)
            finally:
                sim.close()
            if value.shape != self.data.shape:
                status, value = "error", (f"observe returned shape {value.shape}, the data "
                                          f"have {self.data.shape}: return one value per "
                                          "data point")
            elif not np.all(np.isfinite(value)):
                status, value = "failed", "the response is not finite"
        except FAILURES as exc:
            status, value = "failed", f"{type(exc).__name__}: {exc}"
        except Exception as exc:       # noqa: BLE001  (gathered and raised on every rank)
            status, value = "error", f"{type(exc).__name__}: {exc}"
        # the group's ranks agree: the first rank's failure, if any rank failed
        outcomes = self.group.allgather((status, None if status == "ok" else value))
        for other, reason in outcomes:
            if other != "ok":
                status, value = other, reason
                break
        return status, value, self.group.allreduce(time.perf_counter() - start, op=MPI.MAX)

    def batch(self, stage, factory, zs):
        """Weighted residuals w (y - d) of the scaled candidates zs (None for a failed
        run), identical on every rank; each run is appended to the history."""
        zs = [np.clip(np.asarray(z, dtype=float), 0.0, 1.0) for z in zs]
        points = [self.parameters.physical(z) for z in zs]
        mine = {i: self._run_one(factory, points[i])
                for i in range(len(zs)) if i % self.groups == self.color}
        merged = {}
        for part in self.comm.allgather(mine if self.group.rank == 0 else {}):
            merged.update(part)
        errors = [f"candidate {self.parameters.as_dict(points[i])}: {merged[i][1]}"
                  for i in sorted(merged) if merged[i][0] == "error"]
        if errors:
            raise RuntimeError(f"{stage} stage: a forward run raised an error that is not a "
                               f"failed simulation (fix make_scene or observe): {errors[0]}")
        residuals = []
        self.batches += 1
        for i, p in enumerate(points):
            status, value, wall = merged[i]
            if status == "ok":
                r = self.weights * (value - self.data)
                cost = 0.5 * float(r @ r)
            else:
                r, cost = None, self.failed_cost
                log.warning("identify, %s stage: the forward run at %s failed, counted as "
                            "misfit %.3g: %s", stage, self.parameters.as_dict(p), cost, value)
            self.history.append(dict(stage=stage, batch=self.batches, group=i % self.groups,
                                     parameters=self.parameters.as_dict(p),
                                     cost=cost, ok=status == "ok",
                                     reason=None if status == "ok" else value, wall_s=wall,
                                     response=value if status == "ok" else None))
            residuals.append(r)
        return residuals


def fit(make_scene, observe, data, bounds, *, weights=None, log_scale=(), seed=0,
        coarse_scene=None, start=None, popsize=5, maxiter=10, tol=0.01, fd_step=1e-3,
        local_tol=1e-6, max_local_runs=40, ranks_per_run=1, comm=MPI.COMM_WORLD) -> Result:
    """Identify the parameters named in `bounds` (name -> (low, high), physical units)
    that make `observe` of the scene `make_scene` builds match `data` (collective on
    `comm`; every rank returns the same Result).

    make_scene(params) -> (scene, options): params a dict name -> value; options the
    keyword arguments of `pfem.Simulation` (dt, quasi_static, ...; not comm, which is the
    rank group's). observe(sim) -> array of data.shape: runs the simulation as far as it
    needs (`sim.run(t_end, callback=...)`) and returns the response to compare with data.
    weights: per data point, 1 / its standard deviation (default 1). log_scale: names of
    parameters searched in ln p (those spanning decades). seed: differential evolution's
    seed (the result is deterministic for a seed). coarse_scene: a cheaper factory of the
    same signature for the global stage (a coarser spacing, fewer steps; observe must give
    the same shape for it), None: make_scene. start: a dict name -> value to begin the
    local stage at, skipping the global one. popsize, maxiter, tol: differential
    evolution's (population popsize x n, generations, relative spread of the costs at
    which it stops). fd_step: the finite-difference step in scaled parameters (a fraction
    of the range; larger than the model's round-off, which Newton's tolerance sets).
    local_tol: least_squares' ftol, xtol and gtol; max_local_runs: its limit of residual
    evaluations (each Jacobian costs n more runs). ranks_per_run: the ranks of a forward
    run (comm.size must be a multiple).
    """
    wall = time.perf_counter()
    parameters = _Parameters(bounds, log_scale)
    n = len(parameters.names)
    data = np.asarray(data, dtype=float)
    if data.ndim != 1 or len(data) == 0 or not np.all(np.isfinite(data)):
        raise ValueError(f"data must be a non-empty 1-D array of finite numbers (shape "
                         f"{data.shape} given): flatten a curve, one value per point")
    if len(data) <= n:
        raise ValueError(f"{len(data)} data points for {n} parameters: need more points "
                         "than parameters (m > n) for the least squares and its statistics")
    weights = np.ones_like(data) if weights is None else np.asarray(weights, dtype=float)
    if weights.shape != data.shape or not np.all(np.isfinite(weights)) or np.any(weights <= 0):
        raise ValueError(f"weights must be positive finite numbers of the data's shape "
                         f"{data.shape} (1 / each point's standard deviation)")
    for name, fn in (("make_scene", make_scene), ("observe", observe)):
        if not callable(fn):
            raise ValueError(f"{name} must be callable, got {type(fn).__name__}")
    if coarse_scene is not None and not callable(coarse_scene):
        raise ValueError("coarse_scene must be a callable like make_scene, or None")
    if not isinstance(ranks_per_run, int) or ranks_per_run < 1 or comm.size % ranks_per_run:
        raise ValueError(f"ranks_per_run={ranks_per_run!r}: a whole number >= 1 that divides "
                         f"the {comm.size} ranks of comm")
    if not (isinstance(popsize, int) and popsize * n >= 5):
        raise ValueError(f"popsize={popsize!r}: a whole number with popsize x {n} "
                         "parameters >= 5 (differential evolution's smallest population)")
    if not (isinstance(maxiter, int) and maxiter >= 1):
        raise ValueError(f"maxiter={maxiter!r}: a whole number of generations >= 1")
    if not 0.0 < fd_step < 0.5:
        raise ValueError(f"fd_step={fd_step!r}: a fraction of the range in (0, 0.5)")
    if start is not None:
        if not isinstance(start, dict) or set(start) != set(parameters.names):
            raise ValueError(f"start must be a dict with the names {parameters.names}")
        z_start = parameters.scaled([float(start[name]) for name in parameters.names])
        if np.any(z_start < 0.0) or np.any(z_start > 1.0):
            raise ValueError(f"start {start} is outside the bounds {bounds}")

    runner = _Runner(comm, ranks_per_run, observe, data, weights, parameters)
    try:
        result = _identify(runner, make_scene, coarse_scene or make_scene, parameters,
                           None if start is None else z_start, seed, popsize, maxiter, tol,
                           fd_step, local_tol, max_local_runs, len(data))
    finally:
        runner.close()
    result.wall_time = comm.allreduce(time.perf_counter() - wall, op=MPI.MAX)
    return result


def _identify(runner, make_scene, global_scene, parameters, z_start, seed, popsize,
              maxiter, tol, fd_step, local_tol, max_local_runs, m):
    # imported here: scipy.stats alone would add 0.8 s to every `import pfem_dolfinx`
    import scipy.optimize
    import scipy.stats

    n = len(parameters.names)
    global_best = None
    candidates = []
    if z_start is None:
        def population_costs(_func, population):
            # differential evolution's map over a generation: `_func` would run one
            # candidate at a time; the batch runs them over the rank groups instead
            residuals = runner.batch("global", global_scene, list(population))
            return [runner.failed_cost if r is None else 0.5 * float(r @ r) for r in residuals]

        search = scipy.optimize.differential_evolution(
            lambda z: np.nan, [(0.0, 1.0)] * n, popsize=popsize, maxiter=maxiter, tol=tol,
            rng=np.random.default_rng(seed), polish=False, updating="deferred",
            workers=population_costs, init="latinhypercube")
        order = np.argsort(search.population_energies, kind="stable")
        if search.population_energies[order[0]] >= runner.failed_cost:
            reasons = [h["reason"] for h in runner.history if not h["ok"]][:1]
            raise RuntimeError(f"global stage: every forward run failed ({reasons[0]}); "
                               "check the bounds and the scene")
        global_best = parameters.as_dict(parameters.physical(search.population[order[0]]))
        log.info("identify, global stage: %d forward runs, best misfit %.4g at %s",
                 len(runner.history), search.population_energies[order[0]], global_best)
        candidates = [search.population[i] for i in order
                      if search.population_energies[i] < runner.failed_cost]
    else:
        candidates = [z_start]
    global_runs = len(runner.history)

    cache = {}

    def residual_at(zs):
        """Weighted residuals at the scaled points zs, from the cache or one batch."""
        missing = [z for z in zs if np.asarray(z).tobytes() not in cache]
        for z, r in zip(missing, runner.batch("local", make_scene, missing) if missing else []):
            cache[np.asarray(z).tobytes()] = r
        return [cache[np.asarray(z).tobytes()] for z in zs]

    # the local stage starts at the best candidate that also runs on the user's model
    # (a coarse model's best may fail on the fine one)
    z0 = None
    for z in candidates:
        z = np.clip(np.asarray(z, dtype=float), 0.0, 1.0)
        if residual_at([z])[0] is not None:
            z0 = z
            break
    if z0 is None:
        raise RuntimeError("local stage: the forward run failed at every start candidate "
                           f"({runner.history[-1]['reason']}); check the scene at these "
                           "parameters")

    def fun(z):
        r = residual_at([np.asarray(z, dtype=float)])[0]
        return runner.failed_residual if r is None else r

    def jac(z):
        z = np.asarray(z, dtype=float)
        base = fun(z)
        # forward steps, backward at the upper bound; a column whose run fails is tried
        # once from the other side, then left at zero (logged)
        steps = np.where(z + fd_step <= 1.0, fd_step, -fd_step)
        columns = np.zeros((m, n))
        points = [z + steps[j] * np.eye(n)[j] for j in range(n)]
        residuals = residual_at(points)
        retry = [j for j in range(n) if residuals[j] is None]
        if retry:
            steps[retry] *= -1.0
            for j, r in zip(retry, residual_at([z + steps[j] * np.eye(n)[j] for j in retry])):
                residuals[j] = r
        for j in range(n):
            if residuals[j] is None:
                log.warning("identify, local stage: no finite-difference column for %s at "
                            "%s (both runs failed): left at zero", parameters.names[j],
                            parameters.as_dict(parameters.physical(z)))
            else:
                columns[:, j] = (residuals[j] - base) / steps[j]
        return columns

    local = scipy.optimize.least_squares(fun, z0, jac=jac, bounds=(0.0, 1.0), method="trf",
                                         ftol=local_tol, xtol=local_tol, gtol=local_tol,
                                         max_nfev=max_local_runs)
    z = local.x
    p = parameters.physical(z)
    r = fun(z)
    jacobian = local.jac / parameters.dp_dz(p)        # d r / d p = (d r / d z) / (d p / d z)
    cost = 0.5 * float(r @ r)
    dof = m - n
    variance = 2.0 * cost / dof
    u, s, vt = np.linalg.svd(jacobian, full_matrices=False)
    if s[-1] <= 1e-12 * s[0]:
        log.warning("identify: the Jacobian at the optimum is rank-deficient (singular "
                    "values %s): some parameters are not determined by the data", s)
        inverse = np.where(s > 1e-12 * s[0], 1.0 / np.where(s > 0, s, 1.0) ** 2, np.inf)
    else:
        inverse = 1.0 / s ** 2
    with np.errstate(invalid="ignore"):
        covariance = variance * (vt.T * inverse) @ vt
    std = np.sqrt(np.abs(np.diag(covariance)))
    t = float(scipy.stats.t.ppf(0.975, dof))
    intervals = {}
    for k, name in enumerate(parameters.names):
        if parameters.log[k]:
            intervals[name] = (float(p[k] * np.exp(-t * std[k] / p[k])),
                               float(p[k] * np.exp(t * std[k] / p[k])))
        else:
            intervals[name] = (float(p[k] - t * std[k]), float(p[k] + t * std[k]))
    response = runner.data + r / runner.weights     # y = d + r / w
    local_runs = len(runner.history) - global_runs
    log.info("identify, local stage: %d forward runs (%s), misfit %.4g at %s", local_runs,
             local.message, cost, parameters.as_dict(p))
    return Result(parameters=parameters.as_dict(p), residual=r, cost=cost, response=response,
                  covariance=covariance, standard_errors=parameters.as_dict(std),
                  confidence_intervals=intervals, jacobian=jacobian, history=runner.history,
                  runs={"global": global_runs, "local": local_runs},
                  global_best=global_best, message=local.message)
