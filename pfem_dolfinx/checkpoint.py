"""Checkpoints: the whole state of a Simulation in one verified file, written atomically.

Everything a run needs to go on exactly as if it had never stopped: the particles, the
clock, the quasi-static load ramp (loading.py), the ledger (history, work, reactions,
contact forces and the friction history of the interface, ledger.py), the last alpha
shapes, and the Gauss-point state of the current mesh's cells (keyed by their particles, so that the restarted run's first
mesh takes it over cell by cell). The state is replicated, so a checkpoint written on
one rank count restarts on any other.

File layout (FORMAT 5): MAGIC, the header's length (8 bytes, little endian), the header
(JSON: format, payload length, the bodies' names and initial particle counts, the scene's
fingerprint, scene_checks.scene_fingerprint), the payload (the pickled state), and the
sha256 of everything before it (32 bytes). A restart checks the digest (bytes changed or
the file truncated), the format, then the scene part by part, and only then unpickles.
Checkpoints of formats 1-3 (a bare pickle, no checksum, no fingerprint) are refused: they
cannot be verified.

Rank 0 writes and reads the file; every outcome, success or failure, is agreed by all
ranks (parallel.on_rank0, parallel.on_every_rank), so a failure is raised on every rank with
its message. A write goes to a temporary file that is fsynced and renamed over the
previous checkpoint, and removed if anything fails: the previous checkpoint stays whole.
"""
import hashlib
import json
import os
import pickle
from pathlib import Path

import numpy as np

from .parallel import on_every_rank, on_rank0
from .scene_checks import differing_parts, scene_fingerprint

FORMAT = 5        # the file layout and the pickled state's; other formats are refused
NAME = "checkpoint.pkl"
MAGIC = b"pfem-dolfinx checkpoint\n"
DIGEST_BYTES = 32  # sha256


def state_of(sim) -> dict:
    """The restartable state (collective: gathers the Gauss state of all ranks)."""
    gauss = sim.cell_history()
    if gauss is not None:
        keys, values = (np.concatenate(parts) for parts in zip(*sim.comm.allgather(gauss)))
        gauss = (keys, values)
    # the last triangulation (rank 0) seeds the next one's kept diagonals (hysteresis.py)
    # bodies: the scene's initial particle counts (which scene); particle_count: the
    # current one, which insertion and removal change (Simulation(refine=...))
    return dict(format=FORMAT, bodies=_bodies(sim.scene),
                particle_count=len(sim.particles.x), particles=sim.particles.copy(), gauss=gauss,
                triangulation=sim.remesher.shapes,
                steps_since_remesh=sim.remesher.steps_since_remesh,
                clock=sim.clock, ledger=sim.ledger, load_ramp=sim.load_ramp)


def _bodies(scene) -> list:
    return [[b.name, len(b.points)] for b in scene.bodies]


def encode(state: dict, scene) -> bytes:
    """The checkpoint file's bytes for a state of a simulation of `scene`."""
    payload = pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)
    header = json.dumps(dict(format=FORMAT, payload_bytes=len(payload), bodies=_bodies(scene),
                             scene=scene_fingerprint(scene))).encode()
    data = b"".join([MAGIC, len(header).to_bytes(8, "little"), header, payload])
    return data + hashlib.sha256(data).digest()


def decode(data: bytes, scene, path) -> bytes:
    """The verified payload of checkpoint bytes `data` (read from `path`) for a simulation
    of `scene`, or a ValueError saying what is wrong: not a checkpoint, an unverifiable
    older format, damaged (digest), another format, or another scene (which parts)."""
    if not data.startswith(MAGIC):
        if data[:1] == b"\x80":     # a pickle's protocol opcode: formats 1-3
            raise ValueError(f"checkpoint {path} is of an older format (1-3, without checksum "
                             f"and scene fingerprint) that cannot be verified; this version "
                             f"reads format {FORMAT}: restart the run from its beginning")
        raise ValueError(f"{path} is not a pfem-dolfinx checkpoint (or its first bytes are "
                         "damaged)")
    start = len(MAGIC) + 8
    header_bytes = int.from_bytes(data[len(MAGIC):start], "little")
    if hashlib.sha256(data[:-DIGEST_BYTES]).digest() != data[-DIGEST_BYTES:]:
        size = _expected_size(data, start, header_bytes)
        what = (f"truncated ({len(data)} of {size} bytes)" if size and len(data) < size
                else "damaged (its sha256 checksum does not match its bytes)")
        raise ValueError(f"checkpoint {path} is {what}; restart from another checkpoint")
    header = json.loads(data[start:start + header_bytes])
    if header.get("format") != FORMAT:
        raise ValueError(f"checkpoint {path} has format {header.get('format')}, this version "
                         f"reads format {FORMAT}")
    expected = _bodies(scene)
    if header["bodies"] != expected:
        raise ValueError(f"checkpoint {path} is of another scene: it has bodies (name, "
                         f"particles) {header['bodies']}, this simulation {expected}")
    differ = differing_parts(header["scene"], scene_fingerprint(scene))
    if differ:
        raise ValueError(f"checkpoint {path} is of another scene: it differs from this "
                         f"simulation's in {', '.join(differ)}")
    return data[start + header_bytes:-DIGEST_BYTES]


def _expected_size(data, start, header_bytes):
    """The file size the header records, or None if the header itself is unreadable."""
    try:
        header = json.loads(data[start:start + header_bytes])
        return start + header_bytes + int(header["payload_bytes"]) + DIGEST_BYTES
    except (ValueError, KeyError, TypeError):
        return None


def write_atomically(path: Path, data: bytes):
    """Write data to path through a temporary file in its folder (fsync, rename, fsync of
    the folder); on any failure the temporary file is removed and the error re-raised."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    # the rename itself survives a power loss only once the folder is on disk
    folder = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(folder)
    finally:
        os.close(folder)


def write(sim, folder) -> Path:
    """Write folder/checkpoint.pkl atomically (collective; rank 0 writes, every rank
    raises its error if it fails)."""
    state = state_of(sim)
    path = Path(folder) / NAME
    on_rank0(sim.comm, lambda: write_atomically(path, encode(state, sim.scene)))
    return path


def read(sim, path) -> dict:
    """Load a checkpoint (a file, or a folder holding checkpoint.pkl) on every rank,
    verified (decode) and of this simulation's scene (collective; a failure on any rank
    is raised as the same ValueError on every rank)."""
    path = Path(path)

    def verified():
        file = path / NAME if path.is_dir() else path
        try:
            data = file.read_bytes()
        except OSError as exc:
            raise ValueError(f"cannot read checkpoint {file}: {exc}") from None
        return file, decode(data, sim.scene, file)

    # a rank that fails to receive the payload (memory) is heard too
    file, payload = on_every_rank(sim.comm, lambda: on_rank0(sim.comm, verified))
    return on_every_rank(sim.comm, lambda: _unpickled(payload, file))


def _unpickled(payload: bytes, file) -> dict:
    """The state in a verified payload; any failure (a class renamed since, memory, ...)
    as a ValueError naming the file."""
    try:
        state = pickle.loads(payload)
        if not isinstance(state, dict) or state.get("format") != FORMAT:
            raise ValueError(f"its state is not a format {FORMAT} dict")
        if len(state["particles"].x) != state["particle_count"]:
            raise ValueError(f"it has {len(state['particles'].x)} particles but records "
                             f"{state['particle_count']}")
    except Exception as exc:
        raise ValueError(f"cannot unpickle checkpoint {file} (written by another version of "
                         f"pfem_dolfinx?): {type(exc).__name__}: {exc}") from None
    return state
