"""One PFEM run of the cantilever (a whole process, timed by the parent benchmark).

usage: pfem_cantilever.py --spacing 0.1 --t-end 2.0 --remesh always|never|auto
Prints RESULT {...}: first peak of u_y(5, 0.5), its time, loop wall time, steps, particles.
"""
import argparse
import time

import numpy as np

import cantilever as cl

p = argparse.ArgumentParser()
p.add_argument("--spacing", type=float, default=0.1)
p.add_argument("--t-end", type=float, default=2.0)
p.add_argument("--remesh", default="always")
a = p.parse_args()

import pfem_dolfinx as pfem  # noqa: E402

body, tip = cl.beam(a.spacing)
sim = pfem.Simulation(pfem.Scene([body], gravity=(0.0, -cl.G)), dt=cl.DT, remesh=a.remesh,
                      progress=False)
t, uy = [0.0], [0.0]


def record(sim, rec):
    t.append(rec.t)
    uy.append(sim.displacements("beam")[tip, 1])


t0 = time.perf_counter()
sim.run(a.t_end, callback=record)
loop = time.perf_counter() - t0
peak, t_peak = cl.first_peak(t, uy)
cl.report(code=f"pfem remesh={a.remesh}", spacing=a.spacing, particles=len(body.points),
          steps=len(sim.history), newton_iterations=sum(r.newton_iterations for r in sim.history),
          first_peak=peak, t_first_peak=t_peak, uy_end=float(uy[-1]), loop_wall_s=loop)
