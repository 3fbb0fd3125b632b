"""Measures and pictures of a run, from the public queries of a Simulation and plain
arrays: tables of per-step rows, areas and integrals over a body's triangles, contact
and geometry measures (chip, fill ratio, deposit profile, penetration, gaps), the
analytical references the demos compare with (Merchant, slab method, Lube et al.), and
PNG / GIF pictures of a body's field on its triangles.

Positions are in the run's length unit (m in SI runs, mm in the mm / MPa / tonne / s
runs), areas in its square, forces per unit of thickness (N/m or N/mm). The functions
of arrays work on any rank; the pictures are drawn by the rank that calls them (the
demos: rank 0, which holds the alpha shapes).
"""
import csv
from pathlib import Path

import numpy as np

from .output import pyplot
from .parallel import on_rank0

__all__ = ["columns", "step_statistics", "write_columns_csv", "triangle_areas", "cell_integral",
           "depth_inside", "area_fraction_inside", "deepest_penetration",
           "active_contact_particles", "boundary_gap", "first_trough", "merchant_forces",
           "chip_measures", "slab_force", "contact_face_width", "lube_runout",
           "area_left_of", "thickness_profile", "deposit", "plot_lines", "plot_frames",
           "animate_frames"]


# -- tables ------------------------------------------------------------------------------
def columns(rows: list[dict]) -> dict:
    """{key: (steps,) array} of a list of per-step rows (dicts with the same keys)."""
    return {k: np.array([r[k] for r in rows]) for k in rows[0]} if rows else {}


def step_statistics(table: dict) -> dict:
    """newton_median, newton_max (Newton iterations per step, of all its attempts) and
    retries (dt halvings, summed) of a table with the columns newton and retries."""
    return dict(newton_median=float(np.median(table["newton"])),
                newton_max=int(table["newton"].max()), retries=int(table["retries"].sum()))


def write_columns_csv(path, table: dict, comm):
    """CSV file `path` of a table {column: (steps,) values}: a header row of the keys, a
    row per step. Collective over comm: rank 0 writes (parent folders too)."""
    def write():
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(list(table))
            writer.writerows(np.column_stack(list(table.values())).tolist())
    on_rank0(comm, write)


# -- areas and integrals over triangles ----------------------------------------------------
def triangle_areas(x: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(M,) areas of the triangles cells (M, 3) over the points x (N, 2) (length^2)."""
    d1, d2 = x[cells[:, 1]] - x[cells[:, 0]], x[cells[:, 2]] - x[cells[:, 0]]
    return 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])


def cell_integral(x: np.ndarray, values: np.ndarray, cells: np.ndarray) -> float:
    """int f dA over the triangles `cells` (M, 3) of the points x (N, 2), f linear on each
    triangle from its vertex values (N,) (units of f times length^2)."""
    return float(np.sum(triangle_areas(x, cells) * values[cells].mean(axis=1)))


def depth_inside(points: np.ndarray, x: np.ndarray, shape) -> np.ndarray:
    """(P,) depth of each point (P, 2) inside the body meshed by `shape` (an alpha shape
    over its particles x (N, 2): cells, boundary_edges): the distance to the body's
    boundary of a point that lies in a cell, else 0 (length)."""
    tri = x[shape.cells]
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    cross = lambda u, v: u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]      # noqa: E731
    p = points[:, None]
    s = np.sign(cross(b - a, c - a))
    inside = ((s * cross(b - a, p - a) >= 0) & (s * cross(c - b, p - b) >= 0)
              & (s * cross(a - c, p - c) >= 0)).any(axis=1)
    e0, e1 = x[shape.boundary_edges[:, 0]], x[shape.boundary_edges[:, 1]]
    q, d = points[inside][:, None], e1 - e0
    t = np.clip(np.einsum("psd,sd->ps", q - e0, d) / np.einsum("sd,sd->s", d, d), 0.0, 1.0)
    depth = np.zeros(len(points))
    depth[inside] = np.linalg.norm(q - e0 - t[..., None] * d, axis=2).min(axis=1)
    return depth


def _clip(polygon: list, axis: int, bound: float, sign: int) -> list:
    """Sutherland-Hodgman: the part of `polygon` (list of points) where
    sign x[axis] <= sign bound."""
    out = []
    for p, q in zip(polygon, polygon[1:] + polygon[:1]):
        sp, sq = sign * (p[axis] - bound), sign * (q[axis] - bound)
        if sp <= 0:
            out.append(p)
        if (sp <= 0) != (sq <= 0):
            out.append(p + sp / (sp - sq) * (q - p))
    return out


def area_fraction_inside(x: np.ndarray, cells: np.ndarray, lower, upper) -> float:
    """Area of the triangles x[cells] inside the rectangle [lower, upper] (corners
    (x, y)), each triangle clipped exactly to it, over the rectangle's area (-): the
    fill ratio of a die cavity."""
    (x0, y0), (x1, y1) = lower, upper
    tri = x[cells]
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    inside = (lo[:, 0] >= x0) & (hi[:, 0] <= x1) & (lo[:, 1] >= y0) & (hi[:, 1] <= y1)
    cut = ~inside & (hi[:, 0] > x0) & (lo[:, 0] < x1) & (hi[:, 1] > y0) & (lo[:, 1] < y1)
    d1, d2 = tri[inside, 1] - tri[inside, 0], tri[inside, 2] - tri[inside, 0]
    area = (0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])).sum()
    for t in tri[cut]:
        poly = list(t)
        for axis, bound, sign in ((0, x0, -1), (0, x1, 1), (1, y0, -1), (1, y1, 1)):
            poly = _clip(poly, axis, bound, sign) if poly else poly
        if len(poly) > 2:       # the shoelace area of the clipped polygon
            px, py = np.array(poly).T
            area += 0.5 * abs(px @ np.roll(py, -1) - py @ np.roll(px, -1))
    return float(area / ((x1 - x0) * (y1 - y0)))


# -- contact -------------------------------------------------------------------------------
def deepest_penetration(sim) -> float:
    """Deepest penetration of the last step's active interface elements, -min gap
    (length; 0 without an active element). Collective (sim.contact_state)."""
    state = sim.contact_state()
    if len(state["gap"]) == 0 or not state["active"].any():
        return 0.0
    return float(max(0.0, -state["gap"][state["active"]].min()))


def active_contact_particles(sim, count: int) -> np.ndarray:
    """Sorted ids, below `count`, of the particles of the last step's active interface
    elements (slave or master face): with count = the first body's particle count, that
    body's particles in contact, as indices into its positions. Collective."""
    state = sim.contact_state()
    if "active" not in state:
        return np.zeros(0, np.int64)
    nodes = np.concatenate([state["slave"][state["active"]],
                            state["master_edge"][state["active"]].ravel()])
    return np.unique(nodes[nodes < count])


def boundary_gap(sim, first: str, second: str) -> float:
    """Least distance of the boundary particles of body `second` to the boundary
    segments of body `first`, on their last alpha shapes (length). Rank 0 (alpha_shape)."""
    x1, x2 = sim.positions(first), sim.positions(second)
    edges = sim.alpha_shape(first).boundary_edges
    a, b = x1[edges[:, 0]], x1[edges[:, 1]]
    p = x2[sim.alpha_shape(second).boundary_particles]
    t = np.clip(np.einsum("psd,sd->ps", p[:, None] - a, b - a)
                / np.einsum("sd,sd->s", b - a, b - a), 0.0, 1.0)
    return float(np.linalg.norm(p[:, None] - a - t[..., None] * (b - a), axis=2).min())


# -- histories -----------------------------------------------------------------------------
def first_trough(values: np.ndarray) -> int:
    """Index of the first local minimum of a history (the first peak of a downward
    swing); the global minimum's if it has none."""
    falling_then_rising = np.flatnonzero((values[1:-1] <= values[:-2]) & (values[1:-1] < values[2:]))
    return int(falling_then_rising[0] + 1) if len(falling_then_rising) else int(np.argmin(values))


# -- metal cutting -------------------------------------------------------------------------
def merchant_forces(depth, rake, friction, yield_stress):
    """Merchant's shear-plane cutting and thrust forces (force per thickness: stress x
    depth) on a rigid-perfectly plastic material of shear yield stress
    k = sigma_y / sqrt(3), and the shear angle (deg): phi = pi/4 + rake/2 - beta/2,
    beta = atan(mu); F_c = k d cos(beta - rake) / (sin phi cos(phi + beta - rake)),
    F_t = F_c tan(beta - rake). rake in radians."""
    beta = np.arctan(friction)
    phi = 0.25 * np.pi + 0.5 * rake - 0.5 * beta
    k = yield_stress / np.sqrt(3.0)
    cutting = k * depth * np.cos(beta - rake) / (np.sin(phi) * np.cos(phi + beta - rake))
    return cutting, cutting * np.tan(beta - rake), np.degrees(phi)


def chip_measures(x_work, meshed, surface, edge, rake_dir, contact_nodes, spacing):
    """(chip height above the free surface, tool-chip contact length along the rake face,
    chip length along the rake face, gap of the chip's end to the rake face) (length).

    x_work: (N, 2) workpiece positions; meshed: (N,) in the last alpha shape; surface: y
    of the original free surface; edge: a point of the (moving) rake-face line at the
    edge; rake_dir: unit vector up the rake face; contact_nodes: workpiece particles in
    active contact. The chip's end is its particles within one spacing (along the rake
    face) of its farthest one; their smallest distance to the rake-face line is how far
    the chip has curled away from the tool (0: it still slides on the face)."""
    chip = meshed & (x_work[:, 1] > surface)
    if not chip.any():
        return 0.0, 0.0, 0.0, 0.0
    along = (x_work - edge) @ rake_dir
    gap = (x_work - edge) @ np.array([-rake_dir[1], rake_dir[0]])   # out of the tool
    contact = float(along[contact_nodes].max()) if len(contact_nodes) else 0.0
    length = float(along[chip].max())
    end = chip & (along > length - spacing)
    return (float(x_work[chip, 1].max() - surface), contact, length,
            max(0.0, float(gap[end].min())))


# -- upsetting -----------------------------------------------------------------------------
def slab_force(reduction, face_width, friction, height, yield_stress, hardening,
               axisymmetric=False):
    """Slab-method platen force of upsetting with sliding Coulomb friction and linear
    hardening sigma_y(eps) = yield_stress + hardening eps at the homogeneous strain; h =
    h0 (1 - reduction) the current height of the initial one `height`.
    Plane strain (force per thickness): F = 2 k w (1 + mu w / (2 h)), k = sigma_y / sqrt 3,
    eps = (2 / sqrt 3) ln(h0 / h), w the full contact width `face_width`.
    Axisymmetric (force): F = sigma_y pi R^2 (1 + 2 mu R / (3 h)), eps = ln(h0 / h), R the
    contact radius `face_width`."""
    current = height * (1.0 - reduction)
    if axisymmetric:
        flow = yield_stress + hardening * np.log(height / current)
        hill = 1.0 + 2.0 * friction * face_width / (3.0 * current)
        return flow * np.pi * face_width ** 2 * hill
    strain = 2.0 / np.sqrt(3.0) * np.log(height / current)
    k = (yield_stress + hardening * strain) / np.sqrt(3.0)
    return 2.0 * k * face_width * (1.0 + friction * face_width / (2.0 * current))


def contact_face_width(x: np.ndarray, face: float, spacing: float) -> float:
    """x extent of the particles x (N, 2) within a tenth of a spacing below the platen
    face y = face: the width of a billet's contact face (length; 0 if none)."""
    on_face = x[x[:, 1] > face - 0.1 * spacing]
    return float(np.ptp(on_face[:, 0])) if len(on_face) else 0.0


# -- granular collapse ---------------------------------------------------------------------
def lube_runout(a, axisymmetric=False):
    """(L_inf - L0) / L0 of the quasi-2D column collapses of Lube, Huppert, Sparks and
    Freundt (2005, Phys. Rev. E 72, 041301) at aspect ratio a = H0 / L0: 1.2 a below
    a = 2.3, 1.9 a^(2/3) above (-); axisymmetric, (R_inf - R0) / R0 of the cylindrical
    columns of Lube, Huppert, Sparks and Hallworth (2004, J. Fluid Mech. 508, 175),
    a = H0 / R0: 1.24 a below a = 1.7, 1.6 a^(1/2) above."""
    a = np.asarray(a, dtype=float)
    if axisymmetric:
        return np.where(a < 1.7, 1.24 * a, 1.6 * np.sqrt(a))
    return np.where(a < 2.3, 1.2 * a, 1.9 * a ** (2.0 / 3.0))


def area_left_of(x, cells, edges):
    """(cells, edges): the area of each triangle left of each line x = edge (length^2).
    With its vertices sorted by x, x1 <= x2 <= x3, and A its area: 0 for c <= x1,
    A (c - x1)^2 / ((x2 - x1)(x3 - x1)) up to x2 (the tip cut off is similar to the part
    left of x2), A - A (x3 - c)^2 / ((x3 - x1)(x3 - x2)) up to x3, then A."""
    x1, x2, x3 = np.sort(x[cells, 0], axis=1).T[:, :, None]
    area = triangle_areas(x, cells)[:, None]
    c = np.asarray(edges, dtype=float)[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):     # the unused branches
        rising = area * (c - x1) ** 2 / ((x2 - x1) * (x3 - x1))
        falling = area - area * (x3 - c) ** 2 / ((x3 - x1) * (x3 - x2))
    return np.where(c <= x1, 0.0, np.where(c >= x3, area, np.where(c <= x2, rising, falling)))


def thickness_profile(x, cells, grains, spacing):
    """Deposit thickness on strips [k h, (k + 1) h), k = 0, 1, ... (length): the area of
    the cells of grains only (cells whose vertices are all `grains`, (N,) mask; not the
    layer a particle floor meshes between its rows and the grains) inside each strip,
    each cell cut exactly at the strip's edges, over h = spacing."""
    cells = cells[grains[cells].all(axis=1)]
    edges = spacing * np.arange(int(np.ceil(x[cells, 0].max(initial=0.0) / spacing)) + 2)
    return np.diff(area_left_of(x, cells, edges).sum(axis=0)) / spacing


def deposit(x, cells, grains, spacing) -> dict:
    """A granular deposit's measures (length, areas length^2): front (the far edge of the
    last strip at least one spacing thick, thickness_profile; nan if none), tip and
    height (farthest and highest meshed grain), lowest (lowest meshed grain's y), area
    of the grains' cells and base_layer, that of the cells joining grains to the other
    particles (a particle floor's rows)."""
    thin = np.flatnonzero(thickness_profile(x, cells, grains, spacing) < spacing)
    meshed = np.zeros(len(x), bool)
    meshed[cells.ravel()] = True
    meshed &= grains
    own = grains[cells]
    return dict(front=spacing * thin[0] if len(thin) else np.nan, tip=x[meshed, 0].max(),
                height=x[meshed, 1].max(), lowest=x[meshed, 1].min(),
                area=triangle_areas(x, cells[own.all(axis=1)]).sum(),
                base_layer=triangle_areas(x, cells[own.any(axis=1) & ~own.all(axis=1)]).sum())


# -- pictures ------------------------------------------------------------------------------
def _save(fig, path, dpi):
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)


def plot_lines(path, x, lines: dict, xlabel: str, ylabel: str, title: str, dashed=(),
               ylim=None, span=None):
    """PNG `path` of curves over x: lines {label: (len(x),) values}, the labels in
    `dashed` drawn dashed; span (x0, x1, label): a shaded interval."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 4.0), constrained_layout=True)
    if span is not None:
        ax.axvspan(span[0], span[1], color="0.9", label=span[2])
    for label, y in lines.items():
        ax.plot(x, y, "--" if label in dashed else "-", lw=1.4, label=label)
    ax.set(xlabel=xlabel, ylabel=ylabel, title=title)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.grid(alpha=0.3)
    ax.legend()
    _save(fig, path, 150)


def _draw_frame(ax, frame, cmap, vmin, vmax):
    """One frame: dict(x (N, 2), cells (M, 3), values (N,), and optionally title, rigid
    [(x, cells)] drawn grey, polygons [(K, 2)] drawn grey, vlines [(x, label, colour)],
    hline y, xlim, ylim). Particles in no cell are drawn as dots."""
    from matplotlib.patches import Polygon
    from matplotlib.tri import Triangulation

    for x, cells in frame.get("rigid", ()):
        ax.tripcolor(Triangulation(x[:, 0], x[:, 1], cells), facecolors=np.full(len(cells), 0.6),
                     cmap="gray", vmin=0.0, vmax=1.0)
    x = frame["x"]
    tri = Triangulation(x[:, 0], x[:, 1], frame["cells"])
    shade = ax.tripcolor(tri, frame["values"], shading="gouraud", cmap=cmap, vmin=vmin,
                         vmax=vmax)
    ax.triplot(tri, lw=0.12, color="w", alpha=0.3)
    meshed = np.zeros(len(x), bool)
    meshed[np.asarray(frame["cells"]).ravel()] = True
    if (~meshed).any():
        ax.plot(x[~meshed, 0], x[~meshed, 1], ".", color="k", ms=2)
    for outline in frame.get("polygons", ()):
        ax.add_patch(Polygon(outline, closed=True, facecolor="0.65", edgecolor="0.2", lw=0.8,
                             zorder=3))
    for at, label, colour in frame.get("vlines", ()):
        ax.axvline(at, color=colour, ls="--", label=label)
    if frame.get("vlines"):
        ax.legend(fontsize=8, loc="upper right")
    if "hline" in frame:
        ax.axhline(frame["hline"], color="0.5", lw=0.8, ls=":")
    ax.set_aspect("equal")
    if "xlim" in frame:
        ax.set_xlim(*frame["xlim"])
    if "ylim" in frame:
        ax.set_ylim(*frame["ylim"])
    ax.set_title(frame.get("title", ""), fontsize=9, loc="left")
    return shade


def plot_frames(path, frames: list, label: str, cmap="inferno", vmin=0.0, vmax=None,
                columns=1, title="", panel_size=(8.0, 2.5), xlabel="x", ylabel="y"):
    """PNG `path` of frames (_draw_frame: points, cells, vertex values and what is drawn
    around them) on a common colour scale [vmin, vmax] (vmax: the frames' largest value),
    `columns` panels a row, the colour bar labelled `label`."""
    plt = pyplot()
    vmax = vmax if vmax is not None else max(float(f["values"].max()) for f in frames) or 1.0
    rows = (len(frames) + columns - 1) // columns
    fig, axes = plt.subplots(rows, columns, squeeze=False, constrained_layout=True,
                             figsize=(panel_size[0] * columns, panel_size[1] * rows + 0.6))
    for ax, frame in zip(axes.ravel(), frames):
        shade = _draw_frame(ax, frame, cmap, vmin, vmax)
    for ax in axes.ravel()[len(frames):]:
        ax.set_axis_off()
    axes[-1, 0].set_xlabel(xlabel)
    axes[-1, 0].set_ylabel(ylabel)
    fig.colorbar(shade, ax=list(axes.ravel()), label=label, shrink=0.8)
    fig.suptitle(title)
    _save(fig, path, 130)


def animate_frames(path, frames: list, cmap="inferno", vmin=0.0, vmax=None, fps=8):
    """GIF `path` of frames (_draw_frame) on a common colour scale (matplotlib + Pillow);
    nothing without frames."""
    if not frames:
        return
    plt = pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter

    vmax = vmax if vmax is not None else max(float(f["values"].max()) for f in frames) or 1.0
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.12, top=0.92)

    def show(i):
        ax.clear()
        _draw_frame(ax, frames[i], cmap, vmin, vmax)
        return []

    FuncAnimation(fig, show, frames=len(frames)).save(path, writer=PillowWriter(fps=fps), dpi=72)
    plt.close(fig)
