"""Particles -> dolfinx mesh on all ranks (nodes = particles), and the maps between them.

The triangles live on rank 0 (where the alpha shape ran); it partitions them and sends
each rank its cells, from which `create_mesh` builds the distributed mesh.
Particles in no triangle are dropped by dolfinx and stay on the particle side.
"""
from dataclasses import dataclass

import basix.ufl
import numpy as np
import ufl
from dolfinx import graph
from dolfinx import mesh as dmesh

from .gather import scatter_rows
from .partition import coordinate_bisection, facet_ghosts, owner_and_ghost_lists

# Bound on the cells sharing a facet (a body cell and the interface elements on it).
MAX_CELLS_PER_FACET = 8
COORDINATE_ELEMENT = basix.ufl.element("Lagrange", "triangle", 1, shape=(2,))


def ufl_domain() -> ufl.Mesh:
    """The one UFL domain every mesh of a run shares (so forms are compiled once)."""
    return ufl.Mesh(COORDINATE_ELEMENT)


@dataclass
class ParticleMesh:
    """A dolfinx mesh of particles plus its particle maps (all local, owned + ghost).

    node_particle[i]: particle index of geometry node i; cell_particles (ncells, 3):
    particle indices of each local cell; n_owned_cells: cells owned by this rank come first.
    """

    mesh: dmesh.Mesh
    node_particle: np.ndarray
    cell_particles: np.ndarray
    n_owned_cells: int

    @property
    def n_owned_nodes(self) -> int:
        return self.mesh.geometry.index_map().size_local


def _one_part(comm, nparts, cell_types, cells):
    """Cell partitioner (dolfinx's CellPartitionFunction) of a one-rank run: every cell
    to rank 0, no ghost (dolfinx calls the partitioner on one rank too). On several
    ranks `create_particle_mesh` hands dolfinx cells already sent to their owners
    (docs/method.md, section 2.7)."""
    n = len(cells[0]) // 3
    return graph.adjacencylist(np.zeros(n, np.int32),
                               np.arange(n + 1, dtype=np.int32))._cpp_object


def cell_destinations(points, cells, nparts):
    """(owner (M,), data, offsets): each cell's owner rank by coordinate bisection of the
    centroids, and the adjacency list of its destinations, owner first, then the ranks
    that own a cell sharing a facet with it (partition.py)."""
    centroids = (points[cells[:, 0]] + points[cells[:, 1]] + points[cells[:, 2]]) / 3.0
    owner = coordinate_bisection(centroids, nparts)
    ghost_cell, ghost_rank = facet_ghosts(cells, owner, len(points), MAX_CELLS_PER_FACET)
    return (owner, *owner_and_ghost_lists(owner, ghost_cell, ghost_rank))


def _distributed_input(comm, points, cells):
    """Rank 0's cells sent to their owners, with their destination lists, and its
    points in contiguous blocks, as `create_mesh` takes distributed input: (local cells,
    local destination data, offsets, local block of points). Sending the cells to their
    owners ourselves, by one Scatterv, saves `create_mesh` its own distribution from
    rank 0 (benchmarks/results/implementation_notes.md)."""
    if comm.rank == 0:
        owner, data, offsets = cell_destinations(points, cells, comm.size)
        order = np.argsort(owner, kind="stable")
        cells_by_rank = np.bincount(owner, minlength=comm.size)
        n_links = np.diff(offsets)[order]
        # the destinations of the cells in owner order: cell j's run starts at offsets[j]
        starts = np.repeat(offsets[:-1][order] - np.cumsum(n_links) + n_links, n_links)
        links = data[starts + np.arange(n_links.sum())]
        links_by_rank = np.bincount(owner[order], weights=n_links, minlength=comm.size)
        counts = (cells_by_rank, links_by_rank.astype(np.int64), len(points))
        cells, points = cells[order], np.asarray(points, np.float64)
    else:
        counts, n_links, links = None, None, None
    cells_by_rank, links_by_rank, n_points = comm.bcast(counts, root=0)
    local = scatter_rows(comm, cells_by_rank, cells, np.int64, (3,))
    local_links = scatter_rows(comm, cells_by_rank, n_links, np.int32)
    local_offsets = np.zeros(len(local) + 1, np.int32)
    np.cumsum(local_links, out=local_offsets[1:])
    local_data = scatter_rows(comm, links_by_rank, links, np.int32)
    # node i of the global input lives on the rank whose block holds it
    bounds = np.arange(comm.size + 1) * n_points // comm.size
    x = scatter_rows(comm, np.diff(bounds), points, np.float64, (2,))
    return local, local_data, local_offsets, x


def create_particle_mesh(comm, domain, points, cells) -> ParticleMesh:
    """The mesh of rank 0's triangles `cells` (M, 3) over its `points` (N, 2), partitioned
    over all ranks (coordinate bisection, shared-facet ghosts, so that ghost cells carry
    consistent quadrature data). Only rank 0's arguments are read."""
    # up to 8 cells per facet: interface elements of several slaves share a master face.
    # create_mesh needs the bound too: it takes a facet with fewer local cells than the
    # bound as a possible process boundary; with the default 2, a facet with two cells on
    # this rank and a third (interface) cell on another hid their shared vertex, which
    # then got a dof on each rank (a loose dof: singular matrix, seen on 2 ranks). The
    # larger bound costs create_mesh nothing measurable
    # (benchmarks/results/implementation_notes.md).
    if comm.size == 1:
        msh = dmesh.create_mesh(comm, np.asarray(cells, np.int64), domain,
                                np.ascontiguousarray(points, np.float64),
                                partitioner=_one_part,
                                max_facet_to_cell_links=MAX_CELLS_PER_FACET)
    else:
        local, data, offsets, x = _distributed_input(comm, points, cells)
        destinations = graph.adjacencylist(data, offsets)._cpp_object
        msh = dmesh.create_mesh(comm, local, domain, x,
                                partitioner=lambda *args: destinations,
                                max_facet_to_cell_links=MAX_CELLS_PER_FACET)
    node_particle = np.asarray(msh.geometry.input_global_indices, dtype=np.int64)
    cell_nodes = msh.geometry.dofmaps[0]
    cell_map = msh.topology.index_map(2)
    return ParticleMesh(msh, node_particle, node_particle[cell_nodes], cell_map.size_local)


def node_to_dof_block(msh, V) -> np.ndarray:
    """Geometry node -> dof block of the P1 space V (the identity in practice, not by
    contract, so it is built explicitly)."""
    n2d = np.empty(msh.geometry.x.shape[0], np.int32)
    n2d[msh.geometry.dofmaps[0].ravel()] = V.dofmap.list.ravel()
    return n2d
