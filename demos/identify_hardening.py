"""Identification of material parameters from a measured force curve (pfem.identify).

Case "voce" (default): plane-strain upsetting of a J2 steel billet, 1 x 1 mm (per mm of
depth), between frictionless rigid platens. By symmetry the quarter x >= 0, y >= 0 is
modelled (rollers on both symmetry lines); the top platen moves down at 0.5 mm/s to a
30 % height reduction, quasi-static. E = 210 GPa, nu = 0.3 are known; the Voce hardening
sigma_y = sigma_0 + (sigma_s - sigma_0)(1 - exp(-b eps_p)) is not: yield_stress
sigma_0, saturation_stress sigma_s (MPa) and saturation_rate b are identified from the
platen force F(reduction) (N per mm of depth; frictionless upsetting is homogeneous,
F = (2 / sqrt 3) sigma_y(eps_p) w, w the current width).

Case "drucker-prager": two half specimens of a Drucker-Prager soil (1 m high, 1 m wide,
E = 20 MPa, nu = 0.3, psi = 0) compressed side by side by one frictionless rigid platen
to 3 % axial strain, one unconfined, one under a confining pressure of 50 kPa on its free
side: the two limit loads give cohesion c (Pa) and friction angle phi (degrees), which
one of them alone could not separate.

The "measured" curves are the library's own at known parameters, with relative Gaussian
noise (--noise, 2 %: a seeded generator, --seed); each point weighted by 1 / (noise x
its value, smoothed), 1 % taken for noise-free data. A curve has --points points at
uniform reduction or strain, as a testing machine logs it; the model's run (--steps) is
interpolated there. The default 600 (every 0.05 % of reduction) is the design's: by the
linearised covariance at the known parameters (benchmarks/identify_noise.py), the 95 %
half-width of the saturation rate b, the weakest parameter, is 4.6 % at 600 points and
28 % at 15 (one per step): it scales as 1 / sqrt(points). The global stage (differential
evolution) runs a coarser model (twice the spacing, a quarter of the particles), the
local one (least squares) the measured model.
Outputs in --out: identify_<case>.png (measured, fitted and the global stage's best
curves), identify_<case>.csv (the curves), identify_<case>_runs.csv (a row per forward
run: stage, batch, rank group, parameters, misfit, wall time). The identification runs a
few hundred short simulations, so --output-every, --checkpoint-every and --restart do not apply.

    python demos/identify_hardening.py                      # J2 Voce, 2 % noise
    mpirun -n 2 python demos/identify_hardening.py --case drucker-prager
    python demos/identify_hardening.py --quick --noise 0    # the test suite's
"""
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.cli import demo_parser, parse, run_demo
from pfem_dolfinx.postprocess import write_columns_csv

STEEL = dict(E=210e3, nu=0.3, rho=7.85e-9)        # MPa, -, t/mm^3
SOIL = dict(E=20e6, nu=0.3, rho=2000.0)           # Pa, -, kg/m^3
CASES = {   # known parameters, bounds and log-scaled names
    "voce": (dict(yield_stress=250.0, saturation_stress=400.0, saturation_rate=8.0),
             dict(yield_stress=(150.0, 350.0), saturation_stress=(360.0, 700.0),
                  saturation_rate=(1.0, 100.0)), ["saturation_rate"]),
    "drucker-prager": (dict(cohesion=20e3, friction_angle=30.0),
                       dict(cohesion=(5e3, 60e3), friction_angle=(15.0, 45.0)), []),
}
CONFINEMENT = 50e3                                 # Pa, on the second soil specimen


def upsetting(params, spacing, steps):
    """The quarter billet (0.5 x 0.5 mm) and its top platen; the platen force is that of
    the whole billet, 2 x the quarter's. (scene, Simulation options, end time, x axis)."""
    billet = pfem.Body.rectangle("billet", corner=(0.0, 0.0), size=(0.5, 0.5),
                                 spacing=spacing, material=pfem.J2Plastic(**STEEL, **params))
    billet.fix(lambda x: x[:, 0] < 1e-9, components="x")
    billet.fix(lambda x: x[:, 1] < 1e-9, components="y")
    platen = pfem.Body.rectangle("platen", corner=(-spacing, 0.5), size=(1.0, 2 * spacing),
                                 spacing=spacing, material=pfem.Rigid())
    platen.prescribe(velocity=lambda t: (0.0, -0.5))
    scene = pfem.Scene([billet, platen])
    scene.contact_between("billet", "platen", friction=0.0)
    return scene, dict(dt=0.3 / steps, quasi_static=True)


def compression(params, spacing, steps):
    """The two half specimens (0.5 x 1 m), the second confined, under one platen."""
    bodies = []
    for name, x0, confined in (("free", 0.0, False), ("confined", 2.0, True)):
        body = pfem.Body.rectangle(name, corner=(x0, 0.0), size=(0.5, 1.0), spacing=spacing,
                                   material=pfem.DruckerPrager(**SOIL, **params))
        axis = lambda x, x0=x0: np.abs(x[:, 0] - x0) < 1e-9      # noqa: E731
        body.fix(axis, components="x")
        body.fix(lambda x, axis=axis: (x[:, 1] < 1e-9) & ~axis(x), components="y")
        if confined:
            body.pressure(lambda x, x0=x0: x[:, 0] > x0 + 0.5 - 1e-9,
                          value=lambda t: CONFINEMENT)
        bodies.append(body)
    platen = pfem.Body.rectangle("platen", corner=(-spacing, 1.0), size=(3.5, 2 * spacing),
                                 spacing=spacing, material=pfem.Rigid())
    platen.prescribe(velocity=lambda t: (0.0, -1.0))
    scene = pfem.Scene(bodies + [platen])
    for name in ("free", "confined"):
        scene.contact_between(name, "platen", friction=0.0)
    return scene, dict(dt=0.03 / steps, quasi_static=True)


def observer(case, axis):
    """observe(sim): the platen force(s) at the abscissae `axis` (height reduction or
    axial strain), interpolated in the run's steps."""
    def observe(sim):
        # the platens move 0.5 mm/s on 0.5 mm (voce) and 1 m/s on 1 m: the reduction or
        # strain is t (s)
        rows = [(0.0, 0.0, 0.0)]
        if case == "voce":
            sim.run(axis[-1], callback=lambda s, r: rows.append(
                (r.t, -2.0 * s.contact_force("billet", "platen")[1], 0.0)))
            t, force, _ = np.array(rows).T
            return np.interp(axis, t, force)
        sim.run(axis[-1], callback=lambda s, r: rows.append(
            (r.t, -s.contact_force("free", "platen")[1],
             -s.contact_force("confined", "platen")[1])))
        t, free, confined = np.array(rows).T
        return np.concatenate([np.interp(axis, t, free), np.interp(axis, t, confined)])
    return observe


def weights_of(data, noise, curves):
    """1 / (noise x the measured value), the value smoothed per curve (Savitzky-Golay,
    quadratic, over ~5 % of the curve's points; none for fewer than 120): weights from the
    raw points correlate with their noise and bias the fit by -2 noise^2 (-0.08 % at 2 %),
    half a standard error of the Drucker-Prager parameters at 600 points."""
    import scipy.signal
    smooth = []
    for part in np.split(np.asarray(data, dtype=float), curves):
        window = 2 * (len(part) // 40) + 1
        value = scipy.signal.savgol_filter(part, window, 2) if window >= 7 else part
        smooth.append(np.where(value * part > 0.0, value, part))    # keep the sign
    return 1.0 / (max(noise, 0.01) * np.abs(np.concatenate(smooth)))


def main(argv=None):
    parser = demo_parser(__doc__.splitlines()[0], out="results/identify")
    parser.add_argument("--case", choices=list(CASES), default="voce",
                        help="J2 Voce hardening or Drucker-Prager cohesion and friction")
    parser.add_argument("--noise", type=float, default=0.02,
                        help="relative standard deviation of the synthetic data's noise")
    parser.add_argument("--seed", type=int, default=1,
                        help="seed of the noise and of the global search")
    parser.add_argument("--spacing", type=float, default=0.1,
                        help="particle spacing of the measured model (mm or m); --quick: 0.125")
    parser.add_argument("--steps", type=int, default=15,
                        help="steps of the model, interpolated at the points; --quick: 6")
    parser.add_argument("--points", type=int, default=600,
                        help="points of the measured curve (each curve), at uniform "
                             "reduction or strain; --quick: 6")
    parser.add_argument("--popsize", type=int, default=5,
                        help="differential evolution's population per parameter; --quick: 3")
    parser.add_argument("--maxiter", type=int, default=8,
                        help="differential evolution's generations; --quick: 1")
    args = parse(parser, argv, quick=dict(spacing=0.125, steps=6, points=6, popsize=3,
                                            maxiter=1),
                 checks=[(lambda a: 0.0 <= a.noise < 0.5, "--noise must be in [0, 0.5)"),
                         (lambda a: 0.0 < a.spacing <= 0.25, "--spacing must be in (0, 0.25]"),
                         (lambda a: a.steps >= 4, "--steps must be >= 4"),
                         (lambda a: a.points >= 4, "--points must be >= 4"),
                         (lambda a: a.popsize >= 3, "--popsize must be >= 3"),
                         (lambda a: a.maxiter >= 1, "--maxiter must be >= 1"),
                         (lambda a: a.checkpoint_every == 0 and a.restart is None,
                          "an identification has no checkpoint: --checkpoint-every and "
                          "--restart do not apply")])
    comm = MPI.COMM_WORLD
    out = Path(args.out)
    known, bounds, log_scale = CASES[args.case]
    build = upsetting if args.case == "voce" else compression
    axis = np.linspace(1.0, args.points, args.points) / args.points * (
        0.3 if args.case == "voce" else 0.03)
    observe = observer(args.case, axis)

    def make_scene(params):
        return build(params, args.spacing, args.steps)

    def coarse_scene(params):
        return build(params, 2.0 * args.spacing, args.steps)

    # the measured curve: every rank runs it alone, so that all hold the same numbers
    scene, options = make_scene(known)
    clean = observe(pfem.Simulation(scene, comm=MPI.COMM_SELF, progress=False, **options))
    noise = np.random.default_rng(args.seed).standard_normal(len(clean))
    data = clean * (1.0 + args.noise * noise)
    weights = weights_of(data, args.noise, len(data) // len(axis))
    result = pfem.identify.fit(make_scene, observe, data, bounds, weights=weights,
                               log_scale=log_scale, seed=args.seed, coarse_scene=coarse_scene,
                               popsize=args.popsize, maxiter=args.maxiter)
    scene, options = coarse_scene(result.global_best)
    coarse_best = observe(pfem.Simulation(scene, comm=MPI.COMM_SELF, progress=False, **options))

    errors = {k: 100.0 * (result.parameters[k] / known[k] - 1.0) for k in known}
    inside = {k: lo <= known[k] <= hi for k, (lo, hi) in result.confidence_intervals.items()}
    curves = {"axis": np.tile(axis, len(data) // len(axis)), "measured": data, "clean": clean,
              "fitted": result.response, "global_best_coarse": coarse_best}
    write_columns_csv(out / f"identify_{args.case}.csv", curves, comm)
    runs = result.history          # a row per forward run; local 0: the global stage
    write_columns_csv(out / f"identify_{args.case}_runs.csv", {
        "local": [int(h["stage"] == "local") for h in runs], "batch": [h["batch"] for h in runs],
        "group": [h["group"] for h in runs],
        **{k: [h["parameters"][k] for h in runs] for k in known},
        "cost": [h["cost"] for h in runs], "ok": [int(h["ok"]) for h in runs],
        "wall_s": [h["wall_s"] for h in runs]}, comm)
    if comm.rank == 0:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7.0, 4.0), constrained_layout=True)
        # the soil: N/m on the 0.5 m half width -> kPa
        scale = 1.0 if args.case == "voce" else 1e-3 / 0.5
        for k, part in enumerate(np.split(np.arange(len(data)), len(data) // len(axis))):
            label = "" if k == 0 else " (confined)"
            for values, style, name in ((data, "o", "measured"), (result.response, "-", "fitted"),
                                        (coarse_best, ":", "global stage, coarse")):
                dense = style == "o" and len(axis) > 50        # hundreds of points
                ax.plot(100.0 * axis, values[part] * scale, style, color=f"C{k}",
                        ms=1.5 if dense else 4, alpha=0.4 if dense else 1.0,
                        label=name + label)
        ax.set(xlabel="height reduction (%)" if args.case == "voce" else "axial strain (%)",
               ylabel="platen force (N/mm)" if args.case == "voce"
               else "platen force / initial width (kPa)",
               title=f"{args.case}: {100 * args.noise:.0f} % noise, seed {args.seed}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        out.mkdir(parents=True, exist_ok=True)
        fig.savefig(out / f"identify_{args.case}.png", dpi=150)
        plt.close(fig)
        print(f"{args.case}: {len(data)} data points, {100 * args.noise:.0f} % noise; "
              f"forward runs: global {result.runs['global']}, local {result.runs['local']} "
              f"({sum(not h['ok'] for h in result.history)} failed); {result.wall_time:.1f} s "
              f"on {comm.size} rank(s)")
        for k in known:
            lo, hi = result.confidence_intervals[k]
            print(f"  {k}: known {known[k]:.6g}, identified {result.parameters[k]:.6g} "
                  f"({errors[k]:+.3f} %), 95 % interval [{lo:.6g}, {hi:.6g}]"
                  f"{'' if inside[k] else ' (known value outside)'}; global stage "
                  f"{result.global_best[k]:.6g}")
        print(f"  misfit {result.cost:.4g} (0.5 sum of squared weighted residuals); "
              f"results in {out}/")
    return dict(result=result, known=known, errors=errors, inside=inside, data=data,
                clean=clean)


if __name__ == "__main__":
    run_demo(main)
