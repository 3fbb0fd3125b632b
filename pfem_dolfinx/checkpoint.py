"""Checkpoints: the whole state of a Simulation in one file, written atomically.

Everything a run needs to go on exactly as if it had never stopped: the particles, the
clock, the history, the friction history of the interface, and the Gauss-point state of
the current mesh's cells (keyed by their particles, so that the restarted run's first
mesh takes it over cell by cell). Rank 0 writes; a crash while writing leaves the last
complete checkpoint in place (write to a temporary file, fsync, then rename).
"""
import os
import pickle
from pathlib import Path

import numpy as np

FORMAT = 3        # the layout of the pickled state; a checkpoint of another layout is refused
NAME = "checkpoint.pkl"


def state_of(sim) -> dict:
    """The restartable state (collective: gathers the Gauss state of all ranks)."""
    gauss = sim.cell_history()
    if gauss is not None:
        keys, values = (np.concatenate(parts) for parts in zip(*sim.comm.allgather(gauss)))
        gauss = (keys, values)
    fields = ("clock", "_external_work", "history", "_reactions",
              "_contact_forces", "_friction_history")
    # the last triangulation (rank 0) seeds the next one's kept diagonals (hysteresis.py)
    # bodies: the scene's initial particle counts (which scene); particle_count: the
    # current one, which insertion and removal change (Simulation(refine=...))
    return dict(format=FORMAT, bodies=[(b.name, len(b.points)) for b in sim.scene.bodies],
                particle_count=len(sim.particles.x), particles=sim.particles.copy(), gauss=gauss,
                triangulation=sim.remesher.shapes,
                steps_since_remesh=sim.remesher.steps_since_remesh,
                **{name: getattr(sim, name) for name in fields})


def write(sim, folder) -> Path:
    """Write folder/checkpoint.pkl atomically (collective; rank 0 writes)."""
    state = state_of(sim)
    path = Path(folder) / NAME
    if sim.comm.rank == 0:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{NAME}.{os.getpid()}.tmp")
        with open(tmp, "wb") as fh:
            pickle.dump(state, fh, protocol=pickle.HIGHEST_PROTOCOL)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    sim.comm.Barrier()
    return path


def read(sim, path) -> dict:
    """Load a checkpoint (a file, or a folder holding checkpoint.pkl) on every rank, and
    check that it belongs to the same scene."""
    path = Path(path)
    path = path / NAME if path.is_dir() else path
    state, error = None, None
    if sim.comm.rank == 0:
        try:
            with open(path, "rb") as fh:
                state = pickle.load(fh)
        except (OSError, pickle.UnpicklingError, EOFError) as exc:
            error = ValueError(f"cannot read checkpoint {path}: {exc}")
    state, error = sim.comm.bcast((state, error), root=0)
    if error is not None:
        raise error
    expected = [(b.name, len(b.points)) for b in sim.scene.bodies]
    if state.get("format") != FORMAT or state["bodies"] != expected:
        raise ValueError(f"checkpoint {path} is of another scene: it has bodies "
                         f"{state.get('bodies')}, this simulation {expected}")
    if len(state["particles"].x) != state["particle_count"]:
        raise ValueError(f"checkpoint {path} is damaged: it has {len(state['particles'].x)} "
                         f"particles but records {state['particle_count']}")
    return state
