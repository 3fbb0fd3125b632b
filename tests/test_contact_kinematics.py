"""Contact interface mesh (contact/interface.py) and penalty/Coulomb law (contact/law.py).

- the law's Jacobian equals central finite differences of its residual (normal, stick,
  slip), and the normal residual is the gradient of the normal energy;
- Newton's third law (forces sum to zero) and zero moment of the normal forces;
- interface mesh of two grid squares: anticipated contact at a gap, no contact far away,
  zero gaps when touching (with coincident particles), bounding-box filter;
- the merged tributaries (contact/tributary.py) integrate the shape function of every
  face particle of both bodies exactly (the patch-test property), and two convex corners
  meeting head-on get elements (rule 6).
"""

import numpy as np
import pytest

from pfem_dolfinx.contact.interface import (
    all_body_pairs,
    bounding_boxes_overlap,
    interface_elements,
)
from pfem_dolfinx.contact.tributary import merged_tributary_lengths
from pfem_dolfinx.contact.law import (
    contact_response,
    normal_gap,
    total_contact_force,
)

E_P = 2.0e3  # normal penalty [Pa]
FD_STEP = 1.0e-6  # central-difference step [m] on O(1) coordinates
FD_TOLERANCE = 1.0e-6  # relative


# --------------------------------------------------------------------------- helpers


def rotation(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def penetrating_elements(rng, count, penetration=(0.02, 0.2)):
    """(x, x_start) (E, 6) of random rotated segments with P inside (g_N < 0).

    Segment of length L in [0.5, 2], rotated by a random angle, P projecting at xi in
    [0.15, 0.85] and g_N = -L * U(penetration) at the current positions; the step-start
    positions are the current ones minus a small random motion (O(1e-2)).
    """
    length = rng.uniform(0.5, 2.0, count)
    angle = rng.uniform(-np.pi, np.pi, count)
    xi = rng.uniform(0.15, 0.85, count)
    gap = -length * rng.uniform(*penetration, count)
    local = np.zeros((count, 3, 2))
    local[:, 1] = 0.0
    local[:, 2, 0] = length
    local[:, 0, 0] = xi * length
    local[:, 0, 1] = -gap  # outward normal of Q1 -> Q2 along +x is -y
    origin = rng.uniform(-1.0, 1.0, (count, 1, 2))
    x = np.einsum("eab,enb->ena", rotation(angle), local) + origin
    x_start = x - rng.uniform(-1e-2, 1e-2, x.shape)
    return x.reshape(count, 6), x_start.reshape(count, 6)


def finite_difference_jacobian(function, x):
    """(E, 6, 6) central differences d function / dx of an (E, 6) -> (E, 6) map."""
    jac = np.zeros(x.shape + (6,))
    for k in range(6):  # six dofs, each over all elements at once
        step = np.zeros_like(x)
        step[:, k] = FD_STEP
        jac[:, :, k] = (function(x + step) - function(x - step)) / (2.0 * FD_STEP)
    return jac


def relative_error(exact, approx):
    """max_e |exact_e - approx_e| / max_e |exact_e|, per element."""
    scale = np.abs(exact).reshape(exact.shape[0], -1).max(axis=1)
    return (np.abs(exact - approx).reshape(exact.shape[0], -1).max(axis=1) / scale).max()


def grid_square(origin, side, spacing, first_index, body):
    """Particles of a square grid and its CCW boundary edges (global indices)."""
    n = int(round(side / spacing)) + 1
    coordinates = origin[0] + np.linspace(0.0, side, n), origin[1] + np.linspace(0.0, side, n)
    gx, gy = np.meshgrid(*coordinates, indexing="xy")
    points = np.column_stack([gx.ravel(), gy.ravel()])
    grid = np.arange(n * n).reshape(n, n) + first_index  # grid[row = y, column = x]
    ring = np.concatenate(
        [grid[0, :-1], grid[:-1, -1], grid[-1, :0:-1], grid[:0:-1, 0]]
    )  # bottom (left->right), right (up), top (right->left), left (down): CCW
    edges = np.column_stack([ring, np.roll(ring, -1)])
    return points, np.full(n * n, body), edges, np.full(n * n, spacing)


def scene(squares):
    """Concatenate grid squares [(origin, side, spacing), ...] into global arrays."""
    parts, first = [], 0
    for body, (origin, side, spacing) in enumerate(squares):
        part = grid_square(np.asarray(origin, float), side, spacing, first, body)
        parts.append(part)
        first += part[0].shape[0]
    points, body_id, edges, h = (np.concatenate(a) for a in zip(*parts))
    tangent = points[edges[:, 1]] - points[edges[:, 0]]
    normals = np.column_stack([tangent[:, 1], -tangent[:, 0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return points, body_id, edges, normals, h


CONTACT_ALPHA = 1.4
SIDE_A, SPACING_A = 1.0, 0.1
SIDE_B, SPACING_B = 0.96, 0.16


def two_squares(offset):
    """Square A = [0, 1]^2 (spacing 0.1) and square B (spacing 0.16) to its right,
    the facing sides `offset` apart."""
    return scene([((0.0, 0.0), SIDE_A, SPACING_A), ((SIDE_A + offset, 0.0), SIDE_B, SPACING_B)])


def check_mesh_consistency(mesh, points, body_id):
    assert len(mesh) > 0
    assert (body_id[mesh.slave] != body_id[mesh.master_edge[:, 0]]).all()
    assert (body_id[mesh.master_edge[:, 0]] == body_id[mesh.master_edge[:, 1]]).all()
    np.testing.assert_array_equal(mesh.pair[:, 0], body_id[mesh.slave])
    np.testing.assert_array_equal(mesh.pair[:, 1], body_id[mesh.master_edge[:, 0]])
    np.testing.assert_allclose(mesh.projection.sum(axis=1), 1.0, rtol=0, atol=1e-14)
    on_segment = ~mesh.vertex_mask()    # rule 6 elements project beyond Q2
    assert (mesh.projection[on_segment] >= -1e-6).all()
    assert (mesh.projection[on_segment] <= 1 + 1e-6).all()
    gap, xi = normal_gap(mesh.positions(points))
    np.testing.assert_allclose(gap, mesh.gap, rtol=0, atol=1e-14)
    np.testing.assert_allclose(xi, mesh.projection[:, 1], rtol=0, atol=1e-14)
    # No duplicate (slave, master edge).
    assert np.unique(np.column_stack([mesh.slave, mesh.edge_index]), axis=0).shape[0] == len(mesh)


# --------------------------------------------------------------------------- law


def test_normal_jacobian_matches_finite_differences():
    x, x_start = penetrating_elements(np.random.default_rng(1), 200)
    response = contact_response(x, x_start, E_P)
    assert response.active.all()

    def residual(y):
        return contact_response(y, x_start, E_P).residual

    fd = finite_difference_jacobian(residual, x)
    assert relative_error(response.jacobian, fd) < FD_TOLERANCE
    np.testing.assert_allclose(
        response.jacobian, response.jacobian.transpose(0, 2, 1), rtol=0, atol=1e-12 * E_P
    )
    # Residual = dW/dx: central differences of the energy.
    grad = np.zeros_like(x)
    for k in range(6):
        step = np.zeros_like(x)
        step[:, k] = FD_STEP
        grad[:, k] = (
            contact_response(x + step, x_start, E_P).normal_energy
            - contact_response(x - step, x_start, E_P).normal_energy
        ) / (2.0 * FD_STEP)
    assert relative_error(response.residual, grad) < FD_TOLERANCE


def test_normal_law_values():
    """t_N = E_p <-g_N> / h_c, force on P = t_N L_c n, inactive when separated."""
    # Segment (0, 0) -> (2, 0): outward normal n = (0, -1), the body lies at y > 0.
    x = np.array([[0.5, 0.1, 0.0, 0.0, 2.0, 0.0]])
    response = contact_response(x, x, E_P)
    h_c, l_c = 2.0, 1.0
    t_n = E_P * 0.1 / h_c
    np.testing.assert_allclose(response.normal_gap, [-0.1])
    np.testing.assert_allclose(response.normal_traction, [t_n])
    np.testing.assert_allclose(response.normal_energy, [0.5 * E_P * l_c / h_c * 0.1**2])
    # Force on P (-r) pushes it out along n; Q1, Q2 get the reaction split 3/4, 1/4.
    np.testing.assert_allclose(-response.residual[0], t_n * l_c * np.array(
        [0.0, -1.0, 0.0, 0.75, 0.0, 0.25]), atol=1e-15)
    separated = contact_response(np.array([[0.5, -0.1, 0.0, 0.0, 2.0, 0.0]]), x, E_P)
    assert not separated.active.any()
    assert not separated.residual.any() and not separated.jacobian.any()


@pytest.mark.parametrize("state", ["stick", "slip"])
def test_friction_jacobian_matches_finite_differences(state):
    rng = np.random.default_rng(2 if state == "stick" else 3)
    x, x_start = penetrating_elements(rng, 200)
    # Stick: large mu; slip: small mu. Either way far from the stick/slip switch.
    # Stick: |t_T,tr| <= 1 + E_t |g_T| / h_c < 100 << mu t_N >= 50 * 80;
    # slip: |t_T,tr| >= 200 - 100 >> mu t_N <= 0.01 * 800.
    mu = 50.0 if state == "stick" else 0.01
    kwargs = dict(friction_coefficient=mu, tangential_penalty=0.5 * E_P)
    if state == "stick":
        t_t_start = rng.uniform(-1.0, 1.0, x.shape[0])
    else:
        t_t_start = 200.0 * rng.choice([-1.0, 1.0], x.shape[0])
    response = contact_response(x, x_start, E_P, tangential_traction_start=t_t_start, **kwargs)
    assert response.active.all()
    trial = t_t_start + 0.5 * E_P * response.tangential_slip / np.linalg.norm(
        x_start[:, 4:] - x_start[:, 2:4], axis=1
    )
    ratio = np.abs(trial) / (mu * response.normal_traction)
    if state == "stick":
        assert response.sticking.all() and ratio.max() < 0.5
    else:
        assert not response.sticking.any() and ratio.min() > 2.0
        np.testing.assert_allclose(
            np.abs(response.tangential_traction), mu * response.normal_traction, rtol=1e-14
        )

    def residual(y):
        return contact_response(
            y, x_start, E_P, tangential_traction_start=t_t_start, **kwargs
        ).residual

    fd = finite_difference_jacobian(residual, x)
    assert relative_error(response.jacobian, fd) < FD_TOLERANCE
    asymmetry = np.abs(response.jacobian - response.jacobian.transpose(0, 2, 1)).max(axis=(1, 2))
    scale = np.abs(response.jacobian).max(axis=(1, 2))
    if state == "stick":
        assert (asymmetry <= 1e-12 * scale).all()
    else:
        assert (asymmetry > 1e-3 * scale).all()  # the slip tangent is non-symmetric


def test_frictionless_skips_friction():
    x, x_start = penetrating_elements(np.random.default_rng(4), 10)
    response = contact_response(x, x_start, E_P, friction_coefficient=0.0)
    assert not response.tangential_traction.any() and not response.tangential_slip.any()
    assert not response.sticking.any()


def test_momentum_balance():
    """sum of element forces = 0 (normal + friction); moment of normal forces = 0."""
    x, x_start = penetrating_elements(np.random.default_rng(5), 300)
    nodes = x.reshape(-1, 3, 2)
    for mu in (0.0, 0.01, 50.0):
        response = contact_response(x, x_start, E_P, friction_coefficient=mu)
        forces = response.residual.reshape(-1, 3, 2)
        scale = np.abs(forces).max(axis=(1, 2))
        assert (np.abs(forces.sum(axis=1)).max(axis=1) <= 1e-12 * scale).all()
        if mu == 0.0:
            moment = (nodes[..., 0] * forces[..., 1] - nodes[..., 1] * forces[..., 0]).sum(1)
            lever = np.abs(nodes).max(axis=(1, 2))
            assert (np.abs(moment) <= 1e-12 * scale * lever).all()


def test_friction_moment_vanishes_when_starting_on_the_face():
    rng = np.random.default_rng(6)
    x, _ = penetrating_elements(rng, 50)
    x_start = x.copy()
    # Put P on its face at step start: x_P,n = its projection.
    nodes = x_start.reshape(-1, 3, 2)
    _, xi = normal_gap(x_start)
    nodes[:, 0] = (1 - xi)[:, None] * nodes[:, 1] + xi[:, None] * nodes[:, 2]
    response = contact_response(x, x_start, E_P, friction_coefficient=0.3)
    forces = response.residual.reshape(-1, 3, 2)
    current = x.reshape(-1, 3, 2)
    moment = (current[..., 0] * forces[..., 1] - current[..., 1] * forces[..., 0]).sum(1)
    scale = np.abs(forces).max(axis=(1, 2)) * np.abs(current).max(axis=(1, 2))
    assert (np.abs(moment) <= 1e-12 * scale).all()


def test_total_contact_force_is_action_reaction():
    x, x_start = penetrating_elements(np.random.default_rng(7), 40)
    pair = np.tile([0, 1], (40, 1))
    pair[::2] = [1, 0]
    residual = contact_response(x, x_start, E_P, friction_coefficient=0.2).residual
    on_0 = total_contact_force(residual, pair, 0, 1)
    on_1 = total_contact_force(residual, pair, 1, 0)
    np.testing.assert_allclose(on_0, -on_1, rtol=0, atol=1e-12 * np.abs(on_0).max())
    assert np.abs(on_0).max() > 0.0


# --------------------------------------------------------------------------- interface


def test_anticipated_contact_at_a_gap():
    points, body_id, edges, normals, h = two_squares(0.05)
    mesh = interface_elements(points, body_id, edges, normals, h, CONTACT_ALPHA)
    check_mesh_consistency(mesh, points, body_id)
    np.testing.assert_allclose(mesh.gap, 0.05, rtol=0, atol=1e-12)
    # Both directions: B nodes on A's right face and A nodes on B's left face.
    assert {(0, 1), (1, 0)} == set(map(tuple, mesh.pair.tolist()))
    assert np.allclose(points[mesh.master_edge[mesh.pair[:, 1] == 0], 0], 1.0)
    assert np.allclose(points[mesh.master_edge[mesh.pair[:, 1] == 1], 0], 1.05)
    # In this scene every B particle of the facing side is a slave (B is the coarser body;
    # in general a strip particle may instead only be an end Q1, Q2 of the other side).
    facing_b = np.flatnonzero((body_id == 1) & np.isclose(points[:, 0], 1.05))
    assert set(facing_b) <= set(mesh.slave.tolist())
    # Gathered dofs follow particle i -> (2i, 2i+1).
    np.testing.assert_array_equal(mesh.dofs[:, 0], 2 * mesh.slave)
    np.testing.assert_array_equal(mesh.dofs[:, 5], 2 * mesh.master_edge[:, 1] + 1)
    # The classical circumradius test agrees on this well-separated strip.
    classical = interface_elements(
        points, body_id, edges, normals, h, CONTACT_ALPHA, size_measure="circumradius"
    )
    np.testing.assert_array_equal(classical.slave, mesh.slave)
    np.testing.assert_array_equal(classical.edge_index, mesh.edge_index)


def test_no_contact_beyond_alpha():
    points, body_id, edges, normals, h = two_squares(1.0)
    mesh = interface_elements(points, body_id, edges, normals, h, CONTACT_ALPHA)
    assert len(mesh) == 0


@pytest.mark.parametrize("shrink_ratio", [0.1, 0.0])
@pytest.mark.parametrize("spacing_b", [SPACING_B, SPACING_A])
def test_touching_with_coincident_particles(shrink_ratio, spacing_b):
    """Facing sides at the same x: coincident particles (y = 0, 0.8 for spacings 0.1 and
    0.16; all of them for equal spacings) and collinear interleaved ones."""
    side_b = SIDE_B if spacing_b == SPACING_B else SIDE_A
    points, body_id, edges, normals, h = scene(
        [((0.0, 0.0), SIDE_A, SPACING_A), ((SIDE_A, 0.0), side_b, spacing_b)]
    )
    b_face = (body_id == 1) & (points[:, 0] == 1.0)
    a_face = (body_id == 0) & (points[:, 0] == 1.0)
    coincident_b = np.flatnonzero(
        b_face & (np.abs(points[:, 1, None] - points[a_face, 1][None]).min(1) < 1e-12)
    )
    assert coincident_b.size >= 2
    mesh = interface_elements(
        points, body_id, edges, normals, h, CONTACT_ALPHA, shrink_ratio=shrink_ratio
    )
    check_mesh_consistency(mesh, points, body_id)
    np.testing.assert_allclose(mesh.gap, 0.0, rtol=0, atol=1e-12)
    assert set(coincident_b) <= set(mesh.slave.tolist())
    if shrink_ratio > 0.0:
        # The shrunk strip gives every facing B particle a master face on A (this scene).
        assert set(np.flatnonzero(b_face)) <= set(mesh.slave.tolist())


def test_bounding_box_filter_excludes_far_body():
    far = ((10.0, 10.0), 1.0, 0.2)
    points, body_id, edges, normals, h = scene(
        [((0.0, 0.0), SIDE_A, SPACING_A), ((SIDE_A + 0.05, 0.0), SIDE_B, SPACING_B), far]
    )
    boundary = np.unique(edges)
    pairs = all_body_pairs(body_id)
    overlap = bounding_boxes_overlap(points, body_id, boundary, pairs, grow=0.5)
    assert dict(zip(map(tuple, pairs.tolist()), overlap.tolist())) == {
        (0, 1): True, (0, 2): False, (1, 2): False
    }
    mesh = interface_elements(points, body_id, edges, normals, h, CONTACT_ALPHA)
    np.testing.assert_array_equal(mesh.body_pairs, [[0, 1]])
    check_mesh_consistency(mesh, points, body_id)
    assert not (body_id[mesh.nodes] == 2).any()
    # Explicitly excluded pair: no interface work at all.
    none = interface_elements(points, body_id, edges, normals, h, CONTACT_ALPHA, pairs=[[1, 2]])
    assert len(none) == 0 and none.body_pairs.size == 0


def test_rotated_scene_and_penetration():
    """Rigid rotation leaves gaps unchanged; a small penetration gives negative gaps."""
    points, body_id, edges, normals, h = two_squares(-0.01)  # B overlaps A by 0.01
    mesh = interface_elements(points, body_id, edges, normals, h, CONTACT_ALPHA)
    check_mesh_consistency(mesh, points, body_id)
    np.testing.assert_allclose(mesh.gap, -0.01, rtol=0, atol=1e-12)
    # Both faces carry elements (the circumradius test keeps only 2 of the 4 on B here).
    assert {(0, 1), (1, 0)} == set(map(tuple, mesh.pair.tolist()))
    # The law on these elements: A pushes B to the right (+x), action = -reaction.
    x = mesh.positions(points)
    residual = contact_response(x, x, E_P).residual
    on_b = total_contact_force(residual, mesh.pair, on_body=1, by_body=0)
    on_a = total_contact_force(residual, mesh.pair, on_body=0, by_body=1)
    assert on_b[0] > 0.0 and abs(on_b[1]) <= 1e-12 * on_b[0]
    np.testing.assert_allclose(on_a, -on_b, rtol=0, atol=1e-12 * on_b[0])
    q = rotation(0.3)
    rotated = interface_elements(
        points @ q.T + [3.0, -2.0], body_id, edges, normals @ q.T, h, CONTACT_ALPHA
    )
    np.testing.assert_array_equal(rotated.slave, mesh.slave)
    np.testing.assert_array_equal(rotated.edge_index, mesh.edge_index)
    np.testing.assert_allclose(rotated.gap, mesh.gap, rtol=0, atol=1e-12)


@pytest.mark.parametrize("offset", [0.05, 0.0, -0.01])
def test_merged_tributaries_integrate_every_shape_function(offset):
    """sum of W_e N_i over the elements touching particle i (as slave: N = 1; as Q1, Q2:
    the projection weights) equals the integral of i's hat function over the interface:
    h_i inside, h_i / 2 at the common corner y = 0, for both faces (spacings 0.1 and
    0.16), at a gap, touching (coincident particles at y = 0, 0.8) and penetrating."""
    points, body_id, edges, normals, h = two_squares(offset)
    mesh = interface_elements(points, body_id, edges, normals, h, CONTACT_ALPHA)
    check_mesh_consistency(mesh, points, body_id)
    weight = merged_tributary_lengths(mesh, points, h)
    assert (weight >= 0.0).all()
    carried = np.zeros(len(points))
    np.add.at(carried, mesh.slave, weight)
    np.add.at(carried, mesh.master_edge[:, 0], weight * mesh.projection[:, 0])
    np.add.at(carried, mesh.master_edge[:, 1], weight * mesh.projection[:, 1])
    face_x = (1.0, 1.0 + offset)
    for body, spacing in ((0, SPACING_A), (1, SPACING_B)):
        face = np.flatnonzero((body_id == body) & np.isclose(points[:, 0], face_x[body]))
        # hats entirely inside the common part y in [0, 0.96] of the two faces
        inside = face[points[face, 1] + spacing <= SIDE_B + 1e-12]
        expected = np.where(points[inside, 1] < 1e-12, 0.5 * spacing, spacing)
        np.testing.assert_allclose(carried[inside], expected, rtol=1e-9, atol=0)
    # the total is the length of the common part (each merged point counted once)
    assert weight.sum() <= SIDE_B + 2 * SPACING_B


def diamond(tip, spacing, side, first_index, body, pointing):
    """A grid square turned by 45 degrees with one corner at `tip`, pointing in the
    direction `pointing` (+1: its tip is its rightmost point, -1: its leftmost)."""
    points, body_id, edges, h = grid_square(np.zeros(2), side, spacing, first_index, body)
    corner = (side, side) if pointing > 0 else (0.0, 0.0)   # the corner that becomes the tip
    turned = (points - corner) @ rotation(-np.pi / 4).T
    return turned + tip, body_id, edges, h


@pytest.mark.parametrize("distance", [0.01, 0.05, -0.004])
def test_convex_corners_meeting_head_on(distance):
    """Two diamonds whose tips face each other on the x axis, `distance` apart. Apart,
    each tip faces the other's corner and projects on neither adjacent face; rule 6 gives
    it one of them (head-on the gaps tie) with the gap to its line, distance / sqrt 2,
    and the two tips share one tributary (a coincident pair along the interface). Past
    each other (distance < 0) each tip is inside both faces of the other and projects on
    both: regular elements, the same gaps."""
    a = diamond(np.zeros(2), 0.1, 0.5, 0, 0, +1)
    b = diamond(np.array([distance, 0.0]), 0.1, 0.5, a[0].shape[0], 1, -1)
    points, body_id, edges, h = (np.concatenate(v) for v in zip(a, b))
    tangent = points[edges[:, 1]] - points[edges[:, 0]]
    normals = np.column_stack([tangent[:, 1], -tangent[:, 0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    tips = np.array([np.argmin(np.hypot(*(points - [0.0, 0.0]).T) + 10.0 * body_id),
                     np.argmin(np.hypot(*(points - [distance, 0.0]).T) + 10.0 * (1 - body_id))])
    np.testing.assert_allclose(points[tips], [[0.0, 0.0], [distance, 0.0]], atol=1e-12)
    mesh = interface_elements(points, body_id, edges, normals, h, CONTACT_ALPHA)
    check_mesh_consistency(mesh, points, body_id)
    weight = merged_tributary_lengths(mesh, points, h)
    for tip, other in zip(tips, tips[::-1]):
        mine = (mesh.slave == tip) & (mesh.master_edge == other).any(axis=1)
        if distance > 0.0:
            assert mine.sum() == 1 and mesh.vertex_mask()[mine].all()
        else:
            assert mine.sum() == 2 and not mesh.vertex_mask()[mine].any()
        np.testing.assert_allclose(mesh.gap[mine], distance / np.sqrt(2.0), rtol=1e-9)
    if distance > 0.0:
        np.testing.assert_allclose(weight[np.isin(mesh.slave, tips)].sum(), 0.1, rtol=1e-9)


@pytest.mark.parametrize("height", [0.05, 0.1, 0.12])
def test_no_penetration_claimed_beside_a_convex_corner(height):
    """Rule 7. A slave square B leans on the left face of square A (A = [0, 1]^2, spacing
    0.1) with its top right corner P = (0.0005, height): 0.0005 behind A's left face,
    `height` above A's bottom left corner Q = (0, 0), beside the left face and outside
    A's bottom side. The Delaunay joins P to Q, whose bottom face P projects on at its
    end (xi = 0) within the anticipation distance, with the gap -height; likewise Q
    projects on B's top face. The bodies' true overlap is the 0.0005 strip: every element
    has a gap >= -0.0005, and P keeps its elements on A's left face with that gap (without
    rule 7 P and Q were pushed by `height` through the other body)."""
    side, spacing, penetration = 0.48, 0.12, 5e-4
    a = grid_square(np.zeros(2), 1.0, 0.1, 0, 0)
    corner = np.array([penetration, height])
    b = grid_square(corner - side, side, spacing, a[0].shape[0], 1)
    points, body_id, edges, h = (np.concatenate(v) for v in zip(a, b))
    tangent = points[edges[:, 1]] - points[edges[:, 0]]
    normals = np.column_stack([tangent[:, 1], -tangent[:, 0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    mesh = interface_elements(points, body_id, edges, normals, h, CONTACT_ALPHA)
    check_mesh_consistency(mesh, points, body_id)
    assert mesh.gap.min() >= -penetration * (1 + 1e-9), mesh.gap.min()
    p = np.flatnonzero(np.all(np.isclose(points, corner, rtol=0, atol=1e-12), axis=1))
    assert len(p) == 1
    on_left_face = (mesh.slave == p[0]) & np.isclose(points[mesh.master_edge[:, 0], 0], 0.0) \
        & np.isclose(points[mesh.master_edge[:, 1], 0], 0.0)
    assert on_left_face.sum() >= 1      # two at height 0.1, where P faces a vertex of A
    np.testing.assert_allclose(mesh.gap[on_left_face], -penetration, rtol=1e-9)
