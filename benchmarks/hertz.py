"""Hertz line contact: an elastic cylinder on a rigid flat.

Set-up (plane strain, per unit thickness): the lower half of a disk of radius R = 1 m
(centre (0, R), flat top at y = R), LinearElastic E = 1e6 Pa, nu = 0.3, particles at the
nodes of a uniform gmsh mesh of spacing h that has a row of nodes on the symmetry line
x = 0 (the half disk is meshed as two quarters); those particles are fixed in x (the
symmetry condition without a model boundary there; it also removes the rigid rotation of
a frictionless body), nothing else is supported: the cylinder is held by the contact
alone. It touches (initially at the single particle (0, 0)) a fixed pfem.Rigid() floor,
the rectangle [-0.4, 0.4] x [-0.05, 0] with spacing h. A uniform follower pressure q on
the flat top (body.pressure) is ramped linearly over 4 quasi-static load steps
(quasi_static=True, remeshed every step) to the load P_nominal = 2 R q for a target
half-width a = 0.12 R. Frictionless default Contact (augmented Lagrangian, E_p = 10 E*).

Line search: SNES newtonls with snes_linesearch_type "l2" (the contact default). With "bt" the first load
step (a single touching particle, the whole contact zone closing in one step) used to
stall (lambda ~ 1e-2 ... 1e-4 steps, 25 iterations, SNES reason -5, failing after every
dt halving) until the interface got the merged-tributary weights, the faces next to the
Delaunay neighbours and the convex-corner rule (contact/interface.py, tributary.py):
now it converges like l2 (5, 9, 9, 7 iterations); the script still records a 4- and a
20-load-step bt run.

Analytical (Hertz, rigid flat): E* = E / (1 - nu^2), a = sqrt(4 P R / (pi E*)),
p0 = 2 P / (pi a), p(x) = p0 sqrt(1 - x^2 / a^2), with P the measured load: the floor's
support reaction (= the contact force; the follower pressure acts on the current top).

Measured on the cylinder's bottom boundary particles (sorted by x), from
sim.contact_state()["particle_forces"]: pressure p_i = F_y,i / tributary length (half the
adjacent boundary segments). Active = p_i > 1e-9 max p.
  a_edge   the contact edge on each side, by extrapolating p^2 (linear in x^2 for the
           Hertz profile) through the last two active particles to zero; the mean of the
           two sides (primary half-width);
  a_fit    least-squares fit p_i^2 = p0^2 (1 - x_i^2 / a^2) over the active particles;
  a_moment 2 sqrt(sum F x^2 / sum F - h_s^2 / 6) (for a semi-ellipse int p x^2 = P a^2 / 4;
           h_s^2 / 6 removes the bias of nodal forces against x^2, h_s the mean boundary
           segment in the contact);
  p_max    the largest particle pressure (primary peak pressure); p_centre at x = 0; p0_fit;
  t_N max  the largest element normal traction (for comparison: see the note below);
  the max penetration (-gap of active elements) / h, the particles in contact, the RMS of
  p_i - p_Hertz(x_i) over |x_i| < 0.8 a (/ p0), Newton iterations per load step.

Two resolutions h = 0.02 and 0.01 (about 12 and 24 particles across 2a), each with the
default penalty (penalty_factor 10) and ones 10 x smaller and larger (1, 100). Also, at h = 0.01, the loads for a = 0.06 R and 0.2 R (is the small offset of a discretisation
or geometry?).

Writes results/hertz.{json,md,png} (hertz_quick.* with --quick: h = 0.02 only, no
line-search and fix experiments). Serial (1 rank).
"""
import argparse
import json
import sys
import time
from pathlib import Path

import gmsh
import numpy as np

import pfem_dolfinx as pfem

HERE = Path(__file__).resolve().parent
R, E, NU = 1.0, 1.0e6, 0.3
E_STAR = E / (1.0 - NU**2)
A_TARGET = 0.12 * R
P_NOMINAL = np.pi * E_STAR * A_TARGET**2 / (4.0 * R)
Q = P_NOMINAL / (2.0 * R)
FLOOR_HALF_WIDTH, FLOOR_DEPTH = 0.4, 0.05
STEPS = 4
L2 = {"snes_linesearch_type": "l2"}


def half_disk_cloud(h):
    """Nodes of a uniform gmsh mesh of the lower half disk, with a node row on x = 0."""
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        g = gmsh.model.geo
        c, b = g.addPoint(0, R, 0), g.addPoint(0, 0, 0)
        left, right = g.addPoint(-R, R, 0), g.addPoint(R, R, 0)
        arc_l, arc_r = g.addCircleArc(left, c, b), g.addCircleArc(b, c, right)
        axis, top_l, top_r = g.addLine(b, c), g.addLine(c, left), g.addLine(right, c)
        g.addPlaneSurface([g.addCurveLoop([arc_l, axis, top_l])])
        g.addPlaneSurface([g.addCurveLoop([arc_r, top_r, -axis])])
        g.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMin", h)
        gmsh.option.setNumber("Mesh.MeshSizeMax", h)
        gmsh.model.mesh.generate(2)
        _, xyz, _ = gmsh.model.mesh.getNodes()
        return xyz.reshape(-1, 3)[:, :2].copy()
    finally:
        gmsh.finalize()


def load_for(a_target):
    """(P_nominal, q) of the Hertz load that gives the half-width a_target."""
    P = np.pi * E_STAR * a_target**2 / (4.0 * R)
    return P, P / (2.0 * R)


def hertz_simulation(h, penalty_factor=None, steps=STEPS, petsc_options=L2, cloud=None,
                     q=Q):
    pts = half_disk_cloud(h) if cloud is None else cloud
    cyl = pfem.Body.from_points("cylinder", pts, pfem.LinearElastic(E=E, nu=NU, rho=1000.0),
                                spacing=h)
    cyl.fix(lambda x: np.abs(x[:, 0]) < 1e-9, (0,))
    cyl.pressure(lambda x: x[:, 1] > R - 1e-9, lambda t: q * min(t, 1.0))
    floor = pfem.Body.rectangle("floor", (-FLOOR_HALF_WIDTH, -FLOOR_DEPTH),
                                (2 * FLOOR_HALF_WIDTH, FLOOR_DEPTH), h, pfem.Rigid())
    law = {} if penalty_factor is None else dict(penalty_factor=penalty_factor)
    scene = pfem.Scene([floor, cyl], contact=pfem.Contact(**law))
    return pfem.Simulation(scene, dt=1.0 / steps, quasi_static=True, progress=False,
                           petsc_options=petsc_options)


def analytical(P):
    a = np.sqrt(4.0 * P * R / (np.pi * E_STAR))
    return a, 2.0 * P / (np.pi * a)


def edge_side(x, p, side):
    """Half-width on one side: p^2 through the last two active particles, to zero."""
    idx = np.flatnonzero(p > 0)
    i = idx[-1] if side > 0 else idx[0]
    j = i - side
    x2_i, x2_j = x[i] ** 2, x[j] ** 2
    a2 = x2_i + p[i] ** 2 * (x2_i - x2_j) / (p[j] ** 2 - p[i] ** 2)
    nxt = i + side
    bracket = [float(abs(x[i])), float(abs(x[nxt])) if 0 <= nxt < len(x) else None]
    return float(np.sqrt(a2)), bracket


def measure(sim, q=Q):
    cs = sim.contact_state()
    F = cs["particle_forces"]
    p = sim.particles
    off = p.offsets[sim.scene.body_index("cylinder")]
    bnd = sim.boundary_particles("cylinder") + off
    X = p.x
    sel = bnd[X[bnd, 1] < 0.3 * R]
    sel = sel[np.argsort(X[sel, 0])]
    x = X[sel, 0]
    seg = np.linalg.norm(np.diff(X[sel], axis=0), axis=1)
    trib = np.zeros(len(sel))
    trib[:-1] += 0.5 * seg
    trib[1:] += 0.5 * seg
    fy = F[sel, 1]
    pr = fy / trib
    pr[pr < 1e-9 * pr.max()] = 0.0
    active = pr > 0
    P = float(abs(sim.reaction("floor")[1]))
    a_th, p0_th = analytical(P)
    a_right, br_right = edge_side(x, pr, +1)
    a_left, br_left = edge_side(x, pr, -1)
    a_edge = 0.5 * (a_right + a_left)
    A = np.column_stack([np.ones(active.sum()), -x[active] ** 2])
    coef = np.linalg.lstsq(A, pr[active] ** 2, rcond=None)[0]
    a_fit, p0_fit = float(np.sqrt(coef[0] / coef[1])), float(np.sqrt(coef[0]))
    h_s = float(seg[active[:-1] & active[1:]].mean())
    a_moment = float(2.0 * np.sqrt((fy[active] * x[active] ** 2).sum() / fy[active].sum()
                                   - h_s**2 / 6.0))
    centre = int(np.argmin(np.abs(x)))
    inner = np.abs(x) < 0.8 * a_th
    p_hertz = p0_th * np.sqrt(np.clip(1.0 - x**2 / a_th**2, 0.0, None))
    act_el = cs["active"]
    slave_body = p.body[cs["slave"]]
    cyl_index = sim.scene.body_index("cylinder")
    top = np.abs(sim.initial_positions("cylinder")[:, 1] - R) < 1e-9
    xt = sim.positions("cylinder")[top, 0]
    out = dict(
        h=float(sim.scene.bodies[cyl_index].spacing), n_particles=int(len(p.x)),
        n_cylinder_particles=int(sim.particles.offsets[cyl_index + 1] - off),
        P_nominal=float(2.0 * R * q), P_measured=P,
        P_over_q_times_current_top_width=float(P / (q * (xt.max() - xt.min()))),
        contact_force_balance=float(abs(sim.contact_force("cylinder", "floor")[1]) / P - 1.0),
        a_hertz=float(a_th), p0_hertz=float(p0_th), a_over_R=float(a_th / R),
        particles_in_contact=int(active.sum()),
        a_edge=float(a_edge), a_edge_left=a_left, a_edge_right=a_right,
        last_active_first_inactive_left=br_left, last_active_first_inactive_right=br_right,
        a_fit=a_fit, a_moment=a_moment, p0_fit=p0_fit,
        p_max=float(pr.max()), x_of_p_max=float(x[np.argmax(pr)]),
        p_centre=float(pr[centre]), x_centre=float(x[centre]),
        element_tN_max=float(cs["normal_traction"].max()),
        element_tN_max_cylinder_slaves=float(cs["normal_traction"][slave_body == cyl_index].max()),
        element_tN_max_floor_slaves=float(cs["normal_traction"][slave_body != cyl_index].max()),
        x_of_element_tN_max=float(X[cs["slave"][np.argmax(cs["normal_traction"])], 0]),
        centre_particle_is_slave=bool(np.isin(sel[centre], cs["slave"])),
        max_penetration=float(-cs["gap"][act_el].min()),
        rms_profile_error_inner=float(np.sqrt(np.mean((pr[inner] - p_hertz[inner]) ** 2)) / p0_th),
        newton_iterations=[r.newton_iterations for r in sim.history],
        augmentations=[r.contact_augmentations for r in sim.history],
        retries=[r.retries for r in sim.history], dts=[r.dt for r in sim.history],
        profile=dict(x=x[np.abs(x) < 1.6 * a_th].tolist(),
                     p=pr[np.abs(x) < 1.6 * a_th].tolist()))
    out["max_penetration_over_h"] = out["max_penetration"] / out["h"]
    for key in ("a_edge", "a_fit", "a_moment"):
        out[key + "_error"] = out[key] / a_th - 1.0
    for key in ("p_max", "p_centre", "p0_fit", "element_tN_max"):
        out[key + "_error"] = out[key] / p0_th - 1.0
    return out


def run(h, cloud, a_target=A_TARGET, **kw):
    t0 = time.perf_counter()
    q = load_for(a_target)[1]
    sim = hertz_simulation(h, cloud=cloud, q=q, **kw)
    sim.run(1.0)
    res = measure(sim, q)
    res["wall_s"] = time.perf_counter() - t0
    return res


def try_default_line_search(h, cloud, steps):
    t0 = time.perf_counter()
    try:
        res = run(h, cloud, steps=steps, petsc_options=None)
        return dict(steps=steps, converged=True, newton_iterations=res["newton_iterations"],
                    retries=res["retries"], a_edge_error=res["a_edge_error"],
                    wall_s=res["wall_s"])
    except pfem.StepFailed as exc:
        return dict(steps=steps, converged=False, error=str(exc),
                    wall_s=time.perf_counter() - t0)


def core_version():
    import hashlib
    root = Path(pfem.__file__).resolve().parent
    return {str(f.relative_to(root)): hashlib.md5(f.read_bytes()).hexdigest()[:12]
            for f in sorted(root.rglob("*.py"))}


def row(label, r):
    return (f"| {label} | {r['h']} | {r['n_cylinder_particles']} | {r['particles_in_contact']} | "
            f"{r['P_measured']:.1f} | {r['a_hertz']:.4f} | {r['a_edge']:.4f} ({100 * r['a_edge_error']:+.1f} %) | "
            f"{100 * r['a_fit_error']:+.1f} / {100 * r['a_moment_error']:+.1f} | "
            f"{r['p0_hertz']:.0f} | {r['p_max']:.0f} ({100 * r['p_max_error']:+.1f} %) | "
            f"{100 * r['p_centre_error']:+.1f} / {100 * r['p0_fit_error']:+.1f} | "
            f"{100 * r['element_tN_max_error']:+.0f} % | {100 * r['rms_profile_error_inner']:.1f} % | "
            f"{r['max_penetration_over_h']:.1e} | {r['newton_iterations']} (Uzawa {r['augmentations']}, {sum(r['retries'])} dt halvings) | "
            f"{r['wall_s']:.0f} |")


HEADER = ("| run | h | particles | in contact | P (N/m) | a Hertz | a_edge (err) | a_fit / a_moment err "
          "| p0 Hertz | p_max (err) | p_centre / p0_fit err | element t_N max err | RMS p - p_H "
          "(|x| < 0.8a) / p0 | max penetration / h | Newton per step (Uzawa updates) | wall s |\n"
          "|" + "---|" * 16)


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    resolutions = [0.02] if args.quick else [0.02, 0.01]
    runs, penalty = {}, {}
    for h in resolutions:
        cloud = half_disk_cloud(h)
        default = pfem.Contact().penalty_factor
        for pf in (default, default / 10, default * 10):
            label = f"h={h}, penalty {pf:g} E*"
            runs[label] = run(h, cloud, penalty_factor=pf)
            print(row(label, runs[label]), flush=True)
        base = runs[f"h={h}, penalty {default:g} E*"]
        for name, pf in (("/10", default / 10), ("x10", default * 10)):
            other = runs[f"h={h}, penalty {pf:g} E*"]
            penalty[f"h={h}, {name}"] = {
                k: other[k] / base[k] - 1.0
                for k in ("a_edge", "a_fit", "a_moment", "p_max", "P_measured")}
    experiments = {}
    if not args.quick:
        cloud = half_disk_cloud(0.01)
        for a_target in (0.06, 0.2):
            label = f"h=0.01, a target {a_target} R"
            experiments[label] = run(0.01, cloud, a_target=a_target)
            print(row(label, experiments[label]), flush=True)
        cloud = half_disk_cloud(0.02)
        experiments["default bt line search, 4 steps, h=0.02"] = try_default_line_search(0.02, cloud, 4)
        experiments["default bt line search, 20 steps, h=0.02"] = try_default_line_search(0.02, cloud, 20)
        for k in ("default bt line search, 4 steps, h=0.02", "default bt line search, 20 steps, h=0.02"):
            print(k, {kk: v for kk, v in experiments[k].items() if kk != "error"}, flush=True)

    stem = "hertz_quick" if args.quick else "hertz"
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    ok = {label: bool(abs(r["a_edge_error"]) < 0.05 and abs(r["p_max_error"]) < 0.05
                      and r["particles_in_contact"] >= 10) for label, r in runs.items()}
    pen_ok = {k: bool(abs(v["a_edge"]) < 0.01 and abs(v["p_max"]) < 0.01)
              for k, v in penalty.items()}
    (out / f"{stem}.json").write_text(json.dumps(dict(
        setup=dict(R=R, E=E, nu=NU, E_star=E_STAR, a_target=A_TARGET, P_nominal=P_NOMINAL,
                   q=Q, load_steps=STEPS, petsc_options=L2, floor=[-FLOOR_HALF_WIDTH,
                   FLOOR_HALF_WIDTH, -FLOOR_DEPTH, 0.0]),
        runs=runs, penalty_x10_relative_change=penalty, within_5_percent=ok,
        penalty_change_below_1_percent=pen_ok, experiments=experiments,
        core_md5=core_version()), indent=1))
    md = ["# Hertz line contact: elastic half cylinder on a rigid flat\n",
          f"R = {R} m, E = {E:g} Pa, nu = {NU}, E* = {E_STAR:.6g} Pa; target a = {A_TARGET} R "
          f"(P nominal {P_NOMINAL:.1f} N/m, q = {Q:.1f} Pa on the flat top), {STEPS} quasi-static "
          "load steps, SNES line search l2. Hertz a, p0 from the measured P (floor reaction). "
          "a_edge: p^2 extrapolated to 0 through the last two active particles (mean of both "
          "sides); p_max: the largest particle pressure F_y / tributary.\n", HEADER]
    md += [row(k, v) for k, v in runs.items()]
    md += ["\nPenalty /10 and x10 against the default, relative change:\n",
           "| resolution | a_edge | a_fit | a_moment | p_max | P |", "|---|---|---|---|---|---|"]
    md += [f"| {k} | {100 * v['a_edge']:+.2f} % | {100 * v['a_fit']:+.2f} % | "
           f"{100 * v['a_moment']:+.2f} % | {100 * v['p_max']:+.2f} % | {100 * v['P_measured']:+.3f} % |"
           for k, v in penalty.items()]
    md += ["", f"Within 5 % (a_edge and p_max) with >= 10 particles in contact: {ok}",
           f"Penalty /10 and x10 change a_edge and p_max by < 1 %: {pen_ok}"]
    for label, r in runs.items():
        md.append(f"- {label}: centre particle is a slave of an element: "
                  f"{r['centre_particle_is_slave']}; element t_N max {r['element_tN_max']:.0f} Pa "
                  f"at x = {r['x_of_element_tN_max']:+.4f} (cylinder slaves {r['element_tN_max_cylinder_slaves']:.0f}, "
                  f"floor slaves {r['element_tN_max_floor_slaves']:.0f}); edge brackets left "
                  f"{r['last_active_first_inactive_left']}, right {r['last_active_first_inactive_right']}")
    if experiments:
        md += ["\n## Experiments (l2 line search unless stated)\n",
               "a target 0.06 R and 0.2 R: other loads, to see whether the "
               "small negative offset of a scales with a / R.\n", HEADER]
        md += [row(k, v) for k, v in experiments.items() if "line search" not in k]
        for k, v in experiments.items():
            if "line search" in k:
                md.append(f"- {k}: " + ", ".join(f"{kk}={vv}" for kk, vv in v.items()))
    (out / f"{stem}.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6, 4))
        for label, r in runs.items():
            if f"penalty {pfem.Contact().penalty_factor:g} E*" in label:
                ax.plot(np.array(r["profile"]["x"]) / r["a_hertz"],
                        np.array(r["profile"]["p"]) / r["p0_hertz"], "o", ms=4, label=label)
        s = np.linspace(-1, 1, 201)
        ax.plot(s, np.sqrt(1 - s**2), "k-", label="Hertz")
        ax.set_xlabel("x / a_Hertz")
        ax.set_ylabel("p / p0_Hertz")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / f"{stem}.png", dpi=120)
    except Exception as exc:  # the plot is a convenience
        print("no plot:", exc)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
