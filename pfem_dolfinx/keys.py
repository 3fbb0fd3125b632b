"""Integer identities of cells, edges and interface elements, and their look-up.

A triangle is its three particles whatever their order, an edge its two; an interface
element (slave, Q1, Q2) is its ordered triple. Each becomes one int64 key, so that sets
of them are compared by sorting and binary search (np.searchsorted).
"""
import numpy as np

__all__ = ["MAX_PARTICLES", "cell_keys", "key_digits", "lookup", "ordered_triple_keys",
           "pair_keys"]

# n^3 must fit in an int64 (2^63 = 9.2e18) for a key of three ids below n
MAX_PARTICLES = 2_000_000


def _checked(n) -> np.int64:
    if n >= MAX_PARTICLES:
        raise ValueError(f"cell keys support up to {MAX_PARTICLES:.0e} particles, got {n}")
    return np.int64(n)


def cell_keys(cells, n_particles: int) -> np.ndarray:
    """(M,) int64 key of each triangle of cells (M, 3) from its sorted particle triple
    (the same for any vertex order); ids in [0, n_particles)."""
    n = _checked(n_particles)
    s = np.sort(np.asarray(cells).reshape(-1, 3), axis=1).astype(np.int64)
    return (s[:, 0] * n + s[:, 1]) * n + s[:, 2]


def ordered_triple_keys(triples, n_particles: int) -> np.ndarray:
    """(M,) int64 key of each ordered triple (a, b, c) of triples (M, 3), ids in
    [0, n_particles)."""
    n = _checked(n_particles)
    t = np.asarray(triples, dtype=np.int64).reshape(-1, 3)
    return (t[:, 0] * n + t[:, 1]) * n + t[:, 2]


def pair_keys(a, b, n: int) -> np.ndarray:
    """int64 key of each unordered pair (a, b), ids in [0, n); a and b of any shape."""
    a, b = np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)
    return np.minimum(a, b) * np.int64(n) + np.maximum(a, b)


def lookup(sorted_keys: np.ndarray, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(positions, found): where each of `keys` is in `sorted_keys` (ascending) and a
    mask of those that are there (positions of the others: a valid index, unmatched)."""
    keys = np.asarray(keys)
    if len(sorted_keys) == 0:
        return np.zeros(keys.shape, np.int64), np.zeros(keys.shape, bool)
    position = np.searchsorted(sorted_keys, keys).clip(max=len(sorted_keys) - 1)
    return position, sorted_keys[position] == keys


def key_digits(keys, n, per_key=3):
    """(K, per_key) ids of integer keys k = (i n + j) n + l (per_key = 3), the inverse
    of ordered_triple_keys (of cell_keys: the sorted triple)."""
    keys = np.asarray(keys, np.int64)
    digits = np.empty((len(keys), per_key), np.int64)
    rest = keys.copy()
    for d in range(per_key - 1, -1, -1):
        digits[:, d] = rest % n
        rest //= n
    return digits
