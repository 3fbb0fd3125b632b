"""History transfer between particles and Gauss points (the method's Step II,
docs/method.md, sections 5 and 8).

Particles -> Gauss points: sigma_g = sum_I N_I(xi_g) sigma_I. With the one-point rule of
P1 triangles (xi_g = centroid, N_I = 1/3) this is the mean of the cell's three particles.

Gauss points -> particles, increments only (Oliver et al. 2007, Step II):
    sigma_I,n+1 = sigma_I,n + (M_L^{-1})_II int N_I dsigma dOmega,
with the lumped mass M_L,II = int N_I dOmega = sum_{e ni I} A_e/3. Smoothing only the
increment keeps the smoothing error from piling up on the total field.
"""
import numpy as np
from mpi4py import MPI

from .gather import allgather_rows
from .keys import lookup


def gauss_values_from_particles(cell_particles: np.ndarray, particle_values: np.ndarray):
    """(ncells, ...) centroid values of the P1 interpolant of particle values."""
    v = particle_values
    return (v[cell_particles[:, 0]] + v[cell_particles[:, 1]] + v[cell_particles[:, 2]]) / 3.0


def smoothed_increments(comm, cell_particles, cell_increments, cell_areas, n_particles):
    """Lumped L2 projection of cell-wise increments onto the particles.

    cell_particles (nc, 3), cell_increments (nc, k), cell_areas (nc,): owned cells only,
    so that each cell counts once over all ranks. Returns (n_particles, k) increments
    (zero where a particle touches no cell) and the (n_particles,) lumped masses (m^2).
    """
    k = cell_increments.shape[1]
    weights = np.repeat(cell_areas / 3.0, 3)
    ids = cell_particles.ravel()
    sums = np.empty((n_particles, k + 1))
    sums[:, 0] = np.bincount(ids, weights=weights, minlength=n_particles)
    weighted = np.repeat(cell_increments, 3, axis=0) * weights[:, None]
    for j in range(k):   # k <= a few components: a loop over components, not particles
        sums[:, j + 1] = np.bincount(ids, weights=weighted[:, j], minlength=n_particles)
    comm.Allreduce(MPI.IN_PLACE, sums, op=MPI.SUM)
    return lumped_quotient(sums[:, 0], sums[:, 1:]), sums[:, 0]


def lumped_quotient(mass, sums):
    """(M_L^-1)_II int N_I dsigma: the sums over each particle's cells of A_e dsigma_e / 3
    (n, k) over its lumped masses (n,); zero where a particle touches no cell."""
    out = np.zeros_like(sums)
    touched = mass > 0.0
    out[touched] = sums[touched] / mass[touched, None]
    return out


def carried_over_values(comm, old_keys, old_values, new_keys):
    """Gauss values of triangles that survive a remesh unchanged (same three particles).

    old_keys/old_values: this rank's owned cells of the old mesh; new_keys: this rank's
    local cells of the new mesh. Returns (values (n_new, k), found mask). A surviving
    element needs no transfer: its history is kept exactly, so only new elements see the
    smoothing of Step II.
    """
    keys = allgather_rows(comm, old_keys)
    values = allgather_rows(comm, old_values)
    order = np.argsort(keys)
    keys, values = keys[order], values[order]
    pos, found = lookup(keys, new_keys)
    out = np.zeros((len(new_keys), old_values.shape[1]))
    out[found] = values[pos[found]]
    return out, found


def incidence_matrix(cells, n_particles):
    """(n_particles, n_cells) CSR with 1 where a particle is a vertex of a cell."""
    import scipy.sparse as sp

    m = len(cells)
    return sp.csr_matrix((np.ones(3 * m), (cells.ravel(), np.repeat(np.arange(m), 3))),
                         shape=(n_particles, m))


def patch_matrix(incidence, rows=slice(None)):
    """(n_rows, n_cells) CSR pattern of the two-ring patches of the particles `rows`: the
    cells touching a particle or any of its neighbours (sparse incidence products),
    column indices sorted. Only the rows asked for are multiplied out."""
    # the products count shared vertices (> 0, no explicit zeros): a pattern is ones in
    # place (astype(bool) and back would cost a sparse copy each)
    neighbours = incidence[rows] @ incidence.T
    neighbours.data[:] = 1.0
    patch = (neighbours @ incidence).tocsr()
    patch.data[:] = 1.0
    patch.sort_indices()
    return patch


def _patch_topology(comm, cell_particles, n_particles, cache):
    """This rank's rows of the gathered cells' incidence and of the patch pattern
    (particles bounds[rank] ... bounds[rank + 1] - 1: each rank fits its own block of
    particles), with their columns restricted to the cells these patches hold
    (`patch_cells`, indices into the gathered cells, None on one rank: the rest of the
    work runs on those cells only, not on every rank's), kept in `cache` (a dict that
    lives as long as the mesh)."""
    if "patch" not in cache:
        import scipy.sparse as sp

        cells = allgather_rows(comm, cell_particles)
        incidence = incidence_matrix(cells, n_particles)
        bounds = np.arange(comm.size + 1) * n_particles // comm.size
        lo, hi = bounds[comm.rank], bounds[comm.rank + 1]
        patch = patch_matrix(incidence, slice(lo, hi))
        incidence_rows = incidence[lo:hi]
        if comm.size > 1:
            # a cell touching a particle is in its patch; masks, not sorts (O(nnz))
            held = np.zeros(len(cells), bool)
            held[patch.indices] = True
            needed = np.flatnonzero(held)
            column = np.cumsum(held) - 1
            restrict = lambda m: sp.csr_matrix((m.data, column[m.indices], m.indptr),
                                               shape=(m.shape[0], len(needed)))
            patch, incidence_rows = restrict(patch), restrict(incidence_rows)
        else:
            needed = None                   # one rank: every cell, no restriction
        cache.update(incidence_rows=incidence_rows, patch=patch, patch_cells=needed,
                     rows=slice(lo, hi), bounds=bounds)
    return cache


def patch_recovered_increments(comm, cell_particles, cell_increments, cell_areas, x, h,
                               n_particles, cache=None, fitted=None):
    """Step II with a linearly exact smoother: superconvergent-patch-style recovery.

    For each particle I, fit dsigma(y) ~ c0 + c1 (y - x_I) by area-weighted least squares
    to the centroid increments of the cells touching I or any neighbour of I (its
    two-ring patch), and take dsigma_I = c0. A linear increment field is recovered
    exactly, also at the boundary, where the lumped projection averages one-sidedly and
    so softens bending; elsewhere it agrees with the lumped projection to O(h^2).
    Particles whose patch cannot fix a plane (fewer than 3 non-collinear centroids) take
    the lumped projection. Inputs are this rank's owned cells; the fit runs on the
    gathered cells, each rank for its block of particles, and the blocks are gathered
    (every rank gets the same result, that of one rank). `cache`, a dict living as long as
    the mesh, keeps this rank's rows of the incidence and patch pattern. Returns the
    recovered (n_particles, k) increments and, computed on the way, the lumped projection.
    fitted: fit only the first `fitted` components (default all); the others are
    returned as their lumped projection in both (the caller uses only that).

    With d = (y_c - x_I) / h_I the scaled centroid offsets and w_c the cell areas, the
    normal equations N c = r have N = sum_c w_c b b^T, r = sum_c w_c b dsigma_c,
    b = (1, d_x, d_y). Expanded in the centroid moments about one origin o (the mean
    particle position; y = y_c - o, X = x_I - o), e.g. sum w d_x d_x = (sum w y_x^2
    - 2 X_x sum w y_x + X_x^2 sum w) / h^2, they all come from one sparse product of the
    patch pattern with the cells' moments [w, w y, w y y^T, w dsigma, w y dsigma]: no
    per-(particle, cell) arrays. The expansion cancels terms of size (R / h)^2 times the
    result (R: the particles' extent about o), so the round-off is eps (R / h)^2
    relative (benchmarks/results/implementation_notes.md).
    """
    topo = _patch_topology(comm, cell_particles, n_particles, {} if cache is None else cache)
    patch, rows, incidence = topo["patch"], topo["rows"], topo["incidence_rows"]
    origin = x.mean(axis=0)             # x is the same on every rank: so is the origin
    # every rank's cells: areas, centroids about the origin, increments, gathered once;
    # then those of this rank's patches
    own = np.column_stack([cell_areas, gauss_values_from_particles(cell_particles, x) - origin,
                           cell_increments])
    gathered = allgather_rows(comm, own)
    if topo["patch_cells"] is not None:
        gathered = gathered[topo["patch_cells"]]
    w, incs = gathered[:, 0], gathered[:, 3:]
    w_inc = w[:, None] * incs
    # lumped projection (M_L^-1 int N_I dsigma) of this rank's particles: the sums of
    # A_e dsigma_e / 3 over those of A_e / 3, the thirds cancelled
    lumped = lumped_quotient(incidence @ w, incidence @ w_inc)
    k = incs.shape[1] if fitted is None else fitted
    w_inc = w_inc[:, :k]

    # the moments row by row (w b_i b_j for i <= j, and b_i w dsigma, b = (1, y_x, y_y)),
    # each array built C-contiguous at once: column stacking their 6 + 3k columns one
    # by one costs about as much as the sparse product
    b = gathered[:, :3].copy()
    b[:, 0] = 1.0
    upper_i, upper_j = np.triu_indices(3)
    s_0, s_x, s_y, s_xx, s_xy, s_yy = (patch @ ((w[:, None] * b)[:, upper_i] * b[:, upper_j])).T
    r = patch @ (b[:, :, None] * w_inc[:, None, :]).reshape(len(b), 3 * k)
    r_0, r_x, r_y = r[:, :k], r[:, k:2 * k], r[:, 2 * k:]
    X_x, X_y = x[rows, 0] - origin[0], x[rows, 1] - origin[1]
    inv_h = 1.0 / h[rows]
    n_00 = s_0
    n_0x = (s_x - X_x * s_0) * inv_h
    n_0y = (s_y - X_y * s_0) * inv_h
    n_xx = (s_xx - 2.0 * X_x * s_x + X_x * X_x * s_0) * inv_h**2
    n_xy = (s_xy - X_x * s_y - X_y * s_x + X_x * X_y * s_0) * inv_h**2
    n_yy = (s_yy - 2.0 * X_y * s_y + X_y * X_y * s_0) * inv_h**2
    b_x = (r_x - X_x[:, None] * r_0) * inv_h[:, None]        # sum w d_x dsigma
    b_y = (r_y - X_y[:, None] * r_0) * inv_h[:, None]
    # first row of N^-1 (N symmetric): cofactors / det
    c_0 = n_xx * n_yy - n_xy**2
    c_x = n_0y * n_xy - n_0x * n_yy
    c_y = n_0x * n_xy - n_0y * n_xx
    det = n_00 * c_0 + n_0x * c_x + n_0y * c_y
    scale = np.maximum(n_00, 1e-300)
    wp = np.abs(det) > 1e-8 * scale**3         # well posed
    mine = lumped.copy()       # a particle in no cell has an empty patch: det 0, lumped 0
    fit = c_0[:, None] * r_0 + c_x[:, None] * b_x + c_y[:, None] * b_y
    np.divide(fit, det[:, None], out=mine[:, :k], where=wp[:, None])
    if comm.size == 1:
        return mine, lumped
    m = lumped.shape[1]                 # all components (k of them fitted)
    out = np.empty((n_particles, 2 * m))
    counts = np.diff(topo["bounds"]) * 2 * m
    comm.Allgatherv(np.ascontiguousarray(np.hstack([mine, lumped])),
                    [out, counts, counts.cumsum() - counts, MPI.DOUBLE])
    return out[:, :m], out[:, m:]
