"""Remeshing of the particle cloud: Delaunay + alpha-shape, and mesh quality checks."""

from pfem_dolfinx.remesh.alpha_shape import (
    QHULL_OPTIONS,
    SLIVER_AREA_FACTOR,
    Triangulation,
    alpha_shape_triangles,
    circumradii,
    edge_lengths_squared,
    triangle_areas,
)
from pfem_dolfinx.remesh.quality import inverted_cells, min_quality, needs_remesh, signed_areas

__all__ = [
    "QHULL_OPTIONS",
    "SLIVER_AREA_FACTOR",
    "Triangulation",
    "alpha_shape_triangles",
    "circumradii",
    "edge_lengths_squared",
    "inverted_cells",
    "min_quality",
    "needs_remesh",
    "signed_areas",
    "triangle_areas",
]
