import dolfinx_solver  # noqa: F401  (before anything imports dolfinx)
import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem

# The cantilever of benchmarks/drivers/cantilever.py: 5 x 1 m, clamped at x = 0, plane strain.
CANTILEVER = dict(E=2.1e7, nu=0.3, rho=800.0)


def cantilever_body(spacing=0.1, material=None):
    material = material or pfem.LinearElastic(**CANTILEVER)
    beam = pfem.Body.rectangle("beam", corner=(0.0, 0.0), size=(5.0, 1.0), spacing=spacing,
                               material=material)
    beam.fix(lambda x: x[:, 0] < 1e-9)
    return beam


def tip_index(body, point=(5.0, 0.5)):
    return int(np.argmin(np.linalg.norm(body.points - np.asarray(point), axis=1)))


@pytest.fixture
def shared_tmp(tmp_path):
    """One temporary folder for all ranks (tmp_path differs per rank)."""
    return MPI.COMM_WORLD.bcast(tmp_path, root=0)


@pytest.fixture(autouse=True)
def close_simulations(monkeypatch):
    """Close every Simulation a test makes when the test ends, on every rank at the same
    point (Simulation.close). Left to Python's cycle collector, which runs when each
    rank's own allocations say, its MUMPS factors would be freed on one rank while the
    other is in a collective: the 2-rank suite died that way (exit 15, no traceback)."""
    made = []
    init = pfem.Simulation.__init__

    def recording_init(self, *args, **kwargs):
        init(self, *args, **kwargs)
        made.append(self)

    monkeypatch.setattr(pfem.Simulation, "__init__", recording_init)
    yield
    for sim in made:
        sim.close()


def writable(folder) -> bool:
    """Whether this process can create a file in `folder` (a probe, removed again)."""
    try:
        (folder / "probe").write_text("")
    except PermissionError:
        return False
    (folder / "probe").unlink()
    return True


def lock_folder(folder) -> str:
    """Make `folder` read-only for this process: chmod 555, or where that does not stop
    the writes (root) the immutable attribute chattr +i, which stops root too. Returns
    how ("chmod", "chattr") or "neither" if nothing stopped them (one process: rank 0)."""
    import shutil
    import subprocess
    folder.chmod(0o555)
    if not writable(folder):
        return "chmod"
    if shutil.which("chattr") and subprocess.run(["chattr", "+i", str(folder)],
                                                 capture_output=True).returncode == 0:
        return "chattr" if not writable(folder) else "neither"
    return "neither"


def unlock_folder(folder, how: str):
    """Undo lock_folder(folder), which returned `how`."""
    import subprocess
    if how == "chattr":
        subprocess.run(["chattr", "-i", str(folder)], check=True)
    folder.chmod(0o755)

