"""Element validity and shape quality of a triangle mesh carried by moving particles.

Used for ``remesh='auto'``: between remeshes the particles move with the mesh, and the
mesh must be rebuilt before an element inverts or degenerates (docs/method.md,
section 7). Pure numpy; no DOLFINx here.

Shape quality (dimensionless, scale-invariant),

    q = 4 sqrt(3) A / (l_1^2 + l_2^2 + l_3^2),

is 1 for an equilateral triangle, 0 for a degenerate one and negative for an inverted
(clockwise) one, because A is the signed area. A right isosceles triangle of a square
grid has q = sqrt(3)/2 = 0.87.
"""

import numpy as np
import numpy.typing as npt

from pfem_dolfinx.remesh.alpha_shape import edge_lengths_squared, triangle_areas

__all__ = ["inverted_cells", "min_quality", "needs_remesh", "signed_areas"]

_EQUILATERAL = 4.0 * np.sqrt(3.0)  # q = 1 for an equilateral triangle


def signed_areas(points: npt.ArrayLike, cells: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Signed areas A = 1/2 (x_b - x_a) x (x_c - x_a) [length^2]: > 0 counter-clockwise,
    < 0 inverted (clockwise), 0 degenerate."""
    return triangle_areas(points, cells, signed=True)


def min_quality(points: npt.ArrayLike, cells: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Per-cell shape quality q = 4 sqrt(3) A / sum(l_i^2), in [-1, 1] (dimensionless).

    q = 1 equilateral, q -> 0 degenerate, q < 0 inverted. The mesh's minimum is
    ``min_quality(points, cells).min()``. A cell whose three vertices coincide gets q = 0.

    Returns:
        (M,) qualities.
    """
    sum_squared = edge_lengths_squared(points, cells).sum(axis=1)
    numerator = _EQUILATERAL * signed_areas(points, cells)
    return np.divide(numerator, sum_squared, out=np.zeros_like(numerator), where=sum_squared > 0)


def inverted_cells(
    points: npt.ArrayLike, cells: npt.ArrayLike, tol: float = 0.0
) -> npt.NDArray[np.bool_]:
    """Mask of inverted or collapsed cells: A <= tol * A_ref.

    The reference A_ref = sum(l_i^2) / (4 sqrt(3)) is the area of the equilateral triangle
    with the same mean squared edge length, so the test is per cell and scale-free; it is
    the same as q <= tol. ``tol = 0`` flags clockwise and zero-area cells; a small
    positive tol (e.g. 0.05) also flags cells about to collapse.

    Returns:
        (M,) bool mask.
    """
    return min_quality(points, cells) <= tol


def needs_remesh(
    points: npt.ArrayLike, cells: npt.ArrayLike, q_min: float = 0.3
) -> tuple[bool, str]:
    """Whether the mesh moved by the particles must be rebuilt, and why.

    True if any cell is inverted (A <= 0), or if the worst shape quality is below q_min.

    Args:
        points: (N, 2) current particle coordinates.
        cells: (M, 3) cells of the last mesh, counter-clockwise when it was built.
        q_min: quality threshold in (0, 1). 0.3 is reached by an isosceles triangle
            flattened to height / base = 0.13 (equilateral 0.87, right grid triangle 0.5).

    Returns:
        (flag, reason): reason starts with 'inverted element' or
        'poor element quality min q=...' when flag is True.
    """
    if not 0.0 < q_min < 1.0:
        raise ValueError(f"q_min must lie in (0, 1), got {q_min}; 0.3 is a usual choice")
    cells = np.asarray(cells, dtype=np.int64)
    if cells.size == 0:
        raise ValueError("cells is empty: there is no mesh whose quality could be judged")
    q = min_quality(points, cells)
    inverted = np.flatnonzero(q <= 0.0)
    if inverted.size:
        return True, (
            f"inverted element: {inverted.size} of {q.size} cells have signed area <= 0 "
            f"(first cell {inverted[0]})"
        )
    worst = int(np.argmin(q))
    if q[worst] < q_min:
        return True, f"poor element quality min q={q[worst]:.3g} < q_min={q_min:g} (cell {worst})"
    return False, f"mesh valid: min q={q[worst]:.3g} >= q_min={q_min:g}"
