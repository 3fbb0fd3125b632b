"""Packed form coefficients kept between Newton iterates, refreshed where they change.

Every assembly packs each coefficient of the form per integration entity (the cell's
dof values, one row per entity) before running the kernels; for the momentum residual
that costs as much as the assembly itself, or more
(benchmarks/results/implementation_notes.md). Within one Newton solve only the unknown
(and, with plasticity, the returned stress and tangent at the quadrature points)
changes, so the packed array is made once per solve and only those columns are
gathered again: for a coefficient whose element needs no
dof transformation (Lagrange, quadrature and DG elements on triangles), the columns of
entity e are its values at the dofs of e's cell in dofmap order, component by
component of a blocked element, which is what dolfinx writes (for facet integrals it
leaves quadrature-element coefficients at zero, and so do we; checked against
`pack_coefficients` in tests/test_packing.py). dolfinx itself offers the packed
argument of its assemblers for this (`coeffs=`) but no partial repacking.
"""
import numpy as np
from dolfinx import fem

__all__ = ["PackedCoefficients"]


def _entity_cells(cpp_form, integral_type, index):
    """The cells whose dofs fill the packed rows of one integral, or None for integral
    types whose rows are not one cell each (interior facets)."""
    entities = np.asarray(cpp_form.domains(integral_type, index))
    if integral_type == fem.IntegralType.cell:
        return entities
    if integral_type == fem.IntegralType.exterior_facet:
        return entities.reshape(-1, 2)[:, 0]          # (cell, local facet) pairs
    return None


def _value_index(function, cells):
    """(len(cells), ndofs * bs) indices into function.x.array: the values packed for
    each of `cells`, or None if the element needs dof transformations."""
    V = function.function_space
    if V.element.needs_dof_transformations:
        return None
    bs = V.dofmap.bs
    dofs = V.dofmap.list[cells]
    return (dofs[:, :, None] * bs + np.arange(bs)).reshape(len(cells), dofs.shape[1] * bs)


class PackedCoefficients:
    """The packed coefficients of `form` (dolfinx's ``pack_coefficients``), to pass to
    its assemblers as ``coeffs``. `repack()` packs all of them (after any coefficient
    outside `changing` has changed); `refresh()` gathers only the values of the
    functions in `changing` into their columns."""

    def __init__(self, form: fem.Form, changing):
        self.form = form
        self.coeffs = None
        cpp = form._cpp_object
        stored = [np.asarray(c.x.array) for c in cpp.coefficients]
        widths = [c.function_space.element.space_dimension for c in cpp.coefficients]
        offsets = np.concatenate([[0], np.cumsum(widths)]).astype(int)
        # a changing function's position among the form's coefficients: the one whose
        # values are its values (the same memory)
        position = {}
        for f in changing:
            same = [k for k, a in enumerate(stored)
                    if a.size and a.ctypes.data == f.x.array.ctypes.data]
            if same:
                position[same[0]] = f
        self._updates = {}      # (integral type, index) -> [(column slice, function, index)]
        self.partial = True     # whether refresh() updates the changing columns only
        for integral_type in cpp.integral_types:
            for i in range(cpp.num_integrals(integral_type, 0)):      # one cell type
                cells = _entity_cells(cpp, integral_type, i)
                updates = []
                for k, f in sorted(position.items()):
                    if integral_type != fem.IntegralType.cell and \
                            f.function_space.ufl_element().is_quadrature:
                        continue   # dolfinx packs zeros: the points are the cell's
                    index = None if cells is None else _value_index(f, cells)
                    if index is None or index.shape[1] != widths[k]:
                        self.partial = False
                        continue
                    updates.append((slice(offsets[k], offsets[k + 1]), f, index))
                self._updates[(integral_type, i)] = updates

    def invalidate(self):
        """After a change of a coefficient outside `changing`: the next `refresh` packs
        every coefficient."""
        self.coeffs = None

    def repack(self):
        """Pack every coefficient afresh. Returns the packed dict."""
        self.coeffs = fem.pack_coefficients(self.form)
        return self.coeffs

    def refresh(self):
        """Gather the changing functions' current values into their columns (all of
        the form's coefficients when that cannot be done: then it repacks). Returns the
        packed dict."""
        if self.coeffs is None or not self.partial:
            return self.repack()
        for key, updates in self._updates.items():
            packed = self.coeffs[key]
            for columns, function, index in updates:
                packed[:, columns] = function.x.array[index]
        return self.coeffs
