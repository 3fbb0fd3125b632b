"""The time of a run: t, the step count and the time step, with one owner."""
from dataclasses import dataclass

__all__ = ["Clock"]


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
