"""Partial repacking of form coefficients (packing.py) against dolfinx's own packing."""
import numpy as np

import pfem_dolfinx as pfem
from dolfinx import fem
from pfem_dolfinx.packing import PackedCoefficients

from test_plasticity import LIMIT_PRESSURE, quarter_ring, E, NU, SIGMA_Y


def _plastic_ring_problem():
    """The thick cylinder, J2, half way to its limit pressure (plastic cells, a
    follower pressure: cell and exterior-facet integrals), after two steps."""
    points, spacing = quarter_ring(4)
    ring = pfem.Body.from_points("ring", points, pfem.J2Plastic(E=E, nu=NU, rho=1.0,
                                                                 yield_stress=SIGMA_Y), spacing)
    ring.fix(lambda x: x[:, 0] < 1e-9, components=(0,))
    ring.fix(lambda x: x[:, 1] < 1e-9, components=(1,))
    ring.pressure(lambda x: np.hypot(x[:, 0], x[:, 1]) < 1.0 + 1e-9,
                  value=lambda t: LIMIT_PRESSURE * t)
    sim = pfem.Simulation(pfem.Scene([ring]), dt=0.45, quasi_static=True, remesh="never",
                          progress=False)
    sim.step()
    sim.step()
    return sim.problem


def test_refresh_gives_dolfinx_packing_after_newton_changes():
    """After the unknown and the returned stress and tangent change (as within a Newton
    solve), refresh() equals pack_coefficients bit for bit in every integral (on each
    rank's cells), and the columns of the other coefficients are those of the last
    repack: a change of sigma_n shows only after invalidate()."""
    prob = _plastic_ring_problem()
    f = prob.fields
    changing = [f.unknown, f.sigma_q, f.tangent_q]
    for form in (prob.forms.residual, prob.forms.jacobian):
        packed = PackedCoefficients(form, changing)
        assert packed.partial
        packed.repack()
        rng = np.random.default_rng(0)
        for fn in changing:
            fn.x.array[:] = rng.random(fn.x.array.shape)
        mine, theirs = packed.refresh(), fem.pack_coefficients(form)
        assert set(mine) == set(theirs)
        assert any(k[0] == fem.IntegralType.exterior_facet for k in theirs) or form is prob.forms.jacobian
        for key in theirs:
            assert np.array_equal(mine[key], theirs[key]), key
    packed = PackedCoefficients(prob.forms.residual, changing)
    packed.repack()
    f.sigma_n.x.array[:] += 1.0
    before = {k: v.copy() for k, v in packed.refresh().items()}
    theirs = fem.pack_coefficients(prob.forms.residual)
    assert any(not np.array_equal(before[k], theirs[k]) for k in theirs)
    packed.invalidate()
    for key, values in packed.refresh().items():
        assert np.array_equal(values, theirs[key])
