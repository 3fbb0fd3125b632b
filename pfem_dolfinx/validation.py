"""Input checks that raise the same clear ValueError on every MPI rank.

Every check here is a pure function of replicated data (parameters, particle arrays that
all ranks hold), so all ranks raise alike and no rank is left waiting in a collective.
"""
import math

import numpy as np


def finite_number(name: str, value) -> float:
    """Return value as float, or raise if it is not a finite real number (a string or a
    bool is not one, even where float() would take it)."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise ValueError(f"{name} must be a real number, got {value!r} "
                         f"({type(value).__name__}); pass the number itself")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return number


def positive_number(name: str, value, unit: str = "") -> float:
    """Return value as float, or raise if it is not finite and > 0."""
    number = finite_number(name, value)
    if number <= 0.0:
        raise ValueError(f"{name} must be > 0{' ' + unit if unit else ''}, got {number!r}")
    return number


def non_negative_number(name: str, value) -> float:
    """Return value as float, or raise if it is not finite and >= 0."""
    number = finite_number(name, value)
    if number < 0.0:
        raise ValueError(f"{name} must be >= 0, got {number!r}")
    return number


def finite_points(name: str, points) -> np.ndarray:
    """(N, 2) float64 array of finite coordinates, or a ValueError saying what is wrong."""
    array = np.asarray(points, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 2:
        raise ValueError(f"{name}: particle coordinates must have shape (N, 2), got {array.shape}")
    bad = ~np.isfinite(array).all(axis=1)
    if bad.any():
        raise ValueError(
            f"{name}: {int(bad.sum())} particle(s) have non-finite coordinates "
            f"(first at index {int(np.flatnonzero(bad)[0])}); remove or fix them")
    return array


def finite_vector(name: str, value, size: int = 2) -> np.ndarray:
    """A finite float vector of the given size (a load value, gravity, velocity); strings
    and bools are refused, as by finite_number, even where float() would take them."""
    if isinstance(value, (str, bytes)) or any(
            isinstance(v, (str, bytes, bool, np.bool_, np.str_))
            for v in np.asarray(value, dtype=object).reshape(-1)):
        raise ValueError(f"{name} must be {size} real numbers, got {value!r}; pass the "
                         "numbers themselves")
    try:
        array = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {size} finite numbers, got {value!r}") from None
    if array.size != size or not np.isfinite(array).all():
        raise ValueError(f"{name} must be {size} finite numbers, got {value!r}")
    return array


def non_negative_integer(name: str, value, meaning: str = "") -> int:
    """Return value as int, or raise if it is not a whole number >= 0 (2.0 is one, 0.5,
    -1, a string or a bool is not); meaning: what the number counts, for the message."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise ValueError(f"{name} must be a whole number >= 0{meaning}, got {value!r} "
                         f"({type(value).__name__})")
    number = finite_number(name, value)
    if number != int(number) or number < 0:
        raise ValueError(f"{name} must be a whole number >= 0{meaning}, got {value!r}")
    return int(number)
