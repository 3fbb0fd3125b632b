"""remesh="auto": it rebuilds the mesh exactly when the moved particles no longer have
the alpha shape they carry (remesh/reuse.py decides), checked against a fresh alpha shape
on the cases that change it (a surface closing a notch, a drop landing, a grain front
running onto a floor) and in a simulation (a bar that tears)."""
import numpy as np

import pfem_dolfinx as pfem
from pfem_dolfinx.remesh import alpha_shape_triangles
from pfem_dolfinx.remesh.alpha_shape import triangle_areas
from pfem_dolfinx.remesh.reuse import kept_alpha_shape

ALPHA, TOLERANCE = 1.3, 0.05


def grid(nx, ny, h=1.0, origin=(0.0, 0.0)):
    x, y = np.meshgrid(np.arange(nx) * h, np.arange(ny) * h)
    return np.column_stack([x.ravel(), y.ravel()]) + origin


def surface_closes(points, moved=None, h=1.0):
    """Triangulate `points`; would that alpha shape, carried to `moved`, be rebuilt?"""
    tri = alpha_shape_triangles(points, np.full(len(points), h), ALPHA)
    moved = points if moved is None else moved
    return kept_alpha_shape(moved, np.full(len(points), h), ALPHA, tri, TOLERANCE) is None


def meshed_area(points, cells):
    return float(np.abs(triangle_areas(points, cells, signed=True)).sum())


def test_notch_closing_and_free_particle_landing_are_seen():
    """Ground truth is a fresh alpha shape: wherever it meshes more area than the cells
    carried to the moved particles, the trigger must have fired (no false negatives)."""
    # a U: two prongs 3 spacings high on a base 9 wide; the right part moves left and
    # the base between the prongs is squeezed uniformly
    base, left, right = grid(9, 2), grid(2, 3, origin=(0.0, 2.0)), grid(2, 3, origin=(7.0, 2.0))
    points = np.concatenate([base, left, right])
    h = np.ones(len(points))
    carried = alpha_shape_triangles(points, h, ALPHA).cells
    assert not surface_closes(points)
    grew = []
    for gap in (5.5, 4.0, 3.0, 2.0, 1.5):          # gap between the prongs' facing sides
        x = points[:, 0]
        moved = points.copy()
        moved[:, 0] = np.where(x <= 1.0, x, np.where(x >= 7.0, x - (6.0 - gap),
                                                      1.0 + (x - 1.0) * gap / 6.0))
        fresh = alpha_shape_triangles(moved, h, ALPHA).cells
        gain = meshed_area(moved, fresh) - meshed_area(moved, carried)
        closes = surface_closes(points, moved)
        print(f"gap {gap}: fresh alpha shape gains {gain:.3f} h^2; trigger {closes}")
        assert closes or gain < 1e-9
        grew.append(gain > 1e-9)
    assert grew[-1]                               # the notch does close at the end
    # a free drop falling onto a flat surface: seen within 2 alpha h, not further away
    drop = np.vstack([grid(10, 2), [[4.5, 1.0 + 3 * ALPHA]]])
    assert not surface_closes(drop)
    landing = drop.copy()
    landing[-1, 1] = 2.5
    assert surface_closes(drop, landing)


def test_a_front_running_onto_a_floor_is_seen():
    """The granular collapse's case: a block of grains one spacing above two floor rows of
    the same body, meshed to them under its base, slides along: the fresh alpha shape
    meshes the new floor under the front (a concave corner fill, two surface edges
    apart), and the trigger must see it."""
    floor = grid(12, 2)
    grains = grid(4, 3, origin=(0.0, 2.0))
    points = np.concatenate([floor, grains])
    h = np.ones(len(points))
    carried = alpha_shape_triangles(points, h, ALPHA).cells
    assert not surface_closes(points)
    moved = points.copy()
    moved[len(floor):, 0] += 0.6                  # the grains slide, the floor stays
    fresh = alpha_shape_triangles(moved, h, ALPHA).cells
    gain = meshed_area(moved, fresh) - meshed_area(moved, carried)
    print(f"fresh alpha shape gains {gain:.3f} h^2")
    assert gain > 1e-9 and surface_closes(points, moved)


def test_auto_remeshes_when_a_body_tears():
    """A soft bar (wave speed 1 m/s) whose ends are pulled at 2 m/s tears near its ends.
    With remesh="auto" and no interval, the mesh is rebuilt when cells stretch past the
    alpha test, so the driven end columns come off (their particles in no cell, the cells
    joining them gone); a bar that does not tear is never remeshed."""
    mat = pfem.LinearElastic(E=1e3, nu=0.3, rho=1e3)

    def pulled_bar(speed):
        bar = pfem.Body.rectangle("bar", (0.0, 0.0), (2.0, 0.2), 0.1, mat)
        bar.prescribe(lambda x: x[:, 0] < 1e-9, velocity=lambda t: (-speed, 0.0))
        bar.prescribe(lambda x: x[:, 0] > 2.0 - 1e-9, velocity=lambda t: (speed, 0.0))
        sim = pfem.Simulation(pfem.Scene([bar]), dt=0.01, progress=False, remesh="auto",
                              remesh_interval=10**6, gamma=0.6, beta=0.3025)
        sim.step()
        cells = sim.comm.bcast(len(sim.alpha_shape("bar").cells) if sim.comm.rank == 0 else None)
        sim.run(0.3)
        shape = sim.comm.bcast(sim.alpha_shape("bar") if sim.comm.rank == 0 else None)
        return sum(r.remeshed for r in sim.history[1:]), cells, len(shape.cells), len(shape.isolated)

    remeshes, before, after, torn_off = pulled_bar(2.0)
    print(f"torn bar: {remeshes} remeshes in 29 steps, cells {before} -> {after}, "
          f"{torn_off} particles torn off")
    assert remeshes >= 1 and after < before and torn_off > 0
    remeshes, before, after, torn_off = pulled_bar(0.02)
    print(f"slowly pulled bar: {remeshes} remeshes, cells {before} -> {after}")
    assert remeshes == 0 and after == before and torn_off == 0
