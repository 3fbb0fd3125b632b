"""Collapse of a granular column on a rough floor: runout against the 2D experiments.

A column of a cohesionless Drucker-Prager material, L0 wide and H0 = a L0 high (aspect
ratio a), stands against a smooth back wall on a rough floor and collapses under
gravity (9.81 m/s^2) when released at t = 0 (plane strain, per m of depth). It spreads
until it comes to rest; the run reports the normalised runout (L_inf - L0) / L0 beside
the scaling of the quasi-2D channel experiments of Lube, Huppert, Sparks and Freundt
(2005, Phys. Rev. E 72, 041301):

    (L_inf - L0) / L0 = 1.2 a            for a < 2.3,
                        1.9 a^(2/3)      for a > 2.3.

Set-up (defaults: L0 = 0.1 m, a = 1, spacing h = L0 / 10):

* Material: pfem.DruckerPrager(E = 1e6 Pa, nu = 0.3, rho = 1500 kg/m^3, cohesion 0,
  friction angle 30 degrees, dilatancy 0), glass beads or dry sand. E does not enter the
  runout of a rigid-plastic flow as long as the elastic compression under the column's
  own weight, rho g H0 / E = 0.6 % at a = 4, is small; a moderate E keeps the elastic
  (and contact penalty) modes soft, so Newton converges at the dt the flow needs.
* Wall (--wall smooth): the half column with x fixed on the particles initially at x = 0
  (a smooth wall), y free. --wall symmetric simulates the whole column, 2 L0 wide,
  spreading both ways (runouts averaged over the two sides).
* Floor (--floor particles): two rows of fixed particles of the column's own body, at
  y = -h and -2h. A grain that reaches the floor is meshed with its rows and sticks: a
  rough floor (no slip; the grains above shear at their own friction angle, as on the
  sandpaper-lined floors of the experiments). The alpha shape meshes a layer one spacing
  thick between the grains and the floor's top row under every grain that covers new
  floor; its area is reported apart ("base layer") and taken off in the mass balance.
  --floor contact is a rigid body (pfem.Rigid()) in penalty contact with Coulomb friction
  mu = 0.5 (--floor-friction); it is not the default because particles the alpha shape
  cuts loose take part in no contact and fall through it.
* Dynamic: Newmark gamma = 0.6, beta = (gamma + 1/2)^2 / 4 (its numerical damping absorbs
  the elastic ringing the remeshing excites), remeshed every step, alpha 1.3, dt 1 ms
  (in proportion to h; the core halves dt on a failed step and grows it back), SNES line
  search "bt" (--linesearch).
* The run lasts 4 tau, tau = sqrt(H0 / g) the free-fall time scale of the column (the
  experiments stop at about 3 tau); the kinetic energy at the end is printed beside its
  peak (rest: below a few % of it).
* Particle insertion and removal (--refine; --no-refine): pfem.Refinement(max_edge=1.6,
  min_distance=0.5) at every remesh puts a particle at the midpoint of every interior
  cell edge longer than 1.6 h and removes one of two particles closer than 0.5 h (not the
  supported or boundary ones; remesh/insertion.py gives the reasons of the two numbers).
  Without it the runs at a = 2, 3 and 4 stopped where the flowing column shears past the
  static wedge at the wall. The floor reaches 2.5 (without refinement 1.6) times the law's
  runout beyond the face: a grain past the floor's end falls.

Runout: L_inf is where the deposit's thickness, averaged over strips one spacing wide,
first falls below one spacing going out from the wall (the thickness of a strip: the area
of the cells of grains only inside it, each cell cut exactly at the strip's edges, over
h). The deposit at rest is a body several particle rows thick, with a straight free
surface, and ahead of it a tongue of one row of grains on the floor, which runs on to
the farthest grain; one row of grains is no continuum at spacing h. So the front is the
end of the body the continuum resolves, the nearest it has to the toe of the deposit
that the experiments read off side views. The farthest grain of the deposit (the largest
cluster of meshed grains each within 1.5 h of another) is printed beside L_inf, and so is
the front with each cell's whole area put in the strip of its centroid.

Measured runouts for a = 0.5 to 4, their scatter between runs and ranks, and what was
tried: docs/demo_notes.md, section "granular_collapse".

Outputs in --out: pfem.pvd (ParaView series: displacement, velocity, von Mises,
pressure, eps_p, stress), collapse.png (snapshots coloured by the equivalent plastic
strain eps_p), collapse.gif, collapse.csv (per step: energies, front L and farthest
grain, height, meshed area of the grains and of the base layer, grains off the deposit,
lowest meshed grain, floor force, Newton iterations, dt halvings), history.csv
(the core's record with the stage timings). With --sweep A [A ...] each aspect ratio runs
into --out/a_<A>/, runout.csv lists the runouts and runout.png plots them against the
two scaling laws (a run that stops with StepFailed is marked and the sweep goes on).

--quick: a = 1, h = L0 / 6, dt = 2 ms, without refinement unless --refine is given.

    mpirun -n 2 python demos/granular_collapse.py --aspect 1
    python demos/granular_collapse.py --sweep 0.5 1 2 3 4
    python demos/granular_collapse.py --quick          # coarse a = 1 (the test suite)
"""
import argparse
import csv
from pathlib import Path

import numpy as np
from mpi4py import MPI
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

import pfem_dolfinx as pfem
from pfem_dolfinx.cli import demo_parser, parse, resume, run_with_output, run_demo
from pfem_dolfinx.clouds import rectangle_cloud
from pfem_dolfinx.output import write_history_csv, pyplot
from pfem_dolfinx.remesh.alpha_shape import triangle_areas

G = 9.81                 # m/s^2
WIDTH = 0.1              # L0 (m)
GRANULAR = dict(E=1e6, nu=0.3, rho=1500.0, cohesion=0.0, friction_angle=30.0)
TRANSITION = 2.3         # aspect ratio where the two experimental regimes meet


def lube_runout(a):
    """(L_inf - L0) / L0 of Lube et al. (2005), 2D channel: 1.2 a below a = 2.3,
    1.9 a^(2/3) above."""
    a = np.asarray(a, dtype=float)
    return np.where(a < TRANSITION, 1.2 * a, 1.9 * a ** (2.0 / 3.0))


def make_scene(aspect, spacing, floor, floor_friction, E, symmetric, refine=False):
    """(scene, grains, floor area): the column against the back wall x = 0 on a floor
    that reaches well past the expected runout; grains marks the column body's particles
    that are granular material (not floor); the floor area (m^2) is that of the fixed
    floor rows' own cells (their weight rests on the supports too)."""
    height = aspect * WIDTH
    material = pfem.DruckerPrager(**{**GRANULAR, "E": E})
    # the floor ends at 1.6 times the law's runout past the face, 2.5 times with particle
    # insertion: its thin tongue ahead of the deposit ran to 1.8-2.0 times it (a = 1
    # --quick, a = 4), and a grain past the floor's end falls off it
    beyond = 2.5 if refine else 1.6
    reach = spacing * np.ceil(WIDTH * (1.0 + beyond * float(lube_runout(aspect))) / spacing)
    # symmetric: the whole column, 2 L0 wide, free on both sides (x = 0 its plane of
    # symmetry); otherwise the half column against the back wall x = 0
    left = -WIDTH if symmetric else 0.0
    floor_left = -reach if symmetric else 0.0
    grid = rectangle_cloud((left, 0.0), (WIDTH - left, height), spacing)
    below = -0.5 * spacing
    if floor == "particles":
        # two fixed rows at y = -h, -2h of the same body: grains meshed with them stick
        floor_rows = rectangle_cloud((floor_left, -2.0 * spacing),
                                     (reach - floor_left, spacing), spacing)
        column = pfem.Body.from_points("column", np.vstack([grid, floor_rows]), material,
                                       spacing=spacing)
        column.fix(lambda x: x[:, 1] < below)
        if not symmetric:
            column.fix(lambda x: (x[:, 0] < 1e-9 * WIDTH) & (x[:, 1] > below), components=(0,))
        grains = column.points[:, 1] > below
        return pfem.Scene([column], gravity=(0.0, -G)), grains, (reach - floor_left) * spacing
    column = pfem.Body.from_points("column", grid, material, spacing=spacing)
    if not symmetric:
        column.fix(lambda x: x[:, 0] < 1e-9 * WIDTH, components=(0,))
    # half a spacing off the column's grid: no floor particle right under a column one
    rigid = pfem.Body.rectangle("floor", corner=(floor_left - 2.5 * spacing, -2.0 * spacing),
                                size=(reach - floor_left + 2.5 * spacing, 2.0 * spacing),
                                spacing=spacing, material=pfem.Rigid())
    scene = pfem.Scene([rigid, column], gravity=(0.0, -G),
                       contact=pfem.Contact(friction=floor_friction))
    return scene, np.ones(len(grid), bool), 0.0


def column_cells(sim):
    """Rank 0: the column's cells (last alpha shape) over its own particle indices."""
    return sim.alpha_shape("column").cells


def main_mass(x, meshed, reach):
    """Boolean mask of the deposit: the largest cluster of the particles `meshed` (bool)
    in which each lies within `reach` (m) of another one of it."""
    ids = np.flatnonzero(meshed)
    pairs = cKDTree(x[ids]).query_pairs(reach, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                       shape=(len(ids), len(ids)))
    _, label = connected_components(graph, directed=False)
    main = np.zeros(len(x), bool)
    main[ids[label == np.argmax(np.bincount(label))]] = True
    return main


def area_left_of(x, cells, edges):
    """(cells, edges) array: the area (m^2) of each triangle that lies left of each
    vertical line x = edge (m). With the vertices sorted by x, x1 <= x2 <= x3, and A the
    triangle's area, that part is 0 for c <= x1, A (c - x1)^2 / ((x2 - x1)(x3 - x1)) for
    x1 < c <= x2 (the tip at vertex 1 cut off by x = c is similar to the part left of
    x = x2, whose area is A (x2 - x1) / (x3 - x1)), A - A (x3 - c)^2 / ((x3 - x1)
    (x3 - x2)) for x2 < c < x3 (the same cut from the right) and A for c >= x3."""
    x1, x2, x3 = np.sort(x[cells, 0], axis=1).T[:, :, None]
    area = triangle_areas(x, cells)[:, None]
    c = np.asarray(edges, dtype=float)[None, :]
    # the unused branches divide by zero where two vertices share an x: guarded
    with np.errstate(divide="ignore", invalid="ignore"):
        rising = area * (c - x1) ** 2 / ((x2 - x1) * (x3 - x1))
        falling = area - area * (x3 - c) ** 2 / ((x3 - x1) * (x3 - x2))
    return np.where(c <= x1, 0.0, np.where(c >= x3, area,
                                           np.where(c <= x2, rising, falling)))


def thickness_profile(x, cells, grains, spacing):
    """Deposit thickness (m) on strips [k h, (k + 1) h) of x, k = 0, 1, ...: the area of
    the cells of grains only (not the base layer a particle floor meshes between the
    grains and its rows) inside the strip, over h (the cells cut exactly at the strip's
    edges, area_left_of: the thickness moves continuously with the particles)."""
    cells = cells[grains[cells].all(axis=1)]
    edges = spacing * np.arange(int(np.ceil(x[cells, 0].max(initial=0.0) / spacing)) + 2)
    return np.diff(area_left_of(x, cells, edges).sum(axis=0)) / spacing


def centroid_thickness_profile(x, cells, grains, spacing):
    """thickness_profile with each cell's whole area put in the strip of its centroid
    (the earlier measure, printed beside: a cell of area ~h^2 / 2 that crosses a strip's
    edge moves ~h / 2 of thickness at once)."""
    cells = cells[grains[cells].all(axis=1)]
    centroid = x[cells].mean(axis=1)
    bins = np.floor(np.maximum(centroid[:, 0], 0.0) / spacing).astype(int)
    return np.bincount(bins, weights=triangle_areas(x, cells)) / spacing


def side_thickness(x, cells, grains, spacing, side, profile=thickness_profile):
    """profile (thickness_profile or centroid_thickness_profile) of one side (side = +1:
    x >= 0, -1: x <= 0, mirrored): the cells of grains whose centroid is on that side."""
    mirrored = x * np.array([side, 1.0])
    cells = cells[grains[cells].all(axis=1)]
    cells = cells[mirrored[cells, 0].mean(axis=1) >= 0.0]
    return profile(mirrored, cells, grains, spacing)


def deposit_front(thickness, spacing):
    """L (m): the deposit ends, going out from the wall, at the first strip thinner than
    one spacing; L is the far edge of the strip before it."""
    thin = np.flatnonzero(thickness < spacing)
    return spacing * (thin[0] if len(thin) else len(thickness))


def deposit_geometry(x, cells, grains, spacing, sides=(1,)):
    """(front L (m), L of the centroid binning (m), farthest grain of the deposit's
    cluster (m), height (m), meshed area of the grains (m^2), area of the base layer
    (m^2), grains off the cluster, lowest meshed grain y (m), farthest meshed grain (m)).

    L is where the deposit's thickness, averaged over strips one spacing wide, falls below
    one spacing (thickness_profile, deposit_front): the continuum cannot resolve a layer
    thinner than its spacing, and a porous tongue of grains one cell thick with holes
    runs ahead of the deposit. The same front of the earlier centroid binning
    (centroid_thickness_profile) is returned beside it. The cluster is the largest set
    of meshed grains in which each lies within 1.5 spacings of another (a fixed
    distance, not the alpha shape's connectivity, which at rest flickers from one step
    to the next at the tip); its farthest grain is printed beside L. The grains' area is
    that of the cells of grains only; the base layer's, that of the cells that join
    grains to a particle floor's rows (the layer one spacing thick the floor meshes under
    every grain that reaches it: material the floor adds, not the column's)."""
    meshed = np.zeros(len(x), bool)
    meshed[cells.ravel()] = True
    main = main_mass(x, meshed & grains, 1.5 * spacing)
    on_grains = grains[cells]
    area = float(triangle_areas(x, cells[on_grains.all(axis=1)]).sum())
    base = float(triangle_areas(x, cells[on_grains.any(axis=1) & ~on_grains.all(axis=1)]).sum())
    front, centroid_front = (
        np.mean([deposit_front(side_thickness(x, cells, grains, spacing, side, profile),
                               spacing) for side in sides])
        for profile in (thickness_profile, centroid_thickness_profile))
    tip = np.mean([float((side * x[main, 0]).max()) for side in sides])
    return (float(front), float(centroid_front), float(tip), float(x[main, 1].max()), area,
            base, int((grains & ~main).sum()), float(x[meshed & grains, 1].min()),
            float(np.mean([(side * x[meshed & grains, 0]).max() for side in sides])))


def free_mass_fraction(sim) -> float:
    """The column's particles in no cell (free flight): their share of its particles'
    mass (rank 0)."""
    meshed = np.zeros(len(sim.positions("column")), bool)
    meshed[column_cells(sim).ravel()] = True
    mass = sim.field("column", "mass")
    return float(mass[~meshed].sum() / mass.sum())


def run_case(aspect, args, out, comm):
    """One collapse; returns its summary (same on all ranks)."""
    spacing = WIDTH / args.resolution
    height = aspect * WIDTH
    tau = np.sqrt(height / G)
    t_end = args.duration * tau
    symmetric = args.wall == "symmetric"
    sides = (1, -1) if symmetric else (1,)
    scene, grains, _ = make_scene(aspect, spacing, args.floor, args.floor_friction,
                                           args.E, symmetric, args.refine)
    floor_top = -spacing if args.floor == "particles" else 0.0   # floor's surface y (m)
    new_base = spacing if args.floor == "particles" else 0.0      # base layer thickness (m)
    floor_rows = (lambda x: x[:, 1] < -0.5 * spacing) if args.floor == "particles" else None
    gamma = args.gamma
    refine = (pfem.Refinement(max_edge=args.max_edge, min_distance=args.min_distance)
              if args.refine else None)
    sim = pfem.Simulation(scene, dt=args.dt, gamma=gamma, beta=(gamma + 0.5) ** 2 / 4,
                          alpha=args.alpha, progress=not args.quiet, refine=refine,
                          petsc_options={"snes_linesearch_type": args.linesearch},
                          checkpoint_every=args.checkpoint_every, checkpoint_dir=out)
    if args.restart:        # histories below then cover the resumed part of the run
        resume(sim, args.restart, t_end)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    frame_times = list(np.linspace(0.0, t_end, 9 if args.quick else 41)[1:])
    rows, frames = [], []

    def grains_now(sim):        # the column's particles that are grains: not the floor rows
        return ~sim.supported("column").all(axis=1)

    def grain_cells(sim):       # rank 0: the column's cells with a grain (not the floor's)
        cells = column_cells(sim)
        return cells[grains_now(sim)[cells].any(axis=1)]

    def snapshot(sim):
        return sim.on_rank0(lambda: dict(t=sim.time, x=sim.positions("column"),
                                          eps_p=sim.field("column", "eps_p"),
                                          cells=grain_cells(sim), floor_top=floor_top,
                                          symmetric=symmetric))

    def record(sim, rec):
        x = sim.positions("column")
        grains = grains_now(sim)            # the particle count changes with refine
        if frames[0]["cells"] is None:      # the first step meshed the initial positions
            start = x - sim.displacements("column")     # (of any particle it inserted)
            frames[0].update(x=start, eps_p=np.zeros(len(x)),
                             cells=sim.on_rank0(lambda: grain_cells(sim)))
            area0[0] = sim.on_rank0(
                lambda: deposit_geometry(start, column_cells(sim), grains, spacing, sides)[4])
        front, centroid_front, tip, top, area, base, loose, lowest, reach = sim.on_rank0(
            lambda: deposit_geometry(x, column_cells(sim), grains, spacing, sides))
        floor_force = (sim.reaction("column", where=floor_rows) if floor_rows
                       else sim.contact_force("column", "floor"))
        rows.append(dict(t=rec.t, dt=rec.dt, kinetic=rec.kinetic_energy,
                         strain=rec.strain_energy, contact=rec.contact_energy,
                         gravity_work=rec.external_work, front=front,
                         front_centroid=centroid_front, tip=tip, height=top,
                         area=area, base_layer=base, meshed_reach=reach,
                         loose=loose, lowest=lowest, sunk=int(np.sum(x[grains, 1] < floor_top - 0.25 * spacing)),
                         floor_fx=floor_force[0], floor_fy=floor_force[1],
                         mass=rec.body_mass[column], particle_mass=rec.body_particle_mass[column],
                         density_low=rec.body_density_range[column, 0],
                         density_high=rec.body_density_range[column, 1],
                         newton=rec.newton_iterations, retries=rec.retries,
                         particles=len(x)))
        if frame_times and sim.time >= frame_times[0] - 1e-9:
            frames.append(snapshot(sim))
            while frame_times and sim.time >= frame_times[0] - 1e-9:
                frame_times.pop(0)

    x0 = sim.positions("column")
    column = scene.body_index("column")
    area0 = [WIDTH * height]
    frames.append(dict(t=0.0, x=x0, eps_p=np.zeros(len(x0)), cells=None, floor_top=floor_top,
                       symmetric=symmetric))
    wall = run_with_output(sim, t_end, record, out, args.output_every, comm)

    h = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    front = h["front"][-1]
    runout = (front - WIDTH) / WIDTH
    law = float(lube_runout(aspect))
    summary = dict(
        aspect=aspect, spacing=spacing, particles=int(grains.sum()), floor=args.floor,
        runout=runout, law=law,
        runout_error=runout / law - 1.0, front=front,
        runout_centroid=float(h["front_centroid"][-1] - WIDTH) / WIDTH,
        tip=float(h["tip"][-1]),
        tip_runout=float(h["tip"][-1] - WIDTH) / WIDTH, final_height=h["height"][-1],
        height0=height, area0=area0[0],
        # meshed area of grains and base layer, less the most the particle floor can add
        # under the floor the meshed grains newly cover, h (reach - L0), over L0 H0
        area_gain=float(h["area"][-1] + h["base_layer"][-1] - area0[0] - h["base_layer"][0])
        / area0[0],
        base_bound=new_base * len(sides) * float(h["meshed_reach"][-1] - WIDTH) / area0[0],
        base_layer=float(h["base_layer"][-1]), base_layer0=float(h["base_layer"][0]),
        kinetic_peak=float(h["kinetic"].max()), kinetic_final=float(h["kinetic"][-1]),
        potential_drop=float(h["gravity_work"][-1]),
        loose=int(h["loose"][-1]), lowest=float(h["lowest"].min()), sunk=int(h["sunk"][-1]),
        floor_force_final=(float(h["floor_fx"][-1]), float(h["floor_fy"][-1])),
        weight=GRANULAR["rho"] * G * area0[0],
        supported_weight=G * float(h["mass"][-1]),
        # floor force / weight of the mesh, median over the last 20 steps: a grain joining
        # or leaving the alpha shape at the tip kicks the floor force for one step; the
        # median passes over such kicks, not over a deposit the floor does not carry
        floor_force_ratio=float(np.median(h["floor_fy"][-20:] / (G * h["mass"][-20:]))),
        newton_median=float(np.median(h["newton"])), newton_max=int(h["newton"].max()),
        particles_start=len(x0), particles_final=int(h["particles"][-1]),
        particles_max=int(h["particles"].max()),
        retries=int(h["retries"].sum()), steps=sim.step_index, t_end=t_end, tau=tau,
        wall=wall, ranks=comm.size, history=h)
    summary["area_change"] = summary["area_gain"] - summary["base_bound"]
    # the column body's mass (mass.py): the particles carry it, constant to round-off
    # through insertion and removal; the mesh holds the meshed particles' share of it
    summary.update(
        particle_mass_drift=float(h["particle_mass"][-1] / h["particle_mass"][0] - 1.0),
        # the meshed mass int rho dA since the first step, over the grains' initial
        # mass rho_0 L0 H0: what remeshing added
        mass_gain=float((h["mass"][-1] - h["mass"][0]) / (GRANULAR["rho"] * area0[0])),
        mass_balance=sim.mass_balance("column"),
        meshed_mass_fraction=sim.meshed_mass_fraction("column"),
        free_mass_fraction=sim.on_rank0(lambda: free_mass_fraction(sim)),
        density_range=(float(h["density_low"].min() / GRANULAR["rho"]),
                       float(h["density_high"].max() / GRANULAR["rho"])))

    write_history_csv(out / "history.csv", sim.history, comm)
    if comm.rank == 0:
        with open(out / "collapse.csv", "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(list(h))
            writer.writerows(np.column_stack(list(h.values())).tolist())
        plot_snapshots(out / "collapse.png", frames, aspect, summary)
        animate(out / "collapse.gif", frames, aspect)
        s = summary
        print(f"granular collapse a = {aspect:g} (L0 = {WIDTH} m, H0 = {height:.3g} m, "
              f"h = {spacing:.3g} m, {s['particles']} particles, floor: {args.floor}"
              f"{'' if args.floor == 'particles' else f', mu = {args.floor_friction}'}):\n"
              f"  runout (L_inf - L0)/L0 = {runout:.3f}, Lube et al. 2005: {law:.3f} "
              f"({100 * s['runout_error']:+.1f} %); with the cells binned by centroid "
              f"{s['runout_centroid']:.3f}; farthest grain of the deposit: "
              f"{s['tip_runout']:.3f}\n"
              f"  final height {s['final_height']:.4f} m (H0 {height:.4f} m); meshed area: "
              f"grains {s['area0']:.4g} -> {h['area'][-1]:.4g} m^2, base layer "
              f"{s['base_layer0']:.3g} -> {s['base_layer']:.3g} m^2; the sum gains "
              f"{100 * s['area_gain']:+.2f} % of L0 H0, at most "
              f"{100 * s['base_bound']:.2f} % is base layer (h (farthest meshed grain - L0)); "
              f"meshed mass {100 * s['mass_gain']:+.2f} % of rho_0 L0 H0, the particles' "
              f"{100 * s['mass_balance']:+.2f} % of their first; cell density "
              f"{s['density_range'][0]:.3f}-{s['density_range'][1]:.3f} rho_0\n"
              f"  kinetic energy at t = {t_end:.3f} s ({args.duration:g} tau): "
              f"{s['kinetic_final']:.3e} J/m, peak {s['kinetic_peak']:.3e} J/m; "
              f"grains off the deposit {s['loose']}; lowest meshed grain y = {s['lowest']:.2e} m "
              f"(floor at {floor_top:.3g} m; grains below it at the end: {s['sunk']})\n"
              f"  floor force at the end ({s['floor_force_final'][0]:.1f}, "
              f"{s['floor_force_final'][1]:.1f}) N/m, weight of the mesh "
              f"{s['supported_weight']:.1f} N/m (grains at t = 0: {s['weight']:.1f} N/m); "
              f"floor force / weight, median of the last 20 steps {s['floor_force_ratio']:.4f}\n"
              f"  column particles (grains and floor) {len(x0)} -> {s['particles_final']} "
              f"(max {s['particles_max']}; refine: "
              f"{f'max edge {args.max_edge:g} h, min distance {args.min_distance:g} h' if args.refine else 'off'})\n"
              f"  {s['steps']} steps ({s['retries']} dt halvings), Newton median "
              f"{s['newton_median']:.0f} (max {s['newton_max']}), {wall:.1f} s on "
              f"{comm.size} rank(s); results in {out}/", flush=True)
    return summary


def _draw(ax, frame, vmax):
    from matplotlib.tri import Triangulation

    x = frame["x"]
    if frame["cells"] is None:
        return ax.scatter(x[:, 0], x[:, 1], s=2, c="0.5")
    tri = Triangulation(x[:, 0], x[:, 1], frame["cells"])
    shade = ax.tripcolor(tri, frame["eps_p"], shading="gouraud", cmap="inferno",
                         vmin=0.0, vmax=vmax)
    ax.triplot(tri, lw=0.12, color="w", alpha=0.3)
    return shade


def _axes_limits(ax, frames, aspect):
    front = max(float(np.abs(f["x"][np.unique(f["cells"]), 0]).max()) for f in frames
                if f["cells"] is not None)
    floor_top = frames[0]["floor_top"]
    bottom = floor_top - 0.05 * WIDTH
    right = max(front, WIDTH * (1 + float(lube_runout(aspect)))) + 0.05 * WIDTH
    ax.set_xlim(-right if frames[0]["symmetric"] else -0.02 * WIDTH, right)
    ax.set_ylim(bottom, aspect * WIDTH * 1.04)
    ax.set_aspect("equal")
    ax.axhspan(bottom, floor_top, color="0.75", lw=0)


def plot_snapshots(path, frames, aspect, summary):
    """Column at t = 0, two intermediate times and at the end, coloured by eps_p."""
    plt = pyplot()
    final = frames[-1]
    picks = [frames[0], frames[len(frames) // 4], frames[len(frames) // 2], final]
    vmax = max(1e-3, float(np.percentile(final["eps_p"], 98)))
    width = float(np.abs(final["x"][np.unique(final["cells"]), 0]).max()) + 0.1 * WIDTH
    width *= 2 if final["symmetric"] else 1
    fig, axes = plt.subplots(len(picks), 1, figsize=(8.0, 1.6 + len(picks) * 8.0 * 1.1 * aspect
                                                      * WIDTH / max(width, 1e-9)),
                             sharex=True, constrained_layout=True)
    for ax, frame in zip(axes, picks):
        shade = _draw(ax, frame, vmax)
        _axes_limits(ax, frames, aspect)
        ax.set_title(f"t = {frame['t']:.3f} s", fontsize=9, loc="left")
        ax.set_ylabel("y (m)")
    law_front = WIDTH * (1.0 + summary["law"])
    for sign in (1, -1) if final["symmetric"] else (1,):
        axes[-1].axvline(sign * law_front, color="tab:cyan", lw=1.2, ls="--",
                         label="Lube et al. 2005 runout" if sign > 0 else None)
        axes[-1].axvline(sign * summary["front"], color="tab:green", lw=1.2,
                         label="computed front" if sign > 0 else None)
    axes[-1].legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("x (m)")
    fig.colorbar(shade, ax=list(axes), label="equivalent plastic strain", shrink=0.8)
    fig.suptitle(f"granular column collapse, a = {aspect:g}: runout {summary['runout']:.2f} "
                 f"(law {summary['law']:.2f})")
    fig.savefig(path, dpi=150)
    plt.close(fig)


def animate(path, frames, aspect):
    """GIF of the collapse coloured by eps_p (matplotlib + Pillow)."""
    plt = pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter

    vmax = max(1e-3, float(np.percentile(frames[-1]["eps_p"], 98)))
    fig, ax = plt.subplots(figsize=(8.0, 3.2))
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.15, top=0.88)
    _axes_limits(ax, frames, aspect)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    artists = []

    def show(i):
        for artist in artists:
            artist.remove()
        artists[:] = [_draw(ax, frames[i], vmax)]
        ax.set_title(f"eps_p (0 to {vmax:.2f}), t = {frames[i]['t']:.3f} s")
        return artists

    FuncAnimation(fig, show, frames=len(frames)).save(path, writer=PillowWriter(fps=8), dpi=72)
    plt.close(fig)


def plot_sweep(path, results, failed=()):
    """Runouts against the two laws; `failed`: aspect ratios whose run stopped
    (StepFailed), marked on the axis."""
    plt = pyplot()
    a = np.array([r["aspect"] for r in results] + list(failed))
    runout = np.array([r["runout"] for r in results])
    grid = np.linspace(0.0, max(5.0, a.max() * 1.1), 200)
    fig, ax = plt.subplots(figsize=(6.0, 4.2), constrained_layout=True)
    low, high = grid[grid <= TRANSITION], grid[grid >= 1.0]
    ax.plot(low, 1.2 * low, "-", color="tab:blue", label="1.2 a (a < 2.3)")
    ax.plot(high, 1.9 * high ** (2 / 3), "-", color="tab:orange", label="1.9 a^(2/3) (a > 2.3)")
    ax.fill_between(grid, 0.75 * lube_runout(grid), 1.25 * lube_runout(grid), color="0.85",
                    label="law +- 25 %")
    ax.plot(a[:len(runout)], runout, "ko", label="PFEM, Drucker-Prager 30 deg")
    if len(failed):
        ax.plot(list(failed), np.zeros(len(failed)), "rx", ms=9, mew=2, clip_on=False,
                label="run stopped (StepFailed)")
    ax.set_xlabel("aspect ratio a = H0 / L0")
    ax.set_ylabel("runout (L_inf - L0) / L0")
    ax.set_title("granular collapse: runout vs Lube et al. (2005), 2D channel")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=150)
    plt.close(fig)


def main(argv=None):
    parser = demo_parser(__doc__.splitlines()[0], out="results/granular_collapse",
                         output_every=10)
    parser.add_argument("--aspect", type=float, default=1.0, help="aspect ratio a = H0 / L0")
    parser.add_argument("--sweep", type=float, nargs="+", default=None, metavar="A",
                        help="run these aspect ratios and plot the runouts against the laws")
    parser.add_argument("--resolution", type=int, default=10,
                        help="particles across the column width: spacing h = L0 / N")
    parser.add_argument("--dt", type=float, default=None,
                        help="time step (s); default 1 ms x 10 / resolution, in proportion "
                             "to the spacing (at resolution 20 with 1 ms the a = 1 run went "
                             "wrong: runout 5.2, 39 dt halvings; with 0.5 ms it ran)")
    parser.add_argument("--duration", type=float, default=4.0,
                        help="run length in units of tau = sqrt(H0 / g)")
    parser.add_argument("--wall", choices=("smooth", "symmetric"), default="smooth",
                        help="symmetric: the whole column, 2 L0 wide, spreading both ways; "
                             "smooth: the half column, x fixed on the particles at x = 0")
    parser.add_argument("--floor", choices=("particles", "contact"), default="particles",
                        help="particles: two fixed particle rows of the column's body "
                             "(grains stick); contact: a rigid body, penalty Coulomb contact")
    parser.add_argument("--floor-friction", type=float, default=0.5,
                        help="Coulomb friction coefficient of the contact floor")
    parser.add_argument("--E", type=float, default=GRANULAR["E"], help="Young's modulus (Pa)")
    parser.add_argument("--gamma", type=float, default=0.6,
                        help="Newmark gamma, beta = (gamma + 1/2)^2 / 4")
    parser.add_argument("--alpha", type=float, default=1.3, help="alpha-shape parameter")
    parser.add_argument("--linesearch", choices=("bt", "l2", "basic"), default="bt",
                        help="SNES line search (the library default: l2)")
    parser.add_argument("--refine", action=argparse.BooleanOptionalAction, default=None,
                        help="particle insertion and removal (pfem.Refinement) at every "
                             "remesh (default: on; off with --quick unless --refine)")
    parser.add_argument("--max-edge", type=float, default=pfem.Refinement.max_edge,
                        help="insert a particle on cell edges longer than this (spacings)")
    parser.add_argument("--min-distance", type=float, default=pfem.Refinement.min_distance,
                        help="remove one of two particles closer than this (spacings)")
    args = parse(parser, argv, checks=[
        (lambda a: 0.25 <= a.aspect <= 8.0, "--aspect must be in [0.25, 8]"),
        (lambda a: a.sweep is None or all(0.25 <= s <= 8.0 for s in a.sweep),
         "--sweep: every aspect ratio must be in [0.25, 8]"),
        (lambda a: 3 <= a.resolution <= 60, "--resolution must be in [3, 60]"),
        (lambda a: a.dt is None or a.dt > 0, "--dt must be > 0"),
        (lambda a: a.duration > 0, "--duration must be > 0"),
        (lambda a: a.floor_friction >= 0, "--floor-friction must be >= 0"),
        (lambda a: a.E > 0, "--E must be > 0"),
        (lambda a: 0.5 <= a.gamma <= 1.0, "--gamma must be in [0.5, 1]"),
        (lambda a: a.alpha > 1, "--alpha must be > 1"),
        (lambda a: a.output_every >= 0, "--output-every must be >= 0")])
    if args.quick:
        args.aspect, args.resolution, args.dt, args.sweep, args.wall = 1.0, 6, 2e-3, None, "smooth"
    if args.dt is None:     # dt with the spacing h = L0 / resolution (1 ms at L0 / 10)
        args.dt = 1e-3 * 10 / args.resolution
    if args.refine is None:
        args.refine = not args.quick
    comm = MPI.COMM_WORLD
    out = Path(args.out)
    if args.sweep is None:
        return run_case(args.aspect, args, out, comm)
    results, failed = [], []
    for a in args.sweep:
        try:
            results.append(run_case(a, args, out / f"a_{a:g}", comm))
        except pfem.StepFailed as exc:          # the same on every rank
            failed.append((a, str(exc)))
            if comm.rank == 0:
                print(f"granular collapse a = {a:g}: {exc}", flush=True)
    if comm.rank == 0 and results:
        plot_sweep(out / "runout.png", results, [a for a, _ in failed])
        with open(out / "runout.csv", "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(["aspect", "runout", "lube_2005", "relative_error",
                             "runout_centroid_binning", "farthest_grain", "wall_s"])
            writer.writerows([[r["aspect"], r["runout"], r["law"], r["runout_error"],
                               r["runout_centroid"], r["tip_runout"], r["wall"]]
                              for r in results])
            writer.writerows([[a, np.nan, float(lube_runout(a)), np.nan, np.nan, np.nan, np.nan]
                              for a, _ in failed])
        print("sweep: " + "; ".join(f"a = {r['aspect']:g}: {r['runout']:.2f} vs "
                                    f"{r['law']:.2f} ({100 * r['runout_error']:+.0f} %)"
                                    for r in results))
    return results


if __name__ == "__main__":
    run_demo(main)
