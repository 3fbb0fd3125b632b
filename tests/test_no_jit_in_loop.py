"""Forms are compiled once per run: the time loop, remeshing every step, never calls the
form compiler (FFCx JIT), whatever the mesh."""
import dolfinx.jit
import dolfinx.fem.forms
import numpy as np
import pytest

import pfem_dolfinx as pfem

from conftest import cantilever_body


@pytest.fixture
def jit_calls(monkeypatch):
    """The UFL objects dolfinx.jit.ffcx_jit is asked to compile (cache hits included)."""
    calls = []
    original = dolfinx.jit.ffcx_jit

    def counting_jit(*args, **kwargs):
        calls.append(args[1] if len(args) > 1 else kwargs.get("ufl_object"))
        return original(*args, **kwargs)

    monkeypatch.setattr(dolfinx.jit, "ffcx_jit", counting_jit)
    return calls


def test_time_loop_never_compiles(jit_calls):
    calls = jit_calls
    sim = pfem.Simulation(pfem.Scene([cantilever_body()], gravity=(0.0, -9.81)), dt=0.01,
                          progress=False, remesh="always")
    compiled_at_setup = len(calls)
    assert compiled_at_setup >= 6            # residual, Jacobian, projections, energies
    for _ in range(5):
        record = sim.step()
        assert record.remeshed
    assert len(calls) == compiled_at_setup, f"{len(calls) - compiled_at_setup} JIT call(s) in the loop"


def test_axisymmetric_time_loop_never_compiles(jit_calls):
    """The same for an axisymmetric scene with contact, a J2 billet upset between rigid
    platens (its forms carry the radius, its mass rule runs under a subdomain of its own)."""
    calls = jit_calls
    h = 0.25
    billet = pfem.Body.rectangle("billet", (0.0, 0.0), (1.0, 1.5), h,
                                 pfem.J2Plastic(E=200e3, nu=0.3, rho=7.85e-9, yield_stress=200.0))
    bottom = pfem.Body.rectangle("bottom", (0.0, -h), (2.5, h), h, pfem.Rigid())
    top = pfem.Body.rectangle("top", (0.0, 1.5), (2.5, h), h, pfem.Rigid())
    top.prescribe(velocity=lambda t: (0.0, -1.5))
    sim = pfem.Simulation(pfem.Scene([billet, bottom, top], axisymmetric=True), dt=0.02,
                          quasi_static=True, progress=False, remesh="always")
    compiled_at_setup = len(calls)
    assert compiled_at_setup >= 6
    for _ in range(5):
        record = sim.step()
        assert record.remeshed
    assert np.isfinite(record.strain_energy)
    assert len(calls) == compiled_at_setup, f"{len(calls) - compiled_at_setup} JIT call(s) in the loop"
