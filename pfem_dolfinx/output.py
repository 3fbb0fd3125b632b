"""What a run leaves for the user: a time series for ParaView, pyvista and meshio, PNG
pictures, CSV histories.

`Output(folder, every=N)` writes `folder/pfem.pvd`, a collection of one VTU file per frame
(`pfem_<step>.vtu`): the particles as points, the current alpha-shape triangles (and
particles in no triangle as vertex cells), the particle fields as point data and the body
index as point and cell data, all in one series. A writer object, not `sim.write`: it owns
the folder and the frames written so far, and is its own `sim.run` callback.

Format: binary VTU (zlib-compressed, base64 in the XML, VTK's own "binary" encoding) plus a
.pvd collection. The mesh changes at every remesh and a VTU file holds any mesh, so the
series needs no fixed topology (XDMF and VTX series assume one); ParaView and pyvista open
the .pvd as a time series and meshio reads every VTU (`read_series` below reads the
collection). The VTU files are written by meshio (a maintained reader/writer, no
hand-written binary XML); the .pvd, a list of file names and times, by the standard
library. VTKHDF would make one file, but meshio does not read it.

Frames are written by rank 0 from the particle state that every rank holds and rank 0's
current alpha shape (`sim.particles`, `sim.current_cells()`): no ghost cells, the same file
on any rank count, and before the first step the initial cloud and its alpha shape (the
t = 0 frame). Every file is written under a temporary name and renamed when complete, the
collection rewritten after each frame: a failed write (a folder that cannot be made, a full
disk) removes its temporary file, leaves the earlier frames and a readable collection, and
raises its error on every rank (parallel.on_rank0). A run resumed from a checkpoint
continues an existing series (`Output(folder, append=True)`): the collection on disk is
left as it is until the first frame of the resumed run replaces it, in one rename, by its
frames up to the resumed time and the new frame, so no moment lists an empty series.
"""
import contextlib
import csv
import os
import xml.etree.ElementTree as ET
from dataclasses import asdict
from pathlib import Path

import meshio
import numpy as np
from mpi4py import MPI

from .forms import mandel
from .parallel import on_rank0

__all__ = ["Output", "read_series", "write_history_csv", "plot_von_mises"]

SERIES = "pfem.pvd"
POINT_FIELDS = ("displacement", "velocity", "stress", "von_mises", "pressure", "eps_p", "body")


def particle_fields(stress: np.ndarray) -> dict:
    """Derived scalar fields per particle: von Mises (Pa) and pressure -tr(sigma)/3 (Pa,
    positive in compression)."""
    return {"von_mises": mandel.von_mises(stress), "pressure": -mandel.pressure(stress)}


def stress_tensor(stress: np.ndarray) -> np.ndarray:
    """(N, 9) row-major 3 x 3 Cauchy stress (Pa) from Mandel [xx, yy, zz, sqrt2 xy]; zz is
    the plane-strain out-of-plane stress (9 components: a tensor to ParaView)."""
    xy = stress[:, 3] / np.sqrt(2.0)
    zero = np.zeros(len(stress))
    return np.column_stack([stress[:, 0], xy, zero, xy, stress[:, 1], zero,
                            zero, zero, stress[:, 2]])


def particle_mesh(particles, cells: np.ndarray) -> meshio.Mesh:
    """The frame of a ParticleState: points at the current positions (m, z = 0), the
    triangles `cells` (M, 3) over global particle ids, a vertex cell for each particle in
    no triangle (a free particle stays visible), point data POINT_FIELDS (displacement
    (m) and velocity (m/s) as 3-vectors, stress (Pa) a 3 x 3 tensor, von Mises and
    pressure (Pa), eps_p (-), body: index in scene.bodies) and cell data body."""
    n = len(particles.x)
    cells = np.asarray(cells, np.int64).reshape(-1, 3)
    body = particles.body.astype(np.int32)
    free = np.setdiff1d(np.arange(n), cells.ravel())
    blocks = [(kind, ids) for kind, ids in (("triangle", cells), ("vertex", free[:, None]))
              if len(ids)]

    def planar(values):
        return np.column_stack([values, np.zeros(n)])

    point_data = {"displacement": planar(particles.x - particles.x0),
                  "velocity": planar(particles.v), "stress": stress_tensor(particles.stress),
                  **particle_fields(particles.stress), "eps_p": np.asarray(particles.eps_p),
                  "body": body}
    return meshio.Mesh(planar(particles.x), blocks, point_data=point_data,
                       cell_data={"body": [body[ids[:, 0]] for _, ids in blocks]})


def _replace_atomically(path: Path, write):
    """write(tmp) into a temporary file beside `path`, then rename it to `path`: a reader
    never sees a partial file and a failed write leaves the old one; the temporary file
    is removed on failure (the write's own error is raised, not a clean-up's)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise


def write_collection(path: Path, frames):
    """The .pvd collection `path` of `frames`, (t (s), VTU file name relative to it)."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    collection = ET.SubElement(root, "Collection")
    for t, name in frames:
        ET.SubElement(collection, "DataSet", timestep=repr(float(t)), group="", part="0",
                      file=name)
    ET.indent(root)
    _replace_atomically(path, lambda tmp: ET.ElementTree(root).write(
        tmp, encoding="utf-8", xml_declaration=True))


def read_collection(path: Path) -> list[tuple[float, str]]:
    """The frames a .pvd collection `path` lists, in its order: (t (s), VTU file name
    relative to it). A file that is not a collection raises ValueError naming it."""
    try:
        datasets = list(ET.parse(path).getroot().iter("DataSet"))
        return [(float(d.get("timestep")), str(d.get("file"))) for d in datasets
                if d.get("file") is not None]
    except (ET.ParseError, TypeError, ValueError) as error:
        raise ValueError(f"{path} is not a .pvd collection of time steps ({error})") from None


def read_series(path) -> list[tuple[float, meshio.Mesh]]:
    """The frames of a .pvd collection (or of the folder holding pfem.pvd), in the
    order written: (t (s), meshio.Mesh)."""
    path = Path(path)
    path = path / SERIES if path.is_dir() else path
    return [(t, meshio.read(path.parent / name)) for t, name in read_collection(path)]


class Output:
    """Time series of a Simulation in `folder`/pfem.pvd (module docstring: the format).

    `write(sim)` adds a frame of the current state (any time, before the first step
    included: the t = 0 frame; a second write at the same step is skipped); the object
    is a `sim.run` callback that writes after every `every`-th step (step index a
    multiple of `every`). The folder is made (parents too). append=False: a previous
    pfem.pvd in it is replaced by an empty series (an earlier run's VTU files that this
    one does not overwrite stay, unlisted). append=True (a run resumed from a
    checkpoint): an existing pfem.pvd is continued. Its frames at times up to the
    simulation's time at the first `write` are kept, later ones (of a run that went on
    beyond the checkpoint) are dropped from the collection, and the new frames follow;
    a frame it lists for the current step and time (the t = 0 frame of a run at t = 0,
    the checkpoint's step) is not rewritten. The collection on disk is unchanged until
    that first write replaces it whole. Without a pfem.pvd, append=True starts a series
    as append=False does. Collective over `comm` (the simulation's communicator): rank 0
    writes, and its errors are raised on every rank.

        out = pfem.Output("results/beam", every=5)
        out.write(sim)                      # t = 0
        sim.run(2.0, callback=out)          # steps 5, 10, ...
        out.write(sim)                      # the final state, if not written
        out.close()

        sim.restart("results/beam")         # later, a new process: on from a checkpoint
        out = pfem.Output("results/beam", every=5, append=True)
    """

    def __init__(self, folder, every: int = 1, append: bool = False, comm=MPI.COMM_WORLD):
        if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
            raise ValueError(f"every must be an integer >= 1 (steps between frames), "
                             f"got {every!r}")
        if not isinstance(folder, (str, os.PathLike)):
            raise ValueError(f"folder must be a path (str or pathlib.Path), got {folder!r}")
        if not isinstance(append, (bool, np.bool_)):
            raise ValueError(f"append must be True or False, got {append!r}")
        self.folder, self.every, self.comm = Path(folder), int(every), comm
        self.frames: list[tuple[float, str]] = []  # (t (s), file name), as in the collection
        self._last = None                           # (step, t) of the last frame
        self._closed = False
        self._continued = None   # append: the collection's frames, until the first write

        def start():
            self.folder.mkdir(parents=True, exist_ok=True)
            if append and self.path.exists():
                return read_collection(self.path)
            write_collection(self.path, [])
            return None
        self._continued = on_rank0(comm, start)

    @property
    def path(self) -> Path:
        """The collection file, folder/pfem.pvd."""
        return self.folder / SERIES

    def __call__(self, sim, record=None) -> bool:
        """`sim.run` callback: a frame when the step index is a multiple of `every` (step
        0 included). Returns whether a frame was written."""
        return sim.step_index % self.every == 0 and self.write(sim)

    def write(self, sim) -> bool:
        """Add a frame of `sim` at sim.time (collective). Returns False (on every rank)
        when this step's frame was the last one written, True otherwise."""
        if self._closed:
            raise ValueError(f"Output({str(self.folder)!r}) is closed")
        if MPI.Comm.Compare(sim.comm, self.comm) not in (MPI.IDENT, MPI.CONGRUENT):
            raise ValueError("Output and Simulation must run on the same communicator "
                             "(Output(..., comm=sim.comm))")
        key = (sim.step_index, sim.time)
        if key == self._last:
            return False
        name = f"pfem_{sim.step_index:06d}.vtu"
        if self._continued is not None:
            if self._continue(sim, name):
                return False
        listed = any(f[1] == name for f in self.frames)   # this step again (a restart)
        frames = [f for f in self.frames if f[1] != name] + [(sim.time, name)]

        def frame():
            mesh = particle_mesh(sim.particles, sim.current_cells())
            vtu = self.folder / name
            _replace_atomically(vtu, lambda tmp: meshio.write(tmp, mesh, file_format="vtu",
                                                              binary=True, compression="zlib"))
            try:
                write_collection(self.path, frames)
            except BaseException:   # a frame the collection does not list is not left behind
                if not listed:
                    with contextlib.suppress(OSError):
                        vtu.unlink()
                raise
        on_rank0(self.comm, frame)
        self.frames, self._last = frames, key
        return True

    def _continue(self, sim, name) -> bool:
        """The first write of an appended series: keep the frames the collection lists at
        times up to sim.time. When the last of them is this step's frame (name and time),
        it is not rewritten: the collection is rewritten without the later frames, if it
        had any, and True returned."""
        earlier, self._continued = self._continued, None
        until = sim.time * (1.0 + 1e-12)
        kept = [(t, file) for t, file in earlier if t <= until]
        self.frames = kept
        if kept and kept[-1][1] == name and abs(kept[-1][0] - sim.time) <= 1e-12 * sim.time:
            if len(kept) < len(earlier):
                on_rank0(self.comm, lambda: write_collection(self.path, kept))
            self._last = (sim.step_index, sim.time)
            return True
        return False

    def close(self):
        """No more frames (every frame and the collection are complete on disk already)."""
        self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


HISTORY_FIELDS = ("step", "t", "dt", "kinetic_energy", "strain_energy", "contact_energy",
                  "external_work", "total_energy", "newton_iterations", "remeshed", "retries")


def write_history_csv(path, history, comm=MPI.COMM_WORLD):
    """CSV file `path` of a run's StepRecords (sim.history), one row per step: step, t and
    dt (s), the energies (J/m), Newton iterations, remeshed, retries, momentum (N s/m) and
    the stage wall times time_<stage> (s); a header alone for an empty history.
    Collective: rank 0 writes (parent folders too), its errors are raised on every rank."""
    history = list(history)
    stages = sorted({k for r in history for k in r.times})

    def rows(fh):
        writer = csv.writer(fh)
        writer.writerow([*HISTORY_FIELDS, "momentum_x", "momentum_y",
                         *(f"time_{s}" for s in stages)])
        for r in history:
            row = {**asdict(r), "total_energy": r.total_energy}
            momentum = list(r.momentum) if r.momentum is not None else [0.0, 0.0]
            writer.writerow([row[f] for f in HISTORY_FIELDS] + momentum
                            + [r.times.get(s, 0.0) for s in stages])

    def write():
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        _replace_atomically(Path(path), lambda tmp: _with_open(tmp, rows))
    on_rank0(comm, write)


def _with_open(path, write):
    with open(path, "w", newline="") as fh:
        write(fh)


def pyplot():
    """matplotlib.pyplot on the file-only Agg backend (imported when a plot is drawn:
    runs without pictures never load matplotlib; Agg needs no display, on any rank)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_von_mises(path, sim, title=""):
    """PNG file `path` of the bodies as they are (the current alpha-shape cells) coloured
    by the von Mises stress (kPa); title defaults to the time. Collective over sim.comm:
    rank 0 draws (parent folders too), its errors are raised on every rank."""
    on_rank0(sim.comm, lambda: _draw_von_mises(Path(path), sim, title))


def _draw_von_mises(path, sim, title):
    from matplotlib.tri import Triangulation

    plt = pyplot()
    x = sim.particles.x
    vm = particle_fields(sim.particles.stress)["von_mises"]
    fig, ax = plt.subplots(figsize=(8, 3.2), constrained_layout=True)
    try:
        tri = Triangulation(x[:, 0], x[:, 1], sim.current_cells())
        shade = ax.tripcolor(tri, vm / 1e3, shading="gouraud", cmap="viridis")
        ax.triplot(tri, lw=0.15, color="k", alpha=0.4)
        fig.colorbar(shade, ax=ax, label="von Mises stress (kPa)")
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(title or f"t = {sim.time:.3f} s")
        path.parent.mkdir(parents=True, exist_ok=True)
        _replace_atomically(path, lambda tmp: fig.savefig(tmp, dpi=150, format="png"))
    finally:
        plt.close(fig)
