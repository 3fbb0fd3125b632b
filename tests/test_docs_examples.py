"""The documentation's scripts and tables are true to the code.

Every ```python block of README.md and docs/guide.md is run as it stands, in a folder
shared by the ranks (each rank runs the whole script, as under mpirun), and what it
prints or computes is checked against what the text beside it states. Each block has
its own check below: a block added without one fails `test_every_block_is_checked`.
The ```bash blocks' demo commands are run as they stand (1 rank: they are processes of
their own), `make demo`'s recipe on the 2 ranks of the 2-rank half; the others (`make
test`, which is this suite, and mpirun of a script) are compared with the Makefile and
the python blocks they run. The README's option tables and the signatures its API table
writes out are compared with the code's (inspect.signature), defaults included, and the
guide's table of the demos' options with the demos' parser; the README stays short.
"""
import contextlib
import dataclasses
import inspect
import io
import re
import shlex
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.newton import reason_name
from pfem_dolfinx.remesh.insertion import AUTO_REFINEMENT
from pfem_dolfinx.solver import DEFAULT_PETSC_OPTIONS

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = ("README.md", "docs/guide.md")
FENCE = re.compile(r"^```python\n(.*?)^```", re.S | re.M)
BASH = re.compile(r"^```bash\n(.*?)^```", re.S | re.M)


def python_blocks(document):
    return FENCE.findall((ROOT / document).read_text())


def bash_commands(document):
    """The command lines of the ```bash blocks of `document`, without their comments."""
    return [line.split("#")[0].strip() for block in BASH.findall((ROOT / document).read_text())
            for line in block.splitlines() if line.split("#")[0].strip()]


def run_block(document, index, folder, monkeypatch):
    """Execute block `index` of `document` as a script in `folder`: (its globals, what it
    printed)."""
    monkeypatch.chdir(folder)
    printed = io.StringIO()
    namespace = {"__name__": "__main__"}
    code = compile(python_blocks(document)[index], f"{document} python block {index}", "exec")
    with contextlib.redirect_stdout(printed):
        exec(code, namespace)
    return namespace, printed.getvalue()


def printed_on_rank0(printed, pattern):
    """The match of `pattern` in what rank 0 printed (the blocks print on rank 0 only);
    None on the other ranks, which must have printed nothing."""
    if MPI.COMM_WORLD.rank != 0:
        assert printed == ""
        return None
    match = re.search(pattern, printed, re.S)
    assert match, printed
    return match


# -- the checks, one per block ----------------------------------------------------------
def check_first_script(ns, printed, folder):
    # The README states about -0.639 m at 0.48 s (Kratos on the same grid: -0.634 m):
    # benchmarks/results/cantilever_peers.md has -0.6387 m at 0.48 s. 3e-3 m (0.5 %) is
    # far above round-off and the 1 / 2 rank difference (1e-12) and below the 0.7 % by
    # which the remeshed beam differs from a fixed mesh, so a change of the result shows.
    assert abs(ns["peak"] - (-0.639)) < 3e-3
    assert abs(ns["t_peak"] - 0.48) < 0.5 * 0.01 + 1e-9        # the step of 0.48 s
    assert ns["sim"].time == pytest.approx(0.6, abs=1e-12)
    assert (folder / "cantilever.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    match = printed_on_rank0(printed, r"tip deflection (-?\d+\.\d+) m at t = (\d+\.\d+) s")
    if match:
        assert float(match[1]) == pytest.approx(ns["peak"], abs=5e-5)


def check_upsetting(ns, printed, folder):
    # Frictionless plane-strain compression of a perfectly plastic block is uniform, at
    # the yield stress: the pressure is 2k and the platen force 2 k w on the current
    # half-width w, whatever the elastic strain. The block states agreement to 1e-5
    # (measured 1.2e-6); 1e-4 leaves room for Newton's and Uzawa's tolerances.
    force, width, k = ns["force"], ns["width"], ns["k"]
    assert force == pytest.approx(2 * k * width, rel=1e-4)
    # the platen travels 1 mm, the first 0.5 mm to reach the block: 5 % of its height.
    # Plastic flow keeps the volume, so the half-width is 10 mm / 0.95 less the elastic
    # volume change, the mean stress k over the bulk modulus K = E / (3 (1 - 2 nu)):
    # 8.25e-4 (measured 8.24e-4); 1e-4 as above
    bulk = 210e9 / (3 * (1 - 2 * 0.3))
    assert width == pytest.approx(0.01 / 0.95 * (1 - k / bulk), rel=1e-4)
    match = printed_on_rank0(printed, r"platen force (\S+) N/m, 2 k w = (\S+) N/m")
    if match:
        assert float(match[1]) == pytest.approx(force, rel=1e-3)


def check_limit_load(ns, printed, folder):
    # The pressure rises to 1.5 x 2k, 2k the limit load of plane-strain compression: the
    # run must end in StepFailed, naming a reason by its number and PETSc's name, and the
    # load it carried last stays at or below 2k (Newton's tolerance above it) and within
    # the smallest increments of it (min_dt = dt / 8: 1.5 x 0.031 = 0.047 of 2k each).
    message = ns.get("message")
    assert message is not None, "no StepFailed"
    code, name = re.search(r"SNES reason (-?\d+) ([A-Z_0-9]+)", message).groups()
    assert reason_name(int(code)) == name
    assert "limit load" in message
    assert 0.9 <= ns["carried"] <= 1.0 + 1e-6
    assert ns["sim"].time < 1.0
    match = printed_on_rank0(printed, r"carried (\d\.\d+) x 2k")
    if match:
        assert float(match[1]) == pytest.approx(ns["carried"], abs=1e-3)


def check_outputs(ns, printed, folder):
    sim, frames, rows = ns["sim"], ns["frames"], ns["rows"]
    # dt 0.02 s to 0.3 s: 15 steps; frames at t = 0 and after steps 5, 10 and 15
    assert len(sim.history) == 15 and len(rows) == 15
    assert [t for t, _ in frames] == pytest.approx([0.0, 0.1, 0.2, 0.3], abs=1e-12)
    assert [int(r["step"]) for r in rows] == list(range(1, 16))
    assert sum(int(r["newton_iterations"]) for r in rows) == sum(
        r.newton_iterations for r in sim.history)
    # the last frame is the final state (one body: the points are its particles, in order)
    u = sim.displacements("beam")
    assert np.allclose(ns["u"], u, rtol=0.0, atol=1e-12 * np.abs(u).max())
    assert u[:, 1].min() < -0.1                  # the beam has fallen, tip down by decimetres
    match = printed_on_rank0(printed, r"(\d+) frames.*\n(\d+) rows")
    if match:
        assert (int(match[1]), int(match[2])) == (4, 15)


CHECKS = {"README.md": [check_first_script],
          "docs/guide.md": [check_upsetting, check_limit_load, check_outputs]}
EXAMPLES = [(doc, i) for doc in DOCUMENTS for i in range(len(CHECKS[doc]))]


def test_every_block_is_checked():
    for document in DOCUMENTS:
        assert len(python_blocks(document)) == len(CHECKS[document]), document


@pytest.mark.parametrize("document, index", EXAMPLES, ids=[f"{d}-{i}" for d, i in EXAMPLES])
def test_block_runs_and_prints_what_it_states(document, index, shared_tmp, monkeypatch):
    namespace, printed = run_block(document, index, shared_tmp, monkeypatch)
    CHECKS[document][index](namespace, printed, shared_tmp)


# -- the README's tables against the code ------------------------------------------------
def table_rows(text, heading):
    """The body rows of the first table after `heading`, as lists of cell strings."""
    section = text[text.index(heading):]
    lines = [line for line in section.splitlines()[1:] if line.strip()]
    table = []
    for line in lines:
        if not line.startswith("|"):
            if table:
                break
            continue
        table.append([c.strip() for c in line.strip().strip("|").split("|")])
    return [row for row in table[2:]]          # without the header and its rule


def code_spans(cell):
    return re.findall(r"`([^`]*)`", cell)


def default_of(parameter, owner):
    """A parameter's default, a dataclass field's default_factory() included."""
    if dataclasses.is_dataclass(owner):
        field = {f.name: f for f in dataclasses.fields(owner)}.get(parameter.name)
        if field is not None and field.default_factory is not dataclasses.MISSING:
            return field.default_factory()
    return parameter.default


NAMES = {"pfem": pfem, "MPI": MPI, "RemeshShortcuts": pfem.RemeshShortcuts}


def signature(owner):
    """inspect.signature(owner), of Simulation the one taken at import: the conftest's
    close_simulations fixture wraps Simulation.__init__ in a (*args, **kwargs) recorder."""
    return SIMULATION_SIGNATURE if owner is pfem.Simulation else inspect.signature(owner)


SIMULATION_SIGNATURE = inspect.signature(pfem.Simulation)


@pytest.mark.parametrize("heading, owner, skip", [
    ("### `pfem.Simulation(scene, dt, ...)`", pfem.Simulation, {"scene"}),
    ("### `pfem.Contact(...)`", pfem.Contact, set()),
])
def test_option_tables_give_the_code_defaults(heading, owner, skip):
    rows = table_rows((ROOT / "README.md").read_text(), heading)
    parameters = signature(owner).parameters
    listed = {}
    for row in rows:
        names, defaults = code_spans(row[0]), code_spans(row[1])
        if row[1] == "(required)":
            defaults = [None] * len(names)
        assert len(names) == len(defaults), row
        listed.update(zip(names, defaults))
        for name, default in zip(names, defaults):
            parameter = parameters[name]
            if row[1] == "(required)":
                assert parameter.default is inspect.Parameter.empty, name
            else:
                assert eval(default, NAMES) == default_of(parameter, owner), name
    assert set(listed) == set(parameters) - skip
    text = {code_spans(row[0])[0]: row[2] for row in rows}
    if owner is pfem.Simulation:
        auto = AUTO_REFINEMENT
        assert f"max_edge={auto.max_edge}, min_distance={auto.min_distance}" in text["refine"]
        assert f'snes_max_it={DEFAULT_PETSC_OPTIONS["snes_max_it"]}' in text["petsc_options"]
        assert f'"{DEFAULT_PETSC_OPTIONS["snes_linesearch_type"]}"' in text["petsc_options"]


def test_api_table_signatures_are_the_code_s():
    """Every `pfem.Name(...)` the API table writes out names the call's parameters in
    their order (a trailing part may be left out) with the code's defaults."""
    text = (ROOT / "README.md").read_text()
    rows = table_rows(text, "## The public API")
    calls = [span for row in rows for span in code_spans(row[0])
             if re.fullmatch(r"pfem\.[\w.]+\(.*\)", span) and "..." not in span]
    assert len(calls) >= 10
    for call in calls:
        path, arguments = re.fullmatch(r"pfem\.([\w.]+)\((.*)\)", call).groups()
        owner = pfem
        for part in path.split("."):
            owner = getattr(owner, part)
        parameters = list(signature(owner).parameters.values())
        listed = [a.strip() for a in re.split(r",\s*(?![^()]*\))", arguments) if a.strip()]
        assert len(listed) <= len(parameters), call
        for given, parameter in zip(listed, parameters):
            name, _, default = given.partition("=")
            assert name == parameter.name, call
            if default:
                assert eval(default, NAMES) == default_of(parameter, owner), call
            else:
                assert parameter.default is inspect.Parameter.empty, call


def test_the_guide_s_reasons_are_the_ones_step_failed_names():
    """The guide's table of SNES reasons: each code with the name StepFailed's message
    gives it (newton.reason_text, PETSc's names and ours), every reason that has a
    meaning in the message listed, and the meaning in the message of each."""
    from pfem_dolfinx.newton import REASON_ADVICE, reason_text

    rows = table_rows((ROOT / "docs/guide.md").read_text(), "The reasons it names:")
    named = {}
    for row in rows:
        if row[0] == "a positive reason":
            assert "inverts a cell" in row[1] and "inverts a cell" in reason_text(2)
            continue
        code, name = code_spans(row[0])[0].split()
        assert reason_name(int(code)) == name, row
        assert reason_text(int(code)).startswith(f"{code} {name}: {REASON_ADVICE[name]}")
        named[name] = row[1]
    assert set(named) == set(REASON_ADVICE)


# -- the shell commands ------------------------------------------------------------------
def makefile_recipe(target):
    """The prerequisites and recipe lines of a Makefile target, as one string."""
    text = (ROOT / "Makefile").read_text()
    match = re.search(rf"^{target}:(.*?)(?=^\S)", text + "\nend:", re.S | re.M)
    assert match, f"no target {target!r} in the Makefile"
    return " ".join(match[1].split())


# The commands that are not run here, with how what the text says of them is checked.
NOT_RUN = {
    # README: the suite on 1 rank and on 2 ranks (mpiexec -n 2); .ci/run runs it
    "make test": lambda: (makefile_recipe("test").split() == ["test-serial", "test-mpi"]
                          and "-n 2" in makefile_recipe("test-mpi")
                          and "pytest" in makefile_recipe("test-serial")),
    # guide: a python block of the guide on 2 ranks, which this suite does with --with-mpi
    "mpirun -n 2 python script.py": lambda: len(python_blocks("docs/guide.md")) > 0,
}
DEMO_COMMAND = re.compile(r"python demos/\w+\.py( .*)?")
RUN_BY_TEST = {"make demo": "test_make_demo_upsets_the_billet_to_half_its_height"}


def test_every_shell_command_is_run_or_checked():
    for document in DOCUMENTS:
        for command in bash_commands(document):
            if DEMO_COMMAND.fullmatch(command):
                continue                  # run by test_demo_commands_do_what_the_guide_says
            if command in RUN_BY_TEST:
                assert RUN_BY_TEST[command] in globals()
                continue
            assert command in NOT_RUN, f"{document}: {command!r} is neither run nor checked"
            assert NOT_RUN[command](), f"{document}: {command!r} does not do what it says"


def make_demo_command():
    """The `make demo` recipe as (ranks, argv of the python script)."""
    recipe = makefile_recipe("demo")
    match = re.fullmatch(r"venv \$\(MPIEXEC\) -n (\d+) \$\(PY\) (.*)", recipe)
    assert match, recipe
    return int(match[1]), shlex.split(match[2])


@pytest.mark.skipif(MPI.COMM_WORLD.size != make_demo_command()[0],
                    reason="make demo runs on the ranks its recipe names (the 2-rank half)")
def test_make_demo_upsets_the_billet_to_half_its_height(shared_tmp, monkeypatch):
    """`make demo` after its set-up: the recipe's script and arguments, run as they
    stand on this session's ranks (as mpiexec -n 2 would), in a scratch folder. The
    README says: the forging demo on 2 ranks, results in results/forging/."""
    from test_demos import load_demo

    ranks, argv = make_demo_command()
    assert argv[0] == "demos/forging.py" and MPI.COMM_WORLD.size == ranks
    monkeypatch.chdir(shared_tmp)
    summary = load_demo("forging").main(argv[1:] + ["--quiet"])
    h = summary["history"]
    assert summary["ranks"] == 2 and abs(summary["reduction"] - 0.5) < 1e-9
    # quasi-static: the bottom platen carries what the top one pushes (Newton's residual
    # ~1e-8 of the force); plastic flow keeps the area, which changes only by the
    # elastic compression (-0.27 %)
    assert summary["force_balance"] < 1e-6
    assert abs(summary["area_change_percent"]) < 0.5
    assert summary["penetration_percent"] < 1.0
    # friction and hardening: the force grows with the reduction and stays above the
    # slab method's (which assumes uniform strain and no barrelling), by 4-15 % measured
    # at 10-50 %; 25 % bounds it well above that spread
    ratios = [f / slab for f, slab in summary["force_at"].values()]
    assert len(ratios) == 5 and all(1.0 < r < 1.25 for r in ratios), ratios
    forces = [f for f, _ in summary["force_at"].values()]
    assert all(np.diff(forces) > 0), forces
    # step to step it may dip by what one particle folding onto (or off) the platen
    # changes, its share h / w_c of the contact face (measured: -1.5 % once, near 50 %)
    spacing = float(argv[argv.index("--spacing") + 1]) if "--spacing" in argv else 0.05
    share = spacing / h["face_width"][:-1]
    assert (np.diff(h["force"]) > -share * h["force"][:-1]).all()
    MPI.COMM_WORLD.Barrier()
    out = shared_tmp / "results" / "forging"
    for name in ("pfem.pvd", "eps_p.png", "force.png", "forging.gif", "history.csv",
                 "forging.csv"):
        assert (out / name).stat().st_size > 0, name


def run_command(command, folder):
    """A documented `python demos/....py ...` line, run in `folder` with this interpreter."""
    argv = shlex.split(command)
    argv = [sys.executable, str(ROOT / argv[1]), *argv[2:]]
    return subprocess.run(argv, cwd=folder, capture_output=True, text=True, timeout=600)


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="spawns its own demo runs")
def test_demo_commands_do_what_the_guide_says(tmp_path):
    """The guide's run, continuation and repeat: exit codes 0, 0 and 2; the continuation
    reports its own 20 steps; the series lists every 5th step from 0 to 0.8 s once, in
    order, each frame readable by meshio; the repeat has nothing left to run."""
    import meshio

    commands = [c for c in bash_commands("docs/guide.md") if DEMO_COMMAND.fullmatch(c)]
    assert len(commands) == 3
    first, resumed, again = (run_command(c, tmp_path) for c in commands)
    assert first.returncode == 0, first.stderr[-2000:]
    assert "; 60 steps in" in first.stdout, first.stdout
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert "; 20 steps in" in resumed.stdout, resumed.stdout
    assert again.returncode == 2 and "nothing left to run" in again.stderr, again.stderr
    assert "Traceback" not in again.stderr
    folder = tmp_path / "results" / "cantilever"
    frames = [(float(d.get("timestep")), d.get("file"))
              for d in ET.parse(folder / "pfem.pvd").getroot().iter("DataSet")]
    np.testing.assert_allclose([t for t, _ in frames], np.arange(17) * 0.05, atol=1e-12)
    assert [name for _, name in frames] == [f"pfem_{5 * i:06d}.vtu" for i in range(17)]
    counts = {len(meshio.read(folder / name).points) for _, name in frames}
    assert counts == {len(pfem.read_series(folder)[-1][1].points)}
    # sim.history comes back with the checkpoint: history.csv has both runs' steps
    rows = (folder / "history.csv").read_text().splitlines()[1:]
    assert [int(row.split(",")[0]) for row in rows] == list(range(1, 81))


def test_the_demo_options_table_is_the_parser_s():
    """The guide's table of the demos' options: every option of cli.demo_parser, none
    more, with its metavar and its default (granular collapse's own --output-every)."""
    from pfem_dolfinx.cli import demo_parser

    rows = table_rows((ROOT / "docs/guide.md").read_text(), "## Running the demos")
    parser = demo_parser("a demo", out="results/<demo>")
    actions = {a.option_strings[0]: a for a in parser._actions if a.option_strings[0] != "-h"}
    listed = {}
    for row in rows:
        option, *metavar = code_spans(row[0])[0].split()
        listed[option] = row
        action = actions[option]
        assert metavar == ([] if action.metavar is None else [action.metavar]), row
        defaults = code_spans(row[1])
        if action.default is None or action.default is False:
            assert row[1] in ("none", "off"), row
        else:
            assert defaults[0] == str(action.default), row
    assert set(listed) == set(actions)
    granular = (ROOT / "demos" / "granular_collapse.py").read_text()
    assert "output_every=10" in granular and "`10`" in listed["--output-every"][1]


def test_the_readme_is_short_with_the_two_commands_first():
    """Under 12 kB, `make demo` and `make test` on its first screen (24 lines)."""
    text = (ROOT / "README.md").read_text()
    assert len(text.encode()) < 12000
    first_screen = text.splitlines()[:24]
    for command in ("make demo", "make test"):
        assert any(line.startswith(command) for line in first_screen), command
