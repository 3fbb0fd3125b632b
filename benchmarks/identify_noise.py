"""Experimental design of demos/identify_hardening.py: how many points of the measured
curve the identification needs at 2 % relative noise.

The linearised model at the known parameters: J = d y / d p of the platen force(s) at the
measured abscissae (central differences, relative step 1e-3, on the demo's model:
spacing 0.1, --steps model steps, the run interpolated at the abscissae like the demo's
observer), weights w_i = 1 / (noise y_i); with the noise level known the covariance of
the least-squares estimate is C = (J_w^T J_w)^-1, J_w = diag(w) J, and the 95 % half-width
of parameter k is 1.96 sqrt(C_kk) (its relative value printed, % of the known value).
Uniform abscissae: the model curve is piecewise linear between its steps, so J at any
abscissae is the interpolation of J at the steps (one run per column, any number of
points). The half-widths scale as 1 / sqrt(points) once the points outnumber the steps.

The demo's fit on the linearised model y + J (p - known), for the noise of its seeds 1-10
and of 10^4 seeds (the demo's generator; weights from the raw or, like the demo's, the
smoothed data): errors, the known value inside the 95 % interval (s^2 from the residual,
Student's t, the log-scaled b's interval in ln b), "within 5 %"; the errors of seeds 1-10
are to compare with the demo's nonlinear fits.

Also: the model curve at --steps against one at 4x the steps (the time discretisation's
error of the interpolated curve, max over the points, % of the force), which the
synthetic data do not see (they come from the same model) but a real test's would.

    python benchmarks/identify_noise.py                       # voce, 15 and 30 steps (~40 s)
    python benchmarks/identify_noise.py --case drucker-prager
"""
import argparse
import importlib.util
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem

DEMO = Path(__file__).resolve().parents[1] / "demos" / "identify_hardening.py"
spec = importlib.util.spec_from_file_location("identify_hardening", DEMO)
demo = importlib.util.module_from_spec(spec)
spec.loader.exec_module(demo)


def step_curves(case, params, steps, spacing=0.1):
    """(t, force(s) at the model's steps, t = 0 included): the demo's observer on the
    step grid itself."""
    end = 0.3 if case == "voce" else 0.03
    grid = np.linspace(0.0, end, steps + 1)
    build = demo.upsetting if case == "voce" else demo.compression
    scene, options = build(params, spacing, steps)
    y = demo.observer(case, grid)(pfem.Simulation(scene, comm=MPI.COMM_SELF, progress=False,
                                                  **options))
    return grid, y.reshape(-1, len(grid))


def at(axis, grid, curves):
    return np.concatenate([np.interp(axis, grid, c) for c in curves])


def linearised_fits(y, jac, known, log_scale, noise, seeds, smoothed, curves):
    """The demo's fit on the linearised model y + J (p - known), for the noise of each
    seed (the demo's generator; weights 1 / (noise |data|), the data smoothed like the
    demo's if `smoothed`): (errors %, known value inside the 95 % interval), arrays
    seeds x parameters."""
    import scipy.stats
    names = list(known)
    p0 = np.array([known[n] for n in names])
    t = scipy.stats.t.ppf(0.975, len(y) - len(names))
    errors, inside = [], []
    for seed in seeds:
        data = y * (1.0 + noise * np.random.default_rng(seed).standard_normal(len(y)))
        w = (demo.weights_of(data, noise, curves) if smoothed
             else 1.0 / (noise * np.abs(data)))
        a, b = w[:, None] * jac, w * (data - y)
        dp, *_ = np.linalg.lstsq(a, b, rcond=None)
        r = a @ dp - b
        std = np.sqrt(np.diag(r @ r / (len(y) - len(names)) * np.linalg.inv(a.T @ a)))
        p = p0 + dp
        half = t * std
        ok = np.where([n in log_scale for n in names],
                      np.abs(np.log(p0 / p)) <= half / p, np.abs(p - p0) <= half)
        errors.append(100.0 * dp / p0)
        inside.append(ok)
    return np.array(errors), np.array(inside)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=list(demo.CASES), default="voce")
    parser.add_argument("--noise", type=float, default=0.02)
    parser.add_argument("--steps", type=int, nargs="+", default=[15, 30])
    parser.add_argument("--points", type=int, nargs="+",
                        default=[15, 30, 60, 100, 150, 200, 300, 500, 1000])
    parser.add_argument("--design", type=int, default=600,
                        help="the demo's points: its seeds 1-10 and 10^4 seeds on the "
                             "linearised model")
    args = parser.parse_args(argv)
    known = demo.CASES[args.case][0]
    names = list(known)
    end = 0.3 if args.case == "voce" else 0.03
    for steps in args.steps:
        grid, base = step_curves(args.case, known, steps)
        columns = []
        for name in names:
            h = 1e-3 * known[name]
            up = step_curves(args.case, {**known, name: known[name] + h}, steps)[1]
            down = step_curves(args.case, {**known, name: known[name] - h}, steps)[1]
            columns.append((up - down) / (2.0 * h))
        print(f"{args.case}, {steps} model steps, {100 * args.noise:.0f} % noise: 95 % "
              "half-widths (% of the known value)")
        print(f"  {'points':>7} " + " ".join(f"{n:>18}" for n in names))
        need = {}
        for points in args.points:
            axis = np.linspace(1.0, points, points) / points * end
            y = at(axis, grid, base)
            jac = np.column_stack([at(axis, grid, c) for c in columns])
            jac /= (args.noise * y)[:, None]              # weighted: 1 / (noise y)
            std = np.sqrt(np.diag(np.linalg.inv(jac.T @ jac)))
            half = 100.0 * 1.96 * std / np.array([known[n] for n in names])
            print(f"  {points:>7} " + " ".join(f"{v:>18.2f}" for v in half))
            need = {n: max(1, int(np.ceil(points * (v / 5.0) ** 2)))
                    for n, v in zip(names, half)}
        print("  points for a 95 % half-width of 5 % (from the last row, 1 / sqrt(points)): "
              + ", ".join(f"{n} {v}" for n, v in need.items()))
        log_scale = demo.CASES[args.case][2]
        for points, seeds, smoothed in (
                (15, range(1, 11), False), (args.design, range(1, 11), False),
                (args.design, range(1, 11), True), (15, range(1, 10001), False),
                (args.design, range(1, 10001), False), (args.design, range(1, 10001), True)):
            axis = np.linspace(1.0, points, points) / points * end
            jac = np.column_stack([at(axis, grid, c) for c in columns])
            errors, inside = linearised_fits(at(axis, grid, base), jac, known, log_scale,
                                             args.noise, seeds, smoothed, len(base))
            weighting = "smoothed" if smoothed else "raw"
            if len(seeds) <= 10:
                print(f"  linearised fit, {points} points, weights from the {weighting} data, "
                      f"seeds {seeds[0]}-{seeds[-1]}: errors % (* known value outside the "
                      "95 % interval)")
                for seed, e, ok in zip(seeds, errors, inside):
                    print(f"    {seed:>3} " + " ".join(
                        f"{v:>+17.2f}{' ' if k else '*'}" for v, k in zip(e, ok)))
            else:
                print(f"  linearised fit, {points} points, weights from the {weighting} data, "
                      f"{len(seeds)} seeds: mean error % "
                      + ", ".join(f"{v:+.3f}" for v in errors.mean(axis=0))
                      + "; std % " + ", ".join(f"{v:.3f}" for v in errors.std(axis=0))
                      + "; inside the 95 % interval " + ", ".join(
                          f"{100 * v:.1f} %" for v in inside.mean(axis=0))
                      + "; within 5 % " + ", ".join(
                          f"{100 * v:.1f} %" for v in (np.abs(errors) < 5.0).mean(axis=0))
                      + f"; all within 5 % {100 * np.all(np.abs(errors) < 5.0, axis=1).mean():.1f} %"
                      + f"; all inside {100 * np.all(inside, axis=1).mean():.1f} %")
        fine_grid, fine = step_curves(args.case, known, 4 * steps)
        axis = np.linspace(1.0, 300, 300) / 300 * end
        coarse_y, fine_y = at(axis, grid, base), at(axis, fine_grid, fine)
        late = np.tile(axis >= end / steps, len(base))
        overall = np.max(np.abs(coarse_y - fine_y)) / np.max(np.abs(fine_y))
        local = np.max(np.abs(coarse_y / fine_y - 1.0)[late])
        print(f"  the {steps}-step curve against {4 * steps} steps: max |difference| "
              f"{100 * overall:.2f} % of the largest force; {100 * local:.2f} % of the local "
              "force after the first step")


if __name__ == "__main__":
    main()
