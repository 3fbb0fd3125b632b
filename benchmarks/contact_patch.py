"""Contact patch test: two elastic blocks with non-matching spacings.

Set-up: lower block [0, 1] x [0, 0.5], upper block [0, 1] x [0.5, 1], both LinearElastic
E = 1e6 Pa, nu = 0.3; the lower block on rollers at y = 0 (fix components (1,)), both
blocks with x fixed at x = 0 (components (0,)), a uniform follower pressure p = 1e3 Pa on
the top of the upper block (body.pressure), frictionless default Contact (augmented
Lagrangian, E_p = 10 E*, E* = E / (2 (1 - nu^2)) for two equal blocks),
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
(0.1, 0.1), and the 1.6 case with the penalty x10 and /10.

Also listed for the 1.6 case: the interface elements near both ends (slave, master edge,
projection xi, gap, normal traction, integration length L_c = the slave's tributary in the
merged particles of both faces, contact/tributary.py) and the face particles that are
slave of no element / face edges that are master of no element.

History (the results before the fix, measured with this script on the earlier core):
half-tributary two-pass weights and the contact Delaunay's strip only gave
36 % / 16 % (upper / lower, 1.6 case) at the ends, where the coarse face's strip triangle
next to the corner was missing; offering each slave the faces at its Delaunay
neighbours (now rule 3 of docs/method.md, section 4.1) left 2.9 % / 1.8 % at the particles
where the two grids coincide (x = 0, 0.5, 1), the two-pass weighting itself. The merged
tributaries make the two-pass scheme exact for a uniform pressure.

Writes results/contact_patch.{json,md} (contact_patch_quick.* with --quick: the 1.6 case
and the matching case). Serial (1 rank).
"""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import pfem_dolfinx as pfem

HERE = Path(__file__).resolve().parent
E, NU, P = 1.0e6, 0.3, 1.0e3
Y_INTERFACE = 0.5


# -- the set-up ------------------------------------------------------------------------
def patch_simulation(h_lower, h_upper, steps=2, penalty_factor=None):
    mat = pfem.LinearElastic(E=E, nu=NU, rho=1000.0)
    lower = pfem.Body.rectangle("lower", (0.0, 0.0), (1.0, 0.5), h_lower, mat)
    upper = pfem.Body.rectangle("upper", (0.0, 0.5), (1.0, 0.5), h_upper, mat)
    lower.fix(lambda x: x[:, 1] < 1e-9, (1,))
    lower.fix(lambda x: x[:, 0] < 1e-9, (0,))
    upper.fix(lambda x: x[:, 0] < 1e-9, (0,))
    upper.pressure(lambda x: x[:, 1] > 1.0 - 1e-9, lambda t: P * min(t, 1.0))
    law = {} if penalty_factor is None else dict(penalty_factor=penalty_factor)
    scene = pfem.Scene([lower, upper], contact=pfem.Contact(**law))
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
    xu = sim.positions("upper")[np.abs(sim.initial_positions("upper")[:, 1] - 1.0) < 1e-9, 0]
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


# -- report --------------------------------------------------------------------------------
def core_version():
    """md5 of the core sources this run used (the core may change between runs)."""
    import hashlib
    root = Path(pfem.__file__).resolve().parent
    return {str(f.relative_to(root)): hashlib.md5(f.read_bytes()).hexdigest()[:12]
            for f in sorted(root.rglob("*.py"))}


def case_row(label, r):
    lo, up = r["lower"], r["upper"]
    pct = lambda v: f"{100 * v:.1e}"
    return (f"| {label} | {r['total_force_rel_error']:+.1e} ({r['total_force_vs_p_times_current_width']:+.0e}) | {r['max_penetration']:.2e} "
            f"({100 * r['max_penetration_over_coarse_spacing']:.4f} % of coarse h) | "
            f"{pct(up['max_dev_interior'])} / {pct(up['max_dev_all'])} | "
            f"{pct(lo['max_dev_interior'])} / {pct(lo['max_dev_all'])} | "
            f"{pct(up['max_dev_interior_without_2nd'])} / {pct(lo['max_dev_interior_without_2nd'])} | "
            f"{r['newton_iterations']} | {r['wall_s']:.1f} |")


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    cases = [("1.6: lower 0.1, upper 0.0625", 0.1, 0.0625, {}),
             ("matching 0.1 / 0.1", 0.1, 0.1, {})]
    if not args.quick:
        cases[1:1] = [("1.6 swapped: lower 0.0625, upper 0.1", 0.0625, 0.1, {}),
                      ("1.6, penalty x10", 0.1, 0.0625, dict(penalty_factor=100.0)),
                      ("1.6, penalty /10", 0.1, 0.0625, dict(penalty_factor=1.0)),
                      ("1.6, 8 load steps", 0.1, 0.0625, dict(steps=8)),
                      ("ratio 1.6 finer: lower 0.05, upper 0.03125", 0.05, 0.03125, {}),
                      ("ratio 1.3: lower 0.1, upper 0.077", 0.1, 0.077, {})]
    results, sims, failed = {}, {}, {}
    for label, hl, hu, kw in cases:
        try:
            sims[label], results[label] = run_case(hl, hu, **kw)
        except pfem.StepFailed as exc:       # reported, not hidden
            failed[label] = str(exc)
            print(f"| {label} | StepFailed: {exc} |", flush=True)
            continue
        print(case_row(label, results[label]), flush=True)
    main_label = cases[0][0]
    sim = sims[main_label]
    diagnosis = dict(elements_near_ends=element_table(sim, 0.13), coverage=coverage(sim))

    stem = "contact_patch_quick" if args.quick else "contact_patch"
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / f"{stem}.json").write_text(json.dumps(dict(
        setup=dict(E=E, nu=NU, p=P, blocks="1 x 0.5 each", steps=2,
                   penalty_factor=pfem.Contact().penalty_factor),
        cases=results, diagnosis=diagnosis, failed=failed, core_md5=core_version()), indent=1))
    header = ("| case | total force / (p * 1 m) - 1 (/ (p * current top width) - 1) | max penetration | upper dev interior / all (%) "
              "| lower dev interior / all (%) | upper / lower dev without 2 ends each side (%) "
              "| Newton per step | wall s |\n|---|---|---|---|---|---|---|---|")
    md = ["# Contact patch test\n",
          "Two blocks 1 x 0.5, E = 1e6 Pa, nu = 0.3, p = 1e3 Pa on top, quasi-static (2 load "
          "steps unless stated), default augmented-Lagrangian contact. Pressure per face particle = "
          "|contact force| / tributary length; deviation from p. 'interior' = all face "
          "particles but the two end particles. The penetration after the Uzawa updates is "
          "at most 1 % of h_c, the mean spacing of the two faces.\n", header]
    md += [case_row(k, v) for k, v in results.items()]
    md += ["\n## Per-particle pressure / p - 1, 1.6 case\n"]
    for name in ("lower", "upper"):
        r = results[main_label][name]
        md.append(f"{name} (h = {r['spacing']}): " + ", ".join(
            f"{x:.4f}: {100 * d:+.1e}%" for x, d in zip(r["x"], r["deviation"])) + "\n")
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
           f"{cov['lower']['unused_master_edges_x0']}, upper {cov['upper']['unused_master_edges_x0']}."]
    worst = max(max(r["upper"]["max_dev_all"], r["lower"]["max_dev_all"]) for r in results.values())
    pen = max(r["max_penetration_over_fine_spacing"] for r in results.values())
    md += ["", "## Result\n",
           f"Largest |p_i / p - 1| over all face particles of all cases: {worst:.1e} "
           f"(target: 2 %); largest penetration {100 * pen:.4f} % of the finer spacing (target: "
           "1 %). Before (same script, earlier core): 36 % / 16 % at the ends with the contact "
           "Delaunay's strip only, 2.9 % / 1.8 % at the coincident particles once every face "
           "particle had its elements; see the module docstring."]
    if failed:
        md += ["", "Runs that failed (reported, not hidden):"]
        md += [f"- {label}: {text}" for label, text in failed.items()]
    (out / f"{stem}.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
