"""Step I's alpha shapes: the remesh policy and the shapes kept from one step to the next.

A Remesher owns everything Step I remembers between steps (docs/method.md, section 2):
the last alpha shape of every body (rank 0), the replicas the other ranks hold for the
split kept-shape test, the adjacency of the cells (reuse.py CellTopology), the edges a
failed test leaves for the flips (repair.py), a refined body's previous cells over the
new particle ids, and the steps since the last remesh. Simulation asks it when to remesh
(`due`) and for the shapes (`kept_shapes`, collective, then `triangulate` on rank 0).
"""
import dataclasses
import logging
from dataclasses import dataclass

import numpy as np

from ..contact.interface import anticipation_distance, bounding_boxes_overlap
from ..parallel import on_rank0
from .alpha_shape import alpha_shape_triangles, boundary_edge_owners, triangulation_of
from .enclosure import enclosing_cells, new_cells
from .hysteresis import keep_previous_diagonals
from .quality import needs_remesh
from .repair import flip_repair
from .reuse import CellTopology, SplitBalance, kept_shape_test

__all__ = ["REMESH_POLICIES", "RemeshShortcuts", "Remesher"]
log = logging.getLogger("pfem_dolfinx")
REMESH_POLICIES = ("always", "auto", "never")


@dataclass(frozen=True)
class RemeshShortcuts:
    """The work Step I skips when it provably gives the same mesh (switches for
    benchmarks that measure what each skip saves; the results are the same either way).
    kept_shape: keep a body's previous alpha shape when the moved particles still have it
    (remesh/reuse.py), else a fresh Delaunay + alpha shape; flip_repair: repair it by
    edge flips where only shared edges fail that test (remesh/repair.py); kept_mesh: keep
    the current mesh, forms and matrix when the cells are the same; split_test: on
    several ranks each rank runs its share of the kept-shape test, else rank 0 alone."""
    kept_shape: bool = True
    flip_repair: bool = True
    kept_mesh: bool = True
    split_test: bool = True


class Remesher:
    """The alpha shapes of a scene's bodies and the policy of when to rebuild them.

    comm: the run's communicator; names: the bodies' names; rigid: (bodies,) bool;
    contact_pairs: (P, 2) body pairs that take part in contact; alpha: the alpha-shape
    parameter; contact_alpha: the contact law's anticipation factor; persist: the
    previous shapes are kept and tested (transfer="persist"); policy "auto", "always"
    or "never", interval: steps between forced remeshes ("auto"); flip_tolerance (rad):
    a previous diagonal this close to Delaunay is kept (hysteresis.py)."""

    def __init__(self, comm, names, rigid, contact_pairs, alpha, contact_alpha, persist,
                 shortcuts=RemeshShortcuts(), policy="auto", interval=10,
                 flip_tolerance=0.05):
        if policy not in REMESH_POLICIES:
            raise ValueError(f"remesh must be one of {REMESH_POLICIES}, got {policy!r}")
        if not isinstance(shortcuts, RemeshShortcuts):
            raise ValueError(f"shortcuts must be a pfem.RemeshShortcuts, got {shortcuts!r}")
        self.comm, self.names, self.rigid = comm, list(names), np.asarray(rigid, bool)
        self.contact_pairs, self.alpha, self.contact_alpha = contact_pairs, alpha, contact_alpha
        self.persist, self.shortcuts = persist, shortcuts
        self.policy, self.interval, self.flip_tolerance = policy, int(interval), flip_tolerance
        self.reset()

    def reset(self, shapes=None, steps_since_remesh=0):
        """Forget every cached shape (a restart: rank 0 takes `shapes` back)."""
        self.shapes = shapes if self.comm.rank == 0 else None  # rank 0: [(Triangulation, offset)]
        self.pending = None           # rank 0: shapes of the cloud as it is, made ahead
        self.topology = {}            # per body: CellTopology of its current cells
        self.flip_hints = {}          # per body: the shared edges its last test failed
        self.split_balance = {}       # per body: the ranks' shares of the split test
        # per body: rank 0 the cells it last sent, the other ranks the shape they hold
        self.shared_cells, self.replica_shapes = {}, {}
        self.remapped_cells = {}      # rank 0, per refined body: previous cells, new ids
        self.sources = None           # per body name: where the last shapes came from
        self.steps_since_remesh = steps_since_remesh

    # -- when -----------------------------------------------------------------------
    def due(self, particles, have_mesh, refinement_due) -> bool:
        """Collective: whether this step runs Step I. refinement_due(): rank 0, whether
        the particle insertion and removal rule asks for it."""
        if not have_mesh or self.policy == "always":
            return True
        if self.policy == "never":
            return False
        if self.steps_since_remesh >= self.interval:
            return True
        return bool(on_rank0(self.comm, lambda: self._outdated(particles, refinement_due)))

    def _outdated(self, p, refinement_due) -> bool:
        """Rank 0, policy "auto": whether the moved mesh is no longer what Step I would
        build: an inverted or poor cell (quality.py), a body whose moved particles no
        longer have its alpha shape (the exact test of reuse.py), a refinement rule that
        fires, or two bodies close enough for contact (the interface mesh is rebuilt
        with the triangulation)."""
        cells = np.concatenate([t.cells + off for t, off in self.shapes])
        if needs_remesh(p.x, cells)[0]:
            return True
        if refinement_due():
            return True
        for i in range(len(self.names)):
            sl = p.body_slice(i)
            if self.kept_shape(i, p.x[sl], p.h[sl], collect=False) is None:
                return True
        pairs = self.contact_pairs
        if len(pairs) == 0:
            return False
        edges = np.concatenate([t.boundary_edges + off for t, off in self.shapes])
        grow = anticipation_distance(p.h, self.contact_alpha)
        return bool(bounding_boxes_overlap(p.x, p.body, np.unique(edges), pairs, grow).any())

    # -- the shapes -----------------------------------------------------------------
    def triangulate(self, p, kept=None, step=0):
        """Rank 0: per body (alpha shape, offset of its first particle) of the cloud p
        (a ParticleState). kept: per body, the outcome of the split kept-shape test
        (kept_shapes); the other bodies are tested here; step: for the log."""
        kept = kept or {}
        tris, previous_shapes, sources = [], [], []
        for i, name in enumerate(self.names):
            sl = p.body_slice(i)
            persist = self.shapes is not None and self.persist
            # a refined body's cells changed ids: fresh alpha shape, old diagonals kept
            remapped = self.remapped_cells.pop(i, None)
            tri, flipped, source = None, False, "delaunay"
            if persist and remapped is None:
                # flipped None: the flips failed already, on all ranks (kept_shapes)
                tri, flipped = kept[i] if i in kept else (
                    self.kept_shape(i, p.x[sl], p.h[sl]), False)
                source = "kept, split test" if i in kept else "kept"
                if tri is None and flipped is False:
                    tri = self.flipped_shape(i, p.x[sl], p.h[sl])
                    flipped = tri is not None
                if tri is None:
                    source = "delaunay"
                elif flipped and tri.cells is not self.shapes[i][0].cells:
                    source = "flipped"
            if tri is None:
                try:
                    tri = alpha_shape_triangles(p.x[sl], p.h[sl], self.alpha)
                except ValueError as exc:
                    raise ValueError(f"body {name!r}: {exc}") from None
            # flips (repair.py) keep every diagonal within the tolerance already
            if persist and not flipped and tri.cells is not self.shapes[i][0].cells:
                previous = self.shapes[i][0].cells if remapped is None else remapped
                cells = keep_previous_diagonals(p.x[sl], tri.cells, previous,
                                                self.flip_tolerance)
                # an undone flip moves boundary edges between its two cells' rows
                if cells is not tri.cells:
                    tri = dataclasses.replace(tri, cells=cells, boundary_edge_cells=(
                        boundary_edge_owners(cells, tri.boundary_edges, sl.stop - sl.start)))
            tris.append((tri, sl.start))
            sources.append(source)
            # the previous shape, or (refined) its cells over the new ids
            previous_shapes.append(None if self.shapes is None else
                                   self.shapes[i][0] if remapped is None else remapped)
        self.sources = dict(zip(self.names, sources))
        return self._without_enclosing_cells(p, tris, previous_shapes, step)

    def _without_enclosing_cells(self, p, tris, previous, step):
        """Rank 0: each deformable body's alpha shape without its new cells (not in its
        `previous` shape) that hold a boundary or free particle of a body it can touch
        more than ENCLOSED_DEPTH h deeper below its surface than the previous shape did
        (enclosure.py: two bodies' material cannot share a place; kept, such a cell
        makes the enclosed particle a contact slave born penetrated). A kept shape has
        no new cell: nothing to do; with no previous shape (the first step) neither: the
        scene check has the bodies apart at t = 0."""
        pairs = self.contact_pairs
        out = list(tris)
        for i, (tri, offset) in enumerate(tris):
            old = previous[i]
            others = np.concatenate([pairs[pairs[:, 0] == i, 1], pairs[pairs[:, 1] == i, 0]])
            if (self.rigid[i] or old is None or len(others) == 0
                    or tri.cells is getattr(old, "cells", old)):
                continue
            sl = p.body_slice(i)
            new = new_cells(tri.cells, getattr(old, "cells", old), sl.stop - sl.start)
            if not new.any():
                continue
            if isinstance(old, np.ndarray):          # a refined body's previous cells
                old = triangulation_of(p.x[sl], old)
            foreign = np.concatenate(
                [np.union1d(tris[j][0].boundary_particles, tris[j][0].isolated) + tris[j][1]
                 for j in others])
            drop = enclosing_cells(p.x[sl], p.h[sl], tri, new, p.x[foreign], old)
            if drop.any():
                log.info("step %d: body %r: %d new cell(s) dropped that hold another body's "
                         "particle", step, self.names[i], int(drop.sum()))
                out[i] = (triangulation_of(p.x[sl], tri.cells[~drop]), offset)
        return out

    def previous_topology(self, i, n_points):
        """(body i's previous alpha shape, the CellTopology of its cells), the latter
        computed once per cell set (on a rank other than 0: the replica of the shape)."""
        previous = self.shapes[i][0] if self.comm.rank == 0 else self.replica_shapes[i]
        topology = self.topology.get(i)
        if topology is None or topology.cells is not previous.cells:
            topology = self.topology[i] = CellTopology.of(previous, n_points)
        return previous, topology

    def kept_shape(self, i, x, h, comm=None, collect=True):
        """Body i's previous alpha shape if the moved particles x (m), spacings h still
        have it (within the flip tolerance; reuse.py), else None; when only shared
        edges failed, they are kept for the flips that follow (collect False: no flips
        follow, stop at the first failed test). comm: test it on all its ranks together
        (collective)."""
        if not self.shortcuts.kept_shape:
            return None
        previous, topology = self.previous_topology(i, len(x))
        balance = None if comm is None else self.split_balance.setdefault(i, SplitBalance())
        test = kept_shape_test(x, h, self.alpha, previous, self.flip_tolerance, topology,
                               comm=comm, balance=balance, collect=collect)
        self.flip_hints[i] = test.bad_edges
        return test.shape

    def flipped_shape(self, i, x, h):
        """Body i's previous alpha shape repaired by edge flips (repair.py), or None when
        flips cannot give the alpha shape (then: a fresh Delaunay). The adjacency of the
        new cells comes with them (the next step's test needs it)."""
        if not self.shortcuts.flip_repair:
            return None
        previous, topology = self.previous_topology(i, len(x))
        repair = flip_repair(x, h, self.alpha, previous, self.flip_tolerance, topology,
                             self.flip_hints.pop(i, None))
        if repair is None:
            return None
        self.topology[i] = repair.topology
        return repair.shape

    def kept_shapes(self, p) -> dict:
        """Collective, on more than one rank: per body whose previous alpha shape every
        rank holds (and no refinement renumbered), (shape, flipped): its kept shape at
        the moved particles (reuse.py), each rank testing its share of the cells and
        edges, with flipped False; or, when only shared edges failed the test, the shape
        repaired by flips, which every rank then makes itself from the same failed edges
        (flipped True: none waits for it to be sent), or None if that fails too
        (flipped None). Otherwise (None, False). {} on one rank."""
        if self.comm.size == 1 or not self.persist or not self.shortcuts.split_test:
            return {}

        def candidates():
            if self.shapes is None or self.pending is not None:
                return []
            return [i for i, (tri, _) in enumerate(self.shapes)
                    if i not in self.remapped_cells and tri.cells is self.shared_cells.get(i)]
        out = {}
        for i in on_rank0(self.comm, candidates):
            sl = p.body_slice(i)
            tri = self.kept_shape(i, p.x[sl], p.h[sl], self.comm)
            flipped = False
            if tri is None and self.flip_hints.get(i) is not None:
                tri = self.flipped_shape(i, p.x[sl], p.h[sl])
                flipped = tri is not None or None
                if tri is not None and self.comm.rank == 0:
                    self.shared_cells[i] = tri.cells      # every rank holds it
                elif tri is not None:
                    self.replica_shapes[i] = tri
            out[i] = (tri, flipped)
        return out

    def shapes_to_share(self) -> dict:
        """Rank 0: the bodies' alpha shapes the other ranks do not hold yet (for
        kept_shapes), marked as sent."""
        if self.comm.size == 1 or not self.persist:
            return {}
        shapes = {i: tri for i, (tri, _) in enumerate(self.shapes)
                  if tri.cells is not self.shared_cells.get(i)}
        self.shared_cells.update({i: tri.cells for i, tri in shapes.items()})
        return shapes

    def receive(self, shapes: dict):
        """Ranks other than 0: the shapes rank 0 shared (shapes_to_share)."""
        if self.comm.rank != 0:
            self.replica_shapes.update(shapes)

    def renumber(self, old_to_new, offsets, refined_bodies):
        """After a refinement (old_to_new: new id of each old particle, -1 if removed;
        offsets: the bodies' new first particles): a refined body's cells over the new
        ids (its next shape is fresh, its old diagonals kept), the others' offsets."""
        if self.comm.rank != 0 or self.shapes is None:
            return
        for i in refined_bodies:
            tri, offset = self.shapes[i]
            cells = old_to_new[tri.cells + offset]
            self.remapped_cells[int(i)] = cells[(cells >= 0).all(axis=1)] - offsets[i]
            self.topology.pop(int(i), None)
        self.shapes = [(tri, int(offsets[i])) for i, (tri, _) in enumerate(self.shapes)]
