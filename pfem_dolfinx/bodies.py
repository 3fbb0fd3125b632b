"""Bodies: an initial particle cloud, a material, supports and boundary loads.

Particle sets (supports, loaded segments) are chosen by masks evaluated once, on the
initial positions (the material points), so a support follows its particles however the
body moves: the Lagrangian view of a forming code's boundary conditions.
"""
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from mpi4py import MPI

from . import clouds
from .parallel import on_rank0  # gmsh is not MPI-aware: clouds are made on rank 0
from .validation import finite_number, finite_points, finite_vector, positive_number

MaskFn = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Support:
    """Particles whose displacement is prescribed: fixed (velocity None) or moving."""

    particles: np.ndarray                  # local (body) particle indices
    components: tuple[int, ...]            # (0,), (1,) or (0, 1)
    velocity: Callable[[float], tuple] | None = None   # t (s) -> (vx, vy) (m/s)


@dataclass(frozen=True)
class BoundaryLoad:
    """A traction (N/m^2, current length) or follower pressure (Pa) on the boundary
    segments whose two particles are both in `selected` (bool mask over the body)."""

    kind: str                              # "traction" or "pressure"
    selected: np.ndarray
    value: Callable[[float], object]       # t (s) -> (tx, ty) or p


def particle_mask(name: str, mask_fn: MaskFn, x: np.ndarray, what: str) -> np.ndarray:
    """Boolean mask over particles at x (N, 2) from a user mask function of x; a mask of
    the wrong shape or one that selects nothing raises a ValueError naming body `name`
    and `what` the mask is for (a support, a load, a reaction)."""
    mask = np.asarray(mask_fn(x.copy()))
    if mask.shape != (len(x),):
        raise ValueError(f"body {name!r}: the mask for {what} must return one boolean per "
                         f"particle, shape ({len(x)},), got {mask.shape} (a comparison such "
                         "as x[:, 0] < 1e-9; particle indices idx: "
                         "np.isin(np.arange(len(x)), idx))")
    # a float (a coordinate) would select every particle where it is not 0
    if mask.dtype != bool:
        raise ValueError(f"body {name!r}: the mask for {what} must return booleans (a "
                         f"comparison such as x[:, 0] < 1e-9), got {mask.dtype} values; "
                         "for particle indices idx use np.isin(np.arange(len(x)), idx)")
    if not mask.any():
        raise ValueError(f"body {name!r}: the mask for {what} selects no particle; "
                         "check it against the initial positions (body.points)")
    return mask


@dataclass
class Body:
    """A deformable body: particles (initial positions, m), a material, a nominal
    particle spacing h (m) used by the alpha-shape test (a number, or one value per
    particle for graded clouds), supports and loads."""

    name: str
    points: np.ndarray
    material: object
    spacing: float | np.ndarray
    supports: list[Support] = field(default_factory=list)
    loads: list[BoundaryLoad] = field(default_factory=list)
    velocity: np.ndarray = None   # (N, 2) initial velocity of each particle (m/s); None: at rest

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"a body needs a non-empty string name, got {self.name!r}")
        self.points = finite_points(f"body {self.name!r}", self.points)
        if len(self.points) < 3:
            raise ValueError(f"body {self.name!r} has {len(self.points)} particle(s); "
                             "a body needs at least 3 particles to be triangulated")
        if not hasattr(self.material, "lame"):       # every pfem material has its Lame pair
            raise ValueError(f"body {self.name!r}: material must be a pfem material "
                             "(LinearElastic, J2Plastic, DruckerPrager, Rigid), got "
                             f"{self.material!r}; e.g. material=pfem.LinearElastic(E=2.1e11, "
                             "nu=0.3, rho=7850.0) (Pa, -, kg/m^3)")
        self.spacing = _spacing(self.name, self.spacing, len(self.points))

    # -- initial clouds ---------------------------------------------------------------
    @classmethod
    def rectangle(cls, name, corner, size, spacing, material):
        """Structured grid of particles on [corner, corner + size] (m)."""
        points = clouds.rectangle_cloud(corner, size, spacing)
        return cls(name, points, material, spacing)

    @classmethod
    def disk(cls, name, center, radius, spacing, material):
        """Nodes of a gmsh mesh of the disk, characteristic length `spacing` (m)."""
        points = on_rank0(MPI.COMM_WORLD, lambda: clouds.disk_cloud(center, radius, spacing))
        return cls(name, points, material, spacing)

    @classmethod
    def polygon(cls, name, vertices, spacing, material):
        """Nodes of a gmsh mesh of a simple polygon (vertices (K, 2), m)."""
        points = on_rank0(MPI.COMM_WORLD, lambda: clouds.polygon_cloud(vertices, spacing))
        return cls(name, points, material, spacing)

    @classmethod
    def from_gmsh(cls, name, model_or_msh_file, material, spacing=None):
        """Nodes of a user's gmsh model (the gmsh.model module) or of a .msh file."""
        points = on_rank0(MPI.COMM_WORLD, lambda: clouds.gmsh_cloud(model_or_msh_file))
        return cls.from_points(name, points, material, spacing)

    @classmethod
    def from_points(cls, name, points, material, spacing=None):
        """Any cloud; spacing defaults to the median nearest-neighbour distance; give an
        (N,) array for a graded cloud (the alpha test then uses each particle's own)."""
        points = finite_points(f"body {name!r}", points)
        if spacing is None:
            if len(points) < 3:
                raise ValueError(f"body {name!r} has {len(points)} particle(s); "
                                 "a body needs at least 3 particles to be triangulated")
            spacing = clouds.nominal_spacing(points)
        return cls(name, points, material, spacing)

    # -- boundary conditions ----------------------------------------------------------
    def select(self, mask_fn: MaskFn, what: str) -> np.ndarray:
        """Boolean mask over the body's particles from a user mask function of x (N, 2)."""
        return particle_mask(self.name, mask_fn, self.points, what)

    def fix(self, mask_fn: MaskFn, components=None):
        """Fix the selected particles: components None = both, (0,), 0 or "x" = x only,
        (1,), 1 or "y" = y only, (0, 1) or ("x", "y") = both."""
        components = _components(self.name, components)
        particles = np.flatnonzero(self.select(mask_fn, "fix"))
        self.supports.append(Support(particles, components))
        return self

    def prescribe(self, mask_fn: MaskFn | None = None, velocity=None):
        """Move the selected particles (all, if mask_fn is None) with velocity(t) (m/s)."""
        if velocity is None or not callable(velocity):
            raise ValueError(f"body {self.name!r}: prescribe needs velocity=lambda t: (vx, vy)")
        if mask_fn is None:
            particles = np.arange(len(self.points))
        else:
            particles = np.flatnonzero(self.select(mask_fn, "prescribe"))
        self.supports.append(Support(particles, (0, 1), velocity))
        return self

    def set_velocity(self, velocity, mask_fn: MaskFn | None = None):
        """Start the selected particles (all, if mask_fn is None) with the initial velocity
        (vx, vy) (m/s); particles later prescribed move as prescribed."""
        v = finite_vector(f"body {self.name!r}: initial velocity", velocity)
        if self.velocity is None:
            self.velocity = np.zeros((len(self.points), 2))
        selected = (np.ones(len(self.points), bool) if mask_fn is None
                    else self.select(mask_fn, "set_velocity"))
        self.velocity[selected] = v
        return self

    def traction(self, mask_fn: MaskFn, value):
        """Traction value(t) = (tx, ty) (N/m^2 per current length) on selected segments."""
        self.loads.append(BoundaryLoad("traction", self._segments(mask_fn, "traction"),
                                       _load_value(self.name, "traction", value)))
        return self

    def pressure(self, mask_fn: MaskFn, value):
        """Follower pressure value(t) = p (Pa, positive pushes inward) on selected segments."""
        self.loads.append(BoundaryLoad("pressure", self._segments(mask_fn, "pressure"),
                                       _load_value(self.name, "pressure", value)))
        return self

    def _segments(self, mask_fn: MaskFn, what: str) -> np.ndarray:
        """The mask of a boundary load: at least the two ends of one segment (whether
        they are the ends of a boundary edge is known only with the first alpha shape:
        scene_checks.check_loads_on_boundary)."""
        mask = self.select(mask_fn, what)
        if mask.sum() < 2:
            raise ValueError(f"body {self.name!r}: the mask for {what} selects one particle; a "
                             "load acts on boundary segments, whose two particles must both "
                             "be selected")
        return mask


COMPONENT_NAMES = {"x": 0, "y": 1}


def _components(name, components) -> tuple[int, ...]:
    """Support components: None -> (0, 1); 0 or "x", 1 or "y"; or distinct ones of them
    in a sequence, (0, 1) or ("x", "y")."""
    if components is None:
        return (0, 1)
    scalar = isinstance(components, str) or np.ndim(components) == 0
    items = (components,) if scalar else tuple(components)
    valid = all(c in COMPONENT_NAMES if isinstance(c, str) else
                isinstance(c, (int, np.integer)) and not isinstance(c, (bool, np.bool_))
                and c in (0, 1) for c in items)
    kept = tuple(COMPONENT_NAMES[c] if isinstance(c, str) else int(c) for c in items) \
        if valid else ()
    if not kept or len(set(kept)) != len(kept):
        raise ValueError(f"body {name!r}: components must be None (both), (0,) or \"x\" "
                         f"for x, (1,) or \"y\" for y, or (0, 1) / (\"x\", \"y\") for both, got "
                         f"{components!r}")
    return kept


def _load_value(name, kind, value):
    """value(t) of a load given as a function of t, or as a constant checked here (a
    NaN or a string would otherwise reach the solve, or be refused only at a step)."""
    if callable(value):
        return value
    if kind == "traction":
        constant = finite_vector(f"body {name!r}: traction value", value)
        return lambda t: constant.copy()
    constant = finite_number(f"body {name!r}: pressure value", value)
    return lambda t: constant


def _spacing(name, spacing, n_points):
    """A positive spacing (m): one number, or one finite positive value per particle."""
    if np.ndim(spacing) == 0:
        return positive_number(f"body {name!r}: spacing", spacing, "m")
    array = np.asarray(spacing, dtype=np.float64)
    if array.shape != (n_points,) or not np.isfinite(array).all() or (array <= 0).any():
        raise ValueError(f"body {name!r}: spacing must be a positive number or {n_points} "
                         f"finite positive values (one per particle), got shape {array.shape}")
    return array

