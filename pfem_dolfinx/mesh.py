"""Particles -> dolfinx mesh on all ranks (nodes = particles), and the maps between them.

The triangles live on rank 0 (where the alpha shape ran); `create_mesh` partitions them.
Particles in no triangle are dropped by dolfinx and stay on the particle side.
"""
from dataclasses import dataclass

import basix.ufl
import numpy as np
import ufl
from dolfinx import graph
from dolfinx import mesh as dmesh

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


def rank0_cell_partitioner(points):
    """Cell partitioner (dolfinx's CellPartitionFunction) for meshes whose cells all sit
    on rank 0, as `create_particle_mesh` gives them, over the particle coordinates
    `points` (N, 2) on rank 0: owner and shared-facet ghost ranks of every cell by
    recursive coordinate bisection of the cell centroids (partition.py).

    (Until 2026-12 it was PT-SCOTCH on the dual graph, built on MPI.COMM_SELF because
    dolfinx's own partitioner builds it on `comm`, and with a bound on the cells per
    facet above 2, which the interface elements need, it takes every facet with fewer
    cells as a possible process boundary and matches them all across ranks: 59 s
    instead of 0.1 s for 2e5 cells on 2 ranks, dolfinx 0.11.) Into one part there is
    nothing to partition: every cell goes to rank 0 with no ghost (dolfinx calls the
    partitioner on one rank too).
    """
    def partition(comm, nparts, cell_types, cells):
        flat = np.asarray(cells[0]).reshape(-1, 3)
        n_cells = len(flat)
        if nparts == 1 or n_cells == 0:
            return graph.adjacencylist(np.zeros(n_cells, np.int32),
                                       np.arange(n_cells + 1, dtype=np.int32))._cpp_object
        centroids = (points[flat[:, 0]] + points[flat[:, 1]] + points[flat[:, 2]]) / 3.0
        owner = coordinate_bisection(centroids, nparts)
        ghost_cell, ghost_rank = facet_ghosts(flat, owner, len(points), MAX_CELLS_PER_FACET)
        data, offsets = owner_and_ghost_lists(owner, ghost_cell, ghost_rank)
        return graph.adjacencylist(data, offsets)._cpp_object
    return partition


def create_particle_mesh(comm, domain, points, cells) -> ParticleMesh:
    """Partition the rank-0 triangles `cells` (M, 3) over `points` (N, 2) to all ranks.

    Shared-facet ghosting so that ghost cells carry consistent quadrature data.
    """
    if comm.rank != 0:
        points, cells = np.empty((0, 2)), np.empty((0, 3), np.int64)
    # up to 8 cells per facet: interface elements of several slaves share a master face.
    # create_mesh needs the bound too: it takes a facet with fewer local cells than the
    # bound as a possible process boundary; with the default 2, a facet with two cells on
    # this rank and a third (interface) cell on another hid their shared vertex, which
    # then got a dof on each rank (a loose dof: singular matrix, seen on 2 ranks).
    # (Measured on 2 ranks, 22500 particles: create_mesh's bound costs nothing, 0.75 s
    # with 2 or 8; the partitioner is rank0_cell_partitioner, see there.)
    msh = dmesh.create_mesh(comm, np.asarray(cells, np.int64), domain,
                            np.ascontiguousarray(points, np.float64),
                            partitioner=rank0_cell_partitioner(points),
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
