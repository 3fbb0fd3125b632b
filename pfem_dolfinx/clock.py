"""The time of a run (t, the step count, the time step) and its time integrator."""
from dataclasses import dataclass

import numpy as np

from .forms.momentum import newmark_rates

__all__ = ["Clock", "Newmark"]


@dataclass
class Clock:
    """t (s) and the number of committed steps; dt (s), the nominal time step; dt_next
    (s), the one the next step tries first: a failed attempt halves it (down to min_dt,
    at most max_retries times), and after a step of dt_taken it grows back to
    min(dt, 2 dt_taken)."""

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

    def advance(self, dt_taken: float):
        """Commit a step of dt_taken (s)."""
        self.t += dt_taken
        self.step += 1
        self.dt_next = min(self.dt, 2.0 * dt_taken)


@dataclass(frozen=True)
class Newmark:
    """Newmark's time integration: beta, gamma (0 < beta <= 1/2, 0 <= gamma <= 1;
    1/4, 1/2 conserve energy); quasi_static drops the inertia (v = du / dt, a = 0)."""

    beta: float = 0.25
    gamma: float = 0.5
    quasi_static: bool = False

    def __post_init__(self):
        if not (0.0 < self.beta <= 0.5 and 0.0 <= self.gamma <= 1.0):
            raise ValueError(f"Newmark needs 0 < beta <= 0.5 and 0 <= gamma <= 1, got "
                             f"beta={self.beta}, gamma={self.gamma} (energy-conserving: 1/4, 1/2)")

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
        """The forms' constants of the residual's Newmark and inertia terms."""
        constants["beta"].value = self.beta
        constants["gamma"].value = self.gamma
        constants["inertia"].value = 0.0 if self.quasi_static else 1.0
