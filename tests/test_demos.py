"""Every demo is also a test: its --quick mode runs here, on 1 and on 2 ranks."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem

DEMOS = Path(__file__).resolve().parents[1] / "demos"


def load_demo(name):
    spec = importlib.util.spec_from_file_location(f"demo_{name}", DEMOS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_cantilever_demo_quick(shared_tmp):
    out = shared_tmp / "cantilever"
    tip = load_demo("cantilever").main(["--quick", "--quiet", "--out", str(out),
                                        "--output-every", "10"])
    # the tip swings down to its first peak near -0.634 m at t = 0.48 s (Kratos)
    i = int(np.argmin(tip[:, 2]))
    assert abs(tip[i, 2] + 0.634) < 0.03 * 0.634 and abs(tip[i, 0] - 0.48) < 0.021
    MPI.COMM_WORLD.Barrier()
    for name in ("pfem.pvd", "von_mises.png", "history.csv", "tip.csv"):
        assert (out / name).stat().st_size > 0
    rows = (out / "history.csv").read_text().splitlines()
    assert len(rows) == 61 and rows[0].startswith("step,t,dt,kinetic_energy,strain_energy")


def test_explicit_options_win_over_quick(shared_tmp):
    tip = load_demo("cantilever").main(["--quick", "--quiet", "--t-end", "0.2", "--out",
                                        str(shared_tmp), "--output-every", "0"])
    assert len(tip) == 20 and abs(tip[-1, 0] - 0.2) < 1e-12


def test_a_restart_continues_the_series_and_reports_its_own_steps(shared_tmp, capsys):
    """Checkpointed at t = 0.05 s (step 5); restarted to the same end time: exit code 2,
    nothing left to run; restarted to 0.1 s: 5 steps of its own, their frames appended
    to pfem.pvd after the first run's."""
    demo, out = load_demo("cantilever"), shared_tmp / "restarted"
    on_rank_0 = MPI.COMM_WORLD.rank == 0
    common = ["--quick", "--quiet", "--out", str(out), "--output-every", "2"]
    demo.main(common + ["--t-end", "0.05", "--checkpoint-every", "5"])
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        demo.main(common + ["--t-end", "0.05", "--restart", str(out)])
    assert stop.value.code == 2
    assert ("nothing left to run" in capsys.readouterr().err) == on_rank_0
    tip = demo.main(common + ["--t-end", "0.1", "--restart", str(out)])
    assert len(tip) == 5 and abs(tip[0, 0] - 0.06) < 1e-12
    assert ("; 5 steps in" in capsys.readouterr().out) == on_rank_0
    MPI.COMM_WORLD.Barrier()
    times = [t for t, _ in pfem.read_series(out)]
    np.testing.assert_allclose(times, [0.0, 0.02, 0.04, 0.05, 0.06, 0.08, 0.1], atol=1e-12)


# -- the demos' measures (pfem_dolfinx.postprocess) on cases with known answers ---------
def test_area_fraction_inside_clips_triangles_to_the_rectangle():
    from pfem_dolfinx.postprocess import area_fraction_inside
    # the unit square in two triangles, against [0, 2] x [0, 0.5] (area 1): half of it
    # inside; one triangle straddles the edge y = 0.5 and is clipped
    x = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    cells = np.array([[0, 1, 2], [0, 2, 3]])
    assert abs(area_fraction_inside(x, cells, (0.0, 0.0), (2.0, 0.5)) - 0.5) < 1e-15
    assert area_fraction_inside(x, cells, (0.0, 0.0), (1.0, 1.0)) == 1.0
    assert area_fraction_inside(x + 5.0, cells, (0.0, 0.0), (1.0, 1.0)) == 0.0


def test_merchant_and_slab_references():
    from pfem_dolfinx.postprocess import merchant_forces, slab_force
    # rake 0, mu 0: shear angle 45 deg, F_c = k d / (sin 45 cos 45) = 2 k d, no thrust
    cutting, thrust, phi = merchant_forces(0.1, 0.0, 0.0, 300.0)
    assert abs(phi - 45.0) < 1e-12 and abs(thrust) < 1e-12
    assert abs(cutting - 2.0 * 300.0 / np.sqrt(3.0) * 0.1) < 1e-12
    # mu 0 at no reduction: the plane-strain yield load 2 k w; friction adds mu w / (2 h)
    w, h0, sy = 1.0, 1.5, 250.0
    assert abs(slab_force(0.0, w, 0.0, h0, sy, 400.0) - 2.0 * sy / np.sqrt(3.0) * w) < 1e-12
    assert abs(slab_force(0.0, w, 0.2, h0, sy, 0.0)
               / slab_force(0.0, w, 0.0, h0, sy, 0.0) - (1.0 + 0.2 * w / (2.0 * h0))) < 1e-14


def test_first_trough_runout_law_and_face_width():
    from pfem_dolfinx.postprocess import contact_face_width, first_trough, lube_runout
    t = np.linspace(0.0, 2.0, 201)
    assert t[first_trough(-np.sin(np.pi * t))] == 0.5     # the first minimum, not the last
    assert np.allclose(lube_runout([1.0, 8.0]), [1.2, 1.9 * 4.0])
    x = np.array([[-0.5, 1.0], [0.5, 0.995], [0.0, 0.5]])
    assert contact_face_width(x, 1.0, 0.1) == 1.0 and contact_face_width(x, 2.0, 0.1) == 0.0
