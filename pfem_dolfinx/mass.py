"""Particle masses: the material's mass, carried by the particles from one mesh to the next.

Each particle I carries a mass m_I (kg per metre of thickness): on the first mesh
rho_0 V_I, with the tributary area V_I = sum over its cells of A_c / 3, and on every new
mesh its lumped share of the cells' masses, m_I = sum over its cells of rho_c A_c / 3
(lumped_masses), which the cells keep from step to step (rho A constant) until the next. A new mesh's
cells take their mass from the particles, rho_c = mean over the cell's three particles
of m_I / V_I on the new cells (densities_from_masses), so the mesh holds exactly the mass
of the particles it meshes: sum_c rho_c A_c = sum_I m_I. A particle that leaves the mesh
(free flight) takes its mass along and brings it back. What the alpha shape adds at a
remesh (a gap filled, two surfaces closing) is area at a lower density, never mass
(docs/method.md, section 5.1).

Pure numpy apart from one allreduce of an (N,) array per call.
"""
import numpy as np

__all__ = ["tributary_areas", "initial_masses", "lumped_masses", "densities_from_masses",
           "particle_densities"]


def _thirds(comm, cells, values, n_particles) -> np.ndarray:
    """Per particle a third of the values (M,) or (M, k) of `cells` (M, 3) (this rank's
    owned body cells over particle ids) summed over all ranks: (N,) or (N, k)."""
    values = np.asarray(values, np.float64)
    columns = values.reshape(len(values), -1)
    local = np.column_stack([np.bincount(cells.ravel(), weights=np.repeat(c / 3.0, 3),
                                         minlength=n_particles) for c in columns.T])
    total = comm.allreduce(local) if comm.size > 1 else local
    return total.reshape((n_particles,) + values.shape[1:])


def tributary_areas(comm, cells, areas, n_particles) -> np.ndarray:
    """(N,) per particle a third of the areas (M,) (m^2 per m) of `cells` (M, 3), this
    rank's owned body cells over particle ids, summed over all ranks; 0 for a particle
    in no cell."""
    return _thirds(comm, cells, areas, n_particles)


def initial_masses(rho, tributary, body, h) -> np.ndarray:
    """(N,) m_I = rho_I V_I (kg/m) on the first mesh (rho (N,) kg/m^3, tributary (N,)
    m^2, body (N,) body index, h (N,) spacing m). A particle in no cell takes the median
    tributary area of its body's meshed particles (h^2 if the body has none): its share
    of the body were it meshed."""
    area = tributary.copy()
    for i in np.unique(body):
        rows = body == i
        free = rows & (tributary <= 0.0)
        if free.any():
            meshed = tributary[rows & ~free]
            area[free] = np.median(meshed) if len(meshed) else h[free] ** 2
    return rho * area


def lumped_masses(comm, cells, masses, n_particles) -> np.ndarray:
    """(N,) per particle a third of the masses (M,) (kg/m) of `cells` (M, 3), this rank's
    owned body cells, summed over all ranks (any further columns (M, k) likewise); 0 for
    a particle in no cell."""
    return _thirds(comm, cells, masses, n_particles)


def densities_from_masses(cells, mass, tributary) -> np.ndarray:
    """(M,) rho_c = mean over the cell's particles of m_I / V_I (kg/m^3) for `cells`
    (M, 3) whose particles all have V_I > 0: sum_c rho_c A_c = sum_I m_I over the
    particles of the cells when V_I is their tributary area on these cells."""
    return np.mean(mass[cells] / tributary[cells], axis=1)


def particle_densities(mass, tributary, rho) -> np.ndarray:
    """(N,) m_I / V_I (kg/m^3) where the particle is meshed (V_I > 0), else rho (its
    last density)."""
    meshed = tributary > 0.0
    out = rho.copy()
    out[meshed] = mass[meshed] / tributary[meshed]
    return out
