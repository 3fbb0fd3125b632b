"""The step's interface elements with their law, built on rank 0 from the alpha shapes."""
import numpy as np

from ..axisymmetric import AXIS_TOLERANCE
from ..keys import cell_keys, key_digits, lookup
from .assembly import InterfaceData
from .interface import interface_elements
from .tributary import merged_tributary_lengths


def interface_data(x, body, h, triangulations, pairs, scene, materials, friction_history):
    """Rank 0: the anticipating interface mesh between the body `pairs` that can touch,
    each element's penalty, friction and augmentation tolerance from the scene's laws,
    and the tangential traction and normal multiplier carried over from the last step.

    x, body, h: particle positions (m), body index, nominal spacing (m) per particle;
    an axisymmetric scene's elements act on the areas their tributaries sweep
    (tributary_ring_areas) instead of lengths: forces in N, energies in J;
    triangulations: per body (Triangulation, offset of its particles);
    friction_history: (sorted face keys, values) of the last step, or None; values (K, 2)
        are the tangential traction t_T and the normal traction t_N (Pa) of each element
        ((K,) t_T alone is taken too). t_T is matched by slave and master face; t_N by
        face, else by slave particle (a slave that moved on to the next segment keeps
        its pressure) and becomes the element's starting multiplier lambda_N.
    """
    if len(pairs) == 0:
        return InterfaceData.empty()
    edges = np.concatenate([t.boundary_edges + off for t, off in triangulations])
    normals = np.concatenate([t.edge_normals for t, _ in triangulations])
    if scene.axisymmetric:
        # the axis is a symmetry line, not a surface: no contact faces on it
        spacing = np.broadcast_to(np.asarray(h, dtype=np.float64), (len(x),))
        on_axis = (np.abs(x[edges, 0]) <= AXIS_TOLERANCE * spacing[edges]).all(axis=1)
        edges, normals = edges[~on_axis], normals[~on_axis]
    mesh = interface_elements(x, body, edges, normals, h, scene.contact.alpha, pairs)
    _, first = np.unique(cell_keys(mesh.nodes, len(x)), return_index=True)  # one per triangle
    first = np.sort(first)
    tributary = merged_tributary_lengths(mesh, x, h)[first]
    # a slave on a segment it only touches at an end carries nothing there: no element
    first, tributary = first[tributary > 0.0], tributary[tributary > 0.0]
    nodes, pair = mesh.nodes[first], mesh.pair[first]
    if scene.axisymmetric:
        tributary = tributary_ring_areas(tributary, x[nodes[:, 0], 0])
    penalty, friction, tangential, tolerance = (np.empty(len(nodes)) for _ in range(4))
    max_augmentations, multiplier_tolerance = 0, np.inf
    low, high = np.minimum(pair[:, 0], pair[:, 1]), np.maximum(pair[:, 0], pair[:, 1])
    for i, j in pairs:          # a loop over body pairs, not elements
        law = scene.contact_law(i, j)
        on = (low == i) & (high == j)
        penalty[on] = law.normal_penalty(materials[i], materials[j])
        friction[on] = law.friction
        tangential[on] = law.tangential_ratio * penalty[on]
        tolerance[on] = law.penetration_tolerance
        if on.any():
            max_augmentations = max(max_augmentations, law.augmentations)
            multiplier_tolerance = min(multiplier_tolerance, law.multiplier_tolerance)
    data = InterfaceData(nodes, pair, penalty, friction, tangential, np.zeros(len(nodes)),
                         interface_strain_lengths(nodes, h), tributary,
                         multiplier_start=np.zeros(len(nodes)), penetration_tolerance=tolerance,
                         multiplier_tolerance=float(multiplier_tolerance),
                         max_augmentations=max_augmentations)
    if friction_history is not None and len(nodes):
        keys, values = friction_history
        values = np.asarray(values, dtype=np.float64)
        if values.ndim == 1:
            values = np.column_stack([values, np.zeros(len(values))])
        new = data.face_keys(len(x))
        pos, found = lookup(keys, new)
        data.traction_start[found] = values[pos[found], 0]
        data.multiplier_start[found] = values[pos[found], 1]
        by_slave = _slave_pressures(keys, values[:, 1], len(x))
        rest = np.flatnonzero(~found)
        if len(rest) and len(by_slave[0]):
            pos, on = lookup(by_slave[0], nodes[rest, 0])
            data.multiplier_start[rest[on]] = by_slave[1][pos[on]]
    return data


def tributary_ring_areas(lengths, radii):
    """(E,) axisymmetric scenes: the area (m^2) the slave's tributary length L (m) sweeps
    about the axis, 2 pi r_eff L, at the slave's radius r (m) at step start, frozen over
    the step like h_c. The area is that of the slave's linear shape function,
    int phi 2 pi r ds, as the bodies' nodal forces weigh a pressure: 2 pi r L away from
    the axis (equal segments on both sides), and on the axis (one segment l = 2 L)
    pi l^2 / 3, i.e. r_eff = 2 L / 3. Hence r_eff = max(r, 2 L / 3): a uniform contact
    pressure then gives every slave the share of force the bodies' nodal forces carry."""
    return 2.0 * np.pi * np.maximum(radii, 2.0 * lengths / 3.0) * lengths


def _slave_pressures(keys, normal_tractions, n_particles):
    """(sorted slave particles, the largest t_N (Pa) of each) of last step's elements."""
    slaves = key_digits(keys, n_particles)[:, 0]
    order = np.lexsort((-normal_tractions, slaves))
    slaves, values = slaves[order], normal_tractions[order]
    first = np.r_[True, slaves[1:] != slaves[:-1]]
    return slaves[first], values[first]


def interface_strain_lengths(nodes, h):
    """(E,) h_c of the interface strain g / h_c (m): the mean of the nominal spacings of
    the slave and of its master face, h_c = (h_P + (h_Q1 + h_Q2) / 2) / 2, from the
    particles' spacings h (N,). Between bodies of uniform spacings it is uniform along
    the interface whichever body holds the slave (a uniform pressure then means a
    uniform penetration); it follows refinement locally. The integration length of each
    element is the slave's tributary in the merged particles of both faces
    (tributary.py), which makes the two-pass scheme pass the contact patch test."""
    h = np.asarray(h, dtype=np.float64)
    if h.ndim == 0:
        return np.full(len(nodes), float(h))
    return 0.5 * (h[nodes[:, 0]] + 0.5 * (h[nodes[:, 1]] + h[nodes[:, 2]]))
