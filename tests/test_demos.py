"""Every demo is also a test: its --quick mode runs here, on 1 and on 2 ranks."""
import importlib.util
from pathlib import Path

import numpy as np
from mpi4py import MPI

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
