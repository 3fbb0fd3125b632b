"""Run a function on one rank with its outcome, result or error, on every rank."""
__all__ = ["on_rank0"]


def on_rank0(comm, fn):
    """fn() on rank 0 of comm, its result broadcast to every rank; an exception it
    raises is raised on every rank (collective: no rank is left waiting in a collective
    while rank 0 has failed)."""
    result, error = None, None
    if comm.rank == 0:
        try:
            result = fn()
        except Exception as exc:
            error = exc
    result, error = comm.bcast((result, error) if comm.rank == 0 else None, root=0)
    if error is not None:
        raise error
    return result
