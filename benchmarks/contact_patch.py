"""Contact patch test (issue 4, check 1): two elastic blocks with non-matching spacings.

Set-up: lower block [0, 1] x [0, 0.5], upper block [0, 1] x [0.5, 1], both LinearElastic
E = 1e6 Pa, nu = 0.3; the lower block on rollers at y = 0 (fix components (1,)), both
blocks with x fixed at x = 0 (components (0,)), a uniform follower pressure p = 1e3 Pa on
the top of the upper block (body.pressure), frictionless default Contact (penalty 100 E),
quasi-static, the load ramped in 2 steps, remeshed every step. The exact solution is a
uniform stress sigma_yy = -p in both blocks (same material: same lateral strain, no slip),
so the interface pressure must be p everywhere.

Measured per interface face (the particles of each block at y = 0.5 initially):
pressure_i = |contact force on particle i| / tributary length (half the adjacent face
edges, current positions; the end particles get half an edge), from
sim.contact_state()["particle_forces"]. Its max deviation from p over the interior
(all face particles but the two end particles) and over all face particles; the total
force (support reaction of the lower block) against p * 1 m; the max penetration
(-gap of the active interface elements) over the spacing.

Cases: spacings (lower, upper) = (0.1, 0.0625) [ratio 1.6], (0.0625, 0.1), and the matching
(0.1, 0.1), and the 1.6 case with a 10 x penalty.

Diagnosis (the end deviations): for the 1.6 case the script lists every interface element
near both ends (slave, master edge, projection xi, gap, normal traction, tributary L_c),
the face particles that are slave of no element, the master edges no element uses, and
the tributary length the core gives the corner slaves (pfem_dolfinx/simulation.py,
Simulation._interface_lengths). It then reruns the 1.6 case with two candidate core fixes
applied *inside this script only* (monkeypatched, nothing in pfem_dolfinx is edited):

  fix T ("tributary"): a slave's tributary length counts only its own boundary edges that
      face the master edge (edge normal . master normal < -0.1), so a corner particle no
      longer gets half of the block's vertical side edge;
  fix C ("completion"): after the core has built the interface mesh, every boundary
      particle of a contact face is also tried against the boundary edges of the other
      body incident to its neighbours of that body within the anticipation distance
      (same tests 4, 5 and gap window as the core), so the strip elements the contact
      Delaunay misses next to a corner are restored;
  and both together.

Writes results/contact_patch.{json,md} (contact_patch_quick.* with --quick: the 1.6 case
and the matching case, no swapped case). Serial (1 rank).
"""
import argparse
import contextlib
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

import pfem_dolfinx as pfem
import pfem_dolfinx.simulation as psim
from pfem_dolfinx.contact import interface as itf

HERE = Path(__file__).resolve().parent
E, NU, P = 1.0e6, 0.3, 1.0e3
Y_INTERFACE = 0.5


# -- the set-up ------------------------------------------------------------------------
def patch_simulation(h_lower, h_upper, steps=2, penalty_factor=100.0):
    mat = pfem.LinearElastic(E=E, nu=NU, rho=1000.0)
    lower = pfem.Body.rectangle("lower", (0.0, 0.0), (1.0, 0.5), h_lower, mat)
    upper = pfem.Body.rectangle("upper", (0.0, 0.5), (1.0, 0.5), h_upper, mat)
    lower.fix(lambda x: x[:, 1] < 1e-9, (1,))
    lower.fix(lambda x: x[:, 0] < 1e-9, (0,))
    upper.fix(lambda x: x[:, 0] < 1e-9, (0,))
    upper.pressure(lambda x: x[:, 1] > 1.0 - 1e-9, lambda t: P * min(t, 1.0))
    scene = pfem.Scene([lower, upper], contact=pfem.Contact(penalty_factor=penalty_factor))
    sim = pfem.Simulation(scene, dt=1.0 / steps, quasi_static=True, progress=False)
    return sim


def face(sim, body):
    """Global ids of a block's interface-face particles (initially at y = 0.5), by x."""
    p = sim.particles
    rows = np.arange(p.offsets[body], p.offsets[body + 1])
    ids = rows[np.abs(p.x0[rows, 1] - Y_INTERFACE) < 1e-9]
    return ids[np.argsort(p.x0[ids, 0])]


def face_pressure(sim, ids, forces):
    """(x, pressure, tributary) of the face particles: |F| / tributary length."""
    x = sim.particles.x[ids]
    seg = np.linalg.norm(np.diff(x, axis=0), axis=1)
    trib = np.zeros(len(ids))
    trib[:-1] += 0.5 * seg
    trib[1:] += 0.5 * seg
    return x[:, 0], np.linalg.norm(forces[ids], axis=1) / trib, trib


def measure(sim):
    cs = sim.contact_state()
    forces = cs["particle_forces"]
    out = dict(newton_iterations=[r.newton_iterations for r in sim.history],
               retries=[r.retries for r in sim.history])
    total = sim.reaction("lower")[1]
    out["total_force"] = float(total)
    out["total_force_rel_error"] = float(total / (P * 1.0) - 1.0)
    # the follower pressure acts on the current (laterally stretched) top: P = p * width
    xu = sim.positions("upper")[np.abs(sim.particles.x0[sim._body_rows("upper"), 1] - 1.0) < 1e-9, 0]
    out["top_width"] = float(xu.max() - xu.min())
    out["total_force_vs_p_times_current_width"] = float(total / (P * out["top_width"]) - 1.0)
    out["contact_force_on_lower"] = sim.contact_force("lower", "upper").tolist()
    active = cs["active"]
    pen = float(-cs["gap"][active].min()) if active.any() else 0.0
    h = [b.spacing for b in sim.scene.bodies]
    out["max_penetration"] = pen
    out["max_penetration_over_fine_spacing"] = pen / min(h)
    out["max_penetration_over_coarse_spacing"] = pen / max(h)
    out["n_interface_elements"] = int(len(cs["slave"]))
    out["n_active_elements"] = int(active.sum())
    for body, name in ((0, "lower"), (1, "upper")):
        ids = face(sim, body)
        x, pr, trib = face_pressure(sim, ids, forces)
        dev = pr / P - 1.0
        out[name] = dict(
            spacing=sim.scene.bodies[body].spacing, n_face_particles=len(ids),
            x=x.tolist(), pressure=pr.tolist(), deviation=dev.tolist(),
            max_dev_interior=float(np.abs(dev[1:-1]).max()),
            max_dev_all=float(np.abs(dev).max()),
            end_dev=[float(dev[0]), float(dev[-1])],
            second_dev=[float(dev[1]), float(dev[-2])],
            max_dev_interior_without_2nd=float(np.abs(dev[2:-2]).max()))
    return out


def run_case(h_lower, h_upper, **kw):
    t0 = time.perf_counter()
    sim = patch_simulation(h_lower, h_upper, **kw)
    sim.run(1.0)
    res = measure(sim)
    res["wall_s"] = time.perf_counter() - t0
    return sim, res


# -- diagnosis ---------------------------------------------------------------------------
def element_table(sim, x_window):
    """Interface elements whose slave lies within x_window of either end."""
    cs = sim.contact_state()
    I = sim.problem.contact.interface
    lc = {tuple(n): (l, h) for n, l, h in zip(I.nodes.tolist(), I.tributary_length,
                                             I.characteristic_length)}
    p = sim.particles
    X = p.x
    nodes = np.column_stack([cs["slave"], cs["master_edge"]])
    rows = []
    for k in np.argsort(X[nodes[:, 0], 0]):
        s, q1, q2 = (int(v) for v in nodes[k])
        if min(X[s, 0], 1.0 - X[s, 0]) > x_window:
            continue
        t = X[q2] - X[q1]
        xi = float(np.dot(X[s] - X[q1], t) / np.dot(t, t))
        L, hc = lc[(s, q1, q2)]
        rows.append(dict(slave=s, slave_body=["lower", "upper"][p.body[s]],
                         slave_x0=float(p.x0[s, 0]),
                         master=[q1, q2], master_x0=[float(p.x0[q1, 0]), float(p.x0[q2, 0])],
                         xi=xi, gap=float(cs["gap"][k]),
                         normal_traction=float(cs["normal_traction"][k]),
                         active=bool(cs["active"][k]), tributary_Lc=float(L), h_c=float(hc)))
    return rows


def coverage(sim):
    """Face particles that are slave of no element; face edges no element uses as master."""
    cs = sim.contact_state()
    slaves = set(cs["slave"].tolist())
    masters = {tuple(sorted(e)) for e in cs["master_edge"].tolist()}
    out = {}
    for body, name in ((0, "lower"), (1, "upper")):
        ids = face(sim, body)
        x0 = sim.particles.x0[ids, 0]
        edges = [tuple(sorted((int(a), int(b)))) for a, b in zip(ids[:-1], ids[1:])]
        out[name] = dict(
            never_slave_x0=[float(x) for i, x in zip(ids, x0) if int(i) not in slaves],
            unused_master_edges_x0=[[float(sim.particles.x0[a, 0]), float(sim.particles.x0[b, 0])]
                                    for a, b in edges if (a, b) not in masters])
    return out


def corner_tributaries(sim):
    """The core's per-particle tributary (half the incident boundary edges, ALL edges) at
    the four interface corners, against the face-only value."""
    p = sim.particles
    edges = np.concatenate([t.boundary_edges + off for t, off in sim._triangulation])
    length = np.linalg.norm(p.x[edges[:, 1]] - p.x[edges[:, 0]], axis=1)
    trib = np.zeros(len(p.x))
    np.add.at(trib, edges.ravel(), np.repeat(0.5 * length, 2))
    out = []
    for body, name in ((0, "lower"), (1, "upper")):
        ids = face(sim, body)
        for i in (ids[0], ids[-1]):
            out.append(dict(body=name, particle=int(i), x0=float(p.x0[i, 0]),
                            core_tributary=float(trib[i]),
                            face_tributary=float(0.5 * sim.scene.bodies[body].spacing)))
    return out


def diagnose_delaunay(sim):
    """The contact Delaunay (shrunk boundary particles, as interface.py builds it) next to
    the x = 0 corner: which triangles replace the missing strip triangle."""
    p = sim.particles
    edges = np.concatenate([t.boundary_edges + off for t, off in sim._triangulation])
    normals = np.concatenate([t.edge_normals for t, _ in sim._triangulation])
    boundary = np.unique(edges)
    off = itf.shrink_offsets(len(p.x), edges, normals, itf.DEFAULT_SHRINK_RATIO * p.h)
    pts = p.x[boundary] + off[boundary]
    simplices, _ = itf._delaunay(pts)
    tri = boundary[simplices]
    xs = p.x[tri]
    near = (xs[:, :, 0].max(axis=1) < 0.2) & (np.abs(xs[:, :, 1] - Y_INTERFACE).max(axis=1) < 0.15)
    bodies = p.body[tri]
    rows = []
    for t in tri[near & (bodies.min(axis=1) != bodies.max(axis=1))]:
        rows.append(dict(particles=t.tolist(), bodies=[["lower", "upper"][b] for b in p.body[t]],
                         x0=p.x0[t].round(4).tolist()))
    return rows


# -- candidate core fixes, applied by monkeypatching (experiments only) -------------------
def tributary_fix(self, nodes, pair, edges):
    """Fix T: Simulation._interface_lengths with a per-element tributary made of the
    slave's incident boundary edges that face the master edge."""
    p = self.particles
    normals = np.concatenate([t.edge_normals for t, _ in self._triangulation])
    length = np.linalg.norm(p.x[edges[:, 1]] - p.x[edges[:, 0]], axis=1)
    slave = nodes[:, 0]
    d = p.x[nodes[:, 2]] - p.x[nodes[:, 1]]
    t = d / np.linalg.norm(d, axis=1)[:, None]
    n_master = np.column_stack([t[:, 1], -t[:, 0]])
    trib = np.zeros(len(nodes))
    for end in (0, 1):       # edges incident to the slave: edges[:, end] == slave
        order = np.argsort(edges[:, end], kind="stable")
        srt = edges[order, end]
        lo, hi = np.searchsorted(srt, slave, "left"), np.searchsorted(srt, slave, "right")
        for k in range(len(nodes)):      # a handful of edges per slave (diagnostic code)
            for e in order[lo[k]:hi[k]]:
                if normals[e] @ n_master[k] < -itf.NORMAL_OPPOSITION:
                    trib[k] += 0.5 * length[e]
    count = np.bincount(slave, minlength=len(p.x))
    spacing = np.array([b.spacing for b in self.scene.bodies])
    h_c = 0.5 * (spacing[pair[:, 0]] + spacing[pair[:, 1]])
    return h_c, 0.5 * trib / np.maximum(count[slave], 1)


def completed_interface_elements(original):
    """Fix C: the core's elements plus, for every contact-face boundary particle, the
    boundary edges of the other body incident to that body's particles within the
    anticipation distance, filtered by the core's tests 4 and 5 and gap window."""
    def wrapped(points, body_id, boundary_edges, edge_normals, h, contact_alpha, pairs=None,
                **kw):
        mesh = original(points, body_id, boundary_edges, edge_normals, h, contact_alpha,
                        pairs, **kw)
        if len(mesh) == 0:
            return mesh
        pts = np.asarray(points, float)
        body_id = np.asarray(body_id)
        h = np.broadcast_to(np.asarray(h, float), (len(pts),))
        edges = np.asarray(boundary_edges, np.int64).reshape(-1, 2)
        normals = np.asarray(edge_normals, float).reshape(-1, 2)
        tng = pts[edges[:, 1]] - pts[edges[:, 0]]
        rev = tng[:, 1] * normals[:, 0] - tng[:, 0] * normals[:, 1] < 0.0
        edges = np.where(rev[:, None], edges[:, ::-1], edges)
        nodal = itf.boundary_nodal_normals(len(pts), edges, normals)
        # only particles of bodies that already have interface elements with each other
        face_ids = np.unique(np.concatenate([mesh.slave, mesh.master_edge.ravel()]))
        tree = cKDTree(pts[face_ids])
        reach = contact_alpha * float(h[face_ids].max())
        cand = []
        for k, i in enumerate(face_ids):
            for j in tree.query_ball_point(pts[i], reach):
                q = face_ids[j]
                if body_id[q] == body_id[i]:
                    continue
                for e in np.flatnonzero((edges[:, 0] == q) | (edges[:, 1] == q)):
                    cand.append((i, e))
        cand = np.unique(np.array(cand, np.int64).reshape(-1, 2), axis=0)
        slave, e = cand[:, 0], cand[:, 1]
        q1, q2 = edges[e, 0], edges[e, 1]
        seg = pts[q2] - pts[q1]
        L = np.linalg.norm(seg, axis=1)
        t = seg / L[:, None]
        n = np.column_stack([t[:, 1], -t[:, 0]])
        rel = pts[slave] - pts[q1]
        gap = np.einsum("ed,ed->e", n, rel)
        xi = np.einsum("ed,ed->e", t, rel) / L
        h_el = (h[slave] + h[q1] + h[q2]) / 3.0
        keep = ((gap >= -contact_alpha * h_el) & (gap <= contact_alpha * h_el)
                & (np.einsum("ed,ed->e", n, nodal[slave]) < -itf.NORMAL_OPPOSITION)
                & (xi >= -itf.DEFAULT_PROJECTION_TOLERANCE)
                & (xi <= 1.0 + itf.DEFAULT_PROJECTION_TOLERANCE))
        have = set(zip(mesh.slave.tolist(), mesh.edge_index.tolist()))
        new = [k for k in np.flatnonzero(keep) if (int(slave[k]), int(e[k])) not in have]
        if not new:
            return mesh
        new = np.array(new)
        cat = lambda a, b: np.concatenate([a, b])
        merged = itf.InterfaceMesh(
            slave=cat(mesh.slave, slave[new]),
            master_edge=cat(mesh.master_edge, np.column_stack([q1, q2])[new]),
            edge_index=cat(mesh.edge_index, e[new]),
            pair=cat(mesh.pair, np.column_stack([body_id[slave], body_id[q1]])[new]),
            gap=cat(mesh.gap, gap[new]),
            projection=cat(mesh.projection, np.column_stack([1 - xi, xi])[new]),
            length=cat(mesh.length, L[new]), normal=cat(mesh.normal, n[new]),
            body_pairs=mesh.body_pairs)
        order = np.lexsort((merged.edge_index, merged.slave))
        return merged.select(order)
    return wrapped


def _oriented(points, boundary_edges, edge_normals):
    edges = np.asarray(boundary_edges, np.int64).reshape(-1, 2)
    normals = np.asarray(edge_normals, float).reshape(-1, 2)
    tng = points[edges[:, 1]] - points[edges[:, 0]]
    rev = tng[:, 1] * normals[:, 0] - tng[:, 0] * normals[:, 1] < 0.0
    return np.where(rev[:, None], edges[:, ::-1], edges), normals


def _filtered(mesh, points, body_id, h, edges, nodal, contact_alpha, slave, e):
    """The core's tests 4, 5 and gap >= -alpha h on candidates (slave, edge index); the
    mesh with the new elements appended (sorted by slave, edge)."""
    cand = np.unique(np.column_stack([slave, e]).astype(np.int64).reshape(-1, 2), axis=0)
    slave, e = cand[:, 0], cand[:, 1]
    q1, q2 = edges[e, 0], edges[e, 1]
    seg = points[q2] - points[q1]
    L = np.linalg.norm(seg, axis=1)
    t = seg / L[:, None]
    n = np.column_stack([t[:, 1], -t[:, 0]])
    rel = points[slave] - points[q1]
    gap = np.einsum("ed,ed->e", n, rel)
    xi = np.einsum("ed,ed->e", t, rel) / L
    h_el = (h[slave] + h[q1] + h[q2]) / 3.0
    keep = ((body_id[slave] != body_id[q1]) & (gap >= -contact_alpha * h_el)
            & (np.einsum("ed,ed->e", n, nodal[slave]) < -itf.NORMAL_OPPOSITION)
            & (xi >= -itf.DEFAULT_PROJECTION_TOLERANCE)
            & (xi <= 1.0 + itf.DEFAULT_PROJECTION_TOLERANCE))
    have = set(zip(mesh.slave.tolist(), mesh.edge_index.tolist()))
    new = np.array([k for k in np.flatnonzero(keep) if (int(slave[k]), int(e[k])) not in have],
                   np.int64)
    if not new.size:
        return mesh
    cat = np.concatenate
    merged = itf.InterfaceMesh(
        slave=cat([mesh.slave, slave[new]]),
        master_edge=cat([mesh.master_edge, np.column_stack([q1, q2])[new]]),
        edge_index=cat([mesh.edge_index, e[new]]),
        pair=cat([mesh.pair, np.column_stack([body_id[slave], body_id[q1]])[new]]),
        gap=cat([mesh.gap, gap[new]]),
        projection=cat([mesh.projection, np.column_stack([1 - xi, xi])[new]]),
        length=cat([mesh.length, L[new]]), normal=cat([mesh.normal, n[new]]),
        body_pairs=mesh.body_pairs)
    return merged.select(np.lexsort((merged.edge_index, merged.slave)))


def delaunay_neighbour_elements(original):
    """Fix C1, the proposed core change in interface.interface_elements: besides the
    master edge opposite P in each kept interface triangle, try P against every boundary
    edge of the other body incident to P's other-body vertices in that triangle
    (``_incident_edges``, as the coincident route already does); tests 4, 5 decide. The
    contact Delaunay is rebuilt here exactly as the core builds it (shrunk, deduplicated
    boundary particles; half-longest-edge alpha test; multi-body triangles)."""
    def wrapped(points, body_id, boundary_edges, edge_normals, h, contact_alpha, pairs=None,
                **kw):
        mesh = original(points, body_id, boundary_edges, edge_normals, h, contact_alpha,
                        pairs, **kw)
        if len(mesh) == 0:
            return mesh
        pts = np.asarray(points, float)
        body_id = np.asarray(body_id).astype(np.int64)
        n_points = len(pts)
        h = np.broadcast_to(np.asarray(h, float), (n_points,))
        edges, normals = _oriented(pts, boundary_edges, edge_normals)
        nodal = itf.boundary_nodal_normals(n_points, edges, normals)
        boundary = np.unique(edges)
        cand = boundary[np.isin(body_id[boundary], mesh.body_pairs.ravel())]
        offsets = itf.shrink_offsets(n_points, edges, normals, itf.DEFAULT_SHRINK_RATIO * h)
        tri_pts = pts[cand] + offsets[cand]
        rep, _ = itf._coincident_representatives(
            tri_pts, itf.DEFAULT_COINCIDENCE_TOLERANCE * h[cand])
        uniq = np.flatnonzero(rep == np.arange(rep.size))
        simplices, _ = itf._delaunay(tri_pts[uniq])
        if not simplices.size:
            return mesh
        local = uniq[simplices]
        tri = cand[local]
        size = 0.5 * np.sqrt(itf.edge_lengths_squared(tri_pts, local).max(axis=1))
        bt = body_id[tri]
        multi = (bt[:, 0] != bt[:, 1]) | (bt[:, 1] != bt[:, 2])
        tri = tri[multi & (size < contact_alpha * h[tri].mean(axis=1))]
        slaves, edge_ids = [], []
        for k in range(3):
            for m in (1, 2):
                p, q = tri[:, k], tri[:, (k + m) % 3]
                other = body_id[p] != body_id[q]
                row, e = itf._incident_edges(edges, q[other], n_points)
                slaves.append(p[other][row])
                edge_ids.append(e)
        return _filtered(mesh, pts, body_id, h, edges, nodal, contact_alpha,
                         np.concatenate(slaves), np.concatenate(edge_ids))
    return wrapped


@contextlib.contextmanager
def core_fixes(tributary=False, completion=None):
    """completion: None, "delaunay" (fix C1) or "kdtree" (fix C2)."""
    saved = psim.Simulation._interface_lengths, psim.interface_elements
    try:
        if tributary:
            psim.Simulation._interface_lengths = tributary_fix
        if completion == "delaunay":
            psim.interface_elements = delaunay_neighbour_elements(saved[1])
        elif completion == "kdtree":
            psim.interface_elements = completed_interface_elements(saved[1])
        yield
    finally:
        psim.Simulation._interface_lengths, psim.interface_elements = saved


# -- report --------------------------------------------------------------------------------
def core_version():
    """md5 of the core sources this run used (the core may change between runs)."""
    import hashlib
    root = Path(pfem.__file__).resolve().parent
    return {str(f.relative_to(root)): hashlib.md5(f.read_bytes()).hexdigest()[:12]
            for f in sorted(root.rglob("*.py"))}


def case_row(label, r):
    lo, up = r["lower"], r["upper"]
    return (f"| {label} | {r['total_force_rel_error']:+.1e} ({r['total_force_vs_p_times_current_width']:+.0e}) | {r['max_penetration']:.2e} "
            f"({100 * r['max_penetration_over_coarse_spacing']:.4f} % of coarse h) | "
            f"{100 * up['max_dev_interior']:.1f} / {100 * up['max_dev_all']:.1f} | "
            f"{100 * lo['max_dev_interior']:.1f} / {100 * lo['max_dev_all']:.1f} | "
            f"{100 * up['max_dev_interior_without_2nd']:.1f} / {100 * lo['max_dev_interior_without_2nd']:.1f} | "
            f"{r['newton_iterations']} |")


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    cases = [("1.6: lower 0.1, upper 0.0625", 0.1, 0.0625),
             ("matching 0.1 / 0.1", 0.1, 0.1)]
    if not args.quick:
        cases.insert(1, ("1.6 swapped: lower 0.0625, upper 0.1", 0.0625, 0.1))
        cases.append(("1.6, penalty x10 (1000 E)", 0.1, 0.0625, 1000.0))
    results, sims = {}, {}
    failed = {}
    for label, hl, hu, *pf in cases:
        try:
            sims[label], results[label] = run_case(hl, hu, **(dict(penalty_factor=pf[0]) if pf else {}))
        except pfem.StepFailed as exc:       # reported, not hidden
            failed[label] = str(exc)
            print(f"| {label} | StepFailed: {exc} |", flush=True)
            continue
        print(case_row(label, results[label]), flush=True)
    main_label = cases[0][0]
    sim = sims[main_label]
    diagnosis = dict(elements_near_ends=element_table(sim, 0.13), coverage=coverage(sim),
                     corner_tributaries=corner_tributaries(sim),
                     contact_delaunay_near_x0=diagnose_delaunay(sim))
    experiments = {}
    for label, kw in () if args.quick else (("fix T (tributary)", dict(tributary=True)),
                      ("fix C1 (Delaunay-neighbour completion)", dict(completion="delaunay")),
                      ("fix C2 (KD-tree completion)", dict(completion="kdtree")),
                      ("fix T + C1", dict(tributary=True, completion="delaunay"))):
        with core_fixes(**kw):
            s, r = run_case(0.1, 0.0625)
            if label.startswith("fix C1"):
                r["coverage"] = coverage(s)
                r["elements_near_ends"] = element_table(s, 0.13)
        experiments[label] = r
        print(case_row(label, r), flush=True)
        if not args.quick:
            with core_fixes(**kw):
                _, r2 = run_case(0.0625, 0.1)
            experiments[label + ", swapped"] = r2
            print(case_row(label + ", swapped", r2), flush=True)

    stem = "contact_patch_quick" if args.quick else "contact_patch"
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / f"{stem}.json").write_text(json.dumps(dict(
        setup=dict(E=E, nu=NU, p=P, blocks="1 x 0.5 each", steps=2, penalty_factor=100.0),
        cases=results, diagnosis=diagnosis, experiments=experiments,
        core_md5=core_version()), indent=1))
    header = ("| case | total force / (p * 1 m) - 1 (/ (p * current top width) - 1) | max penetration | upper dev interior / all (%) "
              "| lower dev interior / all (%) | upper / lower dev without 2 ends each side (%) "
              "| Newton per step |\n|---|---|---|---|---|---|---|")
    md = [f"# Contact patch test (issue 4, check 1)\n",
          "Two blocks 1 x 0.5, E = 1e6 Pa, nu = 0.3, p = 1e3 Pa on top, quasi-static (2 load "
          "steps), default penalty (100 E). Pressure per face particle = |contact force| / "
          "tributary length; deviation from p. 'interior' = all face particles but the two "
          "end particles.\n", "## Core as is\n", header]
    md += [case_row(k, v) for k, v in results.items()]
    md += ["\n## Per-particle pressure / p - 1, 1.6 case (core as is)\n"]
    for name in ("lower", "upper"):
        r = results[main_label][name]
        md.append(f"{name} (h = {r['spacing']}): " + ", ".join(
            f"{x:.4f}: {100 * d:+.1f}%" for x, d in zip(r["x"], r["deviation"])) + "\n")
    md += ["## Interface elements near the ends (1.6 case, last step)\n",
           "| slave (body, x0) | master edge x0 | xi | gap | t_N | L_c | active |",
           "|---|---|---|---|---|---|---|"]
    for e in diagnosis["elements_near_ends"]:
        md.append(f"| {e['slave']} ({e['slave_body']}, {e['slave_x0']:.4f}) | "
                  f"{e['master_x0'][0]:.4f}-{e['master_x0'][1]:.4f} | {e['xi']:.3f} | "
                  f"{e['gap']:.2e} | {e['normal_traction']:.0f} | {e['tributary_Lc']:.4f} | "
                  f"{e['active']} |")
    cov = diagnosis["coverage"]
    md += ["", f"Face particles that are slave of no element: lower {cov['lower']['never_slave_x0']}, "
               f"upper {cov['upper']['never_slave_x0']}.",
           f"Face edges that are master of no element: lower "
           f"{cov['lower']['unused_master_edges_x0']}, upper {cov['upper']['unused_master_edges_x0']}.",
           "", "Corner tributaries (core: half of ALL incident boundary edges):"]
    md += [f"- {c['body']} x0={c['x0']}: core {c['core_tributary']:.4f}, face only "
           f"{c['face_tributary']:.4f}" for c in diagnosis["corner_tributaries"]]
    md += ["", "Contact Delaunay (shrunk boundary particles) near x = 0, multi-body triangles:"]
    md += [f"- {t['particles']} {t['bodies']} {t['x0']}" for t in diagnosis["contact_delaunay_near_x0"]]
    r0 = results[main_label]
    c1 = experiments.get("fix C1 (Delaunay-neighbour completion)")
    md += ["", "## Result\n",
           f"Core as is: max |p_i / p - 1| upper {100 * r0['upper']['max_dev_all']:.1f} %, lower "
           f"{100 * r0['lower']['max_dev_all']:.1f} % (ends included), penetration "
           f"{r0['max_penetration']:.2e}. Near each end the strip triangle of the coarse face is "
           "replaced by triangles through the side particle, so that face has no element. "
           "Fix C1 (offer each contact-Delaunay vertex the other body's faces at its triangle "
           "neighbours, contact/interface.py) removes that"
           + (f": upper {100 * c1['upper']['max_dev_all']:.1f} %, lower "
              f"{100 * c1['lower']['max_dev_all']:.1f} %" if c1 else "")
           + ". It is not in the core yet: with it the 2-rank run of demos/impact.py --quick "
           "fails at the impact (MUMPS error in the factorization; serial runs are fine), which "
           "is not understood. The rest (about 3 % where the two grids' particles coincide) is "
           "the two-pass node-to-segment weighting itself; below 2 % needs segment-to-segment "
           "(mortar) integration."]
    if failed:
        md += ["", "Runs that failed (reported, not hidden):"]
        md += [f"- {label}: {text}" for label, text in failed.items()]
    if experiments:
        md += ["\n## Candidate core fixes (monkeypatched in this script only)\n", header]
        md += [case_row(k, v) for k, v in experiments.items()]
    (out / f"{stem}.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
