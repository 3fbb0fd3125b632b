"""The loads of a step: the bodies' tractions and pressures at a time, and in a
quasi-static run their ramp over the step.

A quasi-static run has no inertia to spread a load over time: a constant traction or
gravity would be applied in full by the first step, and cutting that step's dt would not
make it any smaller. So in a quasi-static run every load (gravity included) rises
linearly over each step from the value applied at the end of the last committed step to
the value the load's function gives at the step's nominal end, and a step cut to a
fraction s of its nominal dt applies the fraction s of that increment. A body starts
unloaded. A step taken whole applies exactly the load's own value at its end.
"""
from dataclasses import dataclass

import numpy as np

from .validation import finite_number, finite_vector

__all__ = ["LoadRamp", "load_values"]


def load_values(loads, t: float) -> list[np.ndarray]:
    """The value of each load at t (s): a (2,) traction (N/m^2) or a () pressure (Pa).
    loads: the (body index, Load) pairs of the scene."""
    values = []
    for _, load in loads:
        raw = load.value(t)
        if load.kind == "traction":
            values.append(finite_vector("traction value", raw))
        else:
            values.append(np.asarray(finite_number("pressure value", raw)))
    return values


@dataclass
class LoadRamp:
    """The load values applied at the end of the last committed step of a quasi-static
    run: one per load (as `load_values`), then gravity (2,) (m/s^2)."""

    applied: list

    @classmethod
    def unloaded(cls, loads, gravity) -> "LoadRamp":
        """Before the first step: every load and gravity zero."""
        return cls([np.zeros_like(v) for v in load_values(loads, 0.0)]
                   + [np.zeros(len(gravity))])

    def over_step(self, targets: list, fraction: float) -> list:
        """The values at the end of an attempt that takes `fraction` (0 < s <= 1) of the
        step to the targets (the loads and gravity at the step's nominal end)."""
        if fraction >= 1.0:
            return [np.array(t, dtype=float) for t in targets]
        return [a + fraction * (np.asarray(t) - a) for a, t in zip(self.applied, targets)]
