"""The step's interface elements with their law, built on rank 0 from the alpha shapes."""
import numpy as np

from ..keys import cell_keys, lookup
from .assembly import InterfaceData
from .interface import interface_elements
from .tributary import merged_tributary_lengths


def interface_data(x, body, h, triangulations, pairs, scene, materials, friction_history):
    """Rank 0: the anticipating interface mesh between the body `pairs` that can touch,
    each element's penalty and friction from the scene's laws, and the tangential
    traction carried over from the last step (matched by slave and master face).

    x, body, h: particle positions (m), body index, nominal spacing (m);
    triangulations: per body (Triangulation, offset of its particles);
    friction_history: (sorted face keys, tractions) of the last step, or None.
    """
    if len(pairs) == 0:
        return InterfaceData.empty()
    edges = np.concatenate([t.boundary_edges + off for t, off in triangulations])
    normals = np.concatenate([t.edge_normals for t, _ in triangulations])
    mesh = interface_elements(x, body, edges, normals, h, scene.contact.alpha, pairs)
    _, first = np.unique(cell_keys(mesh.nodes, len(x)), return_index=True)  # one per triangle
    first = np.sort(first)
    tributary = merged_tributary_lengths(mesh, x, h)[first]
    # a slave on a segment it only touches at an end carries nothing there: no element
    first, tributary = first[tributary > 0.0], tributary[tributary > 0.0]
    nodes, pair = mesh.nodes[first], mesh.pair[first]
    E = np.array([m.E for m in materials])
    penalty, friction, tangential = (np.empty(len(nodes)) for _ in range(3))
    low, high = np.minimum(pair[:, 0], pair[:, 1]), np.maximum(pair[:, 0], pair[:, 1])
    for i, j in pairs:          # a loop over body pairs, not elements
        law = scene.contact_law(i, j)
        on = (low == i) & (high == j)
        penalty[on] = law.normal_penalty(E[i], E[j])
        friction[on] = law.friction
        tangential[on] = law.tangential_ratio * penalty[on]
    spacing = np.array([np.mean(b.spacing) for b in scene.bodies])
    data = InterfaceData(nodes, pair, penalty, friction, tangential, np.zeros(len(nodes)),
                         interface_strain_lengths(pair, spacing), tributary)
    if friction_history is not None and len(nodes):
        keys, tractions = friction_history
        new = data.face_keys(len(x))
        pos, found = lookup(keys, new)
        data.traction_start[found] = tractions[pos[found]]
    return data


def interface_strain_lengths(pair, spacing):
    """(E,) h_c of the interface strain g / h_c (m): the mean nominal spacing of the two
    bodies, uniform along an interface (so a uniform pressure means a uniform penetration).
    The integration length of each element is the slave's tributary in the merged
    particles of both faces (tributary.py), which makes the two-pass scheme pass the
    contact patch test."""
    return 0.5 * (spacing[pair[:, 0]] + spacing[pair[:, 1]])
