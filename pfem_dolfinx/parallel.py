"""Collective outcomes: a function run on one rank, or a check run on every rank, ends with
every rank knowing whether it failed, and the same error raised on every rank."""
import pickle

__all__ = ["on_rank0", "agree", "on_every_rank", "portable"]


def on_rank0(comm, fn):
    """fn() on rank 0 of comm, its result broadcast to every rank; an exception it
    raises is raised on every rank (collective: no rank is left waiting in a collective
    while rank 0 has failed)."""
    result, error = None, None
    if comm.rank == 0:
        try:
            result = fn()
        except Exception as exc:
            error = portable(exc)
    result, error = comm.bcast((result, error) if comm.rank == 0 else None, root=0)
    if error is not None:
        raise error
    return result


def portable(error: Exception) -> Exception:
    """error itself if it survives pickling (the way it travels to the other ranks), else
    a RuntimeError with its type and message (an exception holding a lambda or a file
    handle would fail to pickle on the sending rank and leave the others waiting)."""
    try:
        pickle.loads(pickle.dumps(error))
        return error
    except Exception:
        return RuntimeError(f"{type(error).__name__}: {error}")


def agree(comm, error: Exception | None = None):
    """Collective: every rank passes its own failure (or None); if any rank failed, the
    failure of the lowest such rank is raised on every rank, else this returns."""
    errors = comm.allgather(None if error is None else portable(error))
    first = next((e for e in errors if e is not None), None)
    if first is not None:
        raise first


def on_every_rank(comm, fn):
    """fn() on every rank of comm, then agree(): its result where no rank failed, else
    the lowest failing rank's exception raised on every rank."""
    result, error = None, None
    try:
        result = fn()
    except Exception as exc:
        error = exc
    agree(comm, error)
    return result
