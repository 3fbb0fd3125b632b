"""Robustness matrix: the library run with its defaults on scenes a new user would set up.

Every scene is built from the public API and physics alone (geometry, materials,
friction, speeds, dt, spacing; `quasi_static=True` for quasi-static loads); no solver,
line-search, penalty, tangential-ratio, alpha-shape, Newmark or retry option is set, so
each row measures what the defaults do. Each scene has a reference value:

    incline_*        elastic block (0.5 x 0.25 m, E 1 MPa, h 0.05 m) set down at rest on a
                     rigid incline (gravity tilted by theta in the incline's frame, on at
                     t = 0). Sliding (mu < tan theta): acceleration of the block's bottom,
                     least-squares parabola after the first 5 steps, against
                     g (sin theta - mu cos theta) (m/s^2). Sticking (mu > tan theta): slip
                     of the bottom from t_end / 2 to t_end (after landing), against 0;
                     target < 1 % of the spacing. The slip while it lands (0 to
                     t_end / 2: the base normal traction rings between 0 and twice the
                     weight when gravity is switched on) is in the JSON (landing_slip).
    landing_*        the same block released one spacing above the incline, to 1 s; it
                     lands, hops and slides to rest (sticking) or on (sliding: the
                     acceleration fitted over the second half).
    drop_*           elastic disk / block / tilted block dropped from rest onto a rigid
                     floor: energy gain max_t (E(t) - E0) / E0, E = K + U + contact energy
                     + sum m_i g y_i (datum: the floor's top), E0 = sum m_i g y_i(0);
                     target <= 1e-8 (round-off and Newton tolerance).
    cantilever_*     5 x 1 m elastic cantilever (E 2.1e7 Pa, nu 0.3), clamped at x = 0,
                     quasi-static, the whole load in one step: an end shear traction q
                     or gravity, sized for a tip deflection of 3 % of the length.
                     Reference: Timoshenko, plane strain (E' = E / (1 - nu^2), kappa = 5/6):
                     P L^3 / (3 E' I) + P L / (kappa G H) (P = q H), or
                     w L^4 / (8 E' I) + w L^2 / (2 kappa G H) (w = rho g H).
    upset_mu*_h*     J2 perfectly plastic block H = W = 1 mm (E 200 GPa, sigma_y 200 MPa)
                     upset between two pfem.Rigid platens (the top one at 1 mm/s, quasi-
                     static), x fixed on the symmetry line x = 0, spacing H / n.
                     Frictionless: force F against 2 k w (k = sigma_y / sqrt 3, w the mean
                     of the particle rows' current widths), the largest |F / (2 k w) - 1|
                     from 5 % reduction on; width uniformity (max - min) / mean of the
                     row widths at the end. Targets: 2 % and 1 %. With friction: the
                     Coulomb slab estimate with a sticking cap, dp/ds = (2 / h) min(mu p, k)
                     from p = 2 k at the free edge (s the distance from it, h the current
                     height), mean pressure over the contact face width w_c (= 2k (e^x -
                     1) / x, x = mu w_c / h, where mu p < k everywhere; for small x
                     2k (1 + mu w_c / (2 h))), times w_c; reported at the final reduction.
                     The friction-factor form 2k (1 + mu w_c / (4 h)) is in the JSON.
    punch_j2         rough rigid punch (prescribed velocity on the block's top under
                     x <= a, half model, block 10a x 5a, graded cloud a/16 at the punch),
                     J2 perfectly plastic as upset: mean pressure over the last 20 % of
                     the 0.05a penetration against Prandtl's (2 + pi) k.
    footing_dp_*     the strip footing of benchmarks/footing_drucker_prager.py (layer
                     12a x 6a, Drucker-Prager c 20 kPa, phi 20 deg, E 100 MPa, rough
                     footing, spacing a/16; a/8 in --quick), associated (psi = phi) and
                     not (psi = 0), settled 0.05a in 40 steps: the limit pressure (mean
                     over the last 20 % of the settlement) against c N_c (N_c = 14.835).
                     Target (associated, a/16): within 10 %.
    demo_*           the demos' --quick runs as subprocesses; the reference is the demo's
                     own printed comparison (forging: slab force; cutting: Merchant's
                     cutting force; granular collapse: Lube et al.'s runout; impact:
                     energy growth <= 0); die filling prints no reference (fill ratio).

Per row: ran to the end (or the StepFailed message, shortened), Newton iterations per
step median / max and dt cuts (sum of `StepRecord.retries`; the demos' history.csv),
deepest penetration / h (geometric: the particles' depth behind the flat rigid surface;
the demos' printed values), energy gain (impacts), the error against the reference, the
wall time (s) of the scene's process. Targets, printed as pass/fail beside each row:
every scene runs to the end; median Newton <= 6; penetration <= 1 % of h; no impact gains
energy; frictionless upsetting within 2 % of 2 k w and width uniform within 1 %;
associated footing within 10 % of c N_c; sticking blocks slip < 1 % of a spacing.

Each scene runs in its own process (`--scene NAME`, which prints one JSON line) with a
wall-time limit (15 min, --quick 3 min; die filling twice that), so a hang or a crash is
a row of the table:

    python benchmarks/robustness.py --quick            # coarse and short, < 15 min
    python benchmarks/robustness.py                    # the full matrix (all spacings)
    python benchmarks/robustness.py --only upset_mu0_h10,drop_disk
    python benchmarks/robustness.py --quick --ranks 2  # each scene under mpirun -n 2

Writes benchmarks/results/robustness{_quick}{_np2}.{md,json}.
"""
import argparse
import csv
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
G = 9.81                                    # m/s^2
RESULT_TAG = "ROBUSTNESS-RESULT "
NEWTON_MEDIAN_MAX, PENETRATION_MAX, ENERGY_ROUNDOFF = 6, 0.01, 1e-8
UPSET_FORCE_TOL, UPSET_WIDTH_TOL, FOOTING_TOL, STICK_SLIP_MAX = 0.02, 0.01, 0.10, 0.01


# ---------------------------------------------------------------- measurements


def newton_stats(history):
    """Newton iterations per step (median, max) and the dt cuts of a run's StepRecords."""
    its = [r.newton_iterations for r in history]
    return dict(steps=len(its), newton_median=float(np.median(its)) if its else None,
                newton_max=int(max(its)) if its else None,
                retries=int(sum(r.retries for r in history)))


def run_sim(sim, t_end, callback):
    """sim.run to t_end; returns the StepFailed message (None when it ran to the end)."""
    import pfem_dolfinx as pfem
    try:
        sim.run(t_end, callback=callback)
    except pfem.StepFailed as exc:
        return str(exc)
    return None


def fitted_acceleration(t, x, skip=5):
    """a (m/s^2) of the least-squares parabola x = x0 + v0 t + a t^2 / 2 past `skip` points."""
    return 2.0 * float(np.polyfit(t[skip:], x[skip:], 2)[0])


def depth_below(y, surface):
    """Deepest penetration (m) of points at heights y behind a surface at height `surface`
    with the body above it (0 if none is below)."""
    return max(0.0, float(surface - np.min(y))) if len(y) else 0.0


# ---------------------------------------------------------------- scene families


def incline(theta, mu, t_end, spacing=0.05, height=0.0):
    """Elastic block (0.5 x 0.25 m, E 1 MPa, nu 0.3, rho 1000 kg/m^3) at rest on a rigid
    incline of `theta` deg, or released `height` (m) above it to land on it, with Coulomb
    friction mu, dt 0.01 s to t_end (s). Sliding: fitted acceleration (m/s^2) against
    g (sin - mu cos); sticking: slip (m) after landing against 0, in spacings."""
    import pfem_dolfinx as pfem
    th = np.radians(theta)
    floor = pfem.Body.rectangle("floor", (-0.5, -0.2), (4.0, 0.2), 0.1, pfem.Rigid())
    block = pfem.Body.rectangle("block", (0.0, height), (0.5, 0.25), spacing,
                                pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0))
    scene = pfem.Scene([floor, block], gravity=(G * np.sin(th), -G * np.cos(th)),
                       contact=pfem.Contact(friction=mu))
    sim = pfem.Simulation(scene, dt=0.01, progress=False)
    bottom = np.flatnonzero(block.points[:, 1] < height + 1e-9)
    t, x, depth = [0.0], [block.points[bottom, 0].mean()], [0.0]

    def record(sim, rec):
        p = sim.positions("block")
        t.append(sim.time)
        x.append(p[bottom, 0].mean())
        depth.append(depth_below(p[:, 1], 0.0))

    failure = run_sim(sim, t_end, record)
    t, x = np.array(t), np.array(x) - x[0]
    out = dict(failure=failure, penetration_h=max(depth) / spacing, **newton_stats(sim.history))
    if mu < np.tan(th):
        ref = G * (np.sin(th) - mu * np.cos(th))
        # landing: fitted once it has landed, over the second half of the run
        skip = len(t) // 2 if height > 0.0 else 5
        a = fitted_acceleration(t, x, skip=skip) if len(t) > skip + 3 else float("nan")
        out.update(quantity="acceleration (m/s^2)", value=a, reference=ref,
                   reference_text="g (sin - mu cos)", error=a / ref - 1.0)
    else:
        # Gravity switched on at t = 0 on a block resting without preload: the base normal
        # traction rings between 0 and twice the weight while the block's waves decay, so
        # the base slips while it lands (so would the exact continuum). Landed: the second
        # half of the run, several of the block's vertical periods 4 H / c_p after t = 0.
        half = len(x) // 2
        slip = abs(x[-1] - x[half]) / spacing if len(x) > 2 else float("nan")
        out.update(quantity="slip after landing, t_end/2 to t_end (spacings)", value=slip,
                   reference=0.0, reference_text="sticks", error=slip,
                   landing_slip=abs(x[half] - x[0]) / spacing if len(x) > 2 else float("nan"),
                   checks=dict(stick=bool(slip < STICK_SLIP_MAX)))
    sim.close()
    return out


def drop(shape, t_end, spacing=0.1, gap=0.02, dt=2e-3):
    """Elastic body (E 1 MPa, nu 0.3, rho 1000 kg/m^3) dropped from rest `gap` (m) above a
    rigid floor (top y = 0), dt (s) to t_end (s): shape "disk" (radius 0.5 m), "block"
    (1 x 0.5 m) or "tilted" (the block turned 10 deg, landing on a corner). Energy gain
    max_t (K + U + contact + sum m g y - E0) / E0."""
    import pfem_dolfinx as pfem
    mat = pfem.LinearElastic(E=1e6, nu=0.3, rho=1000.0)
    if shape == "disk":
        body = pfem.Body.disk("body", (0.0, 0.5 + gap), 0.5, spacing, mat)
    else:
        c = np.array([[-0.5, -0.25], [0.5, -0.25], [0.5, 0.25], [-0.5, 0.25]])
        if shape == "tilted":
            a = np.radians(10.0)
            c = c @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
        c[:, 1] += gap - c[:, 1].min()
        body = (pfem.Body.polygon("body", c.tolist(), spacing, mat) if shape == "tilted"
                else pfem.Body.rectangle("body", tuple(c[0]), (1.0, 0.5), spacing, mat))
    floor = pfem.Body.rectangle("floor", (-1.5, -0.2), (3.0, 0.2), spacing, pfem.Rigid())
    sim = pfem.Simulation(pfem.Scene([floor, body], gravity=(0.0, -G)), dt=dt, progress=False)
    y0, energy, depth, e0 = body.points[:, 1].copy(), [], [0.0], []

    def record(sim, rec):
        m, p = sim.field("body", "mass"), sim.positions("body")
        if not e0:
            e0.append(G * float(np.sum(m * y0)))
        energy.append(rec.kinetic_energy + rec.strain_energy + rec.contact_energy
                      + G * float(np.sum(m * p[:, 1])))
        depth.append(depth_below(p[:, 1], 0.0))

    failure = run_sim(sim, t_end, record)
    gain = (max(energy) - e0[0]) / e0[0] if energy else float("nan")
    sim.close()
    return dict(failure=failure, penetration_h=max(depth) / spacing, energy_gain=gain,
                quantity="energy gain max (E - E0) / E0", value=gain, reference=0.0,
                reference_text="no gain", error=gain, **newton_stats(sim.history))


def cantilever(load, spacing=0.1, deflection=0.03):
    """5 x 1 m elastic cantilever (E 2.1e7 Pa, nu 0.3), clamped at x = 0, quasi-static,
    the whole load in one step (dt = t_end = 1 s): `load` "traction" (end shear q, Pa) or
    "gravity" (rho g, rho chosen), sized for a Timoshenko tip deflection of `deflection`
    x L. Tip = the particle at (5, 0.5); error of its deflection against Timoshenko."""
    import pfem_dolfinx as pfem
    L, H, E, nu = 5.0, 1.0, 2.1e7, 0.3
    Ep, Gs, I, kappa = E / (1 - nu ** 2), E / (2 * (1 + nu)), H ** 3 / 12, 5.0 / 6.0
    if load == "traction":          # delta per unit q
        unit = H * (L ** 3 / (3 * Ep * I) + L / (kappa * Gs * H))
    else:                           # delta per unit rho
        unit = G * H * (L ** 4 / (8 * Ep * I) + L ** 2 / (2 * kappa * Gs * H))
    size = deflection * L / unit
    rho = size if load == "gravity" else 800.0
    beam = pfem.Body.rectangle("beam", (0.0, 0.0), (L, H), spacing,
                               pfem.LinearElastic(E=E, nu=nu, rho=rho))
    beam.fix(lambda x: x[:, 0] < 1e-9)
    if load == "traction":
        beam.traction(lambda x: x[:, 0] > L - 1e-9, value=lambda t: (0.0, -size))
    tip = int(np.argmin(np.linalg.norm(beam.points - [L, 0.5 * H], axis=1)))
    scene = pfem.Scene([beam], gravity=(0.0, -G) if load == "gravity" else (0.0, 0.0))
    sim = pfem.Simulation(scene, dt=1.0, quasi_static=True, progress=False)
    failure = run_sim(sim, 1.0, None)
    uy = -float(sim.displacements("beam")[tip, 1])
    ref = deflection * L
    sim.close()
    return dict(failure=failure, quantity="tip deflection (m)", value=uy, reference=ref,
                reference_text="Timoshenko", error=uy / ref - 1.0, **newton_stats(sim.history))


def slab_pressure(mu, w, h, k):
    """Mean platen pressure (MPa) of the plane-strain slab method with Coulomb friction mu
    capped at sticking (shear <= k): dp/ds = (2 / h) min(mu p, k), p = 2 k at the free
    edge s = 0, averaged over the half-width w / 2 (mm); h the current height (mm)."""
    if mu == 0.0:
        return 2.0 * k
    s = np.linspace(0.0, 0.5 * w, 2001)
    s_stick = 0.5 * h / mu * np.log(max(1.0, 1.0 / (2.0 * mu)))     # where mu p reaches k
    p = np.where(s < s_stick, 2 * k * np.exp(2 * mu * s / h),
                 2 * k * np.exp(2 * mu * s_stick / h) + 2 * k * (s - s_stick) / h)
    return float(np.trapezoid(p, s) / s[-1])


def upset(mu, n, reduction, steps):
    """Plane-strain upsetting of a J2 perfectly plastic block, H = W = 1 mm (E 200 GPa,
    nu 0.3, sigma_y 200 MPa; mm, MPa, N/mm), spacing H / n, between two pfem.Rigid
    platens (3 W wide), the top one down at 1 mm/s, quasi-static, `steps` steps to the
    height `reduction`. Frictionless: max |F / (2 k w) - 1| from 5 % on and the row-width
    uniformity at the end; friction: F / (slab pressure x contact width) - 1 at the end."""
    import pfem_dolfinx as pfem
    H = W = 1.0
    h, sy, v = H / n, 200.0, 1.0
    k = sy / np.sqrt(3.0)
    block = pfem.Body.rectangle("block", (-0.5 * W, 0.0), (W, H), h,
                                pfem.J2Plastic(E=200e3, nu=0.3, rho=7.85e-9, yield_stress=sy))
    block.fix(lambda x: np.abs(x[:, 0]) < 1e-9, components=(0,))
    half = np.ceil(1.5 * W / h) * h
    bottom = pfem.Body.rectangle("bottom", (-half, -h), (2 * half, h), h, pfem.Rigid())
    top = pfem.Body.rectangle("top", (-half, H), (2 * half, h), h, pfem.Rigid())
    top.prescribe(velocity=lambda t: (0.0, -v))
    scene = pfem.Scene([block, bottom, top], contact=pfem.Contact(friction=mu))
    t_end = reduction * H / v
    sim = pfem.Simulation(scene, dt=t_end / steps, quasi_static=True, progress=False)
    rows = np.round(block.points[:, 1] / h).astype(int)
    rows = [np.flatnonzero(rows == r) for r in np.unique(rows)]
    hist = []

    def record(sim, rec):
        x = sim.positions("block")
        gap = H - v * sim.time                      # current height = platen distance
        widths = np.array([np.ptp(x[r, 0]) for r in rows])
        face = x[x[:, 1] > gap - 0.1 * h]
        w_face = float(np.ptp(face[:, 0])) if len(face) > 1 else widths[-1]
        force = -float(sim.contact_force("block", "top")[1])
        hist.append(dict(reduction=1.0 - gap / H, force=force, w=float(widths.mean()),
                         uniform=float(np.ptp(widths) / widths.mean()), w_face=w_face,
                         height=gap, depth=max(depth_below(x[:, 1], 0.0),
                                               depth_below(-x[:, 1], -gap)) / h))

    failure = run_sim(sim, t_end, record)
    sim.close()
    out = dict(failure=failure, **newton_stats(sim.history),
               penetration_h=max((r["depth"] for r in hist), default=float("nan")),
               reached_reduction=hist[-1]["reduction"] if hist else 0.0)
    if not hist:
        return out
    last = hist[-1]
    if mu == 0.0:
        errors = [r["force"] / (2 * k * r["w"]) - 1.0 for r in hist if r["reduction"] >= 0.05]
        worst = max(errors, key=abs) if errors else float("nan")
        out.update(quantity="F (N/mm) at the end; error: largest F / 2kw - 1 from 5 %", value=last["force"],
                   reference=2 * k * last["w"], reference_text="2 k w", error=worst,
                   width_uniformity=last["uniform"],
                   checks=dict(force=bool(abs(worst) <= UPSET_FORCE_TOL),
                               width=bool(last["uniform"] <= UPSET_WIDTH_TOL)))
    else:
        ref = slab_pressure(mu, last["w_face"], last["height"], k) * last["w_face"]
        factor_form = 2 * k * last["w_face"] * (1 + mu * last["w_face"] / (4 * last["height"]))
        out.update(quantity="platen force at the end (N/mm)", value=last["force"],
                   reference=ref, reference_text="Coulomb slab (sticking cap) x w_c",
                   error=last["force"] / ref - 1.0, slab_friction_factor_form=factor_form,
                   contact_width=last["w_face"], width_uniformity=last["uniform"])
    return out


def graded_block(n, a=1.0, width=10.0, depth=5.0):
    """Particles (gmsh nodes, rank 0 then broadcast) of the half block [0, width] x
    [-depth, 0] (in a), size a / n within 0.3 a of the footing face (0 <= x <= a, y = 0),
    growing linearly to a / 2 at 4 a from it; and each particle's local size."""
    from mpi4py import MPI
    comm, points = MPI.COMM_WORLD, None
    h, coarse, fine_zone, zone = a / n, 0.5 * a, 0.3 * a, 4.0 * a
    if comm.rank == 0:
        import gmsh
        gmsh.initialize()
        gmsh.option.setNumber("General.Terminal", 0)
        g = gmsh.model.geo
        p = [g.addPoint(x, y, 0.0) for x, y in
             [(0, -depth), (width, -depth), (width, 0), (a, 0), (0, 0)]]
        lines = [g.addLine(p[i], p[(i + 1) % 5]) for i in range(5)]
        g.addPlaneSurface([g.addCurveLoop(lines)])
        g.synchronize()
        f = gmsh.model.mesh.field
        dist = f.add("Distance")
        f.setNumbers(dist, "CurvesList", [lines[3]])
        f.setNumber(dist, "Sampling", 400)
        size = f.add("Threshold")
        for key, val in (("InField", dist), ("SizeMin", h), ("SizeMax", coarse),
                         ("DistMin", fine_zone), ("DistMax", zone)):
            f.setNumber(size, key, val)
        f.setAsBackgroundMesh(size)
        for opt in ("MeshSizeExtendFromBoundary", "MeshSizeFromPoints", "MeshSizeFromCurvature"):
            gmsh.option.setNumber(f"Mesh.{opt}", 0)
        gmsh.model.mesh.generate(2)
        points = gmsh.model.mesh.getNodes()[1].reshape(-1, 3)[:, :2].copy()
        gmsh.finalize()
    points = comm.bcast(points, root=0)
    d = np.hypot(np.clip(points[:, 0] - a, 0.0, None), points[:, 1])
    local = h + (coarse - h) * np.clip((d - fine_zone) / (zone - fine_zone), 0.0, 1.0)
    return points, local


def footing(n, penetration, steps):
    """Rough rigid footing of half-width a = 1 (prescribed velocity 1 per s on the top
    particles x <= a, half model, x fixed on x = 0 below it, bottom fixed), quasi-static, to
    `penetration` x a in `steps` steps; graded cloud a / n at the footing; J2 perfectly
    plastic, E 200 GPa, sigma_y 200 MPa (mm, MPa). Mean footing pressure over the last
    20 % of the penetration against Prandtl's (2 + pi) k."""
    import pfem_dolfinx as pfem
    a, v = 1.0, 1.0
    mat = pfem.J2Plastic(E=200e3, nu=0.3, rho=7.85e-9, yield_stress=200.0)
    ref, text = (2 + np.pi) * 200.0 / np.sqrt(3.0), "(2 + pi) k"
    points, local = graded_block(n, a)
    under = lambda x: (x[:, 1] > -1e-9) & (x[:, 0] < a + 1e-9)       # noqa: E731
    block = pfem.Body.from_points("block", points, mat, spacing=local)
    block.fix(lambda x: (x[:, 0] < 1e-9) & ~under(x), components=(0,))   # symmetry
    block.fix(lambda x: x[:, 1] < -5.0 + 1e-9)
    block.prescribe(under, velocity=lambda t: (0.0, -v))
    t_end = penetration * a / v
    sim = pfem.Simulation(pfem.Scene([block]), dt=t_end / steps, quasi_static=True,
                          progress=False)
    curve = []

    def record(sim, rec):
        curve.append((sim.time * v / a, abs(float(sim.reaction("block", where=under)[1])) / a))

    failure = run_sim(sim, t_end, record)
    sim.close()
    out = dict(failure=failure, particles=len(points), **newton_stats(sim.history))
    if curve:
        c = np.array(curve)
        last = c[:, 0] >= 0.8 * penetration - 1e-12
        p = float(c[last, 1].mean()) if last.any() else float(c[-1, 1])
        out.update(quantity="mean pressure, last 20 % of the penetration", value=p,
                   reference=float(ref), reference_text=text, error=p / ref - 1.0,
                   reached_penetration=float(c[-1, 0]), curve=c.tolist())
    return out


def footing_dp(dilatancy, n):
    """The Drucker-Prager strip footing of benchmarks/footing_drucker_prager.py (layer
    12a x 6a, E 100 MPa, nu 0.3, c 20 kPa, phi 20 deg, rough footing of half-width a,
    spacing a / n under it, declared per particle), settled 0.05a in 40 quasi-static
    steps with the library's defaults; the limit pressure (mean over the last 20 % of the settlement reached)
    against c N_c (Prandtl, N_c = 14.835)."""
    from mpi4py import MPI
    import footing_drucker_prager as fdp
    import pfem_dolfinx as pfem
    comm = MPI.COMM_WORLD
    points = fdp.footing_cloud(fdp.A / n, comm)
    # the cloud's own spacing per particle, as a user declares a graded cloud
    scene = fdp.footing_scene(points, dilatancy, spacing=fdp.cloud_spacing(points, fdp.A / n))
    sim = pfem.Simulation(scene, dt=fdp.SETTLEMENT / fdp.VELOCITY / fdp.STEPS,
                          quasi_static=True, progress=False, comm=comm)
    reference = fdp.COHESION * fdp.prandtl_nc(fdp.PHI)
    curve, work = [], [0.0]

    def pressure(sim, record):
        force_y = -(record.external_work - work[0]) / (fdp.VELOCITY * record.dt)
        work[0] = record.external_work
        curve.append((sim.time * fdp.VELOCITY / fdp.A, -force_y / fdp.A / reference))

    failure = run_sim(sim, fdp.SETTLEMENT / fdp.VELOCITY, pressure)
    sim.close()
    out = dict(failure=failure, **newton_stats(sim.history))
    if curve:
        c = np.array(curve)
        last = c[:, 0] >= 0.8 * c[-1, 0] - 1e-12
        ratio = float(c[last, 1].mean())
        out.update(quantity="limit pressure / c N_c, last 20 % of the settlement",
                   value=ratio * reference, reference=reference, reference_text="c N_c",
                   error=ratio - 1.0, reached_settlement=float(c[-1, 0]))
        if dilatancy > 0.0 and n >= 16:       # the target is at a/16
            out["checks"] = dict(footing=bool(abs(ratio - 1.0) <= FOOTING_TOL))
    return out


# ---------------------------------------------------------------- demos (subprocesses)


def _number(pattern, text, group=1):
    m = re.search(pattern, text)
    return float(m.group(group)) if m else None


def _forging(text):
    f, slab = _number(r"platen force ([-\d.]+) N/mm", text), _number(r"slab method ([-\d.]+)\)", text)
    return dict(quantity="platen force (N/mm)", value=f, reference=slab,
                reference_text="slab method (demo)",
                penetration_h=_pct(_number(r"max penetration ([-\d.e]+) %", text)))


def _cutting(text):
    f = _number(r"cutting force ([-\d.]+)", text)
    merchant = _number(r"Merchant, sigma_y = \d+ MPa perfectly plastic: ([-\d.]+)", text)
    return dict(quantity="steady cutting force (N/mm)", value=f, reference=merchant,
                reference_text="Merchant (demo)")


def _die_filling(text):
    h = _number(r"die filling: h ([-\d.e]+) mm", text)
    depths = [_number(rf"inside the {wall} ([-\d.e]+) mm", text) for wall in ("die", "shoe")]
    known = [d for d in depths if d is not None]
    return dict(quantity="final fill ratio", value=_number(r"fill ratio ([-\d.]+) at the end", text),
                reference=None, reference_text="(none printed)",
                penetration_h=max(known) / h if known and h else None)


def _granular(text):
    m = re.search(r"runout \(L_inf - L0\)/L0 = ([-\d.]+), Lube et al. 2005: ([-\d.]+)", text)
    return dict(quantity="runout (L_inf - L0) / L0", value=float(m.group(1)) if m else None,
                reference=float(m.group(2)) if m else None, reference_text="Lube et al. 2005")


def _impact(text):
    gain = _number(r"energy growth max\(E - E0\)/E0 = ([-+\d.e]+)", text)
    return dict(quantity="energy gain max (E - E0) / E0", value=gain, reference=0.0,
                reference_text="no gain", energy_gain=gain, error=gain)


def _pct(x):
    return None if x is None else x / 100.0


DEMOS = {   # scene -> (demo file, extra CLI arguments, parser of its printed summary)
    "demo_forging": ("forging.py", [], _forging),
    "demo_cutting_mu0.3": ("cutting.py", [], _cutting),
    "demo_cutting_mu0": ("cutting.py", ["--friction", "0"], _cutting),
    "demo_die_filling": ("die_filling.py", [], _die_filling),
    "demo_granular_collapse": ("granular_collapse.py", [], _granular),
    "demo_impact": ("impact.py", [], _impact),
}


def run_demo_scene(name, quick, launcher, limit):
    """Run a demo (--quick when quick) under `launcher` with a wall-time limit (s); its
    row from the printed summary and its history.csv."""
    script, extra, parse = DEMOS[name]
    with tempfile.TemporaryDirectory() as out:
        cmd = [*launcher, sys.executable, str(ROOT / "demos" / script), *extra, "--quiet",
               "--out", out] + (["--quick"] if quick else [])
        row, text = run_process(cmd, limit)
        history = Path(out) / "history.csv"
        if history.exists():
            with open(history) as fh:
                recs = list(csv.DictReader(fh))
            its = [int(float(r["newton_iterations"])) for r in recs]
            if its:
                row.update(steps=len(its), newton_median=float(np.median(its)),
                           newton_max=max(its),
                           retries=int(sum(int(float(r["retries"])) for r in recs)))
    failed = re.search(r"StepFailed: [^\n]*", text)
    if failed and row.get("failure"):
        row["failure"] = failed.group(0)
    try:
        row.update({k: v for k, v in parse(text).items() if v is not None or k not in row})
    except Exception as exc:            # a changed summary line is a row, not a crash
        row.setdefault("failure", f"summary not parsed: {exc}")
    if row.get("error") is None and row.get("value") is not None and row.get("reference"):
        row["error"] = row["value"] / row["reference"] - 1.0
    return row


# ---------------------------------------------------------------- the matrix

UPSET_SPACINGS = (10, 16, 20, 24, 32)


def scene_table(quick):
    """{name: (function, kwargs)} of the matrix; quick: the coarse, short subset."""
    t_inc = 0.3 if quick else 0.5
    s = {f"incline_{th}_mu{mu:g}": (incline, dict(theta=th, mu=mu, t_end=t_inc))
         for th, mu in ((15, 0.1), (30, 0.0), (30, 0.3), (15, 0.5), (30, 0.7))}
    # released a spacing above the incline: it lands at ~0.11 s with the along-slope
    # speed of its fall, hops once and, sticking, has slid to rest by ~0.5 s (mu 0.7)
    s.update({f"landing_{th}_mu{mu:g}": (incline, dict(theta=th, mu=mu, t_end=1.0, height=0.05))
              for th, mu in ((30, 0.3), (30, 0.7))})
    for shape in ("disk", "block", "tilted"):
        s[f"drop_{shape}"] = (drop, dict(shape=shape, t_end=0.2 if quick else 0.4,
                                         spacing=0.1 if quick else 0.05,
                                         dt=2e-3 if quick else 1e-3))
    for load in ("traction", "gravity"):
        s[f"cantilever_{load}"] = (cantilever, dict(load=load, spacing=0.1 if quick else 0.05))
    reduction, steps = (0.3, 30) if quick else (0.5, 50)
    for mu in (0.0, 0.1, 0.3):
        for n in ((10, 16) if mu == 0.0 else (10,)) if quick else UPSET_SPACINGS:
            s[f"upset_mu{mu:g}_h{n}"] = (upset, dict(mu=mu, n=n, reduction=reduction,
                                                     steps=steps))
    s["punch_j2_a16"] = (footing, dict(n=16, penetration=0.05, steps=25))
    n_dp = 8 if quick else 16
    for kind, psi in (("assoc", 20.0), ("nonassoc", 0.0)):
        s[f"footing_dp_{kind}_a{n_dp}"] = (footing_dp, dict(dilatancy=psi, n=n_dp))
    for name in DEMOS:
        s[name] = (None, {})
    return s


def run_process(cmd, limit):
    """Run cmd with a wall-time limit (s): (row with wall, failure or exit code, its
    RESULT_TAG line parsed if printed; stdout + stderr text)."""
    t0 = time.perf_counter()
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=ROOT, env=env, start_new_session=True)
    try:
        text, _ = proc.communicate(timeout=limit)
        row = {}
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)          # the scene's own process group
        text, _ = proc.communicate()
        row = dict(failure=f"timeout after {limit:.0f} s")
    row["wall"] = time.perf_counter() - t0
    for line in text.splitlines():
        if line.startswith(RESULT_TAG):
            row.update(json.loads(line[len(RESULT_TAG):]))
    if proc.returncode and "failure" not in row:
        row["code"] = proc.returncode
        tail = [ln for ln in text.splitlines() if ln.strip()][-1:] or [""]
        row["failure"] = f"exit {proc.returncode}: {tail[0][:160]}"
    return row, text


def run_scene_here(name, quick):
    """--scene NAME: run one scene in this process, print its row as one JSON line."""
    from mpi4py import MPI
    fn, kwargs = scene_table(quick)[name]
    t0 = time.perf_counter()
    try:
        row = fn(**kwargs)
    except Exception as exc:            # an error is the row's outcome
        row = dict(failure=f"{type(exc).__name__}: {exc}")
    row["scene_wall"] = MPI.COMM_WORLD.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    row["params"] = kwargs
    if MPI.COMM_WORLD.rank == 0:
        print(RESULT_TAG + json.dumps(row, default=float), flush=True)


def code_version():
    """(commit of the checkout the library is imported from, its modified library/demo
    files as one string, empty when clean)."""
    import pfem_dolfinx
    src = Path(pfem_dolfinx.__file__).resolve().parent.parent

    def git(*a):
        try:
            return subprocess.run(["git", *a], cwd=src, capture_output=True,
                                  text=True).stdout.strip()
        except OSError:
            return ""
    changed = git("status", "--porcelain", "--untracked-files=no", "--", "pfem_dolfinx",
                  "forms", "demos")
    return git("rev-parse", "HEAD") or "unknown", " ".join(
        line.split()[-1] for line in changed.splitlines())


def checks(row):
    """{target: pass} for the targets that apply to the row."""
    c = dict(ran=row.get("failure") is None)
    if row.get("newton_median") is not None:
        c["newton"] = row["newton_median"] <= NEWTON_MEDIAN_MAX
    if row.get("penetration_h") is not None:
        c["penetration"] = row["penetration_h"] <= PENETRATION_MAX
    if row.get("energy_gain") is not None:
        c["energy"] = row["energy_gain"] <= ENERGY_ROUNDOFF
    c.update(row.get("checks") or {})
    return c


def fmt(v, spec=".3g"):
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    return format(v, spec)


def shorten(text, n=90):
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[:n - 3] + "..."


def short_failure(text):
    """A StepFailed message as 'step N at t = T s, after K dt halvings: SNES reason';
    any other failure cut to 90 characters."""
    step = re.search(r"step (\d+) from t=(\S+) s", text)
    cuts = re.search(r"after (\d+) dt halvings", text)
    reason = re.search(r"SNES reason (-?\d+ \w+)", text)
    if step and reason:
        return (f"StepFailed: step {step.group(1)} at t = {step.group(2)} s"
                + (f", after {cuts.group(1)} dt halvings" if cuts else "")
                + f": {reason.group(1)}")
    return shorten(text)


def markdown(rows, meta):
    head = ["scene", "ran", "Newton med / max", "dt cuts", "pen. / h", "energy gain",
            "quantity", "value", "reference", "error", "wall s", "targets"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        c = checks(r)
        targets = ", ".join(f"{k} {'pass' if ok else 'FAIL'}" for k, ok in c.items())
        ref = r.get("reference")
        out.append("| " + " | ".join([
            r["scene"], "yes" if r.get("failure") is None else short_failure(r["failure"]),
            f"{fmt(r.get('newton_median'), 'g')} / {fmt(r.get('newton_max'), 'd')}",
            fmt(r.get("retries"), "d"), fmt(r.get("penetration_h"), ".2%"),
            fmt(r.get("energy_gain"), ".2e"), r.get("quantity", "-"), fmt(r.get("value"), ".4g"),
            f"{fmt(ref, '.4g')} ({r.get('reference_text', '')})" if ref is not None
            else r.get("reference_text", "-"),
            fmt(r.get("error"), "+.2%"), fmt(r.get("wall"), ".1f"), targets]) + " |")
    npass = sum(all(checks(r).values()) for r in rows)
    out += ["", f"{npass} of {len(rows)} scenes meet every target. {meta}"]
    return "\n".join(out) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="coarse, short matrix (< 15 min)")
    ap.add_argument("--only", default=None, help="comma-separated scene names")
    ap.add_argument("--ranks", type=int, default=1, help="run each scene on this many ranks")
    ap.add_argument("--scene", default=None, help=argparse.SUPPRESS)   # one scene, here
    ap.add_argument("--limit", type=float, default=None, help="wall-time limit per scene (s)")
    args = ap.parse_args(argv)
    if args.scene:
        return run_scene_here(args.scene, args.quick)
    table = scene_table(args.quick)
    names = list(table) if not args.only else args.only.split(",")
    unknown = [n for n in names if n not in table]
    if unknown:
        ap.error(f"unknown scene(s) {unknown}; known: {', '.join(table)}")
    launcher = ([str(Path(sys.executable).parent / "mpirun"), "-n", str(args.ranks)]
                if args.ranks > 1 else [])
    base = args.limit or (180.0 if args.quick else 900.0)
    rows, t0 = [], time.perf_counter()
    for name in names:
        limit = base * (2 if name == "demo_die_filling" else 1)
        if name in DEMOS:
            row = run_demo_scene(name, args.quick, launcher, limit)
        else:
            cmd = [*launcher, sys.executable, str(Path(__file__).resolve()), "--scene", name]
            row, _ = run_process(cmd + (["--quick"] if args.quick else []), limit)
        row["scene"] = name
        rows.append(row)
        c = checks(row)
        print(f"{name}: {'ran' if row.get('failure') is None else short_failure(row['failure'])}; "
              f"{row.get('quantity', '')} {fmt(row.get('value'), '.4g')} vs "
              f"{fmt(row.get('reference'), '.4g')} ({fmt(row.get('error'), '+.2%')}); "
              f"Newton {fmt(row.get('newton_median'), 'g')}/{fmt(row.get('newton_max'), 'd')}, "
              f"{fmt(row.get('wall'), '.1f')} s; "
              + ", ".join(f"{k} {'pass' if ok else 'FAIL'}" for k, ok in c.items()), flush=True)
    total = time.perf_counter() - t0
    commit, dirty = code_version()
    meta = (f"{'quick' if args.quick else 'full'} matrix, {args.ranks} rank(s), commit "
            f"{commit}{' with uncommitted changes to ' + dirty if dirty else ''}, total "
            f"{total:.0f} s, load average {os.getloadavg()[0]:.2f}.")
    md = "# Robustness matrix: library defaults, public API only\n\n" + markdown(rows, meta)
    print(md)
    if not args.only:
        stem = "robustness" + ("_quick" if args.quick else "") + (
            f"_np{args.ranks}" if args.ranks > 1 else "")
        (HERE / "results").mkdir(exist_ok=True)
        (HERE / "results" / f"{stem}.md").write_text(md)
        (HERE / "results" / f"{stem}.json").write_text(json.dumps(
            dict(meta=meta, commit=commit, rows=rows), indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
