"""The elastic cantilever under sudden gravity, shared by the benchmark drivers.

5 x 1 m, clamped at x = 0, plane strain, E = 2.1e7 Pa, nu = 0.3, rho = 800 kg/m^3,
gravity (0, -9.81) m/s^2 applied suddenly at t = 0, dt = 0.01 s; tip point (5, 0.5).
"""
import json

import numpy as np

L, H, E, NU, RHO, G, DT = 5.0, 1.0, 2.1e7, 0.3, 800.0, 9.81, 0.01
TIP = (5.0, 0.5)


def grid(spacing):
    """(nx, ny) squares of the fixed grid with this spacing (50 x 10 at 0.1)."""
    return int(round(L / spacing)), int(round(H / spacing))


def beam(spacing, material=None):
    """The pfem Body (particles on the grid points), clamped at x = 0, and its tip index;
    `material` defaults to pfem.LinearElastic(E, NU, RHO) above."""
    import pfem_dolfinx as pfem
    material = material or pfem.LinearElastic(E=E, nu=NU, rho=RHO)
    body = pfem.Body.rectangle("beam", corner=(0.0, 0.0), size=(L, H), spacing=spacing,
                               material=material)
    body.fix(lambda x: x[:, 0] < 1e-9)
    tip = int(np.argmin(np.linalg.norm(body.points - np.asarray(TIP), axis=1)))
    return body, tip


def first_peak(t, uy, threshold=-0.05):
    """(u_y, t) at the first local minimum of u_y below threshold (m), as in
    the Kratos peer script kratos/kratos_cantilever.py (benchmarks/cantilever_peers.py); (nan, nan) if there is none yet."""
    t, uy = np.asarray(t, float), np.asarray(uy, float)
    i = np.flatnonzero((uy[1:-1] < uy[:-2]) & (uy[1:-1] <= uy[2:]) & (uy[1:-1] < threshold)) + 1
    return (float(uy[i[0]]), float(t[i[0]])) if len(i) else (float("nan"), float("nan"))


def report(**summary):
    """The one line a parent benchmark parses from a driver's stdout."""
    print("RESULT " + json.dumps(summary), flush=True)


def parse(stdout):
    lines = [ln for ln in stdout.splitlines() if ln.startswith(("RESULT ", "SUMMARY "))]
    return json.loads(lines[-1].split(" ", 1)[1]) if lines else None


def markdown_table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(out)
