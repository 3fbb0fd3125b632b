"""Forms are compiled once per run: the time loop, remeshing every step, never calls the
form compiler (FFCx JIT), whatever the mesh."""
import dolfinx.jit
import dolfinx.fem.forms

import pfem_dolfinx as pfem

from conftest import cantilever_body


def test_time_loop_never_compiles(monkeypatch):
    calls = []
    original = dolfinx.jit.ffcx_jit

    def counting_jit(*args, **kwargs):
        calls.append(args[1] if len(args) > 1 else kwargs.get("ufl_object"))
        return original(*args, **kwargs)

    monkeypatch.setattr(dolfinx.jit, "ffcx_jit", counting_jit)
    sim = pfem.Simulation(pfem.Scene([cantilever_body()], gravity=(0.0, -9.81)), dt=0.01,
                          progress=False, remesh="always")
    compiled_at_setup = len(calls)
    assert compiled_at_setup >= 6            # residual, Jacobian, projections, energies
    for _ in range(5):
        record = sim.step()
        assert record.remeshed
    assert len(calls) == compiled_at_setup, f"{len(calls) - compiled_at_setup} JIT call(s) in the loop"
