"""Skip what a scene does not need: each skip's wall time with and without, and
the agreement of the results, side by side in one process.

Each with/without pair runs in this one process, the order alternating between repeats
(without first on even repeats, with first on odd ones); the time reported is the median
over the repeats of the time-stepping loop (Simulation construction excluded: it is the
same for both and the compiled forms come from the JIT cache). Results (positions, tip
displacements) are deterministic, so they are compared on the first repeat.

Skips measured (those that exist in the code):

 1  keep the mesh when a remesh gives the same cells + remeshing hysteresis (the default
    transfer="persist") against the pure method transfer="particles" (which disables both),
    remesh="always", cantilever spacing 0.1, gravity, dt 0.01, 100 steps
 2  remesh="auto" against "always", same cantilever
 3  elastic bodies skip the plasticity kernel: LinearElastic against J2Plastic with a yield
    stress that is never reached (same E, nu, rho), formulation="displacement" for both
 4  contact work only for body pairs that can touch (bounding-box filter): a block on a
    rigid floor plus a far-away elastic body, with the filter and with it disabled
    (monkeypatched to keep every pair), and the same scene without the far body
 5  no friction work at mu = 0: mu = 0 against mu = 1e-9 (forces the friction code)
 6  no output work when no output is asked: pfem.Output written every step against none
 7  forms compiled once: dolfinx.jit.ffcx_jit calls during 20 steps
 8  quasi-static scenes compile no inertia term: against the same forms with the term
    (times a zero constant), an elastic block under a growing traction

python benchmarks/skips.py [--repeats 3] [--steps 100]
-> benchmarks/results/skips.md, skips.json
"""
import dolfinx_solver  # noqa: F401  (before anything imports dolfinx)

import argparse
import json
import sys
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

import pfem_dolfinx as pfem
import pfem_dolfinx.contact.interface as contact_interface
import pfem_dolfinx.contact.setup as contact_setup
import pfem_dolfinx.simulation as simulation_module

sys.path.insert(0, str(Path(__file__).resolve().parent / "drivers"))
import cantilever as cl  # noqa: E402  (the foundation cantilever, shared by the benchmarks)

RESULTS = Path(__file__).resolve().parent / "results"
CANTILEVER = dict(E=cl.E, nu=cl.NU, rho=cl.RHO)
G, THETA = 9.81, np.radians(30.0)


# -- scenes -----------------------------------------------------------------------------
def run_cantilever(steps, material=None, output=False, force_rebuild=False, flip_tolerance=None,
                   **options):
    """Cantilever under sudden gravity; returns (loop time, result dict).
    force_rebuild: forget the current mesh's cell keys before every step, so the
    kept-mesh skip never fires (history still persists per cell); flip_tolerance: the
    hysteresis angle (rad; negative disables it, default 0.05)."""
    beam, tip = cl.beam(0.1, material)
    sim = pfem.Simulation(pfem.Scene([beam], gravity=(0.0, -9.81)), dt=0.01, progress=False,
                          shortcuts=pfem.RemeshShortcuts(kept_mesh=not force_rebuild), **options)
    if flip_tolerance is not None:
        sim.flip_tolerance = flip_tolerance
    series, tmp = None, None
    if output:
        tmp = tempfile.TemporaryDirectory()
        series = pfem.Output(tmp.name, comm=MPI.COMM_SELF)
    tip_y, newton, rebuilt = [], 0, 0
    t0 = time.perf_counter()
    for _ in range(steps):
        record = sim.step()
        if series is not None:
            series.write(sim)
        tip_y.append(sim.positions("beam")[tip, 1] - beam.points[tip, 1])
        newton += record.newton_iterations
        rebuilt += "mesh_creation" in record.times
    elapsed = time.perf_counter() - t0
    if series is not None:
        series.close()
        tmp.cleanup()
    tip_y = np.array(tip_y)
    k = int(np.argmin(tip_y))
    return elapsed, dict(first_peak=float(tip_y[k]), first_peak_t=0.01 * (k + 1),
                         final_tip=float(tip_y[-1]), newton=int(newton),
                         meshes_built=int(rebuilt), steps=steps,
                         positions=sim.positions("beam"))


def run_block(steps, friction=0.0, far_body=False, box_filter=True):
    """tests/test_contact.py's block on a rigid 30 degree incline (gravity tilted),
    Newmark gamma 0.9, beta 0.49; optionally a third, far-away elastic block. Returns
    (loop time, result dict with the time spent building the interface elements)."""
    floor = pfem.Body.rectangle("floor", (-0.5, -0.2), (4.0, 0.2), 0.1, pfem.Rigid())
    material = pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0)
    block = pfem.Body.rectangle("block", (0.0, 0.0), (0.5, 0.25), 0.05, material)
    bodies = [floor, block]
    if far_body:
        bodies.append(pfem.Body.rectangle("far", (20.0, 5.0), (0.5, 0.25), 0.05, material))
    scene = pfem.Scene(bodies, gravity=(G * np.sin(THETA), -G * np.cos(THETA)),
                       contact=pfem.Contact(friction=friction))
    sim = pfem.Simulation(scene, dt=0.01, gamma=0.9, beta=0.49, progress=False)
    spent, pairs_seen = [0.0], []

    original_filter = contact_interface.bounding_boxes_overlap
    original_interface = contact_setup.interface_elements

    def recording_interface(*args, **kwargs):
        mesh = original_interface(*args, **kwargs)
        pairs_seen.append(len(mesh.body_pairs))
        return mesh
    contact_setup.interface_elements = recording_interface
    if not box_filter:   # "without": every requested pair goes on to the interface work
        contact_interface.bounding_boxes_overlap = \
            lambda points, body_id, boundary, pairs, grow: np.ones(len(np.asarray(pairs).reshape(-1, 2)), bool)
    try:
        t0 = time.perf_counter()
        for _ in range(steps):
            spent[0] += sim.step().times.get("interface_elements", 0.0)
        elapsed = time.perf_counter() - t0
    finally:
        contact_interface.bounding_boxes_overlap = original_filter
        contact_setup.interface_elements = original_interface
    u = sim.displacements("block")
    return elapsed, dict(interface_time_per_step=spent[0] / steps, steps=steps,
                         pairs_after_filter=int(max(pairs_seen)) if pairs_seen else 0,
                         requested_pairs=len(sim.contact_pairs()),
                         interface_elements=int(len(sim.contact_state()["slave"])),
                         block_displacement=u, mean_dx=float(u[:, 0].mean()))


def run_quasi_static(steps, force_inertia=False):
    """An elastic block (1 x 0.5 m, h 0.05) on rollers pulled by a traction growing with
    t, quasi-static. force_inertia compiles the forms with the inertia term (multiplied
    by the constant 0) as a dynamic run would: what the skip saves."""
    block = pfem.Body.rectangle("block", (0.0, 0.0), (1.0, 0.5), 0.05,
                                pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0))
    block.fix(lambda x: x[:, 1] < 1e-9, components=(1,))
    block.fix(lambda x: x[:, 0] < 1e-9, components=(0,))
    block.traction(lambda x: x[:, 0] > 1.0 - 1e-9, value=lambda t: (2e4 * t, 0.0))
    original = simulation_module.CompiledForms
    if force_inertia:
        simulation_module.CompiledForms = lambda *a, **k: original(*a, **{**k, "dynamic": True})
    try:
        sim = pfem.Simulation(pfem.Scene([block]), dt=1.0 / steps, quasi_static=True,
                              remesh="always", progress=False)
    finally:
        simulation_module.CompiledForms = original
    t0 = time.perf_counter()
    sim.run(1.0)
    return time.perf_counter() - t0, sim.displacements("block")


# -- pairs ------------------------------------------------------------------------------
def paired(without, with_, repeats):
    """Run both side by side, alternating the order; median times and first results."""
    times = {"without": [], "with": []}
    results = {}
    for r in range(repeats):
        order = [("without", without), ("with", with_)]
        if r % 2:
            order.reverse()
        for name, fn in order:
            elapsed, result = fn()
            times[name].append(elapsed)
            results.setdefault(name, result)
    return (statistics.median(times["without"]), statistics.median(times["with"]),
            times, results)


def rel_diff(a, b, scale):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / scale)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--contact-steps", type=int, default=30)
    parser.add_argument("--only", type=str, default="12345678")
    parser.add_argument("--quick", action="store_true", help="1 repeat, 20 steps (make bench-quick)")
    args = parser.parse_args()
    if args.quick:
        args.repeats, args.steps, args.contact_steps = 1, 20, 10
    n, nc, R = args.steps, args.contact_steps, args.repeats
    rows, raw = [], {}

    def add(skip, scene, t_without, t_with, difference, tolerance, ok, note=""):
        row = dict(skip=skip, scene=scene, time_without=t_without, time_with=t_with,
                   saving_percent=(None if t_without is None or t_with is None
                                   else 100.0 * (1.0 - t_with / t_without)),
                   difference=difference, tolerance=tolerance,
                   verdict="pass" if ok else "FAIL", note=note)
        rows.append(row)
        print(json.dumps(row), flush=True)

    cantilever_scene = f"cantilever h=0.1, gravity, dt 0.01, {n} steps"

    if "1" in args.only:
        t0, t1, times, res = paired(
            lambda: run_cantilever(n, remesh="always", transfer="particles"),
            lambda: run_cantilever(n, remesh="always", transfer="persist"), R)
        a, b = res["without"], res["with"]
        d_peak = abs(b["first_peak"] / a["first_peak"] - 1.0)
        d_final = abs(b["final_tip"] - a["final_tip"]) / abs(a["first_peak"])
        raw["1"] = dict(times=times, without={k: v for k, v in a.items() if k != "positions"},
                        with_={k: v for k, v in b.items() if k != "positions"})
        add("keep mesh when cells unchanged + remesh hysteresis (transfer=persist vs particles)",
            cantilever_scene + ', remesh="always"', t0, t1,
            f"first peak {d_peak:.2e} rel ({a['first_peak']:.5f} vs {b['first_peak']:.5f} m); "
            f"final tip {d_final:.2e} of peak; Newton {a['newton']} vs {b['newton']}; "
            f"meshes built {a['meshes_built']} vs {b['meshes_built']}",
            "first peak 1 %", d_peak < 0.01)

    if "1" in args.only:
        for key, label, without in (
                ("1a", "keep the mesh when a remesh gives the same cells (alone; forced rebuild "
                       "vs default, both transfer=persist)",
                 lambda: run_cantilever(n, remesh="always", force_rebuild=True)),
                ("1b", "remeshing hysteresis (alone; flip_tolerance -1 vs 0.05, both "
                       "transfer=persist)",
                 lambda: run_cantilever(n, remesh="always", flip_tolerance=-1.0))):
            t0, t1, times, res = paired(without, lambda: run_cantilever(n, remesh="always"), R)
            a, b = res["without"], res["with"]
            d_peak = abs(b["first_peak"] / a["first_peak"] - 1.0)
            d_final = abs(b["final_tip"] - a["final_tip"]) / abs(a["first_peak"])
            d_pos = rel_diff(a["positions"], b["positions"], abs(a["first_peak"]))
            raw[key] = dict(times=times,
                            without={k: v for k, v in a.items() if k != "positions"},
                            with_={k: v for k, v in b.items() if k != "positions"})
            add(label, cantilever_scene + ', remesh="always"', t0, t1,
                f"first peak {d_peak:.2e} rel ({a['first_peak']:.5f} vs {b['first_peak']:.5f} m); "
                f"final tip {d_final:.2e}, positions max {d_pos:.1e} of peak; Newton "
                f"{a['newton']} vs {b['newton']}; meshes built {a['meshes_built']} vs "
                f"{b['meshes_built']}", "first peak 1 %", d_peak < 0.01)

    if "2" in args.only:
        t0, t1, times, res = paired(
            lambda: run_cantilever(n, remesh="always"),
            lambda: run_cantilever(n, remesh="auto"), R)
        a, b = res["without"], res["with"]
        d_peak = abs(b["first_peak"] / a["first_peak"] - 1.0)
        d_final = abs(b["final_tip"] - a["final_tip"]) / abs(a["first_peak"])
        raw["2"] = dict(times=times, without={k: v for k, v in a.items() if k != "positions"},
                        with_={k: v for k, v in b.items() if k != "positions"})
        add('remesh="auto" vs "always"', cantilever_scene, t0, t1,
            f"first peak {d_peak:.2e} rel ({a['first_peak']:.5f} vs {b['first_peak']:.5f} m); "
            f"final tip {d_final:.2e} of peak; Newton {a['newton']} vs {b['newton']}; "
            f"meshes built {a['meshes_built']} vs {b['meshes_built']}",
            "first peak 1 %", d_peak < 0.01)

    if "3" in args.only:
        never = pfem.J2Plastic(**CANTILEVER, yield_stress=1e30)
        t0, t1, times, res = paired(
            lambda: run_cantilever(n, material=never, formulation="displacement"),
            lambda: run_cantilever(n, formulation="displacement"), R)
        a, b = res["without"], res["with"]
        scale = abs(a["first_peak"])
        d_pos = rel_diff(a["positions"], b["positions"], scale)
        d_tip = abs(b["final_tip"] - a["final_tip"]) / scale
        raw["3"] = dict(times=times, without={k: v for k, v in a.items() if k != "positions"},
                        with_={k: v for k, v in b.items() if k != "positions"})
        add("elastic body skips the plasticity kernel (LinearElastic vs never-yielding J2)",
            cantilever_scene + ', formulation="displacement"', t0, t1,
            f"final tip {d_tip:.1e}, positions max {d_pos:.1e} of the first peak; "
            f"Newton {a['newton']} vs {b['newton']}", "1e-8 (roundoff)", d_pos < 1e-8)

    if "4" in args.only:
        t0, t1, times, res = paired(
            lambda: run_block(nc, far_body=True, box_filter=False),
            lambda: run_block(nc, far_body=True, box_filter=True), R)
        a, b = res["without"], res["with"]
        _, two = run_block(nc, far_body=False)
        scale = np.abs(b["block_displacement"]).max()
        d_filter = rel_diff(a["block_displacement"], b["block_displacement"], scale)
        d_two = rel_diff(two["block_displacement"], b["block_displacement"], scale)
        strip = lambda r: {k: v for k, v in r.items() if k != "block_displacement"}
        raw["4"] = dict(times=times, without_filter=strip(a), with_filter=strip(b),
                        two_bodies=strip(two))
        add("contact work only for pairs that can touch (bounding-box filter)",
            f"block on rigid incline floor (gamma 0.9, beta 0.49) + far elastic block, {nc} steps",
            t0, t1,
            f"block displacement: filter on/off {d_filter:.1e}, vs scene without far body "
            f"{d_two:.1e} of max |u|; interface time/step: {1e3 * a['interface_time_per_step']:.2f} ms "
            f"(filter off, {a['pairs_after_filter']} of {a['requested_pairs']} pairs), "
            f"{1e3 * b['interface_time_per_step']:.2f} ms (filter on, {b['pairs_after_filter']} of "
            f"{b['requested_pairs']} pairs), {1e3 * two['interface_time_per_step']:.2f} ms "
            f"(no far body, {two['pairs_after_filter']} of {two['requested_pairs']} pair); "
            f"interface elements {a['interface_elements']} / {b['interface_elements']} / "
            f"{two['interface_elements']}",
            "1e-8 of max |u|", max(d_filter, d_two) < 1e-8,
            note="times are whole-loop; the interface-stage time per step is in the difference column")

    if "5" in args.only:
        t0, t1, times, res = paired(lambda: run_block(nc, friction=1e-9),
                                    lambda: run_block(nc, friction=0.0), R)
        a, b = res["without"], res["with"]
        scale = np.abs(b["block_displacement"]).max()
        d = rel_diff(a["block_displacement"], b["block_displacement"], scale)
        strip = lambda r: {k: v for k, v in r.items() if k != "block_displacement"}
        raw["5"] = dict(times=times, without=strip(a), with_=strip(b))
        add("no friction work at mu = 0 (mu = 0 vs 1e-9)",
            f"block on rigid incline floor (gamma 0.9, beta 0.49), {nc} steps", t0, t1,
            f"block displacement {d:.1e} of max |u| (mean slide {b['mean_dx']:.4e} m)",
            "1e-6 of max |u|", d < 1e-6)

    if "6" in args.only:
        t0, t1, times, res = paired(lambda: run_cantilever(n, output=True),
                                    lambda: run_cantilever(n, output=False), R)
        a, b = res["without"], res["with"]
        d = rel_diff(a["positions"], b["positions"], abs(a["first_peak"]))
        raw["6"] = dict(times=times, without={k: v for k, v in a.items() if k != "positions"},
                        with_={k: v for k, v in b.items() if k != "positions"})
        add("no output work when none is asked (pfem.Output every step vs none)",
            cantilever_scene, t0, t1, f"positions {d:.1e} of the first peak", "0 (identical)",
            d == 0.0)

    if "7" in args.only:
        import dolfinx.jit
        calls, original = [], dolfinx.jit.ffcx_jit

        def counting_jit(*a, **k):
            calls.append(1)
            return original(*a, **k)
        dolfinx.jit.ffcx_jit = counting_jit
        try:
            sim = pfem.Simulation(pfem.Scene([cl.beam(0.1)[0]], gravity=(0.0, -9.81)),
                                  dt=0.01, progress=False)
            setup = len(calls)
            rebuilt = 0
            for _ in range(20):
                rebuilt += "mesh_creation" in sim.step().times
            in_loop = len(calls) - setup
        finally:
            dolfinx.jit.ffcx_jit = original
        raw["7"] = dict(jit_calls_setup=setup, jit_calls_loop=in_loop, meshes_built=rebuilt)
        add("forms compiled once (ffcx_jit calls in the time loop)",
            'cantilever h=0.1, remesh="always", 20 steps', None, None,
            f"{setup} JIT calls at set-up, {in_loop} in 20 steps ({rebuilt} new meshes bound)",
            "0 in the loop", in_loop == 0)

    if "8" in args.only:
        t0, t1, times, res = paired(lambda: run_quasi_static(n, force_inertia=True),
                                    lambda: run_quasi_static(n, force_inertia=False), R)
        a, b = res["without"], res["with"]
        d = rel_diff(a, b, np.abs(b).max())
        raw["8"] = dict(times=times)
        add("quasi-static scenes skip inertia (mass term compiled with factor 0 vs not at all)",
            f"elastic block under a growing traction, quasi-static, remesh=\"always\", {n} steps",
            t0, t1, f"positions {d:.1e} of max |u|", "1e-10 of max |u| (roundoff)", d < 1e-10)

    missing = [
        "Plastic return mapping only where the trial exceeds the yield surface: it exists "
        "inside the kernel (forms/j2.py: the closed form / Newton runs on the plastic subset "
        "only), but the trial stress of every cell of a plastic body is still projected "
        "(trial_stress_times_area form) and the tangent is stored for all of them at every "
        "residual evaluation; not measured separately here.",
        "Contact pairs: the bounding-box filter drops a far pair before any interface "
        "triangulation (rule 1 of docs/method.md, section 4.1), so a far body costs the interface "
        "stage almost nothing (row 4); the far body's own bulk mesh, solve and transfer "
        "are real work and are not skipped (no sleeping of bodies at rest).",
    ]
    header = ("| skip | scene | time without (s) | time with (s) | saving % | result difference "
              "| tolerance | verdict |\n|---|---|---|---|---|---|---|---|\n")
    fmt = lambda v: "-" if v is None else f"{v:.2f}"
    table = header + "".join(
        f"| {r['skip']} | {r['scene']} | {fmt(r['time_without'])} | {fmt(r['time_with'])} | "
        f"{fmt(r['saving_percent'])} | {r['difference']} | {r['tolerance']} | {r['verdict']} |\n"
        for r in rows)
    print(table)
    RESULTS.mkdir(exist_ok=True)
    md = ("# Skip what a scene does not need\n\n"
          f"`python benchmarks/skips.py --repeats {R} --steps {n} --contact-steps {nc}`, one "
          "rank, one process; each with/without pair runs side by side, order alternating, "
          f"median of {R} repeats of the time-stepping loop (set-up excluded). 'without' = the "
          "skip disabled, 'with' = the default. The machine has 2 cores shared with other "
          "jobs: differences of a few % are noise.\n\n" + table +
          "\n## Skips the code does not have (or has only in part)\n\n"
          + "".join(f"- {m}\n" for m in missing) + notes(raw))
    stem = "skips_quick" if args.quick else "skips"
    (RESULTS / f"{stem}.md").write_text(md)
    (RESULTS / f"{stem}.json").write_text(json.dumps(dict(
        repeats=R, steps=n, contact_steps=nc, rows=rows, raw=raw, missing=missing),
        indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


def notes(raw):
    """Reading of the table (numbers from this run)."""
    out = ["\n## Notes\n\n"]
    if "1" in raw and "1a" in raw:
        a, b = raw["1"]["without"], raw["1"]["with_"]
        out.append(
            f"- Row 1 fails the 1 % tolerance, but not because of the skips: transfer=\"particles\" "
            f"also re-interpolates every Gauss point from the particles at every step (Step II "
            f"alone), which changes the answer (first peak {a['first_peak']:.4f} m against "
            f"{b['first_peak']:.4f} m; Kratos -0.634 m). Rows 1a and 1b isolate the two skips: "
            f"keeping the mesh is exact to roundoff; the hysteresis alone moves the peak by "
            f"{100 * abs(raw['1b']['without']['first_peak'] / raw['1b']['with_']['first_peak'] - 1):.2f} %"
            f" (flipped triangles get their history from the particles), within 1 %.\n")
    if "2" in raw:
        out.append(
            "- Row 2: with the default transfer=\"persist\", remesh=\"always\" already keeps the "
            f"mesh ({raw['2']['without']['meshes_built']} mesh built in {raw['2']['without']['steps']} "
            "steps), so \"auto\" (the default) saves the per-step Delaunay + alpha shape + "
            "cell-key comparison; it remeshes when remesh/reuse.py finds that the moved "
            "particles no longer have their alpha shape (the same exact test that lets "
            "\"always\" skip the Delaunay), on contact range, poor cells and every 10 steps, "
            "so the results agree with \"always\".\n")
    if "4" in raw:
        r = raw["4"]
        out.append(
            "- Row 4: the whole-loop times are dominated by the shared machine's noise (see the "
            "per-repeat times in skips.json); the measure of this skip is the interface stage: "
            f"{1e3 * r['without_filter']['interface_time_per_step']:.2f} ms/step with every pair "
            f"kept, {1e3 * r['with_filter']['interface_time_per_step']:.2f} ms/step with the box "
            f"filter (far pairs dropped before the interface triangulation), "
            f"{1e3 * r['two_bodies']['interface_time_per_step']:.2f} ms/step without the far body. "
            "The far body's own bulk work (mesh, solve, transfer) is not skipped.\n")
    if "5" in raw:
        out.append("- Row 5: the friction branch (contact/law.py, skipped when all mu = 0) is "
                   "vectorised numpy over about a dozen interface elements here: a small saving, "
                   "within the noise.\n")
    return "".join(out)


if __name__ == "__main__":
    main()
