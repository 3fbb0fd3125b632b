"""What a run says on the pfem_dolfinx logger: a line per accepted step, a notice before
the forms are JIT-compiled; the demos' --log-level sets that logger only, and their
progress bar stays off a redirected stderr."""
import logging
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.compiled_forms import compile_forms

DEMOS = Path(__file__).resolve().parents[1] / "demos"
STEP_LINE = re.compile(
    r"step (\d+): t=(\S+) s, dt=(\S+) s, (\d+) Newton iterations, (remeshed|mesh kept), "
    r"(\d+) contact elements, total energy (\S+) J/m")


def block_on_floor():
    """An elastic block resting on a rigid floor under gravity: contact from the first step."""
    floor = pfem.Body.rectangle("floor", (-0.2, -0.2), (0.9, 0.2), 0.1, pfem.Rigid())
    block = pfem.Body.rectangle("block", (0.0, 0.0), (0.5, 0.2), 0.1,
                                pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0))
    scene = pfem.Scene([floor, block], gravity=(0.0, -9.81))
    return pfem.Simulation(scene, dt=0.01, progress=False)


def test_one_info_line_per_step_from_its_record(caplog):
    sim = block_on_floor()
    interface_elements = []
    with caplog.at_level(logging.INFO, logger="pfem_dolfinx"):
        sim.run(0.03, callback=lambda sim, record: interface_elements.append(
            len(sim.contact_state()["gap"])))
    lines = [STEP_LINE.fullmatch(r.getMessage()) for r in caplog.records
             if r.name == "pfem_dolfinx" and r.levelno == logging.INFO]
    lines = [m for m in lines if m is not None]
    assert len(lines) == len(sim.history) == 3
    for m, record, elements in zip(lines, sim.history, interface_elements):
        step, t, dt, newton, remeshed, contact, energy = m.groups()
        assert int(step) == record.step and int(newton) == record.newton_iterations
        # printed to 6 (t, energy) and 3 (dt) significant digits
        assert float(t) == pytest.approx(record.t, rel=1e-6)
        assert float(dt) == pytest.approx(record.dt, rel=1e-3)
        assert float(energy) == pytest.approx(record.total_energy, rel=1e-5, abs=1e-12)
        assert (remeshed == "remeshed") == record.remeshed
        # the interface elements of the step, all ranks': the block rests on the floor
        assert int(contact) == elements > 0


def test_the_first_compilation_of_a_form_set_is_announced(caplog):
    msh = mesh.create_unit_square(MPI.COMM_WORLD, 1, 1)
    one = fem.Constant(msh, 1.0)
    forms = {"area": one * ufl.dx(msh)}
    form_set = ("a form set of test_logging", os.getpid())
    with caplog.at_level(logging.DEBUG, logger="pfem_dolfinx"):
        compile_forms(MPI.COMM_WORLD, forms, None, form_set)
        first = [(r.levelno, r.getMessage()) for r in caplog.records]
        caplog.clear()
        compiled = compile_forms(MPI.COMM_WORLD, forms, None, form_set)
        again = [(r.levelno, r.getMessage()) for r in caplog.records]
    assert [level for level, _ in first] == [logging.INFO, logging.INFO]
    assert first[0][1].startswith("JIT-compiling the forms") and "compiled in" in first[1][1]
    # the same forms again load from the cache: no INFO line
    assert [level for level, _ in again] == [logging.DEBUG, logging.DEBUG]
    assert np.isclose(MPI.COMM_WORLD.allreduce(fem.assemble_scalar(fem.create_form(
        compiled["area"], [], msh, {}, {}, {one: one}))), 1.0)


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="spawns its own demo run")
def test_demo_log_level_and_redirected_progress_bar(tmp_path):
    """--log-level DEBUG shows pfem_dolfinx's lines, not matplotlib's DEBUG lines (the
    demo draws a PNG); without --quiet, a stderr that is a pipe gets no progress bar
    (tqdm's carriage-return updates)."""
    cmd = [sys.executable, str(DEMOS / "cantilever.py"), "--quick", "--t-end", "0.05",
           "--output-every", "0", "--log-level", "DEBUG", "--out", str(tmp_path)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    err = done.stderr
    steps = [m.group(1) for m in STEP_LINE.finditer(err)]
    assert steps == ["1", "2", "3", "4", "5"], err[-2000:]
    assert "DEBUG matplotlib" not in err and "matplotlib" not in err, err[-2000:]
    assert "\r" not in err and "pfem:" not in err, err[-2000:]


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="spawns its own demo run")
def test_the_progress_bar_shows_on_a_terminal(tmp_path):
    """The same run with stderr on a pseudo-terminal: tqdm draws its bar there."""
    import fcntl
    import pty
    import struct
    import termios
    cmd = [sys.executable, str(DEMOS / "cantilever.py"), "--quick", "--t-end", "0.05",
           "--output-every", "0", "--out", str(tmp_path)]
    leader, follower = pty.openpty()
    # 24 rows of 80 columns: a new pseudo-terminal is 0 columns wide, where tqdm draws nothing
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
    run = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=follower)
    os.close(follower)
    err = b""
    while True:                 # read while it runs: a full terminal would block it
        try:
            chunk = os.read(leader, 4096)
        except OSError:         # EIO: the run has closed the terminal
            break
        if not chunk:
            break
        err += chunk
    os.close(leader)
    assert run.wait(timeout=300) == 0
    assert b"\r" in err and b"pfem:" in err, err[-500:]

