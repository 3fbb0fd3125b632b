"""Side by side: PFEM vs fixed-mesh dolfinx vs Kratos on the elastic cantilever.

Measured, in one run on one machine, one rank and OMP_NUM_THREADS=1 each, as the wall time
of the whole process (each code is spawned as a subprocess, so start-up, imports and mesh
set-up count alike): the cantilever (5 x 1 m, clamped at x = 0, E = 2.1e7 Pa, nu = 0.3,
rho = 800 kg/m^3, sudden gravity, dt = 0.01 s, t_end = 2 s) at spacing 0.1, 0.05, 0.025 m
(--quick: 0.1 only and t_end 0.6 s; --spacings, --t-end to choose) with
  - PFEM, remesh="always" (the method)          drivers/pfem_cantilever.py
  - PFEM, remesh="never" (our fixed mesh)       drivers/pfem_cantilever.py --remesh never
  - plain dolfinx UL Newmark on the Kratos grid drivers/dolfinx_fixed_cantilever.py
  - Kratos Multiphysics 10.4.4 (own venv, /tmp/kratos-venv): UpdatedLagrangianElement2D3N,
    HyperElasticPlaneStrain2DLaw (Neo-Hookean), Newmark beta = 1/4, residual criterion
    rel 1e-6, sparse_lu, fixed nx x ny grid split along one diagonal
    (kratos/kratos_cantilever.py of the peer scripts' folder, which is not part of this
    repository: give it with --peers DIR or the environment variable PFEM_PEERS_DIR;
    without it, or if Kratos cannot be installed, the Kratos columns are skipped with a
    message and the PFEM and dolfinx columns run).
and the first peak of u_y(5, 0.5) and its time for each (drivers/cantilever.first_peak).
JIT caches are warmed by one untimed short run of each code first.

Reference numbers (the peer scripts' README.md, "one of these machines", whole process, one
thread): Kratos 5.2 / 22 / 103 s at 50x10 / 100x20 / 200x40;
plain dolfinx 1.1 / 3.2 / 16.4 s; Kratos first peak -0.6339 m at 0.48 s (50x10), -0.6522
(100x20), -0.6574 (200x40); dolfinx agrees to 1e-4 m. Targets: PFEM <= 0.5x Kratos
at 0.1, <= 0.33x Kratos at 0.025, <= 1.5x fixed-mesh dolfinx at 0.025, first peak within
1 % of the fixed-mesh (dolfinx) value at the same spacing.
Writes results/cantilever_peers.{json,md} (cantilever_peers_quick.* with --quick).
"""
import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DRIVERS = HERE / "drivers"
sys.path.insert(0, str(DRIVERS))
import cantilever as cl  # noqa: E402
import kratos_env  # noqa: E402

# the Kratos peer script, relative to the peer scripts' folder (--peers / PFEM_PEERS_DIR)
KRATOS_SCRIPT = Path("kratos") / "kratos_cantilever.py"
KRATOS_OPTIONS = ["--element", "UpdatedLagrangianElement2D3N", "--law",
                  "HyperElasticPlaneStrain2DLaw", "--scheme", "newmark", "--tol", "1e-6"]
TARGET_KRATOS = {0.1: 0.5, 0.025: 0.33}
TARGET_DOLFINX = {0.025: 1.5}
PEAK_TOLERANCE = 1.0    # %
ENV = {**os.environ, "OMP_NUM_THREADS": "1",
       "XDG_CACHE_HOME": os.environ.get("XDG_CACHE_HOME", str(HERE.parent / ".venv" / "cache"))}


def timed(cmd, cwd=None):
    """(whole-process wall time s, parsed RESULT/SUMMARY dict) of one subprocess."""
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=cwd, env=ENV, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed:\n{r.stderr[-2000:]}")
    return wall, cl.parse(r.stdout)


def commands(spacing, t_end, kratos_py, kratos_script=None):
    """{code: (cmd, post-processing)} for one spacing."""
    py, nx, ny = sys.executable, *cl.grid(spacing)
    args = ["--spacing", str(spacing), "--t-end", str(t_end)]
    runs = {"pfem": ([py, DRIVERS / "pfem_cantilever.py", *args, "--remesh", "always"], None),
            "pfem_never": ([py, DRIVERS / "pfem_cantilever.py", *args, "--remesh", "never"], None),
            "dolfinx": ([py, DRIVERS / "dolfinx_fixed_cantilever.py", *args], None)}
    if kratos_py:
        out = tempfile.mkdtemp(prefix="kratos-cantilever-")
        runs["kratos"] = ([kratos_py, kratos_script, "--nx", str(nx), "--ny", str(ny),
                           "--dt", str(cl.DT), "--tend", str(t_end), *KRATOS_OPTIONS,
                           "--out", out], out)
    return runs


def run_one(cmd, kratos_out):
    wall, res = timed(cmd)
    if kratos_out is not None:   # same first-peak rule for every code: from the tip history
        h = np.loadtxt(Path(kratos_out) / "tip_history.csv", delimiter=",", skiprows=1)
        res["first_peak"], res["t_first_peak"] = cl.first_peak(h[:, 0], h[:, 2])
        res["loop_wall_s"] = res.pop("solve_wall_s")
        shutil.rmtree(kratos_out, ignore_errors=True)
    res["wall_s"] = wall
    return res


def kratos_setup(peers, log):
    """(python with Kratos, path of the Kratos script), or (None, None) with one message."""
    script = Path(peers).expanduser().resolve() / KRATOS_SCRIPT if peers else None
    if script is None or not script.exists():
        log("Kratos columns skipped: "
            + (f"{script} not found" if script else "no folder of peer scripts given")
            + f" (give the folder that holds {KRATOS_SCRIPT} with --peers DIR or "
              "PFEM_PEERS_DIR=DIR)")
        return None, None
    py = kratos_env.kratos_python(log)
    return py, (script if py else None)


def ratio_cell(num, den, target):
    if num is None or den is None:
        return "-"
    r = num / den
    return f"{r:.2f}" + (f" ({'ok' if r <= target else 'MISS'} <= {target})" if target else "")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--spacings", type=float, nargs="+", default=[0.1, 0.05, 0.025])
    p.add_argument("--t-end", type=float, default=2.0)
    p.add_argument("--quick", action="store_true", help="spacing 0.1, t_end 0.6 s")
    p.add_argument("--no-kratos", action="store_true")
    p.add_argument("--peers", metavar="DIR", default=os.environ.get("PFEM_PEERS_DIR"),
                   help="folder of the peer scripts, holding kratos/kratos_cantilever.py "
                        "(default: $PFEM_PEERS_DIR; without it the Kratos columns are skipped)")
    a = p.parse_args()
    if a.quick:
        a.spacings, a.t_end = [0.1], 0.6
    notes = []
    log = lambda msg: (print(msg, flush=True), notes.append(msg))  # noqa: E731
    kratos_py, kratos_script = (None, None) if a.no_kratos else kratos_setup(a.peers, log)
    for cmd, out in commands(0.1, 2 * cl.DT, kratos_py, kratos_script).values():  # warm caches
        run_one(cmd, out)
    rows = []
    for h in a.spacings:
        row = {"spacing": h, "grid": "x".join(map(str, cl.grid(h)))}
        for code, (cmd, out) in commands(h, a.t_end, kratos_py, kratos_script).items():
            row[code] = run_one(cmd, out)
            print(f"  spacing {h}: {code:10s} {row[code]['wall_s']:7.2f} s, first peak "
                  f"{row[code]['first_peak']:.4f} m at {row[code]['t_first_peak']:.2f} s", flush=True)
        rows.append(row)

    wall = lambda r, c: r[c]["wall_s"] if c in r else None  # noqa: E731
    peak = lambda r, c: f"{r[c]['first_peak']:.4f} @ {r[c]['t_first_peak']:.2f}" if c in r else "-"  # noqa: E731
    fmt = lambda x: "-" if x is None else f"{x:.2f}"  # noqa: E731
    table = []
    for r in rows:
        h, ref = r["spacing"], r["dolfinx"]["first_peak"]
        d_fixed = 100 * (r["pfem"]["first_peak"] - ref) / abs(ref)
        d_never = 100 * (r["pfem"]["first_peak"] - r["pfem_never"]["first_peak"]) / abs(ref)
        r["peak_diff_vs_dolfinx_pct"], r["peak_diff_vs_never_pct"] = d_fixed, d_never
        table.append([h, r["grid"], fmt(wall(r, "pfem")), fmt(wall(r, "pfem_never")),
                      fmt(wall(r, "dolfinx")), fmt(wall(r, "kratos")),
                      ratio_cell(wall(r, "pfem"), wall(r, "kratos"), TARGET_KRATOS.get(h)),
                      ratio_cell(wall(r, "pfem"), wall(r, "dolfinx"), TARGET_DOLFINX.get(h)),
                      peak(r, "pfem"), peak(r, "pfem_never"), peak(r, "dolfinx"), peak(r, "kratos"),
                      f"{d_fixed:+.3f} ({'ok' if abs(d_fixed) <= PEAK_TOLERANCE else 'MISS'} <= 1%)",
                      f"{d_never:+.3f}"])
    header = ["spacing", "grid", "PFEM s", "PFEM never s", "dolfinx fixed s", "Kratos s",
              "PFEM/Kratos", "PFEM/dolfinx", "peak PFEM m @ s", "peak PFEM never",
              "peak dolfinx fixed", "peak Kratos", "PFEM vs fixed %", "PFEM vs never %"]
    md = cl.markdown_table(header, table)
    info = (f"t_end = {a.t_end} s, dt = {cl.DT} s; whole-process wall time, 1 rank, "
            f"OMP_NUM_THREADS=1, {platform.node()} ({os.cpu_count()} cores, load average "
            f"{os.getloadavg()[0]:.2f} at end). Kratos: "
            + (f"KratosMultiphysics {kratos_env.VERSION} (+ StructuralMechanics, LinearSolvers, "
               f"ConstitutiveLaws {kratos_env.VERSION}) in {kratos_env.VENV}, "
               f"{KRATOS_SCRIPT.name} {' '.join(KRATOS_OPTIONS)}" if kratos_py else "skipped"))
    print(md + "\n" + info + "".join(f"\n{n}" for n in notes))
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    stem = "cantilever_peers" + ("_quick" if a.quick else "")
    (out / f"{stem}.json").write_text(json.dumps(dict(info=info, notes=notes, rows=rows), indent=2))
    (out / f"{stem}.md").write_text("# Cantilever: PFEM vs fixed-mesh dolfinx vs Kratos\n\n"
                                    + md + "\n\n" + info + "".join(f"\n\n{n}" for n in notes) + "\n")


if __name__ == "__main__":
    main()
