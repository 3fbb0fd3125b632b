"""demos/granular_collapse.py --quick (a = 1 Drucker-Prager half column, h = L0 / 6,
floor of fixed particle rows, 4 tau), on 1 and 2 ranks: the column must really collapse
and come to rest on the floor, with its mass kept; and the deposit's thickness profile,
from which the runout is read, must integrate the cells exactly strip by strip.

Measured on the quick case, 1 rank / 2 ranks (the flow amplifies roundoff, so they
differ): runout (L - L0) / L0 = 0.50 / 0.67 where the deposit thins below one spacing
(the same with the cells binned by centroid, the earlier measure), 1.20 / 0.81 to its
farthest grain (Lube et al. 2005: 1.2; at h = L0 / 6 the front is known to a spacing,
0.17), final height 0.080 / 0.082 m of 0.1 m, meshed area +18 / +20 % of L0 H0 of which
at most 20 / 19 % can be base layer, kinetic energy at the end 3e-3 / 1.5e-3 of its peak,
floor force / weight of the mesh (median of the last 20 steps) 1.013 / 0.994, 3 / 4 of 49
grains off the deposit, 202 / 203 steps, 0 / 1 dt halvings, median 6 Newton iterations.
With --refine (particle insertion and removal, the full runs' default): runout 0.67 /
1.17 (0.67 / 0.67 binned by centroid), farthest grain 2.31 / 2.34 (a tongue one cell
thick), final height 0.074 / 0.073 m, meshed area +31 / +33 % of L0 H0 of which at most
38 / 39 % can be base layer, kinetic energy at the end 6e-3 / 9e-3 of its peak, floor
force / weight 1.002 / 1.001, 0 of 49 grains off the deposit, column particles 99 -> 117
/ 115, 203 / 202 steps, 1 / 0 dt halvings, median 6 Newton iterations.
"""
import numpy as np
import pytest
from mpi4py import MPI

from test_demos import load_demo

H0 = 0.1          # a = 1, L0 = 0.1 m
SPACING = 0.1 / 6


def run_quick(tmp_path_factory, *extra):
    comm = MPI.COMM_WORLD
    out = comm.bcast(tmp_path_factory.mktemp("granular") if comm.rank == 0 else None, root=0)
    result = load_demo("granular_collapse").main(["--quick", "--quiet", "--out", str(out),
                                                  "--output-every", "20", *extra])
    comm.Barrier()
    return out, result


@pytest.fixture(scope="module", params=["plain", "refined"])
def collapse(request, tmp_path_factory):
    """The quick case as it is (no refinement), and with particle insertion and removal
    (--refine, the full runs' default)."""
    out, result = run_quick(tmp_path_factory,
                            *(["--refine"] if request.param == "refined" else []))
    return out, dict(result, kind=request.param)


def test_the_column_spreads_and_slumps(collapse):
    _, r = collapse
    # A column that does not yield stays at runout 0 (only the elastic bulge, ~1e-3);
    # one that the solver blows apart flies far beyond the experiments' 1.2. Both
    # fronts are known to about one spacing (0.17 in these units).
    assert r["runout"] >= 0.3, r["runout"]
    if r["kind"] == "plain":
        # (with --refine the thin tongue ahead of the deposit, one cell of h = L0 / 6
        # thick, runs on to 2.2-2.35 L0 beyond the face at this resolution: not asserted)
        assert r["tip_runout"] < 2.0, r["tip_runout"]
    else:
        assert r["particles_final"] > r["particles_start"]     # particles were inserted
    # L is a bin's far edge, at most one spacing beyond the deposit's farthest grain
    assert r["tip_runout"] > r["runout"] - SPACING / 0.1 - 1e-12
    # the top falls: the failure wedge takes the column's top corner with it
    assert r["final_height"] < 0.95 * H0, r["final_height"]
    # the flow is away from the wall: the front never falls back behind the column's face
    assert (r["history"]["front"] > 0.1 - 1e-3 * SPACING).all()


def test_the_mass_is_kept(collapse):
    _, r = collapse
    # Cohesionless Drucker-Prager with zero dilatancy flows at constant volume (the
    # elastic compression rho g H0 / K is 0.2 %). The particle floor meshes a layer one
    # spacing thick between its top row and the grains that cover new floor: the meshed
    # area (grains and that base layer) may grow by at most h (farthest meshed grain -
    # L0), and loses nothing beyond the alpha shape's own surface losses (3 %).
    assert r["area_gain"] > -0.03, r["area_gain"]
    # The bound uses the farthest meshed grain at the end, which the flow (chaotic: 1 and
    # 2 ranks differ from round-off on, each repeats bit for bit, test_reproducible.py)
    # places within about a spacing: measured gain / bound 0.226 / 0.212 (1 rank), 0.182
    # / 0.199 (2 ranks); refined 0.327 / 0.390 on both. 6 % covers the spread of the
    # bound (h^2 / (L0 H0) = 2.8 % per spacing, about two spacings); a remesh that
    # invents area grows it by far more.
    assert r["area_gain"] < r["base_bound"] + 0.06, (r["area_gain"], r["base_bound"])
    # The meshed mass int rho dA is bounded as the area is: cells keep rho A from step to
    # step and the cells a remesh creates take the particles' density rho_0 exp(p / K),
    # within 0.2 % of rho_0 here; so what remeshing adds to the mass is the area it adds.
    print(f"{r['kind']}: area gain {r['area_gain']:.4f}, bound {r['base_bound']:.4f}, "
          f"mass gain {r['mass_gain']:.4f}")
    assert -0.03 < r["mass_gain"] < r["base_bound"] + 0.06, (r["mass_gain"], r["base_bound"])
    # The particles carry the mass (pfem_dolfinx/mass.py): on each new mesh a meshed
    # particle holds its lumped share of its cells' masses, so the mesh holds what its
    # particles carry, short only of the grains in free flight (their share computed
    # apart, from the particles' masses); round-off is about 1e-16 per cell.
    assert abs(r["meshed_mass_fraction"] - 1.0 + r["free_mass_fraction"]) < 1e-12, (
        r["meshed_mass_fraction"], r["free_mass_fraction"])


def test_the_deposit_comes_to_rest_on_the_floor(collapse):
    _, r = collapse
    # at 4 tau the deposit is at rest (the flow itself lasts about 3 tau): measured 3e-6
    # and 5e-5 of the peak, but 1.3e-2 in one 2-rank realisation where a grain at the thin
    # front still slides; a deposit still flowing keeps tens of % of the peak
    assert r["kinetic_final"] < 0.05 * r["kinetic_peak"], (r["kinetic_final"], r["kinetic_peak"])
    # at rest the smooth back wall carries no vertical force: the floor carries the
    # weight of everything meshed (grains, base layer, floor rows). Taken as the median
    # of floor force / weight over the last 20 steps (0.4 tau): when a grain at the tip
    # joins or leaves the alpha shape the meshed weight changes by a cell and the floor
    # force is kicked for that one step (measured on 2 ranks: 329 N/m against 266 N/m,
    # and a run whose last step was such a kick, 299.7 against 269.3 N/m, while the 11
    # steps before it were within 1.7 %; another realisation ended 8 % low). Measured
    # medians: 0.983 to 1.030 in 8 realisations on 2 ranks.
    ratio = r["floor_force_ratio"]
    assert abs(ratio - 1.0) < 0.05, (ratio, r["floor_force_final"], r["supported_weight"])
    # no meshed grain passes through the floor's top row (y = -h) (a grain the alpha
    # shape cuts loose flies free and may fall through the rows: counted, not asserted)
    assert r["lowest"] > -SPACING, r["lowest"]
    # most grains stay in the deposit (measured 4 and 9 of 49 off its cluster, the thin
    # tongue at the front)
    assert r["loose"] <= 0.25 * r["particles"], r["loose"]


def test_outputs(collapse):
    out, r = collapse
    for name in ("pfem.pvd", "history.csv", "collapse.csv", "collapse.png", "collapse.gif"):
        assert (out / name).stat().st_size > 0, name
    assert len((out / "collapse.csv").read_text().splitlines()) == r["steps"] + 1
    assert (out / "collapse.csv").read_text().startswith("t,dt,kinetic,strain")


def test_bad_command_line_values_exit_with_code_2():
    demo = load_demo("granular_collapse")
    for argv in (["--aspect", "0"], ["--sweep", "1", "-2"], ["--resolution", "1"],
                 ["--dt", "0"], ["--floor", "ice"]):
        with pytest.raises(SystemExit) as exit_info:
            demo.main(argv + ["--quiet"])
        assert exit_info.value.code == 2, argv


def test_thickness_profile_cuts_cells_at_the_strip_edges():
    """The runout is read from the thickness of strips one spacing wide: each cell's area
    must go to the strips it covers, in proportion, so that a particle moving a little
    moves a little thickness (a cell put whole in the strip of its centroid moves ~h / 2
    of thickness at once when the centroid crosses a strip's edge)."""
    demo = load_demo("granular_collapse")
    # right triangle (0, 0), (3, 0), (0, 3): the parts on strips [0, 1), [1, 2), [2, 3)
    # are 3 - 1/2, (4 - 1) / 2 and 1/2 (areas of the similar tips cut off at x = 1, 2, 3)
    x = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]])
    thickness = demo.thickness_profile(x, np.array([[0, 1, 2]]), np.ones(3, bool), 1.0)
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
    thickness = demo.thickness_profile(x, cells, grains, 0.01)
    assert thickness.sum() * 0.01 == pytest.approx(area, rel=1e-12)
    # continuity: a triangle whose centroid sits on a strip's edge (x = 0.01), its right
    # vertex moved by 1e-9 m either way: the strips change by about 1e-9 of their value
    # (the centroid binning would move the whole cell from one strip to the next)
    x = np.array([[0.0, 0.0], [0.03, 0.0], [0.0, 0.03]])
    left, right = (demo.thickness_profile(x + [[0, 0], [shift, 0], [0, 0]], np.array([[0, 1, 2]]),
                                          np.ones(3, bool), 0.01) for shift in (-1e-9, 1e-9))
    assert np.abs(left[:3] - right[:3]).max() < 1e-6 * left[:3].max()
