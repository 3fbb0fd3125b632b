"""Powder die filling: a Drucker-Prager powder in a moving shoe passes over a die cavity and falls in.

Plane strain, SI units, three bodies remeshed every step:

* die: rigid (pfem.Rigid(), fixed), a thin-walled U (Body.polygon): a top plate at y = 0
  and a W x D = 20 x 20 mm cavity at x in [0, 20 mm]. The two cavity edges are rounded
  (`--edge-radius` = 2 spacings, 4 segments): a particle facing an exact convex corner of
  another body gets no interface element (rule 5 of docs/method.md, section 4.1), a round
  leaves no corner to face. `--far-edge chamfer` cuts the far edge at 45 deg instead (see
  die_outline; not the default).
* shoe: rigid, two walls 2 h thick (a box open at the bottom and the top, inner width
  `--shoe-width` = 40 mm), their feet on the plate (`--lift` = 0). It starts beside the
  die, its front wall's inner face 3 spacings before the cavity's edge, rests
  `--dwell` = 20 ms (the bed settles on the plate), speeds up to `--shoe-speed` =
  0.1 m/s over 20 ms and slides (+x) over the cavity until its back (trailing) wall has
  cleared the cavity by a spacing (t = 0.81 s), then stops.
* powder: a bed 40 mm - h/2 wide and `--fill-height` = 30 mm tall (1200 mm^2 for the
  400 mm^2 cavity) resting on the plate inside the shoe, DruckerPrager(E = 1e6 Pa,
  nu = 0.3, rho = 1500 kg/m^3, cohesion 100 Pa, friction angle 30 deg, dilatancy 0).
  Coulomb friction 0.3 powder-die and powder-shoe (penalty 10 E on the interface strain
  g/h). The shoe pushes the bed over the plate; as the open bottom passes over the
  cavity the bed's nose sags and breaks off into the cavity (a cantilever of the bed
  over the mouth cracks once rho g L^2 / H passes the tensile strength c cot(phi) = 173
  Pa), the rest follows, and the trailing wall, sliding on the plate, strikes off what
  stands above the mouth and carries it away.

Why these values, in short: with the wall feet on the plate no powder is pinched under
them (two rigid bodies never take part in contact); 100 Pa is the least cohesion tried
that runs through (less swells and sprays particles, 200 Pa pulls the filled cavity's top
out with the surplus); at 0.2 m/s the bed tips into the cavity as a block; at h = 4 mm
the bed swelled, and smaller edge radii than 2 h did not help. Newmark gamma = 0.7 damped
the ringing of a powder column landing in the cavity (not re-measured for the shoe's
pass). On more than one rank the LU solver is SuperLU_DIST (--solver): its runs repeat to
the last digit, MUMPS's do not.

Fill ratio = powder area inside the cavity / cavity area (W D = 400 mm^2): each powder
triangle of the last alpha shape is clipped exactly to the cavity rectangle
(Sutherland-Hodgman, `area_inside_box`). Exact for the meshed powder; a sum of particle
tributary areas would put whole particles on either side of the cavity's mouth (an
error up to h / (2 D), 7.5 % at h = 3 mm). The die's alpha shape keeps one triangle
across each concave bottom corner of the cavity (about h^2 / 2 each), where no powder
can go: a full cavity reads about 1 - h^2 / (W D). The run prints the fill ratio when
the back wall leaves the cavity and at the end.

Other checks per step (die_filling.csv): powder mesh area, free (alpha-shape isolated)
powder particles, powder particles inside the die's and the shoe's triangles and the
deepest of them (penalty contact always leaves a small penetration g = p h / E_p), those
deeper than h/2 (through a wall) and how many of those were free (a free particle flies
ballistically in the core and takes part in no contact: its nodal normal is zero), the
bed's mean x (carried with the shoe) and the highest powder particle over the cavity's mouth.

Measured runs, the settings tried and why they failed, and the fixes in the core they
led to: docs/demo_notes.md, section "die_filling".

Outputs in --out: pfem.pvd (ParaView series), history.csv (energies, Newton iterations,
stage timings per step), die_filling.csv (the checks above, shoe position, energies,
Newton iterations per step), fill_ratio.png, snapshots.png (die and shoe in grey, the
powder coloured by speed) and die_filling.gif. A run that stops (StepFailed) still
writes die_filling.csv up to its last step.

Default: h = 3 mm, dt = 2 ms, to t = 0.86 s (the shoe's stop + 0.05 s); --quick: the
same spacing and dt to t = 0.32 s, when the front wall reaches the cavity's far edge (the
filling, without the strike-off).

    mpirun -n 2 python demos/die_filling.py --out results/die_filling
    python demos/die_filling.py --quick      # the filling, to t = 0.32 s (the test suite)
"""
import csv
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.cli import demo_parser, parse, resume, run_with_output, run_demo
from pfem_dolfinx.output import write_history_csv, pyplot
from pfem_dolfinx.scene_checks import particles_inside_body

MM = 1e-3
CAVITY = dict(width=20 * MM, depth=20 * MM)        # the die cavity (m)
NAMES = ("die", "shoe", "powder")
G = 9.81                                             # m/s^2
SHOE_RAMP = 0.02                                     # s, the shoe's start-up
FAR_EDGE = dict(chamfer=1, round=4)                  # chords of the far cavity edge


# -- geometry ---------------------------------------------------------------------------
def rounded_corner(corner, start_dir, end_dir, radius, segments):
    """Vertices of a circular round of `radius` replacing the convex corner `corner`
    between an edge arriving along start_dir and one leaving along end_dir (unit
    vectors at right angles): the arc from corner - r start_dir to corner + r end_dir."""
    corner, a, b = (np.asarray(v, float) for v in (corner, start_dir, end_dir))
    centre = corner - radius * a + radius * b
    angles = np.linspace(0.0, 0.5 * np.pi, segments + 1)
    # from -b (pointing at the arc start from the centre) to +a
    return centre + radius * (-np.cos(angles)[:, None] * b + np.sin(angles)[:, None] * a)


def die_outline(width, depth, wall, plate_left, plate_right, radius, segments=4,
                far_segments=4):
    """Counter-clockwise vertices (m) of a thin-walled die: a top plate at y = 0 from
    x = -plate_left to width + plate_right with a width x depth cavity at x in [0, width],
    walls and floor `wall` thick. The near (x = 0) cavity edge is rounded by `radius` in
    `segments` chords. The far edge (x = width), which the shoe's flat feet slide over
    with powder under them, is cut by `far_segments` chords of the same radius (1: a 45
    deg chamfer): under a foot a round closes to a gap thinner than 0.1 mm over its last
    1.1 mm (at radius 6 mm), where a powder particle was pinched and Newton failed (run
    E of docs/demo_notes.md); a chamfer's wedge closes at 45 deg, wider than the two friction angles
    (2 atan 0.3 = 33 deg) that would jam powder in it."""
    left_edge = rounded_corner((0.0, 0.0), (1.0, 0.0), (0.0, -1.0), radius, segments)
    right_edge = rounded_corner((width, 0.0), (0.0, 1.0), (1.0, 0.0), radius, far_segments)
    top = [(-plate_left, 0.0), *left_edge, (0.0, -depth), (width, -depth), *right_edge,
           (width + plate_right, 0.0)]
    bottom = [(width + plate_right, -wall), (width + wall, -wall), (width + wall, -depth - wall),
              (-wall, -depth - wall), (-wall, -wall), (-plate_left, -wall)]
    # clockwise as listed (top from left to right, then back underneath): reverse
    return np.array((top + bottom)[::-1])


def shoe_points(x_back, inner_width, height, wall, lift, spacing):
    """Particles of the shoe's two walls (a box open at the bottom and the top): grids
    `wall` thick, `height` tall, their bottoms `lift` above the die plate."""
    walls = [pfem.Body.rectangle("w", (x, lift), (wall, height), spacing, pfem.Rigid()).points
             for x in (x_back - wall, x_back + inner_width)]
    return np.concatenate(walls)


# -- fill ratio -------------------------------------------------------------------------
def clip_polygons(polygons, counts, normal, offset):
    """Sutherland-Hodgman clip of polygons (M, K, 2) with `counts` vertices each against
    the half-plane normal . x <= offset: (M, 2K, 2) vertices and their counts."""
    m, k, _ = polygons.shape
    index = np.arange(k)
    valid = index[None, :] < counts[:, None]
    nxt = np.where(index[None, :] + 1 < counts[:, None], index[None, :] + 1, 0)
    p = polygons
    q = np.take_along_axis(polygons, nxt[..., None], axis=1)
    sp, sq = p @ normal - offset, q @ normal - offset
    p_in, q_in = sp <= 0.0, sq <= 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(sp != sq, sp / (sp - sq), 0.0)
    cut = p + t[..., None] * (q - p)
    # each edge p -> q emits p if p is inside, then the crossing point if it crosses
    emit = np.stack([valid & p_in, valid & (p_in != q_in)], axis=2).reshape(m, 2 * k)
    points = np.stack([p, cut], axis=2).reshape(m, 2 * k, 2)
    order = np.argsort(~emit, axis=1, kind="stable")
    return np.take_along_axis(points, order[..., None], axis=1), emit.sum(axis=1)


def area_inside_box(triangles, lower, upper):
    """Total area (m^2) of the triangles (M, 3, 2) inside the box lower <= x <= upper:
    each triangle clipped exactly by the box's four half-planes (shoelace areas)."""
    polygons, counts = triangles, np.full(len(triangles), 3)
    for normal, offset in (((-1, 0), -lower[0]), ((1, 0), upper[0]),
                           ((0, -1), -lower[1]), ((0, 1), upper[1])):
        polygons, counts = clip_polygons(polygons, counts, np.array(normal, float), offset)
    k = polygons.shape[1]
    index = np.arange(k)
    nxt = np.where(index[None, :] + 1 < counts[:, None], index[None, :] + 1, 0)
    q = np.take_along_axis(polygons, nxt[..., None], axis=1)
    cross = polygons[..., 0] * q[..., 1] - polygons[..., 1] * q[..., 0]
    cross = np.where(index[None, :] < counts[:, None], cross, 0.0)
    return float(np.abs(0.5 * cross.sum(axis=1)).sum())


def fill_ratio(x, powder_cells, width, depth):
    """Powder area inside the cavity [0, width] x [-depth, 0] over the cavity area."""
    inside = area_inside_box(x[powder_cells], (0.0, -depth), (width, 0.0))
    return inside / (width * depth)


# -- the scene --------------------------------------------------------------------------
def make_scene(args, spacing):
    """Die (rigid, fixed), shoe (rigid, slides in +x from beside the die over the cavity)
    and the powder resting on the die plate inside the shoe. Returns the scene and the
    shoe's motion (times in s, lengths in m)."""
    width, depth = CAVITY["width"], CAVITY["depth"]
    wall = max(2.0 * spacing, 4 * MM)
    shoe_width = args.shoe_width
    # the shoe starts with its front wall's inner face 3 spacings before the cavity's
    # rounded edge (radius 2 spacings): the powder starts on the flat plate
    front = -3.0 * spacing
    back = front - shoe_width
    # it stops when its back wall has cleared the cavity by a spacing
    travel = width + spacing - (back - wall)
    plate_left = -(back - wall) + 2 * wall
    plate_right = travel + 2.0 * wall + 10 * MM
    die = pfem.Body.polygon("die", die_outline(width, depth, wall, plate_left, plate_right,
                                               radius=args.edge_radius * spacing,
                                               far_segments=FAR_EDGE[args.far_edge]), spacing,
                      pfem.Rigid())
    lift = args.lift * spacing
    shoe = pfem.Body.from_points("shoe", shoe_points(back, shoe_width, args.fill_height + 10 * MM,
                                                     wall, lift, spacing),
                                 pfem.Rigid(), spacing=spacing)
    dwell, speed, ramp = args.dwell, args.shoe_speed, SHOE_RAMP
    stop = dwell + 0.5 * ramp + travel / speed
    shoe.prescribe(velocity=lambda t: (shoe_velocity(t, dwell, ramp, stop, speed), 0.0))
    material = pfem.DruckerPrager(E=args.E, nu=0.3, rho=args.rho, cohesion=args.cohesion,
                                  friction_angle=args.friction_angle)
    gap = 0.25 * spacing                                # clear of the shoe walls
    powder = pfem.Body.rectangle("powder", (back + gap, 0.0),
                                 (shoe_width - 2.0 * gap, args.fill_height), spacing, material)
    scene = pfem.Scene([die, shoe, powder], gravity=(0.0, -G),
                       contact=pfem.Contact(friction=args.wall_friction,
                                            penalty_factor=args.penalty_factor))
    # times at which the shoe's front wall (inner face) reaches the cavity's near and far
    # edges (the whole mouth under the open bottom), and its back wall (inner face) the
    # near and the far edge (the strike-off's end)
    def reach(x0, x):
        return dwell + 0.5 * ramp + (x - x0) / speed
    return scene, dict(dwell=dwell, ramp=ramp, stop=stop, travel=travel, wall_thickness=wall,
                       lift=lift, t_front_in=reach(front, 0.0),
                       t_front_out=reach(front, width),
                       t_back_in=reach(back, 0.0),
                       t_back_out=reach(back, width))


def shoe_velocity(t, dwell, ramp, stop, speed):
    """Shoe speed (m/s): at rest until `dwell`, up to `speed` linearly over `ramp` (an
    abrupt start shears the powder under the wall feet in one step), at rest from `stop`."""
    return 0.0 if t >= stop else speed * float(np.clip((t - dwell) / ramp, 0.0, 1.0))


def shoe_offset(t, dwell, ramp, stop, speed):
    """x displacement of the shoe at time t (m): the integral of shoe_velocity."""
    def integral(s):
        s = np.clip(s - dwell, 0.0, None)
        return speed * np.where(s < ramp, 0.5 * s**2 / ramp, s - 0.5 * ramp)
    return float(integral(min(t, stop)))


# -- measurements -----------------------------------------------------------------------
def measure(sim):
    """Rank 0, from the last alpha shapes: fill ratio, powder mesh area (m^2), free powder
    particles, and the powder particles inside the die's and the shoe's material with
    the depth of the deepest (m). Penalty contact always leaves a small penetration
    (g = p h / E_p), so `inside_die` counts particles in contact too; a particle that went
    through a wall sits deeper than half a spacing (`through_die`, `through_shoe`), and
    `through_free` counts those that were free (in no powder triangle: the core flies
    them ballistically and they take part in no contact). Also the mean x of the powder
    particles (m) and the height of the highest powder particle over the cavity's mouth
    (0 <= x <= width; m above the plate, -inf if none)."""
    x = sim.particles.x
    (die, die_off), (shoe, shoe_off), (powder, powder_off) = (
        (sim.alpha_shape(n), sim.particles.offsets[i]) for i, n in enumerate(NAMES))
    rows = np.arange(len(x))[sim.particles.body_slice(NAMES.index("powder"))]
    h = sim.particles.h[rows]
    free = np.isin(rows, powder.isolated + powder_off)
    depths = {}
    for name, (tool, off) in (("die", (die, die_off)), ("shoe", (shoe, shoe_off))):
        edges = tool.boundary_edges + off
        inside = particles_inside_body(x, tool.cells + off, edges,
                                       tool.boundary_particles + off, x[rows])
        depth = np.zeros(len(rows))
        depth[inside] = _distance_to_segments(x[rows][inside], x[edges[:, 0]], x[edges[:, 1]])
        depths[name] = (inside, depth)
    inside, depth = depths["die"]
    through = (depth > 0.5 * h) | (depths["shoe"][1] > 0.5 * h)
    cells = powder.cells + powder_off
    over = (x[rows, 0] >= 0.0) & (x[rows, 0] <= CAVITY["width"])
    return dict(fill=fill_ratio(x, cells, CAVITY["width"], CAVITY["depth"]),
                powder_x=float(x[rows, 0].mean()),
                top_over_cavity=float(x[rows][over, 1].max()) if over.any() else -np.inf,
                powder_area=float(_triangle_areas(x[cells]).sum()),
                free=int(len(powder.isolated)), inside_die=int(inside.sum()),
                depth=float(depth.max()),
                shoe_depth=float(depths["shoe"][1].max()),
                through_die=int(np.sum(depth > 0.5 * h)),
                through_shoe=int(np.sum(depths["shoe"][1] > 0.5 * h)),
                through_free=int(np.sum(through & free)))


def _distance_to_segments(points, a, b):
    """(P,) distance of each point to the nearest of the segments a-b (S, 2) each (m)."""
    if len(points) == 0:
        return np.zeros(0)
    d = b - a
    t = np.einsum("psd,sd->ps", points[:, None, :] - a[None], d) / np.einsum("sd,sd->s", d, d)
    foot = a[None] + np.clip(t, 0.0, 1.0)[..., None] * d[None]
    return np.linalg.norm(points[:, None, :] - foot, axis=2).min(axis=1)


def _triangle_areas(tri):
    d1, d2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    return 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])


def max_drop(fill):
    """Largest fall of the fill ratio below its running maximum (0 for a monotone rise)."""
    return float(np.max(np.maximum.accumulate(fill) - fill))


# -- pictures ---------------------------------------------------------------------------
def _draw(ax, frame, vmax):
    """Die and shoe as grey triangles, the powder coloured by its speed (mm/s), free
    powder particles as red dots. Returns the powder's colour mappable."""
    from matplotlib.collections import PolyCollection
    from matplotlib.tri import Triangulation

    x, cells, body = frame["x"] / MM, frame["cells"], frame["body"]
    owner = body[cells[:, 0]]
    for index, colour in ((0, "0.6"), (1, "0.35")):
        tools = cells[owner == index]
        ax.add_collection(PolyCollection(x[tools], facecolors=colour, edgecolors=colour,
                                         lw=0.3))
    powder = cells[owner == NAMES.index("powder")]
    speed = np.linalg.norm(frame["v"], axis=1) / MM
    shade = None
    if len(powder):
        tri = Triangulation(x[:, 0], x[:, 1], powder)
        shade = ax.tripcolor(tri, speed, shading="gouraud", cmap="viridis", vmin=0.0, vmax=vmax)
        ax.triplot(tri, lw=0.2, color="k", alpha=0.35)
    free = frame["free"]
    if len(free):
        ax.plot(x[free, 0], x[free, 1], "r.", ms=3)
    ax.set_aspect("equal")
    return shade


def _view(ax, frames):
    """Axes limits: the tools at the start and the end, the die's long plate cut short."""
    tools = np.concatenate([f["x"][f["body"] < 2] for f in frames[:1] + frames[-1:]]) / MM
    shoe = np.concatenate([f["x"][f["body"] == 1] for f in frames[:1] + frames[-1:]]) / MM
    ax.set_xlim(tools[:, 0].min() - 2, shoe[:, 0].max() + 10)
    ax.set_ylim(tools[:, 1].min() - 2, tools[:, 1].max() + 2)


def plot_snapshots(path, frames, times, vmax):
    """PNG: the frames nearest to `times`, one panel each."""
    plt = pyplot()

    picked = [min(frames, key=lambda f: abs(f["t"] - t)) for t in times]
    rows = (len(picked) + 1) // 2
    fig, axes = plt.subplots(rows, 2, figsize=(10, 2.9 * rows), constrained_layout=True,
                             sharex=True, sharey=True, squeeze=False)
    for ax, frame in zip(axes.ravel(), picked):
        shade = _draw(ax, frame, vmax)
        _view(ax, frames)
        ax.set_title(f"t = {frame['t']:.3f} s, fill ratio {frame['fill']:.3f}", fontsize=10)
    for ax in axes[:, 0]:
        ax.set_ylabel("y (mm)")
    for ax in axes[-1]:
        ax.set_xlabel("x (mm)")
    if shade is not None:
        fig.colorbar(shade, ax=axes, label="powder speed (mm/s)", shrink=0.6)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def plot_fill(path, h, dwell, stop):
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    ax.plot(h["t"], h["fill"], lw=1.8, label="fill ratio (powder area in cavity / cavity area)")
    ax.axvspan(dwell, min(stop, h["t"][-1]), color="0.9", label="shoe moving")
    ax.axhline(1.0, color="k", lw=0.6, ls=":")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("fill ratio")
    ax.set_ylim(0.0, 1.05)
    ax.set_title("die filling: fill ratio against time")
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=150)
    plt.close(fig)


def animate(path, frames, vmax):
    """GIF of the powder speed, one frame per stored snapshot (matplotlib + Pillow)."""
    plt = pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter

    fig, ax = plt.subplots(figsize=(7, 3.2))
    fig.subplots_adjust(left=0.09, right=0.97, bottom=0.15, top=0.9)

    def show(i):
        ax.clear()
        _draw(ax, frames[i], vmax)
        _view(ax, frames)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_title(f"powder speed (0 to {vmax:.0f} mm/s), t = {frames[i]['t']:.3f} s, "
                     f"fill {frames[i]['fill']:.2f}", fontsize=9)

    FuncAnimation(fig, show, frames=len(frames)).save(path, writer=PillowWriter(fps=10), dpi=72)
    plt.close(fig)


# -- the run ----------------------------------------------------------------------------
def main(argv=None):
    parser = demo_parser(__doc__.splitlines()[0], out="results/die_filling")
    parser.add_argument("--spacing", type=float, default=3 * MM, help="particle spacing (m)")
    parser.add_argument("--dt", type=float, default=None,
                        help="time step (s); default 2e-3")
    parser.add_argument("--t-end", type=float, default=None,
                        help="end time (s); default: the shoe's stop + 0.05 s, --quick: "
                             "the shoe's front wall at the cavity's far edge (the filling, "
                             "without the strike-off)")
    parser.add_argument("--fill-height", type=float, default=30 * MM,
                        help="height of the powder bed in the shoe (m)")
    parser.add_argument("--shoe-width", type=float, default=40 * MM,
                        help="inner width of the shoe (m); the cavity is 20 mm wide")
    parser.add_argument("--dwell", type=float, default=0.02,
                        help="time the shoe rests beside the die before it starts (s)")
    parser.add_argument("--shoe-speed", type=float, default=0.1, help="shoe speed (m/s)")
    parser.add_argument("--lift", type=float, default=0.0,
                        help="height of the shoe walls' feet above the die plate (spacings)")
    parser.add_argument("--edge-radius", type=float, default=2.0,
                        help="radius of the cavity's rounded edges (spacings)")
    parser.add_argument("--solver", choices=("mumps", "superlu_dist"), default=None,
                        help="parallel LU of the Newton steps: SuperLU_DIST (the default on "
                             "more than one rank: its runs repeat to the last digit, MUMPS's "
                             "do not, and its 2-rank full run completed where four with MUMPS "
                             "stopped) or MUMPS")
    parser.add_argument("--far-edge", choices=tuple(FAR_EDGE), default="round",
                        help="the cavity's far edge, which the shoe's feet slide over with "
                             "powder under them: a 45 deg chamfer or a round (4 chords)")
    parser.add_argument("--E", type=float, default=1e6, help="powder Young's modulus (Pa)")
    parser.add_argument("--rho", type=float, default=1500.0, help="powder density (kg/m^3)")
    parser.add_argument("--cohesion", type=float, default=100.0, help="powder cohesion (Pa)")
    parser.add_argument("--friction-angle", type=float, default=30.0,
                        help="powder internal friction angle (degrees)")
    parser.add_argument("--wall-friction", type=float, default=0.3,
                        help="Coulomb friction coefficient powder-die and powder-shoe")
    parser.add_argument("--penalty-factor", type=float, default=10.0,
                        help="contact penalty / powder E")
    # 0.7 damped the ringing of a column landing in the cavity (docs/demo_notes.md)
    parser.add_argument("--gamma", type=float, default=0.7,
                        help="Newmark gamma, beta = (gamma + 1/2)^2 / 4")
    args = parse(parser, argv, checks=[
        (lambda a: 0 < a.spacing <= 4 * MM, "--spacing must be in (0, 4e-3] m"),
        (lambda a: a.dt is None or a.dt > 0, "--dt must be > 0"),
        (lambda a: a.t_end is None or a.t_end > 0, "--t-end must be > 0"),
        (lambda a: a.fill_height > 0, "--fill-height must be > 0"),
        (lambda a: a.shoe_width >= CAVITY["width"],
         "--shoe-width must be >= the cavity width, 0.02 m"),
        (lambda a: a.dwell >= 0, "--dwell must be >= 0"),
        (lambda a: a.shoe_speed > 0, "--shoe-speed must be > 0"),
        (lambda a: 0 <= a.lift <= 5, "--lift must be in [0, 5] spacings"),
        (lambda a: 0 < a.edge_radius <= 3, "--edge-radius must be in (0, 3] spacings"),
        (lambda a: a.E > 0, "--E must be > 0"),
        (lambda a: a.rho > 0, "--rho must be > 0"),
        (lambda a: a.cohesion >= 0, "--cohesion must be >= 0"),
        (lambda a: 0 <= a.friction_angle < 90, "--friction-angle must be in [0, 90) degrees"),
        (lambda a: a.wall_friction >= 0, "--wall-friction must be >= 0"),
        (lambda a: a.penalty_factor > 0, "--penalty-factor must be > 0"),
        (lambda a: 0.5 <= a.gamma <= 1.0, "--gamma must be in [0.5, 1]"),
        (lambda a: a.output_every >= 0, "--output-every must be >= 0")])
    spacing = 3 * MM if args.quick else args.spacing
    dt = args.dt or 2e-3
    comm = MPI.COMM_WORLD
    out = Path(args.out)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)

    scene, motion = make_scene(args, spacing)
    t_end = args.t_end or (motion["t_front_out"] if args.quick else motion["stop"] + 0.05)
    gamma = args.gamma
    sim = pfem.Simulation(scene, dt=dt, gamma=gamma, beta=(gamma + 0.5) ** 2 / 4,
                          max_retries=6, progress=not args.quiet,
                          petsc_options={"snes_max_it": 60, **solver_options(args.solver, comm)},
                          checkpoint_every=args.checkpoint_every, checkpoint_dir=out)
    if args.restart:        # histories below then cover the resumed part of the run
        resume(sim, args.restart, t_end)
    frame_every = max(1, int(round(0.005 / dt)))
    rows, frames = [], []

    def frame(sim, fill):
        powder, offset = sim.alpha_shape("powder"), sim.particles.offsets[NAMES.index("powder")]
        return dict(t=sim.time, x=sim.particles.x.copy(), v=sim.particles.v.copy(),
                    body=sim.particles.body, cells=sim.current_cells(),
                    free=powder.isolated + offset, fill=fill)

    def record(sim, rec):
        m = sim.on_rank0(lambda: measure(sim))
        rows.append(dict(t=rec.t, fill=m["fill"], powder_area=m["powder_area"],
                         powder_x=m["powder_x"], top_over_cavity=m["top_over_cavity"],
                         free_particles=m["free"], inside_die=m["inside_die"],
                         penetration=m["depth"], through_die=m["through_die"],
                         shoe_penetration=m["shoe_depth"], through_shoe=m["through_shoe"],
                         through_free=m["through_free"],
                         shoe_x=shoe_offset(rec.t, motion["dwell"], motion["ramp"],
                                            motion["stop"], args.shoe_speed),
                         kinetic=rec.kinetic_energy, strain=rec.strain_energy,
                         contact=rec.contact_energy, external_work=rec.external_work,
                         newton=rec.newton_iterations, retries=rec.retries, dt=rec.dt))
        if comm.rank == 0 and (sim.step_index % frame_every == 0 or not frames):
            frames.append(frame(sim, m["fill"]))

    if comm.rank == 0:
        frames.append(dict(t=0.0, x=sim.particles.x.copy(), v=sim.particles.v.copy(),
                           body=sim.particles.body, cells=sim.current_cells(),
                           free=np.zeros(0, np.int64), fill=0.0))
    try:
        wall = run_with_output(sim, t_end, record, out, args.output_every, comm)
    except pfem.StepFailed:
        # keep the measured history of a run that stopped (the same on every rank)
        if comm.rank == 0 and rows:
            write_rows(out / "die_filling.csv", rows)
        raise

    h = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    area0 = float(np.prod(np.ptp(scene.bodies[2].points, axis=0)))
    result = dict(
        fill_final=float(h["fill"][-1]), fill_max=float(h["fill"].max()),
        fill_max_drop=max_drop(h["fill"]),
        fill_at_strike_off=float(np.interp(motion["t_back_out"], h["t"], h["fill"])),
        powder_area_change=float(h["powder_area"][-1] / area0 - 1.0),
        # the powder's meshed mass int rho dA since the first step (what remeshing added)
        powder_mass_change=sim.mass_balance("powder"),
        top_over_cavity_final=float(h["top_over_cavity"][-1]),
        free_max=int(h["free_particles"].max()), inside_die_max=int(h["inside_die"].max()),
        penetration_max=float(h["penetration"].max()),
        through_die_max=int(h["through_die"].max()),
        shoe_penetration_max=float(h["shoe_penetration"].max()),
        through_shoe_max=int(h["through_shoe"].max()),
        through_free_max=int(h["through_free"].max()),
        through_final=int(h["through_die"][-1] + h["through_shoe"][-1]),
        newton_median=float(np.median(h["newton"])), newton_max=int(h["newton"].max()),
        retries=int(h["retries"].sum()), steps=sim.step_index, wall=wall, ranks=comm.size,
        spacing=spacing, dt=dt, t_end=t_end, history=h, **motion)

    write_history_csv(out / "history.csv", sim.history, comm)
    if comm.rank == 0:
        write_rows(out / "die_filling.csv", rows)
        vmax = max(float(np.percentile(np.linalg.norm(f["v"][f["body"] == 2], axis=1), 99))
                   for f in frames) / MM or 1.0
        plot_fill(out / "fill_ratio.png", h, motion["dwell"], motion["stop"])
        times = (0.0, 0.5 * (motion["t_front_in"] + motion["t_back_in"]),
                 motion["t_back_in"], 0.5 * (motion["t_back_in"] + motion["t_back_out"]),
                 motion["t_back_out"], t_end)
        plot_snapshots(out / "snapshots.png", frames, times, vmax)
        animate(out / "die_filling.gif", frames, vmax)
        r = result
        print(f"die filling: spacing {spacing * 1e3:g} mm, dt {dt:g} s, cohesion "
              f"{args.cohesion:g} Pa, friction angle {args.friction_angle:g} deg, wall "
              f"friction {args.wall_friction:g}; shoe rests {motion['dwell']:g} s, then "
              f"{args.shoe_speed:g} m/s until t = {motion['stop']:.3f} s\n"
              f"  fill ratio: {r['fill_at_strike_off']:.3f} when the back wall leaves the cavity, final "
              f"{r['fill_final']:.3f} (max {r['fill_max']:.3f}, largest drop below the "
              f"running max {r['fill_max_drop']:.4f})\n"
              f"  powder mesh area change {100 * r['powder_area_change']:+.2f} %, mass (its particles') "
              f"{100 * r['powder_mass_change']:+.2f} %; free "
              f"particles at most {r['free_max']}; in contact inside the die at most "
              f"{r['inside_die_max']}, deepest {r['penetration_max'] * 1e3:.3f} mm (shoe "
              f"{r['shoe_penetration_max'] * 1e3:.3f} mm), through a wall (deeper than h/2) "
              f"of the die {r['through_die_max']}, of the shoe {r['through_shoe_max']} "
              f"({r['through_free_max']} of them free), at the end {r['through_final']}\n"
              f"  Newton iterations per step median {r['newton_median']:.0f} (max "
              f"{r['newton_max']}); {r['retries']} dt halvings; {r['steps']} steps in "
              f"{wall:.1f} s on {comm.size} rank(s); results in {out}/")
    return result


def solver_options(solver, comm):
    """PETSc options of the LU solver. MUMPS factorises in parallel with a dynamic
    schedule: two 2-rank runs of this demo differed from the first step on (1e-13
    relative in the energies; the same runs with SuperLU_DIST, and with MUMPS on 1 rank,
    repeat to the last digit), and a realisation's round-off grows where the powder
    flows. On 1 rank the default (MUMPS or PETSc's LU) is kept."""
    if solver is None:
        solver = "superlu_dist"
    if solver == "mumps" or comm.size == 1:
        return {}
    return {"pc_factor_mat_solver_type": solver}


def write_rows(path, rows):
    """The per-step measurements (list of dicts with the same keys) as a CSV table."""
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(list(rows[0]))
        writer.writerows([list(r.values()) for r in rows])



if __name__ == "__main__":
    run_demo(main)
