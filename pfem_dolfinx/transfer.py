"""History transfer between particles and Gauss points (the method's Step II).

Particles -> Gauss points: sigma_g = sum_I N_I(xi_g) sigma_I. With the one-point rule of
P1 triangles (xi_g = centroid, N_I = 1/3) this is the mean of the cell's three particles.

Gauss points -> particles, increments only (Oliver et al. 2007, Step II):
    sigma_I,n+1 = sigma_I,n + (M_L^{-1})_II int N_I dsigma dOmega,
with the lumped mass M_L,II = int N_I dOmega = sum_{e ni I} A_e/3. Smoothing only the
increment keeps the smoothing error from piling up on the total field.
"""
import numpy as np
from mpi4py import MPI


def gauss_values_from_particles(cell_particles: np.ndarray, particle_values: np.ndarray):
    """(ncells, ...) centroid values of the P1 interpolant of particle values."""
    return particle_values[cell_particles].mean(axis=1)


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
    mass = sums[:, 0]
    increments = np.zeros((n_particles, k))
    touched = mass > 0.0
    increments[touched] = sums[touched, 1:] / mass[touched, None]
    return increments, mass


def cell_keys(cell_particles: np.ndarray, n_particles: int) -> np.ndarray:
    """One int64 key per triangle from its sorted particle triple (order-free identity)."""
    if n_particles >= 2_000_000:   # n^3 must fit in int64
        raise ValueError("cell keys support up to 2e6 particles")
    s = np.sort(cell_particles, axis=1).astype(np.int64)
    return (s[:, 0] * n_particles + s[:, 1]) * n_particles + s[:, 2]


def carried_over_values(comm, old_keys, old_values, new_keys):
    """Gauss values of triangles that survive a remesh unchanged (same three particles).

    old_keys/old_values: this rank's owned cells of the old mesh; new_keys: this rank's
    local cells of the new mesh. Returns (values (n_new, k), found mask). A surviving
    element needs no transfer: its history is kept exactly, so only new elements see the
    smoothing of Step II.
    """
    keys = np.concatenate(comm.allgather(old_keys))
    values = np.concatenate(comm.allgather(old_values))
    order = np.argsort(keys)
    keys, values = keys[order], values[order]
    pos = np.clip(np.searchsorted(keys, new_keys), 0, max(len(keys) - 1, 0))
    found = (keys[pos] == new_keys) if len(keys) else np.zeros(len(new_keys), bool)
    out = np.zeros((len(new_keys), old_values.shape[1]))
    out[found] = values[pos[found]]
    return out, found


def patch_pairs(cells, n_particles):
    """(particle, cell) pairs of the two-ring patches: the cells touching a particle or
    any of its neighbours (sparse incidence products)."""
    import scipy.sparse as sp

    m = len(cells)
    incidence = sp.csr_matrix((np.ones(3 * m), (np.repeat(np.arange(m), 3), cells.ravel())),
                              shape=(m, n_particles))
    neighbours = (incidence.T @ incidence).astype(bool).astype(np.float64)
    patch = (neighbours @ incidence.T).tocoo()
    return patch.row, patch.col


def patch_recovered_increments(comm, cell_particles, cell_increments, cell_areas, x, h,
                               n_particles, cache=None):
    """Step II with a linearly exact smoother: superconvergent-patch-style recovery.

    For each particle I, fit dsigma(y) ~ c0 + c1 (y - x_I) by area-weighted least squares
    to the centroid increments of the cells touching I or any neighbour of I (its
    two-ring patch), and take dsigma_I = c0. A linear increment field is recovered
    exactly, also at the boundary, where the lumped projection averages one-sidedly and
    so softens bending; elsewhere it agrees with the lumped projection to O(h^2).
    Particles whose patch cannot fix a plane (fewer than 3 non-collinear centroids) take
    the lumped projection. Inputs are this rank's owned cells; the fit runs on the
    gathered cells (every rank gets the same result). `cache`, a dict living as long as
    the mesh, keeps the gathered cells and patches between steps. Returns the recovered
    (n_particles, k) increments and, computed on the way, the lumped projection.
    """
    lumped, mass = smoothed_increments(comm, cell_particles, cell_increments, cell_areas,
                                       n_particles)
    cache = {} if cache is None else cache
    if "pairs" not in cache:
        cache["cells"] = np.concatenate(comm.allgather(cell_particles))
        cache["pairs"] = patch_pairs(cache["cells"], n_particles)
    cells = cache["cells"]
    node, cell = cache["pairs"]
    incs = np.concatenate(comm.allgather(cell_increments))
    areas = np.concatenate(comm.allgather(cell_areas))
    centroids = x[cells].mean(axis=1)
    d = (centroids[cell] - x[node]) / h[node, None]        # scaled offsets, O(1)
    basis = np.column_stack([np.ones(len(node)), d])       # (nnz, 3)
    w = areas[cell]
    normal = np.zeros((n_particles, 3, 3))
    rhs = np.zeros((n_particles, 3, incs.shape[1]))
    for i in range(3):          # 3 x 3 + 3 x k bincounts: loops over basis terms only
        for j in range(i, 3):
            normal[:, i, j] = normal[:, j, i] = np.bincount(
                node, weights=w * basis[:, i] * basis[:, j], minlength=n_particles)
        for k in range(incs.shape[1]):
            rhs[:, i, k] = np.bincount(node, weights=w * basis[:, i] * incs[cell, k],
                                       minlength=n_particles)
    scale = np.maximum(normal[:, 0, 0], 1e-300)
    well_posed = np.abs(np.linalg.det(normal)) > 1e-8 * scale**3
    out = lumped.copy()
    if well_posed.any():
        coef = np.linalg.solve(normal[well_posed], rhs[well_posed])
        out[well_posed] = coef[:, 0, :]
    out[mass <= 0.0] = 0.0
    return out, lumped
