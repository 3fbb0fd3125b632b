"""Particle insertion and removal (remesh/insertion.py, Simulation(refine=...)).

The rules: a particle at the midpoint of every interior cell edge longer than
max_edge h; of two particles closer than min_distance h one goes unless protected. The
facts checked: the rules hold (and only the cells that break them are touched), the
inserted state is the P1 interpolant over the host cell, insertion keeps the meshed area
and the linear momentum int rho v to round-off, the options are validated on every rank,
and a checkpoint taken after a refinement restarts exactly (1 and 2 ranks).
"""
import numpy as np
import pytest
from mpi4py import MPI

import pfem_dolfinx as pfem
from pfem_dolfinx.clouds import rectangle_cloud
from pfem_dolfinx.remesh.alpha_shape import alpha_shape_triangles, triangle_areas
from pfem_dolfinx.remesh.insertion import (close_pairs, crowded_particles, insertion_edges,
                                           interior_edges, long_edges, refined_arrays,
                                           split_cells)

H = 0.1          # spacing (m)
STRETCH = 1.5    # the grid stretched in x: diagonals sqrt(1.5^2 + 1) h = 1.80 h > 1.6 h


def stretched_cloud(nx=8, ny=5, jitter=0.0, seed=0):
    x = rectangle_cloud((0.0, 0.0), (nx * H, ny * H), H) * np.array([STRETCH, 1.0])
    rng = np.random.default_rng(seed)
    return x + jitter * H * rng.uniform(-1.0, 1.0, x.shape)


def test_the_insertion_rule_picks_exactly_the_long_interior_edges():
    x = stretched_cloud(jitter=0.05)
    h = np.full(len(x), H)
    cells = alpha_shape_triangles(x, h, 1.3).cells
    edges = interior_edges(cells)
    length = np.linalg.norm(x[edges[:, 1]] - x[edges[:, 0]], axis=1)
    picked = long_edges(x, cells, h, 1.6)
    key = lambda e: e[:, 0] * len(x) + e[:, 1]
    assert np.array_equal(np.sort(key(picked)), np.sort(key(edges[length > 1.6 * H])))
    assert len(picked) > 0
    # the unstretched grid (diagonal sqrt 2 h = 1.41 h) is left alone
    grid = rectangle_cloud((0.0, 0.0), (0.8, 0.5), H)
    assert len(long_edges(grid, alpha_shape_triangles(grid, h[:len(grid)], 1.3).cells,
                          h[:len(grid)], 1.6)) == 0


def test_inserted_midpoints_keep_the_minimum_distance():
    # a fan of thin cells at a point: its long edges' midpoints crowd; the longest go first
    angles = np.linspace(0.0, 0.6, 7)
    rim = 1.8 * H * np.column_stack([np.cos(angles), np.sin(angles)])
    x = np.vstack([[0.0, 0.0], rim])
    h = np.full(len(x), H)
    cells = np.column_stack([np.zeros(6, int), np.arange(1, 7), np.arange(2, 8)])
    edges = insertion_edges(x, cells, h, 1.6, 0.5)
    assert 0 < len(edges) < 5            # 5 interior radial edges, midpoints 0.09 h apart
    mid = 0.5 * (x[edges[:, 0]] + x[edges[:, 1]])
    pairs = close_pairs(np.vstack([x, mid]), np.full(len(x) + len(mid), H), 0.5)
    assert not (pairs >= len(x)).any()     # (the rim's own particles are 0.19 h apart)


def test_the_inserted_state_is_the_host_cell_interpolant():
    x = stretched_cloud(jitter=0.1, seed=1)
    n = len(x)
    h = np.full(n, H)
    cells = alpha_shape_triangles(x, h, 1.3).cells
    rng = np.random.default_rng(2)
    fields = {"x": x, "v": rng.normal(size=(n, 2)), "stress": rng.normal(size=(n, 4)),
              "eps_p": rng.uniform(size=n), "tag": rng.uniform(size=n) < 0.7}
    edges = insertion_edges(x, cells, h, 1.6, 0.5)
    new, body, old_to_new, _ = refined_arrays(fields, np.zeros(n, np.int64), [], edges)
    inserted = np.setdiff1d(np.arange(len(body)), old_to_new)
    assert len(inserted) == len(edges) > 0
    # every host cell (the two cells of the edge): barycentric coordinates of the new
    # particle, and the P1 interpolant of each field there
    for k, (a, b) in zip(inserted, edges):
        hosts = cells[((cells == a) | (cells == b)).sum(axis=1) == 2]
        assert len(hosts) == 2
        for cell in hosts:
            corners = x[cell]
            T = np.column_stack([corners[1] - corners[0], corners[2] - corners[0]])
            l12 = np.linalg.solve(T, new["x"][k] - corners[0])
            weights = np.array([1.0 - l12.sum(), *l12])
            assert (weights > -1e-12).all()              # inside the host cell
            for name in ("v", "stress", "eps_p"):
                expected = np.tensordot(weights, fields[name][cell], axes=1)
                assert np.allclose(new[name][k], expected, rtol=0, atol=1e-12), name
        # a tag holds on the segment between two tagged particles
        assert new["tag"][k] == (fields["tag"][a] and fields["tag"][b])
    # the old particles keep their values, in their order
    assert np.array_equal(new["v"][old_to_new], fields["v"])


def test_the_halves_of_a_split_cell_tile_it():
    # the Gauss state (constant per cell) of a bisected cell goes to its two halves:
    # they must tile the parent, so that its mass rho A is kept
    x = stretched_cloud(jitter=0.1, seed=5)
    n = len(x)
    h = np.full(n, H)
    cells = alpha_shape_triangles(x, h, 1.3).cells
    edges = insertion_edges(x, cells, h, 1.6, 0.5)
    new, _, old_to_new, midpoints = refined_arrays({"x": x}, np.zeros(n, np.int64), [], edges)
    parent, children = split_cells(cells, edges, old_to_new, midpoints)
    assert len(parent) > 0
    halves = triangle_areas(new["x"], children.reshape(-1, 3)).reshape(-1, 2)
    assert np.allclose(halves.sum(axis=1), triangle_areas(x, cells[parent]), rtol=1e-13, atol=0)
    assert np.isin(children, midpoints).any(axis=2).all()      # each half has the midpoint


def test_splitting_an_edge_keeps_mass_and_momentum_of_any_field():
    # one long edge split: the mesh of the untouched cells and the halves of its two
    # cells (each half with its parent's rho) carries the same int rho dA and int rho v dA
    # (P1 v, the midpoint's v the mean of the edge's) to round-off, whatever v and rho
    x = stretched_cloud(jitter=0.1, seed=6)
    n = len(x)
    h = np.full(n, H)
    cells = alpha_shape_triangles(x, h, 1.3).cells
    edge = long_edges(x, cells, h, 1.6)[:1]
    rng = np.random.default_rng(7)
    v, rho = rng.normal(size=(n, 2)), rng.uniform(1000.0, 2000.0, len(cells))
    new, _, old_to_new, midpoints = refined_arrays({"x": x, "v": v}, np.zeros(n, np.int64),
                                                   [], edge)
    parent, children = split_cells(cells, edge, old_to_new, midpoints)
    assert len(parent) == 2                                    # an interior edge
    untouched = np.setdiff1d(np.arange(len(cells)), parent)
    split_mesh = np.concatenate([old_to_new[cells[untouched]], children.reshape(-1, 3)])
    split_rho = np.concatenate([rho[untouched], np.repeat(rho[parent], 2)])

    def mass_and_momentum(points, cells, rho, velocity):
        m = rho * triangle_areas(points, cells)
        return m.sum(), (m[:, None] * velocity[cells].mean(axis=1)).sum(axis=0)

    m0, p0 = mass_and_momentum(x, cells, rho, v)
    m1, p1 = mass_and_momentum(new["x"], split_mesh, split_rho, new["v"])
    assert abs(m1 - m0) < 1e-13 * m0
    assert np.allclose(p1, p0, rtol=0, atol=1e-13 * np.abs(p0).max())


def test_insertion_keeps_the_area_and_the_momentum_of_a_linear_field():
    x = stretched_cloud(jitter=0.05, seed=3)
    n = len(x)
    h = np.full(n, H)
    tri = alpha_shape_triangles(x, h, 1.3)
    v = np.column_stack([1.0 + 2.0 * x[:, 1], -0.5 + 3.0 * x[:, 0]])   # linear (m/s)
    edges = insertion_edges(x, tri.cells, h, 1.6, 0.5)
    new, _, _, _ = refined_arrays({"x": x, "v": v, "h": h}, np.zeros(n, np.int64), [], edges)
    refined = alpha_shape_triangles(new["x"], new["h"], 1.3)

    def area_and_momentum(points, cells, velocity):     # rho = 1: int v dA, P1 exact
        area = triangle_areas(points, cells)
        return area.sum(), (area[:, None] * velocity[cells].mean(axis=1)).sum(axis=0)

    a0, m0 = area_and_momentum(x, tri.cells, v)
    a1, m1 = area_and_momentum(new["x"], refined.cells, new["v"])
    assert len(refined.cells) > len(tri.cells)
    assert abs(a1 - a0) < 1e-13 * a0
    assert np.allclose(m1, m0, rtol=1e-13, atol=0)
    assert len(refined.isolated) == 0            # every inserted particle is meshed


def test_removal_obeys_the_distance_rule():
    rng = np.random.default_rng(4)
    x = rng.uniform(0.0, 1.0, (400, 2))           # a random cloud: many close pairs
    h = np.full(len(x), H)
    protected = rng.uniform(size=len(x)) < 0.2
    removed = crowded_particles(x, h, 0.5, ~protected)
    assert len(removed) > 0
    assert not protected[removed].any()           # supported/boundary particles stay
    kept = np.setdiff1d(np.arange(len(x)), removed)
    pairs = kept[close_pairs(x[kept], h[kept], 0.5)]
    # what stays too close is between protected particles only
    assert protected[pairs].all()
    # and nothing was removed without need: each removed particle is within the
    # distance of a kept one
    d = np.linalg.norm(x[removed][:, None] - x[kept][None], axis=2)
    assert (d.min(axis=1) < 0.5 * H).all()
    # the greedy choice: the same set as keeping particles one by one in index order
    # (protected first), each unless a kept one lies within the distance
    reference, taken = [], np.zeros(len(x), bool)
    for i in np.concatenate([np.flatnonzero(protected), np.flatnonzero(~protected)]):
        near = np.linalg.norm(x[taken] - x[i], axis=1) < 0.5 * H
        if protected[i] or not near.any():
            taken[i] = True
        else:
            reference.append(i)
    assert np.array_equal(removed, np.sort(reference))


@pytest.mark.parametrize("kwargs", [dict(max_edge=1.4), dict(max_edge=float("nan")),
                                    dict(min_distance=0.0), dict(min_distance=0.9),
                                    dict(max_edge=1.5, min_distance=0.6),
                                    dict(max_edge="2")])
def test_bad_refinement_values_raise_on_every_rank(kwargs):
    with pytest.raises(ValueError, match="Refinement"):
        pfem.Refinement(**kwargs)


def test_refine_must_be_a_refinement():
    body = pfem.Body.rectangle("b", (0, 0), (0.4, 0.2), H, pfem.LinearElastic(1e6, 0.3, 1000.0))
    with pytest.raises(ValueError, match="refine must be None or a pfem.Refinement"):
        pfem.Simulation(pfem.Scene([body]), dt=1e-3, refine=1.6, progress=False)


def stretched_body():
    """A free elastic block whose cloud is stretched 1.5 in x (spacing h in y): the first
    remesh inserts a particle at the centre of every interior cell."""
    return pfem.Body.from_points("block", stretched_cloud(), pfem.LinearElastic(1e6, 0.3, 1000.0),
                                 spacing=H)


def test_a_simulation_keeps_area_and_momentum_through_insertion():
    body = stretched_body()
    area = 8 * STRETCH * H * 5 * H
    sim = pfem.Simulation(pfem.Scene([body]), dt=1e-3, progress=False,
                          refine=pfem.Refinement())
    n0 = len(sim.particles.x)
    x = sim.particles.x
    # a translation with a shear: linear, and its mean over the block is v0
    v0 = np.array([0.3, -0.2])
    sim.particles.v[:] = v0 + np.column_stack([0.5 * (x[:, 1] - x[:, 1].mean()),
                                               np.zeros(n0)])
    record = sim.step()
    assert len(sim.particles.x) > n0                   # particles were inserted
    assert len(sim.positions("block")) == len(sim.particles.x)
    # no external force: int rho v = rho A v0 through the insertion and the step
    assert np.allclose(record.momentum, 1000.0 * area * v0, rtol=1e-10, atol=0)
    at_rest = pfem.Simulation(pfem.Scene([stretched_body()]), dt=1e-3, progress=False,
                              refine=pfem.Refinement())
    at_rest.step()
    assert abs(at_rest.mesh_area() - area) < 1e-12 * area


def test_a_checkpoint_after_insertion_restarts_exactly(tmp_path):
    comm = MPI.COMM_WORLD
    folder = comm.bcast(str(tmp_path) if comm.rank == 0 else None, root=0)

    def make():
        body = stretched_body()
        body.fix(lambda x: x[:, 0] < 1e-9)
        # the tangent of every iterate: a lagged one persists over steps, which a
        # restart cannot reproduce (the runs then differ within the SNES tolerance)
        return pfem.Simulation(pfem.Scene([body], gravity=(0.0, -9.81)), dt=1e-3,
                               progress=False, refine=pfem.Refinement(),
                               petsc_options={"snes_lag_jacobian": 1})

    sim = make()
    n0 = len(sim.particles.x)
    for _ in range(2):
        sim.step()
    assert len(sim.particles.x) > n0
    sim.checkpoint(folder)
    count = len(sim.particles.x)
    for _ in range(3):
        sim.step()
    resumed = make().restart(folder)
    assert len(resumed.particles.x) == count and resumed.step_index == 2
    while resumed.step_index < sim.step_index:
        resumed.step()
    # as tests/test_restart.py: to 1e-12 of the displacement (the restarted run
    # rebuilds the mesh the other one moved: another summation order)
    scale = np.abs(sim.displacements("block")).max()
    assert scale > 0
    assert np.abs(resumed.positions("block") - sim.positions("block")).max() <= 1e-12 * scale
    assert np.array_equal(resumed.supported("block"), sim.supported("block"))
    assert sim.supported("block")[:, 0].sum() == 6      # the fixed edge x = 0: 6 particles


def test_a_restart_whose_first_step_refines_goes_on_exactly(tmp_path):
    # the checkpoint's Gauss state is keyed by the particles of its time: the first step
    # after the restart renumbers it (and splits it onto the halves) like a running sim
    comm = MPI.COMM_WORLD
    folder = comm.bcast(str(tmp_path) if comm.rank == 0 else None, root=0)

    def make():
        x = rectangle_cloud((0.0, 0.0), (0.8, 0.5), H)
        body = pfem.Body.from_points("block", x, pfem.LinearElastic(1e5, 0.3, 1000.0), spacing=H)
        sim = pfem.Simulation(pfem.Scene([body]), dt=2e-3, progress=False,
                              refine=pfem.Refinement(), petsc_options={"snes_lag_jacobian": 1})
        sim.particles.v[:, 0] = 40.0 * (sim.particles.x[:, 0] - 0.4)   # stretching (m/s)
        return sim

    probe, counts = make(), []
    while len(counts) < 2 or counts[-1] == counts[-2]:
        probe.step()
        counts.append(len(probe.particles.x))
        assert len(counts) < 30, "the stretching block never refined"
    first = len(counts)              # the first step that inserts (after step 1)
    assert first >= 2
    sim = make()
    while sim.step_index < first - 1:
        sim.step()
    sim.checkpoint(folder)
    while sim.step_index < first + 2:
        sim.step()
    resumed = make().restart(folder)
    while resumed.step_index < sim.step_index:
        resumed.step()
    assert len(resumed.particles.x) == len(sim.particles.x) > counts[0]
    scale = np.abs(sim.displacements("block")).max()
    assert np.abs(resumed.positions("block") - sim.positions("block")).max() <= 1e-12 * scale
    assert np.allclose(resumed.stresses("block"), sim.stresses("block"), rtol=0,
                       atol=1e-12 * np.abs(sim.stresses("block")).max())


def test_close_pairs_split_over_the_ranks_are_the_serial_ones():
    """close_pairs with comm (each rank one slab of the cloud): the same pairs as the
    serial search, on every rank, also for pairs across the cuts and points at a cut."""
    from mpi4py import MPI

    from pfem_dolfinx.remesh.insertion import close_pairs
    comm = MPI.COMM_WORLD
    rng = np.random.default_rng(5)
    points = comm.bcast(rng.random((3000, 2)) * [4.0, 1.0])
    points[1::7] = points[::7][: len(points[1::7])] + 0.01     # many close pairs
    points[5, 0] = np.quantile(points[:, 0], 0.5)              # a point on the middle cut
    h = np.full(len(points), 0.1)
    serial = close_pairs(points, h, 0.3)
    split = close_pairs(points, h, 0.3, comm)
    order = lambda p: p[np.lexsort((p[:, 1], p[:, 0]))]
    assert len(serial) > 400
    assert np.array_equal(order(serial), order(split))
    assert np.array_equal(comm.bcast(split, root=0), split)
