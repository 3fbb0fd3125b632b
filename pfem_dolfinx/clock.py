"""The time of a run (t, the step count, the time step) and its time integrator."""
from dataclasses import dataclass

import numpy as np

from .forms.momentum import newmark_rates
from .validation import finite_number

__all__ = ["Clock", "GeneralizedAlpha", "Newmark", "time_integrator", "DISSIPATIVE_RHO_INF"]

# rho_inf of scenes with contact (or impact) or plastic flow: the trapezoidal rule
# (rho_inf = 1) keeps the ringing of the stiff contact springs for ever, which biases
# friction and gains energy over impacts; of 1, 0.5, 0.2 and 0, 0 stops an elastic block
# landing on an incline with mu > tan(theta) soonest (docs/method.md, section 3.2). A
# flowing plastic body is remeshed and refined as it goes, and the noise each new mesh
# leaves in a_n is kept by the trapezoidal rule: the granular collapse with insertion
# inverted a cell at t = 0.335 s with rho_inf = 1 and runs with 0.
DISSIPATIVE_RHO_INF = 0.0


@dataclass
class Clock:
    """t (s) and the number of committed steps; dt (s), the nominal time step; dt_next
    (s), the one the next step tries first: a failed attempt halves it (down to min_dt,
    at most max_retries times); the step after one that needed a cut tries its dt_taken
    again, and after a step without a cut dt_next grows back to min(dt, 2 dt_taken)."""

    dt: float
    min_dt: float
    max_retries: int
    t: float = 0.0
    step: int = 0
    dt_next: float = None

    def __post_init__(self):
        if self.dt_next is None:
            self.dt_next = self.dt

    def land_on(self, t_max: float):
        """Shorten the next step so that it ends at t_max (s) at the latest."""
        self.dt_next = min(self.dt_next, t_max - self.t)

    def may_retry(self, retries: int, dt: float) -> bool:
        """Whether an attempt with this dt (after `retries` halvings) is allowed."""
        return retries <= self.max_retries and (retries == 0 or dt >= self.min_dt * (1 - 1e-12))

    def advance(self, dt_taken: float, cut: bool = False):
        """Commit a step of dt_taken (s); cut: its dt was halved after a failed attempt.
        After a cut the next step keeps dt_taken: a hard stretch of a run would otherwise
        fail at the larger dt every other step (benchmarks/results/dt_after_a_cut.md)."""
        self.t += dt_taken
        self.step += 1
        self.dt_next = min(self.dt, dt_taken if cut else 2.0 * dt_taken)


@dataclass(frozen=True)
class GeneralizedAlpha:
    """Generalized-alpha time integration (Chung and Hulbert 1993), force-averaged.

    The step's balance is taken at t_{n+1-alpha_m} for the inertia and t_{n+1-alpha_f}
    for the forces, x_{n+1-a} = (1 - a) x_{n+1} + a x_n (forms/momentum.py):

        M ((1 - alpha_m) a_{n+1} + alpha_m a_n)
            + (1 - alpha_f) (F_int,n+1 - F_ext,n+1) + alpha_f (F_int,n - F_ext,n) + F_c,n+1 = 0

    with Newmark's (beta, gamma) relations between du, v and a. Dimensionless
    parameters: -1 <= alpha_m <= alpha_f <= 1/2, gamma >= 1/2 and beta >= 1/4 +
    (alpha_f - alpha_m) / 2 (unconditional stability on linear problems; Newmark,
    alpha_m = alpha_f = 0, takes any 0 < beta <= 1/2, 0 <= gamma <= 1).
    alpha_m = alpha_f = 0 is Newmark's method (beta = 1/4, gamma = 1/2: the trapezoidal
    rule, which conserves energy); gamma = 1/2 - alpha_m + alpha_f makes it second order and beta = (1 - alpha_m + alpha_f)^2 / 4
    unconditionally stable with the least low-frequency dissipation (from_rho_inf).
    quasi_static drops the inertia (v = du / dt, a = 0) and then needs alpha_m = alpha_f
    = 0."""

    alpha_m: float = 0.0
    alpha_f: float = 0.0
    beta: float = 0.25
    gamma: float = 0.5
    quasi_static: bool = False

    def __post_init__(self):
        if not self.averages:
            if not (0.0 < self.beta <= 0.5 and 0.0 <= self.gamma <= 1.0):
                raise ValueError(f"Newmark needs 0 < beta <= 0.5 and 0 <= gamma <= 1, got "
                                 f"beta={self.beta}, gamma={self.gamma} (energy-conserving: "
                                 "1/4, 1/2)")
            return
        if self.quasi_static:
            raise ValueError("a quasi-static run has no inertia to integrate: it needs "
                             "alpha_m = alpha_f = 0 (drop rho_inf)")
        if not -1.0 <= self.alpha_m <= self.alpha_f <= 0.5 or self.alpha_f < 0.0:
            raise ValueError(f"generalized-alpha needs -1 <= alpha_m <= alpha_f <= 1/2 and "
                             f"alpha_f >= 0, got alpha_m={self.alpha_m}, alpha_f={self.alpha_f} "
                             "(GeneralizedAlpha.from_rho_inf gives them)")
        if not (self.gamma >= 0.5 and
                self.beta >= 0.25 + 0.5 * (self.alpha_f - self.alpha_m) - 1e-14):
            raise ValueError(f"generalized-alpha is unconditionally stable only for gamma >= "
                             f"1/2 and beta >= 1/4 + (alpha_f - alpha_m) / 2, got beta={self.beta},"
                             f" gamma={self.gamma}, alpha_m={self.alpha_m}, "
                             f"alpha_f={self.alpha_f}")

    @classmethod
    def from_rho_inf(cls, rho_inf: float, quasi_static: bool = False) -> "GeneralizedAlpha":
        """The one-parameter family of Chung and Hulbert: rho_inf in [0, 1], the spectral
        radius of the amplification matrix as omega dt -> infinity (1: no numerical
        dissipation; 0: the highest frequencies are annihilated in one step):

            alpha_m = (2 rho_inf - 1) / (rho_inf + 1),  alpha_f = rho_inf / (rho_inf + 1),
            gamma = 1/2 - alpha_m + alpha_f,  beta = (1 - alpha_m + alpha_f)^2 / 4.

        Second order in dt for every rho_inf. rho_inf = 1 gives the trapezoidal rule
        itself, alpha_m = alpha_f = 0, beta = 1/4, gamma = 1/2 (the formulas give
        alpha_m = alpha_f = 1/2, the same scheme on a linear problem)."""
        rho = _check_rho_inf(rho_inf)
        if rho == 1.0:
            return cls(0.0, 0.0, 0.25, 0.5, quasi_static)
        alpha_m, alpha_f = (2.0 * rho - 1.0) / (rho + 1.0), rho / (rho + 1.0)
        return cls(alpha_m, alpha_f, 0.25 * (1.0 - alpha_m + alpha_f) ** 2,
                   0.5 - alpha_m + alpha_f, quasi_static)

    @classmethod
    def newmark(cls, beta: float = 0.25, gamma: float = 0.5,
                quasi_static: bool = False) -> "GeneralizedAlpha":
        """Newmark's method: alpha_m = alpha_f = 0 (second order only for gamma = 1/2)."""
        return cls(0.0, 0.0, beta, gamma, quasi_static)

    @classmethod
    def hht(cls, rho_inf: float) -> "GeneralizedAlpha":
        """Hilber-Hughes-Taylor: alpha_m = 0, alpha_f = (1 - rho_inf) / (1 + rho_inf),
        rho_inf in [1/2, 1]; gamma = 1/2 + alpha_f, beta = (1 + alpha_f)^2 / 4."""
        rho = _check_rho_inf(rho_inf)
        if rho < 0.5:
            raise ValueError(f"HHT needs rho_inf in [1/2, 1], got {rho_inf!r} (below 1/2: "
                             "use from_rho_inf)")
        alpha_f = (1.0 - rho) / (1.0 + rho)
        return cls(0.0, alpha_f, 0.25 * (1.0 + alpha_f) ** 2, 0.5 + alpha_f)

    @classmethod
    def bossak(cls, rho_inf: float) -> "GeneralizedAlpha":
        """Wood-Bossak-Zienkiewicz: alpha_f = 0, alpha_m = (rho_inf - 1) / (rho_inf + 1),
        rho_inf in [0, 1]; gamma = 1/2 - alpha_m, beta = (1 - alpha_m)^2 / 4."""
        rho = _check_rho_inf(rho_inf)
        alpha_m = (rho - 1.0) / (rho + 1.0)
        return cls(alpha_m, 0.0, 0.25 * (1.0 - alpha_m) ** 2, 0.5 - alpha_m)

    @property
    def averages(self) -> bool:
        """Whether the balance is not the end-of-step one (alpha_m or alpha_f != 0): the
        run then compiles the averaged residual and the end-of-step one beside it."""
        return self.alpha_m != 0.0 or self.alpha_f != 0.0

    def rates(self, du, v_n, a_n, dt):
        """(a_{n+1} (m/s^2), v_{n+1} (m/s)) of an increment du (m) over dt (s), numpy."""
        if self.quasi_static:
            return np.zeros_like(a_n), du / dt
        return newmark_rates(du, v_n, a_n, dt, self.beta, self.gamma)

    def set_step(self, constants: dict, dt: float):
        """The forms' view of this step's dt (s): the one copy the residual and the
        return mappings read (the Clock owns dt)."""
        constants["dt"].value = dt

    def set_constants(self, constants: dict):
        """The forms' constants of the residual's time integration and inertia terms
        (dimensionless)."""
        constants["beta"].value = self.beta
        constants["gamma"].value = self.gamma
        constants["inertia"].value = 0.0 if self.quasi_static else 1.0
        if "alpha_m" in constants:
            constants["alpha_m"].value = self.alpha_m
            constants["alpha_f"].value = self.alpha_f


def Newmark(beta: float = 0.25, gamma: float = 0.5, quasi_static: bool = False):
    """Newmark's method (beta, gamma) as a GeneralizedAlpha with alpha_m = alpha_f = 0."""
    return GeneralizedAlpha.newmark(beta, gamma, quasi_static)


def time_integrator(beta=None, gamma=None, rho_inf=None, quasi_static=False,
                    dissipative=False) -> GeneralizedAlpha:
    """The time integrator of Simulation(beta=, gamma=, rho_inf=, quasi_static=): Newmark
    when beta or gamma is given (the other then 1/4 or 1/2); else generalized-alpha with
    rho_inf, by default (None) 1 (the trapezoidal rule) for elastic bodies without contact
    and DISSIPATIVE_RHO_INF for a scene with contact or plastic flow (`dissipative`: it
    has a pair of bodies that can touch, or a plastic body). A quasi-static run takes no
    rho_inf but 1."""
    quasi_static = bool(quasi_static)
    if rho_inf is not None and (beta is not None or gamma is not None):
        given = ", ".join(f"{name}={value!r}" for name, value in (("beta", beta), ("gamma", gamma))
                          if value is not None)
        raise ValueError(f"rho_inf={rho_inf!r} and {given} both choose the time integrator: "
                         "drop beta and gamma (generalized-alpha with rho_inf sets them) or "
                         "drop rho_inf (Newmark with beta, gamma)")
    if beta is not None or gamma is not None:
        return GeneralizedAlpha.newmark(0.25 if beta is None else finite_number("beta", beta),
                                        0.5 if gamma is None else finite_number("gamma", gamma),
                                        quasi_static)
    if rho_inf is None:
        rho_inf = DISSIPATIVE_RHO_INF if dissipative and not quasi_static else 1.0
    return GeneralizedAlpha.from_rho_inf(rho_inf, quasi_static)


def _check_rho_inf(rho_inf) -> float:
    rho = finite_number("rho_inf", rho_inf)
    if not 0.0 <= rho <= 1.0:
        raise ValueError(f"rho_inf must be in [0, 1] (1: no numerical dissipation, 0: the "
                         f"highest frequencies damped in one step), got {rho_inf!r}")
    return rho
