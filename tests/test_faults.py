"""Faults in checkpoint writing and reading: each raises the same error on every rank
within seconds (never a rank waiting in a collective), leaves no temporary file behind
and leaves the previous checkpoint readable; a damaged checkpoint or one of another scene
is refused with the reason; a scene that differs between ranks is refused. Small scenes:
seconds in all, on 1 and 2 ranks."""
import errno
import faulthandler
import os
import pickle
import re
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem
from conftest import lock_folder, unlock_folder
from pfem_dolfinx import checkpoint, scene_checks

COMM = MPI.COMM_WORLD
SECONDS = 10.0       # a failure reaches every rank within this (a hang is the fault)
MATERIAL = pfem.LinearElastic(E=2.1e7, nu=0.3, rho=800.0)


class Vanishing:
    """A class a checkpoint pickles and a later version no longer has."""


@pytest.fixture(autouse=True)
def watchdog():
    """A rank stuck in a collective ends the whole run with its traceback (mpiexec then
    stops the other ranks), so a hang fails instead of waiting for the CI's timeout."""
    faulthandler.dump_traceback_later(120, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()


def beam(size=(2.0, 0.5), material=MATERIAL, supports=1):
    body = pfem.Body.rectangle("beam", (0.0, 0.0), size, 0.25, material)
    body.fix(lambda x: x[:, 0] < 1e-9)
    if supports > 1:
        body.fix(lambda x: x[:, 0] > size[0] - 1e-9, components=(1,))
    return body


def simulation(comm=COMM, **body):
    return pfem.Simulation(pfem.Scene([beam(**body)], gravity=(0.0, -9.81)), dt=0.01,
                           progress=False, comm=comm)


def raised_everywhere(fn) -> str:
    """fn() must raise on every rank, the same type and message, within SECONDS: that
    message."""
    start, message = time.perf_counter(), None
    try:
        fn()
    except Exception as exc:
        message = f"{type(exc).__name__}: {exc}"
    elapsed = COMM.allreduce(time.perf_counter() - start, op=MPI.MAX)
    messages = COMM.allgather(message)
    assert None not in messages, f"not raised on every rank: {messages}"
    assert len(set(messages)) == 1, f"different errors on the ranks: {messages}"
    assert elapsed < SECONDS
    return message


def temporary_files(folder) -> list:
    folder = Path(folder)
    return sorted(p.name for p in folder.glob(".*.tmp")) if folder.is_dir() else []


def on_rank0(fn):
    """fn() on rank 0 (a file change); the other ranks wait for it."""
    if COMM.rank == 0:
        fn()
    COMM.Barrier()


@pytest.fixture
def previous(shared_tmp):
    """A run at step 2 with its checkpoint in shared_tmp/good; at the test's end that
    checkpoint must still restart exactly, and the run go on."""
    sim = simulation()
    sim.step()
    sim.step()
    good = shared_tmp / "good"
    sim.checkpoint(good)
    x = sim.particles.x.copy()
    yield sim, good
    assert temporary_files(good) == []
    resumed = simulation().restart(good)
    assert resumed.step_index == 2 and np.array_equal(resumed.particles.x, x)
    resumed.step()
    sim.step()      # every rank still in step after the fault


# -- writing ------------------------------------------------------------------------------
def test_checkpoint_below_a_regular_file(previous, shared_tmp):
    sim, _ = previous
    on_rank0(lambda: (shared_tmp / "file").write_text("not a folder"))
    message = raised_everywhere(lambda: sim.checkpoint(shared_tmp / "file" / "sub"))
    assert "Not a directory" in message or "File exists" in message


def test_checkpoint_into_a_read_only_folder(previous):
    """chmod 555; where that does not stop the writes (root), the immutable attribute
    (chattr +i), which stops root too. The previous checkpoint stays (the fixture
    restarts from it)."""
    sim, good = previous
    how = COMM.bcast(lock_folder(good) if COMM.rank == 0 else None, root=0)
    try:
        if how == "neither":
            pytest.skip("neither chmod 555 nor chattr +i stops this user's writes")
        message = raised_everywhere(lambda: sim.checkpoint(good))
    finally:
        on_rank0(lambda: unlock_folder(good, how))
    assert "Permission denied" in message or "Operation not permitted" in message
    assert sorted(p.name for p in good.iterdir()) == [checkpoint.NAME]


class FullDisk:
    """A file whose write stores half its data, then fails as a full disk does."""

    def __init__(self, path, mode):
        self.file = open(path, mode)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.file.close()

    def write(self, data):
        self.file.write(data[:len(data) // 2])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_disk_full_while_writing(previous, monkeypatch):
    sim, good = previous
    monkeypatch.setattr(checkpoint, "open", FullDisk, raising=False)
    message = raised_everywhere(lambda: sim.checkpoint(good))
    assert "No space left on device" in message
    assert temporary_files(good) == []


def test_disk_full_at_fsync(previous, monkeypatch):
    sim, good = previous

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(checkpoint.os, "fsync", full)
    message = raised_everywhere(lambda: sim.checkpoint(good))
    monkeypatch.undo()
    assert "No space left on device" in message
    assert temporary_files(good) == []


def test_unpicklable_state(previous):
    sim, good = previous
    sim.history[-1].times["unpicklable"] = lambda: None      # a user's addition
    message = raised_everywhere(lambda: sim.checkpoint(good))
    del sim.history[-1].times["unpicklable"]
    assert "pickle" in message.lower()


# -- reading ------------------------------------------------------------------------------
def damaged(folder, change):
    """folder/checkpoint.pkl replaced (on rank 0) by change(its bytes)."""
    path = folder / checkpoint.NAME
    on_rank0(lambda: path.write_bytes(change(path.read_bytes())))
    return folder


def flipped(data, at):
    data = bytearray(data)
    data[at] ^= 0x10
    return bytes(data)


@pytest.mark.parametrize("change, reason", [
    (lambda d: flipped(d, len(d) // 2), "sha256 checksum does not match"),        # payload
    (lambda d: flipped(d, len(checkpoint.MAGIC) + 20), "sha256 checksum does not match"),
    (lambda d: flipped(d, len(d) - 1), "sha256 checksum does not match"),        # digest
    (lambda d: d[:len(d) // 2], r"truncated \(\d+ of \d+ bytes\)"),
    (lambda d: d[:100], r"truncated|checksum"),
    (lambda d: b"", "not a pfem-dolfinx checkpoint"),
    (lambda d: pickle.dumps({"format": 3}), "older format"),
], ids=["payload byte", "header byte", "digest byte", "half", "100 bytes", "empty",
        "format 3"])
def test_damaged_checkpoint(previous, shared_tmp, change, reason):
    sim, _ = previous
    folder = shared_tmp / "damaged"
    sim.checkpoint(folder)
    damaged(folder, change)
    message = raised_everywhere(lambda: simulation().restart(folder))
    assert message.startswith("ValueError") and str(folder) in message
    assert re.search(reason, message), message


def test_missing_checkpoint(previous, shared_tmp):
    message = raised_everywhere(lambda: simulation().restart(shared_tmp / "nowhere.pkl"))
    assert "cannot read checkpoint" in message and "No such file" in message


def test_checkpoint_whose_class_is_gone(previous, shared_tmp, monkeypatch):
    """A valid file (checksum, scene) whose pickle names a class that no longer exists."""
    sim, _ = previous
    folder = shared_tmp / "renamed"
    sim.checkpoint(folder)
    state = checkpoint.state_of(sim)
    state["history"] = [Vanishing()]
    on_rank0(lambda: (folder / checkpoint.NAME).write_bytes(checkpoint.encode(state, sim.scene)))
    monkeypatch.delattr(sys.modules[__name__], "Vanishing")
    message = raised_everywhere(lambda: simulation().restart(folder))
    assert "cannot unpickle" in message and "Vanishing" in message


@pytest.mark.parametrize("stage", ["receive", "unpickle"])
def test_memory_runs_out_on_the_last_rank_only(previous, monkeypatch, stage):
    """Memory runs out on one rank while it receives the payload from rank 0 or unpickles
    the state: every rank raises that rank's error."""
    _, good = previous
    on_rank0_, loads = checkpoint.on_rank0, pickle.loads

    def short_of_memory(fn, *args):
        result = fn(*args)
        if COMM.rank == COMM.size - 1:
            raise MemoryError(f"simulated, {stage}")
        return result

    if stage == "receive":
        monkeypatch.setattr(checkpoint, "on_rank0", lambda *a: short_of_memory(on_rank0_, *a))
    else:
        monkeypatch.setattr(checkpoint, "pickle", SimpleNamespace(
            loads=lambda *a: short_of_memory(loads, *a), dumps=pickle.dumps,
            HIGHEST_PROTOCOL=pickle.HIGHEST_PROTOCOL))
    message = raised_everywhere(lambda: simulation().restart(good))
    monkeypatch.undo()
    assert f"MemoryError: simulated, {stage}" in message


@pytest.mark.parametrize("other, part", [
    (dict(size=(0.5, 2.0)), "body 'beam': particles"),     # a column: same name and count
    (dict(supports=2), "body 'beam': supports"),
    (dict(material=pfem.LinearElastic(E=2.0e7, nu=0.3, rho=800.0)), "body 'beam': material"),
], ids=["column", "support", "material"])
def test_checkpoint_of_another_scene(previous, other, part):
    _, good = previous
    message = raised_everywhere(lambda: simulation(**other).restart(good))
    assert "of another scene" in message and part in message
    assert "body 'beam': loads" not in message             # only what differs


def test_checkpoint_of_other_bodies(previous):
    _, good = previous
    body = pfem.Body.rectangle("bar", (0.0, 0.0), (2.0, 0.5), 0.25, MATERIAL)
    sim = pfem.Simulation(pfem.Scene([body]), dt=0.01, progress=False)
    message = raised_everywhere(lambda: sim.restart(good))
    assert "it has bodies (name, particles) [['beam', 27]], this simulation [['bar', 27]]" \
        in message


def test_restart_on_another_rank_count_is_exact(shared_tmp):
    """A checkpoint written by a run on rank 0 alone restarts on all ranks with exactly its
    state, and the next step agrees to round-off (another partition, another sum order)."""
    folder, saved, after = shared_tmp / "serial", None, None
    if COMM.rank == 0:
        serial = simulation(comm=MPI.COMM_SELF)
        for _ in range(3):
            serial.step()
        serial.checkpoint(folder)
        saved = serial.particles.copy()
        serial.step()
        after = serial.particles.x.copy()
        serial.close()
    saved, after = COMM.bcast((saved, after), root=0)
    resumed = simulation().restart(folder)
    assert resumed.step_index == 3
    for name, value in vars(saved).items():
        assert np.array_equal(getattr(resumed.particles, name), value), name
    resumed.step()
    scale = np.abs(after - saved.x0).max()
    assert scale > 0
    assert np.abs(resumed.particles.x - after).max() <= 1e-10 * scale


# -- the scene on every rank --------------------------------------------------------------
def test_identical_scenes_pass():
    sim = simulation()
    scene_checks.check_identical_on_ranks(COMM, sim.scene, sim.particles)


class OtherRank:
    """A two-rank communicator's view on one rank: the other rank holds `fingerprint`."""

    def __init__(self, fingerprint):
        self.fingerprint = fingerprint

    def allgather(self, mine):
        return [mine, self.fingerprint]


def test_a_scene_that_differs_on_another_rank_is_refused():
    sim, column = simulation(), simulation(size=(0.5, 2.0))
    other = scene_checks.rank_fingerprint(column.scene, column.particles)
    with pytest.raises(ValueError, match=r"rank\(s\) \[1\] differ from rank 0 in body 'beam': "
                                         r"particles, body 'beam': supports, particles: "
                                         r"support_mask, particles: x, particles: x0;"):
        scene_checks.check_identical_on_ranks(OtherRank(other), sim.scene, sim.particles)


@pytest.mark.mpi(min_size=2)
def test_an_unseeded_jitter_is_refused_on_every_rank():
    body = beam()
    body.points = body.points + 0.01 * np.random.default_rng(COMM.rank).random(body.points.shape)
    scene = pfem.Scene([body])
    message = raised_everywhere(lambda: scene_checks.check_identical_on_ranks(COMM, scene))
    assert "differ from rank 0 in body 'beam': particles" in message


@pytest.mark.mpi(min_size=2)
@pytest.mark.parametrize("differs, part", [
    ("jitter", "body 'beam': particles"),       # an unseeded random jitter of the cloud
    ("mask", "body 'beam': supports"),          # a mask that reads rank-local data
    ("material", "body 'beam': material"),
    ("gravity", "gravity"),
])
def test_a_simulation_whose_scene_differs_between_ranks_is_refused(differs, part):
    """Simulation() compares every rank's scene with rank 0's before anything else, and
    refuses on every rank, naming the part that differs."""
    rank = COMM.rank
    material = pfem.LinearElastic(E=2.1e7 * (1 + (differs == "material") * rank), nu=0.3,
                                  rho=800.0)
    body = pfem.Body.rectangle("beam", (0.0, 0.0), (2.0, 0.5), 0.25, material)
    if differs == "jitter":
        jitter = 0.01 * np.random.default_rng(rank).random(body.points.shape)
        body = pfem.Body.from_points("beam", body.points + jitter, material, spacing=0.25)
    reach = 0.02 + (0.25 * rank if differs == "mask" else 0.0)      # beyond the jitter
    body.fix(lambda x: x[:, 0] < reach)
    gravity = (0.0, -9.81 * (1 + (differs == "gravity") * rank))
    message = raised_everywhere(lambda: pfem.Simulation(
        pfem.Scene([body], gravity=gravity), dt=0.01, progress=False))
    assert message.startswith("ValueError: the scene differs between MPI ranks: rank(s) [1] "
                              f"differ from rank 0 in {part}")
