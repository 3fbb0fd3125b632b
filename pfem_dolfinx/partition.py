"""Owners and shared-facet ghosts of the rank-0 cells: recursive coordinate bisection.

Every remesh hands `create_mesh` all cells on rank 0 (mesh.py), which then asks a cell
partitioner for each cell's owner rank and ghost ranks. A graph partitioner (PT-SCOTCH
on the dual graph) minimises the cut exactly, but on rank 0 alone and at every remesh,
while the other ranks wait (benchmarks/results/implementation_notes.md). A particle
cloud of
nearly uniform spacing is partitioned about as well by its geometry: recursive
coordinate bisection (Berger and Bokhari 1987) splits the cells at the median centroid
across the longer side of their bounding box, the parts in proportion, until there is
one part per rank; its cut is a straight line of about (box side / h) facets, what a
graph partitioner finds on a compact body. Written here because it needs the particle
coordinates, which dolfinx's partitioners do not see, and the library with an RCB
(Zoltan) is not in our stack.

Ghosts: a cell is sent, besides its owner, to the owners of the cells that share a
facet with it (dolfinx's shared-facet ghost mode). Such cells have every vertex of that
facet touched by two owners, so the facet matching runs on the cells with such a
vertex only (a band one cell wide along the cuts).
"""
import numpy as np

__all__ = ["coordinate_bisection", "facet_ghosts", "owner_and_ghost_lists"]


def coordinate_bisection(centroids: np.ndarray, nparts: int) -> np.ndarray:
    """Part (0..nparts-1) of each point of `centroids` (M, 2): recursive bisection at
    the median across the longer side of the bounding box, the parts in proportion
    (sizes within one of M / nparts per level of bisection)."""
    part = np.zeros(len(centroids), np.int32)

    def split(rows, first, count):
        if count == 1 or len(rows) == 0:
            part[rows] = first
            return
        left = count // 2
        x = centroids[rows]
        axis = int(np.argmax(x.max(axis=0) - x.min(axis=0)))
        n_left = (len(rows) * left) // count
        order = np.argpartition(x[:, axis], n_left) if 0 < n_left < len(rows) else \
            np.arange(len(rows))
        split(rows[order[:n_left]], first, left)
        split(rows[order[n_left:]], first + left, count - left)

    split(np.arange(len(centroids)), 0, int(nparts))
    return part


def facet_ghosts(cells: np.ndarray, owner: np.ndarray, n_points: int,
                 max_cells_per_facet: int) -> tuple[np.ndarray, np.ndarray]:
    """(cell, rank) pairs, unique: the cell shares a facet (edge) with a cell that
    `rank` owns, rank != owner[cell]. cells (M, 3) over points 0..n_points-1."""
    vertex_min = np.full(n_points, np.iinfo(np.int32).max, np.int32)
    vertex_max = np.full(n_points, -1, np.int32)
    owner3 = np.repeat(owner, 3)
    np.minimum.at(vertex_min, cells.ravel(), owner3)
    np.maximum.at(vertex_max, cells.ravel(), owner3)
    mixed = vertex_min != vertex_max
    band = np.flatnonzero(mixed[cells].any(axis=1))
    if len(band) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int32)
    local = cells[band]
    edges = np.sort(np.concatenate([local[:, [0, 1]], local[:, [1, 2]], local[:, [2, 0]]]),
                    axis=1).astype(np.int64)
    keys = edges[:, 0] * n_points + edges[:, 1]
    edge_cell = np.tile(band, 3)
    order = np.argsort(keys, kind="stable")
    keys, edge_cell = keys[order], edge_cell[order]
    pairs = []
    for shift in range(1, max_cells_per_facet):     # cells sharing a facet: equal keys
        same = np.flatnonzero(keys[shift:] == keys[:-shift])
        if len(same) == 0:
            break
        a, b = edge_cell[same], edge_cell[same + shift]
        pairs += [np.column_stack([a, owner[b]]), np.column_stack([b, owner[a]])]
    if not pairs:
        return np.zeros(0, np.int64), np.zeros(0, np.int32)
    pairs = np.unique(np.concatenate(pairs), axis=0)
    pairs = pairs[owner[pairs[:, 0]] != pairs[:, 1]]
    return pairs[:, 0], pairs[:, 1].astype(np.int32)


def owner_and_ghost_lists(owner: np.ndarray, ghost_cell: np.ndarray,
                          ghost_rank: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(data, offsets) of the adjacency list dolfinx's partitioners return: per cell its
    owner first, then its ghost ranks."""
    n = len(owner)
    count = 1 + np.bincount(ghost_cell, minlength=n)
    offsets = np.zeros(n + 1, np.int32)
    np.cumsum(count, out=offsets[1:])
    data = np.empty(offsets[-1], np.int32)
    data[offsets[:-1]] = owner
    order = np.argsort(ghost_cell, kind="stable")
    # the k-th ghost of a cell sits at offsets[cell] + 1 + k
    cell = ghost_cell[order]
    rank_in_cell = np.arange(len(cell)) - np.searchsorted(cell, cell)
    data[offsets[cell] + 1 + rank_in_cell] = ghost_rank[order]
    return data, offsets
