"""Gathering rank-local arrays on every rank, and scattering rank 0's, by MPI buffer
collectives.

mpi4py's lower-case ``allgather`` pickles each rank's array and unpickles every other
one; for the per-step exchanges of Step II (2e5 cells x 8 values, 1e5 particles x 7)
that takes several times as long as ``Allgatherv`` on the raw buffers
(benchmarks/results/implementation_notes.md). Only the row counts travel pickled.
"""
import numpy as np

__all__ = ["allgather_rows", "scatter_rows"]


def allgather_rows(comm, array):
    """Every rank's `array` stacked along the first axis, in rank order, on every rank:
    ``np.concatenate(comm.allgather(array))`` without the pickling. The arrays must have
    the same dtype and trailing shape on all ranks. On one rank, `array` itself."""
    array = np.ascontiguousarray(array)
    if comm.size == 1:
        return array
    rows = np.asarray(comm.allgather(array.shape[0]), np.int64)
    per_row = int(np.prod(array.shape[1:], dtype=np.int64))
    out = np.empty((int(rows.sum()),) + array.shape[1:], array.dtype)
    counts = rows * per_row
    comm.Allgatherv(array, [out, (counts, np.cumsum(counts) - counts)])
    return out


def scatter_rows(comm, rows_by_rank, rows, dtype, row_shape=()):
    """Rank 0's `rows` (grouped by destination rank, `rows_by_rank[r]` of them for rank
    r; read on rank 0 only) scattered: each rank gets its group, an array of `dtype` and
    row shape `row_shape` (MPI Scatterv on the raw buffer)."""
    per_row = int(np.prod(row_shape, dtype=np.int64))
    out = np.empty((int(rows_by_rank[comm.rank]),) + tuple(row_shape), dtype)
    counts = np.asarray(rows_by_rank, np.int64) * per_row
    send = [np.ascontiguousarray(rows, dtype), (counts, np.cumsum(counts) - counts)] \
        if comm.rank == 0 else None
    comm.Scatterv(send, out, root=0)
    return out
