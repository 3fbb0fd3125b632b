"""Work-precision: wall time against error for every verification problem.

Each problem runs a ladder of spacings h (or time steps dt) and records the wall time of
the run and its error against a reference value:

| problem | quantity | reference | expected order |
|---|---|---|---|
| cantilever, h ladder (dt 0.01) | first peak of u_y(5, 0.5) | Richardson extrapolation of the ladder | 2 (P1, smooth) |
| cantilever, dt ladder (h 0.2, 3 s) | mean period of the tip's bending swing | Richardson extrapolation | 2 (trapezoidal Newmark: period error (omega dt)^2 / 12) |
| cantilever, dt ladder, generalized-alpha rho_inf = 1, 0.9, 0.8 | the same period | Richardson extrapolation | 2 |
| vibration energy, dt ladder (h 0.2, 2 s) | max abs(K + U - W) / max W | 0 (conservation) | 2 |
| thick cylinder (J2, quasi-static) | last carried pressure / (2/sqrt(3) sigma_y ln(b/a)), a, b the current radii | 1 | 1 |
| Prandtl punch (J2, mixed) | plateau punch pressure | (2 + pi) k | 1 |
| Cook's membrane (mixed) | u_y(48, 52) / F | 16.4326 (converged mixed/TH value) | 2, less for the corner singularity |
| incline (contact, mu 0.3), dt ladder | block acceleration | g (sin 30 - 0.3 cos 30) = 2.3558 | - (exact for rigid sliding: penalty ringing only) |
| Hertz (contact), h ladder | contact half-width | sqrt(4 P R / (pi E*)) | 1 (the edge lies between particles) |

Observed orders between consecutive levels p = ln(e_1 / e_2) / ln(s_1 / s_2) (s = h or dt)
are printed beside the expected ones. Writes results/work_precision{,_quick}.json, .md and
.png (error against wall time, log-log, one panel per problem). Run on one rank.
"""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent / "tests")]

import pfem_dolfinx as pfem  # noqa: E402
from mpi4py import MPI  # noqa: E402

from conftest import cantilever_body, tip_index  # noqa: E402

G = 9.81
INCLINE = G * (np.sin(np.radians(30.0)) - 0.3 * np.cos(np.radians(30.0)))


def timed(fn, *args, **kwargs):
    t0 = time.perf_counter()
    value = fn(*args, **kwargs)
    return value, time.perf_counter() - t0


def parabolic_minimum(t, y, window=0.04):
    """(time, value) of the vertex of the parabola fitted to the samples within
    `window` (s) of the sampled minimum: the peak of the slow bending swing without the
    sampling error of min(y) and without following the high-frequency ripple that the
    sudden load sets off (a 3-point fit at small dt does)."""
    i = int(np.argmin(y))
    near = np.abs(t - t[i]) <= window + 1e-12
    c = np.polyfit(t[near], y[near], 2)
    t_peak = -c[1] / (2 * c[0])
    return float(t_peak), float(np.polyval(c, t_peak))


def tip_history(spacing, dt, t_end, gravity=G, rho_inf=None):
    """(t, u_y(5, 0.5)) of the cantilever under gravity (m/s^2) to t_end (s), with the
    generalized-alpha rho_inf (None: the default, the trapezoidal rule)."""
    beam = cantilever_body(spacing)
    sim = pfem.Simulation(pfem.Scene([beam], gravity=(0.0, -gravity)), dt=dt, progress=False,
                          rho_inf=rho_inf, comm=MPI.COMM_SELF)
    tip = tip_index(beam)
    t, uy = [0.0], [0.0]
    while sim.time < t_end - 1e-12:
        sim.step()
        t.append(sim.time)
        uy.append(sim.displacements("beam")[tip, 1])
    return np.array(t), np.array(uy)


def cantilever_peak(spacing, dt, t_end=0.75, what="value"):
    """First peak of u_y(5, 0.5) (m), or its time (s) with what="time"."""
    t_peak, peak = parabolic_minimum(*tip_history(spacing, dt, t_end))
    return t_peak if what == "time" else peak


def cantilever_period(dt, spacing=0.2, t_end=3.0, gravity=0.01 * G, rho_inf=None):
    """Mean period (s) of the bending swing of the tip about its mean, under 1 % of g
    (small deflection: the period does not depend on the amplitude, so the time
    integrator's period error is all that dt changes), from a two-mode fit of u_y(t)."""
    return fitted_period(*tip_history(spacing, dt, t_end, gravity, rho_inf))


def fitted_period(t, u):
    """Period 2 pi / omega_1 (s) of a least-squares fit of the first two bending modes,
    u = c + sum_k a_k cos(omega_k t) + b_k sin(omega_k t), k = 1, 2 (the sudden load
    excites both; fitting only the first lets the second bias the period by an amount
    that depends on how dt resolves it). Start: omega_1 from the upward crossings of
    u - mean(u), omega_2 = 6.27 omega_1 (the Euler-Bernoulli cantilever's ratio)."""
    from scipy.optimize import least_squares
    v = u - u.mean()
    up = np.flatnonzero((v[:-1] < 0.0) & (v[1:] >= 0.0))
    crossings = t[up] - v[up] * (t[up + 1] - t[up]) / (v[up + 1] - v[up])
    omega0 = 2.0 * np.pi / np.diff(crossings).mean()

    def linear_part(omegas):
        columns = [np.ones_like(t)]
        for w in omegas:
            columns += [np.cos(w * t), np.sin(w * t)]
        basis = np.column_stack(columns)
        return basis, np.linalg.lstsq(basis, u, rcond=None)[0]

    def residual(omegas):
        basis, coef = linear_part(omegas)
        return basis @ coef - u

    fit = least_squares(residual, [omega0, 6.27 * omega0], x_scale="jac")
    return float(2.0 * np.pi / fit.x[0])


def vibration_drift(dt, spacing=0.2, t_end=2.0):
    sim = pfem.Simulation(pfem.Scene([cantilever_body(spacing)], gravity=(0.0, -G)), dt=dt,
                          progress=False, comm=MPI.COMM_SELF)
    sim.run(t_end)
    total = np.array([r.total_energy for r in sim.history])
    return float(np.abs(total).max() / max(r.external_work for r in sim.history))


def cylinder_limit(n_radial):
    """Last carried pressure over the limit pressure of the ring as deformed then,
    2/sqrt(3) sigma_y ln(b/a) with the current radii a, b (so the geometric softening
    of the expanded, thinner ring is in the reference, not in the error)."""
    from test_plasticity import SIGMA_Y, run_cylinder
    curve, sim = run_cylinder(n_radial=n_radial)
    r = np.linalg.norm(sim.positions("ring"), axis=1)
    return float(curve[-1, 0]) / (2.0 / np.sqrt(3.0) * SIGMA_Y * np.log(r.max() / r.min()))


def incline_acceleration(dt, t_end=0.5, spacing=0.05):
    """tests/test_contact.py's block on a 30 degree rigid incline (mu 0.3), here with a
    free dt: acceleration of the block's bottom from a parabola fitted after 0.05 s."""
    theta = np.radians(30.0)
    floor = pfem.Body.rectangle("floor", (-0.5, -0.2), (4.0, 0.2), 0.1, pfem.Rigid())
    block = pfem.Body.rectangle("block", (0.0, 0.0), (0.5, 0.25), spacing,
                                pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0))
    scene = pfem.Scene([floor, block], gravity=(G * np.sin(theta), -G * np.cos(theta)),
                       contact=pfem.Contact(friction=0.3))
    sim = pfem.Simulation(scene, dt=dt, gamma=0.9, beta=0.49, progress=False,
                          comm=MPI.COMM_SELF)
    bottom = np.flatnonzero(block.points[:, 1] < 1e-9)
    t, x = [0.0], [0.0]
    while sim.time < t_end - 1e-12:
        sim.step()
        t.append(sim.time)
        x.append(sim.positions("block")[bottom, 0].mean() - block.points[bottom, 0].mean())
    t, x = np.array(t), np.array(x)
    late = t >= 0.05 - 1e-12
    return 2.0 * np.polyfit(t[late], x[late], 2)[0]


def richardson(sizes, values):
    """Extrapolated value from the three finest levels (constant refinement ratio)."""
    v1, v2, v3 = values[-3:]
    r = sizes[-2] / sizes[-1]
    p = np.log(abs((v1 - v2) / (v2 - v3))) / np.log(r)
    return float(v3 + (v3 - v2) / (r**p - 1.0)), float(p)


def observed_orders(sizes, errors):
    s, e = np.asarray(sizes, float), np.abs(np.asarray(errors, float))
    with np.errstate(divide="ignore", invalid="ignore"):
        return (np.log(e[:-1] / e[1:]) / np.log(s[:-1] / s[1:])).tolist()


def ladder(name, variable, sizes, run, reference=None, relative=True, expected="-"):
    """Run `run(size)` -> value for each size; errors against `reference` (or the
    Richardson extrapolation of the ladder when reference is None)."""
    values, walls = [], []
    for s in sizes:
        value, wall = timed(run, s)
        values.append(float(value))
        walls.append(wall)
        print(f"  {name}: {variable} = {s:g}: value {value:.6g}, {wall:.2f} s", flush=True)
    note = ""
    if reference is None:
        reference, p = richardson(sizes, values)
        note = f"reference = Richardson extrapolation {reference:.6g} (order {p:.2f})"
    errors = [(v - reference) / (abs(reference) if relative and reference else 1.0)
              for v in values]
    return dict(name=name, variable=variable, sizes=list(sizes), values=values,
                wall_s=walls, reference=reference, errors=errors, note=note,
                orders=observed_orders(sizes, errors), expected_order=expected)


RHO_INF_LADDER = (1.0, 0.9, 0.8)


def rho_inf_period_ladder(rho_inf, dts):
    """The cantilever period's dt ladder with generalized-alpha rho_inf."""
    return ladder(f"cantilever period (dt), rho_inf {rho_inf:g}", "dt", dts,
                  lambda dt: cantilever_period(dt, rho_inf=rho_inf), expected="2")


def problems(quick):
    import cooks_membrane
    import hertz
    import prandtl_punch
    out = []
    hs = (0.2, 0.1, 0.05) if quick else (0.2, 0.1, 0.05, 0.025)
    out.append(ladder("cantilever (h)", "h", hs, lambda h: cantilever_peak(h, 0.01),
                      expected="2"))
    dts = (0.04, 0.02, 0.01) if quick else (0.04, 0.02, 0.01, 0.005)
    period_dts = (0.08, 0.04, 0.02) if quick else (0.08, 0.04, 0.02, 0.01)
    out.append(ladder("cantilever period (dt)", "dt", period_dts, cantilever_period,
                      expected="2"))
    for rho_inf in RHO_INF_LADDER:
        out.append(rho_inf_period_ladder(rho_inf, period_dts))
    out.append(ladder("vibration energy (dt)", "dt", dts, vibration_drift, reference=0.0,
                      relative=False, expected="2"))
    rings = (2, 4) if quick else (2, 4, 8)
    out.append(ladder("thick cylinder (h)", "h", [0.3 / n for n in rings],
                      lambda h: cylinder_limit(int(round(0.3 / h))), reference=1.0,
                      expected="1"))
    ns = (8, 16) if quick else (8, 16, 32)
    out.append(ladder("Prandtl punch (h)", "h", [prandtl_punch.A / n for n in ns],
                      lambda h: prandtl_punch.run(int(round(prandtl_punch.A / h)), "mixed",
                                                  "never", 25, MPI.COMM_SELF)["plateau_ratio"],
                      reference=1.0, expected="1"))
    cooks = (4.0, 2.0, 1.0) if quick else (4.0, 2.0, 1.0, 0.5)
    out.append(ladder("Cook's membrane (h)", "h", cooks,
                      lambda h: cooks_membrane.pfem_run(h, "mixed", MPI.COMM_SELF)["mid_edge"],
                      reference=cooks_membrane.FINEALE_REFERENCE, expected="<= 2"))
    incline_dts = (0.02, 0.01) if quick else (0.02, 0.01, 0.005)
    out.append(ladder("incline mu 0.3 (dt)", "dt", incline_dts, incline_acceleration,
                      reference=INCLINE, expected="-"))
    hertz_hs = (0.04, 0.02) if quick else (0.04, 0.02, 0.01)
    out.append(ladder("Hertz half-width (h)", "h", hertz_hs,
                      lambda h: hertz.run(h, hertz.half_disk_cloud(h))["a_edge_error"],
                      reference=0.0, relative=False, expected="1"))
    return out


def markdown(results, quick):
    md = ["# Work-precision: wall time against error" + (" (quick)" if quick else ""), "",
          "One rank, whole run of each case (set-up included). Error relative to the reference "
          "unless stated; p = observed order between consecutive levels.", "",
          "| problem | size | value | error | wall s | observed p | expected p |",
          "|---|---|---|---|---|---|---|"]
    for r in results:
        for k, s in enumerate(r["sizes"]):
            p = f"{r['orders'][k - 1]:.2f}" if k else ""
            md.append(f"| {r['name']} | {r['variable']} = {s:g} | {r['values'][k]:.6g} | "
                      f"{r['errors'][k]:+.3e} | {r['wall_s'][k]:.2f} | {p} | "
                      f"{r['expected_order'] if k == 0 else ''} |")
        if r["note"]:
            md.append(f"| {r['name']} | {r['note']} | | | | | |")
    md += ["", "Notes: the vibration row's error is the energy drift itself (conservation "
           "error, reference 0); the Hertz row's value is the half-width error a/a_Hertz - 1; "
           "the thick cylinder's value is the ratio to the limit pressure of the ring as "
           "deformed at the end (against the initial radii, 75.74, it is ~1.4 % lower: the "
           "expanded ring is thinner)."]
    return "\n".join(md) + "\n"


def plot(results, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    n = len(results)
    cols = 4
    fig, axes = plt.subplots((n + cols - 1) // cols, cols, figsize=(4 * cols, 3.4 * ((n + cols - 1) // cols)))
    for ax, r in zip(axes.ravel(), results):
        e = np.maximum(np.abs(r["errors"]), 1e-16)
        ax.loglog(r["wall_s"], e, "o-")
        for s, w, ee in zip(r["sizes"], r["wall_s"], e):
            ax.annotate(f"{r['variable']}={s:g}", (w, ee), fontsize=7, xytext=(3, 3),
                        textcoords="offset points")
        ax.set_title(r["name"], fontsize=9)
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel("|error|")
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter ladders (CI)")
    ap.add_argument("--rho-inf-rows", action="store_true",
                    help="only the generalized-alpha rows (cantilever period dt ladder for "
                         "rho_inf = 1, 0.9, 0.8), written to work_precision_rho_inf.*")
    args = ap.parse_args(argv)
    if args.rho_inf_rows:
        dts = (0.08, 0.04, 0.02) if args.quick else (0.08, 0.04, 0.02, 0.01)
        results = [rho_inf_period_ladder(rho, dts) for rho in RHO_INF_LADDER]
        stem = "work_precision_rho_inf"
    else:
        results = problems(args.quick)
        stem = "work_precision_quick" if args.quick else "work_precision"
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / f"{stem}.json").write_text(json.dumps(results, indent=1))
    (out / f"{stem}.md").write_text(markdown(results, args.quick))
    plot(results, out / f"{stem}.png")
    print(markdown(results, args.quick))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
