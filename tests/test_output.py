"""pfem.Output, the time series (pfem.pvd + binary VTU), read back with meshio (and pyvista
where installed), and the output files' collective error discipline: a folder that
cannot be made, a read-only folder, a full disk (the writer patched to raise ENOSPC)
raise on every rank with the same message, leave no temporary or empty file, and leave
the earlier frames readable. On 1 rank, and on 2 with --with-mpi."""
import errno
import faulthandler
import os
import time
import xml.etree.ElementTree as ET
from types import SimpleNamespace

import meshio
import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx import cli, output

from conftest import cantilever_body, lock_folder, unlock_folder

DT = 0.01
FIELDS = {"displacement", "velocity", "stress", "von_mises", "pressure", "eps_p", "body"}


@pytest.fixture(autouse=True)
def no_hang():
    """A rank left waiting ends the process after 120 s (with the stacks) instead of
    hanging the suite."""
    faulthandler.dump_traceback_later(120, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()


def beam_over_floor_scene():
    """The cantilever (spacing 0.25 m) and a rigid floor 0.5 m below it: two bodies."""
    floor = pfem.Body.rectangle("floor", corner=(0.0, -1.0), size=(5.0, 0.5), spacing=0.25,
                                material=pfem.Rigid())
    return pfem.Scene([cantilever_body(0.25), floor], gravity=(0.0, -9.81))


def simulation():
    return pfem.Simulation(beam_over_floor_scene(), dt=DT, progress=False)


def leftovers(folder):
    """Temporary or empty files under folder."""
    return sorted(str(p) for p in folder.rglob("*")
                  if p.is_file() and (p.name.endswith(".tmp") or p.stat().st_size == 0))


def raised_everywhere(exc_type, fn):
    """fn() raises exc_type on this rank, within seconds; returns the error, after
    checking that every rank got the same message."""
    start = time.perf_counter()
    with pytest.raises(exc_type) as info:
        fn()
    elapsed = time.perf_counter() - start
    messages = MPI.COMM_WORLD.allgather(str(info.value))
    assert len(set(messages)) == 1, messages
    assert elapsed < 10.0
    return info.value


def test_series_reads_back_with_t0_frame_fields_and_counts(shared_tmp):
    """Frames at t = 0 and every 2nd step of 4: per frame one point per particle, the
    alpha shape's triangles, all the fields; the times in the collection."""
    sim = simulation()
    out = pfem.Output(shared_tmp / "series", every=2)
    expected = {}      # step -> (t, particle count, alpha-shape triangles, positions)

    def write(sim, record=None):
        if out(sim, record):
            cells = sim.on_rank0(lambda: len(sim.current_cells()))
            expected[sim.step_index] = (sim.time, len(sim.particles.x), cells,
                                        sim.particles.x.copy())

    write(sim)                                   # before the first step: t = 0
    sim.run(4 * DT, callback=write)
    assert out.write(sim) is False               # step 4 is written already
    out.close()
    MPI.COMM_WORLD.Barrier()

    frames = pfem.read_series(out.path)
    steps = sorted(expected)
    assert steps == [0, 2, 4]
    assert [t for t, _ in frames] == pytest.approx([0.0, 2 * DT, 4 * DT])
    assert [name for _, name in out.frames] == [f"pfem_{s:06d}.vtu" for s in steps]
    for (t, mesh), step in zip(frames, steps):
        t_sim, n, n_cells, x = expected[step]
        assert t == pytest.approx(t_sim)
        assert mesh.points.shape == (n, 3)
        assert np.allclose(mesh.points[:, :2], x) and not mesh.points[:, 2].any()
        assert [c.type for c in mesh.cells] == ["triangle"]      # no particle is free
        assert len(mesh.cells[0].data) == n_cells
        assert set(mesh.point_data) == FIELDS and set(mesh.cell_data) == {"body"}
        assert set(np.unique(mesh.cell_data["body"][0])) == {0, 1}
        assert np.array_equal(mesh.point_data["body"], sim.particles.body)
    zero = frames[0][1]
    assert not zero.point_data["displacement"].any() and not zero.point_data["velocity"].any()
    last = frames[-1][1]
    u = sim.particles.x - sim.particles.x0
    assert np.abs(u).max() > 0
    assert np.allclose(last.point_data["displacement"][:, :2], u)
    assert np.allclose(last.point_data["velocity"][:, :2], sim.particles.v)
    s = last.point_data["stress"].reshape(-1, 3, 3)
    mandel = np.column_stack([s[:, 0, 0], s[:, 1, 1], s[:, 2, 2], np.sqrt(2.0) * s[:, 0, 1]])
    assert np.allclose(mandel, sim.particles.stress) and np.allclose(s, s.transpose(0, 2, 1))
    assert np.allclose(last.point_data["von_mises"], sim.field("beam", "von_mises").tolist()
                       + [0.0] * len(sim.positions("floor")))
    assert leftovers(shared_tmp / "series") == []


def test_series_opens_in_pyvista(shared_tmp):
    pv = pytest.importorskip("pyvista")
    sim = simulation()
    out = pfem.Output(shared_tmp / "pv")
    out.write(sim)
    sim.step()
    out.write(sim)
    n_cells = sim.on_rank0(lambda: len(sim.current_cells()))
    reader = pv.get_reader(str(out.path))
    assert list(reader.time_values) == pytest.approx([0.0, DT])
    reader.set_active_time_value(DT)
    grid = reader.read()[0]
    assert grid.n_points == len(sim.particles.x) and grid.n_cells == n_cells
    assert FIELDS <= set(grid.point_data.keys())


def test_free_particles_are_vertex_cells(tmp_path):
    """A particle in no triangle is a vertex cell of its body; the stress a symmetric
    3 x 3 tensor; meshio reads both blocks back."""
    stress = np.array([[1.0, 2.0, 3.0, 4.0 * np.sqrt(2.0)]] * 4)
    x = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [3.0, 3.0]])
    particles = SimpleNamespace(x=x, x0=x, v=np.ones((4, 2)), stress=stress, eps_p=np.zeros(4),
                                body=np.array([0, 0, 0, 1]))
    mesh = output.particle_mesh(particles, np.array([[0, 1, 2]]))
    path = tmp_path / "free.vtu"
    meshio.write(path, mesh, binary=True, compression="zlib")
    back = meshio.read(path)
    assert [(c.type, c.data.tolist()) for c in back.cells] == [("triangle", [[0, 1, 2]]),
                                                               ("vertex", [[3]])]
    assert [b.tolist() for b in back.cell_data["body"]] == [[0], [1]]
    assert back.point_data["stress"][0].tolist() == [1.0, 4.0, 0.0, 4.0, 2.0, 0.0, 0.0, 0.0, 3.0]
    assert back.point_data["velocity"][0].tolist() == [1.0, 1.0, 0.0]


def test_run_with_output_writes_start_every_nth_and_end(shared_tmp):
    """The demos' loop: frames at step 0, 3 and the final step 4."""
    sim = simulation()
    steps = []
    cli.run_with_output(sim, 4 * DT, lambda sim, record: steps.append(record.step),
                        shared_tmp / "demo", 3)
    MPI.COMM_WORLD.Barrier()
    times = [t for t, _ in pfem.read_series(shared_tmp / "demo")]
    assert times == pytest.approx([0.0, 3 * DT, 4 * DT]) and len(steps) == 4


def listing(folder):
    """(t, file) of folder/pfem.pvd as on disk, each VTU it lists read back by meshio
    directly: {file: particle count}."""
    frames = [(float(d.get("timestep")), d.get("file"))
              for d in ET.parse(folder / "pfem.pvd").getroot().iter("DataSet")]
    return frames, {name: len(meshio.read(folder / name).points) for _, name in frames}


def assert_once_increasing(frames):
    times, names = [t for t, _ in frames], [name for _, name in frames]
    assert len(set(names)) == len(names) and np.all(np.diff(times) > 0), frames


def series_with_checkpoint(folder, shared_tmp, checkpoint_step):
    """A run to step 6 writing every 2nd step (and t = 0) to `folder`, checkpointed
    after `checkpoint_step`: (the simulation, the checkpoint, the positions there)."""
    sim = simulation()
    out = pfem.Output(folder, every=2)
    out.write(sim)
    sim.run(checkpoint_step * DT, callback=out)
    checkpoint = sim.checkpoint(shared_tmp / "checkpoint")
    checkpoint_x = sim.particles.x.copy()
    sim.run(6 * DT, callback=out)
    MPI.COMM_WORLD.Barrier()
    return sim, checkpoint, checkpoint_x


def test_a_restarted_run_appends_to_the_series(shared_tmp):
    """Frames every 2nd step, a checkpoint after step 3, the run on to step 6. A new
    Simulation restarted from the checkpoint with Output(append=True): the collection
    stays as it was until the resumed run's first frame (step 3), which lists the frames
    at t <= 3 dt and itself; the first run's frames 4 and 6 are dropped and written anew.
    Each frame once, in increasing time, read back by read_series and by meshio."""
    folder = shared_tmp / "appended"
    first, checkpoint, checkpoint_x = series_with_checkpoint(folder, shared_tmp, 3)
    before = (folder / "pfem.pvd").read_bytes()
    assert [t for t, _ in listing(folder)[0]] == pytest.approx([0.0, 2 * DT, 4 * DT, 6 * DT])
    MPI.COMM_WORLD.Barrier()

    resumed = simulation()
    resumed.restart(checkpoint)
    assert resumed.step_index == 3
    appended = pfem.Output(folder, every=2, append=True)
    MPI.COMM_WORLD.Barrier()
    assert (folder / "pfem.pvd").read_bytes() == before     # nothing rewritten yet
    MPI.COMM_WORLD.Barrier()       # every rank has read before the next frame is written
    assert appended.write(resumed)
    MPI.COMM_WORLD.Barrier()
    frames, points = listing(folder)
    assert frames == [(0.0, "pfem_000000.vtu"), (pytest.approx(2 * DT), "pfem_000002.vtu"),
                      (pytest.approx(3 * DT), "pfem_000003.vtu")]
    MPI.COMM_WORLD.Barrier()       # every rank has read before the next frame is written
    resumed.run(6 * DT, callback=appended)
    appended.write(resumed)        # step 6 is written already: skipped
    appended.close()
    MPI.COMM_WORLD.Barrier()
    frames, points = listing(folder)
    assert [name for _, name in frames] == [f"pfem_{s:06d}.vtu" for s in (0, 2, 3, 4, 6)]
    assert [t for t, _ in frames] == pytest.approx([0.0, 2 * DT, 3 * DT, 4 * DT, 6 * DT])
    assert_once_increasing(frames)
    assert set(points.values()) == {len(resumed.particles.x)}
    series = pfem.read_series(folder)
    assert [t for t, _ in series] == [t for t, _ in frames]
    assert np.allclose(series[2][1].points[:, :2], checkpoint_x)
    assert np.allclose(series[-1][1].points[:, :2], resumed.particles.x)
    assert np.allclose(resumed.particles.x, first.particles.x, rtol=0.0, atol=1e-12)
    assert leftovers(folder) == []


def test_an_appended_series_keeps_a_listed_frame_of_the_current_step(shared_tmp):
    """Resumed at a step the collection lists (the checkpoint's step 4, the t = 0 frame
    of a run at t = 0): that frame's file is not rewritten (same inode and mtime), the
    later frames leave the collection at that first write."""
    folder = shared_tmp / "kept"
    _, checkpoint, _ = series_with_checkpoint(folder, shared_tmp, 4)

    def stamps():
        return {name: ((folder / name).stat().st_ino, (folder / name).stat().st_mtime_ns)
                for name in ("pfem_000000.vtu", "pfem_000004.vtu")}
    before = stamps()
    resumed = simulation()
    resumed.restart(checkpoint)
    appended = pfem.Output(folder, every=2, append=True)
    assert appended.write(resumed) is False                           # step 4: listed
    MPI.COMM_WORLD.Barrier()
    assert [name for _, name in listing(folder)[0]] == [f"pfem_{s:06d}.vtu" for s in (0, 2, 4)]
    assert stamps() == before
    MPI.COMM_WORLD.Barrier()
    resumed.run(6 * DT, callback=appended)
    MPI.COMM_WORLD.Barrier()
    frames, _ = listing(folder)
    assert [name for _, name in frames] == [f"pfem_{s:06d}.vtu" for s in (0, 2, 4, 6)]
    assert_once_increasing(frames)
    MPI.COMM_WORLD.Barrier()
    assert pfem.Output(folder, append=True).write(simulation()) is False   # t = 0: listed
    MPI.COMM_WORLD.Barrier()
    assert [name for _, name in listing(folder)[0]] == ["pfem_000000.vtu"]
    assert stamps()["pfem_000000.vtu"] == before["pfem_000000.vtu"]


def test_append_without_a_series_starts_one(shared_tmp):
    folder = shared_tmp / "new" / "series"
    sim = simulation()
    out = pfem.Output(folder, append=True)
    MPI.COMM_WORLD.Barrier()
    assert listing(folder)[0] == []                  # an empty collection, as append=False
    MPI.COMM_WORLD.Barrier()
    assert out.write(sim)
    sim.step()
    assert out.write(sim)
    MPI.COMM_WORLD.Barrier()
    assert [t for t, _ in pfem.read_series(folder)] == pytest.approx([0.0, DT])


def test_append_to_a_file_that_is_no_collection_raises_on_every_rank(shared_tmp):
    folder = shared_tmp / "broken"
    if MPI.COMM_WORLD.rank == 0:
        folder.mkdir()
        (folder / "pfem.pvd").write_text("<VTKFile><Collection>")      # cut short
    MPI.COMM_WORLD.Barrier()
    error = raised_everywhere(ValueError, lambda: pfem.Output(folder, append=True))
    assert "pfem.pvd is not a .pvd collection" in str(error)
    raised_everywhere(ValueError, lambda: pfem.Output(folder, append="yes"))


def test_run_with_output_restarted_continues_the_series(shared_tmp):
    """The demos' loop: a run to step 5 with checkpoints every 3 steps and frames every
    2nd, resumed from the step-3 checkpoint to step 7: frames 0, 2, 3 (the resumed
    start), 4, 6, 7, each once; the resumed run's callback sees its own 4 steps only."""
    folder = shared_tmp / "demo_restart"
    sim = pfem.Simulation(beam_over_floor_scene(), dt=DT, progress=False,
                          checkpoint_every=3, checkpoint_dir=folder)
    cli.run_with_output(sim, 5 * DT, lambda sim, record: None, folder, 2)
    resumed = pfem.Simulation(beam_over_floor_scene(), dt=DT, progress=False)
    steps = []
    cli.run_with_output(resumed, 7 * DT, lambda sim, record: steps.append(record.step),
                        folder, 2, restart=folder)
    MPI.COMM_WORLD.Barrier()
    assert steps == [4, 5, 6, 7]
    frames, points = listing(folder)
    assert [t for t, _ in frames] == pytest.approx([s * DT for s in (0, 2, 3, 4, 6, 7)])
    assert_once_increasing(frames)
    assert [t for t, _ in pfem.read_series(folder)] == [t for t, _ in frames]


def test_history_csv_and_plot(shared_tmp):
    sim = simulation()
    sim.step()
    sim.step()
    pfem.write_history_csv(shared_tmp / "csv" / "history.csv", sim.history)
    pfem.plot_von_mises(shared_tmp / "png" / "von_mises.png", sim)
    MPI.COMM_WORLD.Barrier()
    rows = (shared_tmp / "csv" / "history.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[0].startswith("step,t,dt,kinetic_energy")
    assert (shared_tmp / "png" / "von_mises.png").read_bytes()[:4] == b"\x89PNG"
    assert leftovers(shared_tmp) == []


# -- faults --------------------------------------------------------------------------
def below_a_file(shared_tmp, name):
    """A path whose parent is a regular file (mkdir fails: not a directory)."""
    if MPI.COMM_WORLD.rank == 0:
        (shared_tmp / "a_file").write_text("not a folder")
    MPI.COMM_WORLD.Barrier()
    return shared_tmp / "a_file" / name


def test_folder_below_a_regular_file_raises_on_every_rank(shared_tmp):
    folder = below_a_file(shared_tmp, "out")
    raised_everywhere(NotADirectoryError, lambda: pfem.Output(folder))
    sim = simulation()
    sim.step()
    raised_everywhere(NotADirectoryError, lambda: pfem.write_history_csv(folder / "h.csv",
                                                                         sim.history))
    raised_everywhere(NotADirectoryError, lambda: pfem.plot_von_mises(folder / "vm.png", sim))
    assert (shared_tmp / "a_file").read_text() == "not a folder"
    assert leftovers(shared_tmp) == []


def test_read_only_folder_raises_on_every_rank(shared_tmp):
    """chmod 555; where that does not stop the writes (root), the immutable attribute."""
    folder = shared_tmp / "read_only"

    def lock():
        folder.mkdir()
        return lock_folder(folder)
    how = pfem.on_rank0(MPI.COMM_WORLD, lock)
    try:
        if how == "neither":
            pytest.skip("neither chmod 555 nor chattr +i stops this user's writes")
        raised_everywhere(PermissionError, lambda: pfem.Output(folder))
        assert list(folder.iterdir()) == []
    finally:
        pfem.on_rank0(MPI.COMM_WORLD, lambda: unlock_folder(folder, how))


def disk_full(path, written=b"<?xml version"):
    """What a full disk does to a write: part of the file, then ENOSPC."""
    with open(path, "wb") as fh:
        fh.write(written)
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))


@pytest.mark.parametrize("failing", ["frame", "collection"])
def test_full_disk_raises_on_every_rank_and_keeps_the_earlier_frames(shared_tmp, monkeypatch,
                                                                      failing):
    """ENOSPC in the frame's VTU, or in the collection after the VTU: raised on every rank;
    the failed frame leaves no file, the t = 0 frame stays listed and readable, and the
    next write (space freed) goes on."""
    folder = shared_tmp / f"full_{failing}"
    sim = simulation()
    out = pfem.Output(folder)
    out.write(sim)
    sim.step()
    if failing == "frame":
        monkeypatch.setattr(meshio, "write", lambda path, *a, **k: disk_full(path))
    else:
        monkeypatch.setattr(ET.ElementTree, "write", lambda self, path, *a, **k: disk_full(path))
    error = raised_everywhere(OSError, lambda: out.write(sim))
    assert error.errno == errno.ENOSPC and "No space left on device" in str(error)
    assert leftovers(folder) == []
    assert sorted(p.name for p in folder.iterdir()) == ["pfem.pvd", "pfem_000000.vtu"]
    assert out.frames == [(0.0, "pfem_000000.vtu")]
    frames = pfem.read_series(folder)
    assert [t for t, _ in frames] == [0.0] and len(frames[0][1].points) == len(sim.particles.x)
    MPI.COMM_WORLD.Barrier()       # every rank has read before the next frame is written
    monkeypatch.undo()
    assert out.write(sim)
    assert [t for t, _ in pfem.read_series(folder)] == pytest.approx([0.0, DT])


def test_bad_arguments_raise_on_every_rank(shared_tmp):
    for every in (0, -1, 1.5, "2", True):
        raised_everywhere(ValueError, lambda: pfem.Output(shared_tmp / "bad", every=every))
    raised_everywhere(ValueError, lambda: pfem.Output(None))
    out = pfem.Output(shared_tmp / "closed")
    out.close()
    raised_everywhere(ValueError, lambda: out.write(simulation()))


@pytest.mark.mpi(min_size=2)
def test_simulation_on_another_communicator_is_refused(shared_tmp):
    sim = pfem.Simulation(beam_over_floor_scene(), dt=DT, progress=False, comm=MPI.COMM_SELF)
    out = pfem.Output(shared_tmp / "comm")
    raised_everywhere(ValueError, lambda: out.write(sim))
