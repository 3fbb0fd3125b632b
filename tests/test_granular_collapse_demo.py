"""demos/granular_collapse.py --quick (a = 1 Drucker-Prager half column, h = L0 / 6,
floor of fixed particle rows, 4 tau, the library's defaults), on 1 and 2 ranks: the
column must really collapse and come to rest on the floor, with its mass kept; and the
deposit's thickness profile, from which the runout is read, must integrate the cells
exactly strip by strip.

Measured on the quick case with the library's defaults for a plastic body (generalized-
alpha with rho_inf = 0, particle insertion refine="auto"), the same on 1 and 2 ranks:
runout (L - L0) / L0 = 0.83 where the deposit thins below one spacing (Lube et al. 2005:
1.2; at h = L0 / 6 the front is known to a spacing, 0.17, and the deposit ends in a thin
tongue), farthest meshed grain 1.74, final height 0.078 m of 0.1 m, kinetic energy at the
end 1.7 % of its peak, floor force / weight of the mesh 1.008, no grain free, 99 -> 101
particles, 202 steps, no dt halving, Newton median 5 (max 10).
"""
import numpy as np
import pytest
from mpi4py import MPI

from pfem_dolfinx.postprocess import thickness_profile
from test_demos import load_demo

H0 = 0.1          # a = 1, L0 = 0.1 m
SPACING = 0.1 / 6


@pytest.fixture(scope="module")
def collapse(tmp_path_factory):
    comm = MPI.COMM_WORLD
    out = comm.bcast(tmp_path_factory.mktemp("granular") if comm.rank == 0 else None, root=0)
    result = load_demo("granular_collapse").main(["--quick", "--quiet", "--out", str(out),
                                                  "--output-every", "20"])
    comm.Barrier()
    return out, result


def test_the_column_spreads_and_slumps(collapse):
    _, r = collapse
    # A column that does not yield stays at runout 0 (only the elastic bulge, ~1e-3);
    # one that the solver blows apart flies far beyond the experiments' 1.2. Both
    # fronts are known to about one spacing (0.17 in these units).
    assert r["runout"] >= 0.3, r["runout"]
    # A tongue of single grains runs ahead of the deposit: without particle insertion it
    # stayed within 1.2-1.5 L0 beyond the face, with the library's insertion 1.74 L0 (and
    # 2.2-2.35 with pfem.Refinement(), one cell of h = L0 / 6 thick); a column blown
    # apart throws grains off the floor's end (4 L0).
    refined = r["particles_final"] != r["particles_start"]
    assert r["tip_runout"] < (2.5 if refined else 2.0), (r["tip_runout"], refined)
    # L is a bin's far edge, at most one spacing beyond the deposit's farthest grain
    assert r["tip_runout"] > r["runout"] - SPACING / 0.1 - 1e-12
    # the top falls: the failure wedge takes the column's top corner with it
    assert r["final_height"] < 0.95 * H0, r["final_height"]
    # the flow is away from the wall: the front never falls back behind the column's face
    assert (r["history"]["front"] > 0.1 - 1e-3 * SPACING).all()


def test_the_mass_is_kept(collapse):
    """The library's default conserve_mass=True gives every new mesh its cells' masses
    from the particles: the column's mass is then exact through every remesh, and the
    meshed area no longer measures it. The former bound on the meshed area's growth
    (at most h (farthest meshed grain - L0) of base layer, + 6 %) stood for the mass a
    remesh invents when new cells took the particles' density; it is replaced by the
    mass itself, to round-off. The area is kept as a lower bound (the alpha shape loses
    no more than its surface losses). The area the alpha shape now spans at lower cell
    density is printed: measured +30 % of L0 H0 (the base layer's bound 29 %), the mass
    at the same time within 2e-16; +38 % (bound 22 %) in a 2-rank realisation without
    particle insertion."""
    _, r = collapse
    # Cohesionless Drucker-Prager with zero dilatancy flows at constant volume (the
    # elastic compression rho g H0 / K is 0.2 %): the meshed area loses nothing beyond
    # the alpha shape's own surface losses (3 %).
    print(f"area gain {r['area_gain']:.4f} (base layer at most {r['base_bound']:.4f}), "
          f"mass balance {r['mass_balance']:.2e}")
    assert r["area_gain"] > -0.03, r["area_gain"]
    # the particles' mass, that of the column's body (grains and floor rows), is constant
    # through remeshing to round-off
    assert abs(r["mass_balance"]) < 1e-12, r["mass_balance"]
    # The particles carry the mass (pfem_dolfinx/mass.py): on each new mesh a meshed
    # particle holds its lumped share of its cells' masses, so the mesh holds what its
    # particles carry, short only of the grains in free flight (their share computed
    # apart, from the particles' masses); round-off is about 1e-16 per cell.
    assert abs(r["meshed_mass_fraction"] - 1.0 + r["free_mass_fraction"]) < 1e-12, (
        r["meshed_mass_fraction"], r["free_mass_fraction"])


def test_the_deposit_comes_to_rest_on_the_floor(collapse):
    _, r = collapse
    # at 4 tau the deposit is at rest (the flow itself lasts about 3 tau): measured 1.7e-2
    # of the peak (a grain at the thin front still slides); a deposit still flowing keeps
    # tens of % of the peak
    assert r["kinetic_final"] < 0.05 * r["kinetic_peak"], (r["kinetic_final"], r["kinetic_peak"])
    # at rest the smooth back wall carries no vertical force: the floor carries the
    # weight of everything meshed (grains, base layer, floor rows). Taken as the median
    # of floor force / weight over the last 20 steps (0.4 tau): when a grain at the tip
    # joins or leaves the alpha shape the meshed weight changes by a cell and the floor
    # force is kicked for that one step (+10 to +30 % measured in single steps at rest).
    # Measured medians: 0.983 to 1.030 in 8 earlier realisations on 2 ranks, 1.008 now.
    ratio = r["floor_force_ratio"]
    assert abs(ratio - 1.0) < 0.05, (ratio, r["floor_force_final"], r["supported_weight"])
    # no meshed grain passes through the floor's top row (y = -h) (a grain the alpha
    # shape cuts loose flies free and may fall through the rows: counted, not asserted)
    assert r["lowest"] > -SPACING, r["lowest"]
    # most grains stay meshed (measured 0 of 49 free; 2 without particle insertion, at
    # the thin tongue at the front)
    assert r["free"] <= 0.25 * r["grains"], (r["free"], r["grains"])


def test_outputs(collapse):
    out, r = collapse
    for name in ("pfem.pvd", "history.csv", "collapse.csv", "collapse.png"):
        assert (out / name).stat().st_size > 0, name
    assert len((out / "collapse.csv").read_text().splitlines()) == r["steps"] + 1
    assert (out / "collapse.csv").read_text().startswith("t,dt,kinetic,strain")


def test_bad_command_line_values_exit_with_code_2():
    demo = load_demo("granular_collapse")
    for argv in (["--aspect", "0"], ["--resolution", "1"], ["--dt", "0"],
                 ["--floor", "ice"]):
        with pytest.raises(SystemExit) as exit_info:
            demo.main(argv + ["--quiet"])
        assert exit_info.value.code == 2, argv


def test_thickness_profile_cuts_cells_at_the_strip_edges():
    """The runout is read from the thickness of strips one spacing wide: each cell's area
    must go to the strips it covers, in proportion, so that a particle moving a little
    moves a little thickness (a cell put whole in the strip of its centroid moves ~h / 2
    of thickness at once when the centroid crosses a strip's edge)."""
    # right triangle (0, 0), (3, 0), (0, 3): the parts on strips [0, 1), [1, 2), [2, 3)
    # are 3 - 1/2, (4 - 1) / 2 and 1/2 (areas of the similar tips cut off at x = 1, 2, 3)
    x = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]])
    thickness = thickness_profile(x, np.array([[0, 1, 2]]), np.ones(3, bool), 1.0)
    assert np.allclose(thickness[:3], [2.5, 1.5, 0.5]) and np.allclose(thickness[3:], 0.0)
    # a Delaunay mesh of scattered points: the strips add up to the area of the cells of
    # grains only (a cell touching a non-grain, floor particle is not counted)
    from scipy.spatial import Delaunay
    rng = np.random.default_rng(0)
    x = rng.random((60, 2)) * [0.3, 0.05]
    cells = Delaunay(x).simplices
    grains = x[:, 1] > 0.005
    own = cells[grains[cells].all(axis=1)]
    (ux, uy), (vx, vy) = (x[own[:, 1]] - x[own[:, 0]]).T, (x[own[:, 2]] - x[own[:, 0]]).T
    area = 0.5 * np.abs(ux * vy - uy * vx).sum()
    thickness = thickness_profile(x, cells, grains, 0.01)
    assert thickness.sum() * 0.01 == pytest.approx(area, rel=1e-12)
    # continuity: a triangle whose centroid sits on a strip's edge (x = 0.01), its right
    # vertex moved by 1e-9 m either way: the strips change by about 1e-9 of their value
    # (the centroid binning would move the whole cell from one strip to the next)
    x = np.array([[0.0, 0.0], [0.03, 0.0], [0.0, 0.03]])
    left, right = (thickness_profile(x + [[0, 0], [shift, 0], [0, 0]], np.array([[0, 1, 2]]),
                                          np.ones(3, bool), 0.01) for shift in (-1e-9, 1e-9))
    assert np.abs(left[:3] - right[:3]).max() < 1e-6 * left[:3].max()
