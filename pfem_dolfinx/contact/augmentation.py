"""The Uzawa loop of the augmented-Lagrangian contact law within one step.

Each Newton solve holds the normal multipliers lambda_N (Pa) fixed (law.py). After a
converged solve, lambda_N <- t_N, and Newton starts again from that solution; the loop
ends when the deepest penetration <-g_N> / h_c is at most the law's
`penetration_tolerance` and the multipliers have settled: the next update would move no
element's gap by more than `multiplier_tolerance` x h_c, max |t_N - lambda_N| / E_p at
most that fraction (an update changes an element's gap by at most |t_N - lambda_N| h_c /
E_p, its interface spring in series with the bodies; this also bounds the open gap at an
element still pushed by its carried lambda_N, which would bias the contact
edge), or after `max_augmentations` updates. A solve that does
not converge ends the loop with its SNES reason (the step's attempt failed). The
tolerance not met still gives an accepted step: the penalty bounds the penetration, and
the state says how deep it went; only a penetration beyond REFUSED_PENETRATION h_c
refuses the attempt (newton.CONTACT_TOO_DEEP), so that the caller cuts dt instead of
letting a body sink through what it rests on.
"""
import logging

import numpy as np

from ..newton import CONTACT_TOO_DEEP

log = logging.getLogger("pfem_dolfinx")

__all__ = ["REFUSED_PENETRATION", "augmented_solve"]

# deepest penetration / h_c that refuses a converged attempt: half the interface height,
# fifty times the default tolerance (the robustness scenes stay below 1e-4)
REFUSED_PENETRATION = 0.5


def augmented_solve(assembler, newton_solve, respond, comm):
    """Collective. newton_solve() -> (reason, iterations, residual norms) solves from the
    current unknown and leaves its result there; respond() evaluates the contact law at
    the current unknown. Returns (reason, total Newton iterations, residual norms of all
    solves); assembler.augmentation holds the loop's figures."""
    reason, iterations, norms = newton_solve()
    state = assembler.augmentation
    state.newton_iterations = [iterations]
    all_norms = [norms]
    while reason > 0:
        respond()
        assembler.measure(comm)
        if state.converged or state.augmentations >= assembler.interface.max_augmentations:
            break
        assembler.augment()
        reason, its, norms = newton_solve()
        state.newton_iterations.append(its)
        all_norms.append(norms)
        iterations += its
    if reason > 0 and state.penetration > REFUSED_PENETRATION:
        log.info("contact: the deepest penetration %.3g h_c is beyond %.3g h_c; the attempt "
                 "is refused", state.penetration, REFUSED_PENETRATION)
        return CONTACT_TOO_DEEP, iterations, np.concatenate(all_norms)
    if reason > 0 and not state.converged and assembler.interface.max_augmentations:
        log.info("contact: after %d augmentations the deepest penetration is %.3g h_c, the "
                 "multiplier change %.3g E_p", state.augmentations, state.penetration,
                 state.multiplier_change)
    return reason, iterations, np.concatenate(all_norms)
