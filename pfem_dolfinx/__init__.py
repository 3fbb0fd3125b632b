"""pfem-dolfinx: the Particle Finite Element Method for solid mechanics on DOLFINx 0.11.

Oliver, Cante, Weyler, González, Hernández, "Particle finite element methods in solid
mechanics problems", Computational Plasticity, Springer 2007.
"""
import dolfinx_solver  # noqa: F401  (must be imported before dolfinx: sets up PETSc/MPI libs)

from .bodies import Body  # noqa: E402
from .contact.config import Contact  # noqa: E402
from .materials import DruckerPrager, J2Plastic, LinearElastic, Rigid  # noqa: E402
from .output import Output, plot_von_mises, read_series, write_history_csv  # noqa: E402
from .remesh.insertion import Refinement  # noqa: E402
from .parallel import on_rank0  # noqa: E402
from . import postprocess  # noqa: E402  (pfem.postprocess: measures and pictures of a run)
from .simulation import RemeshShortcuts, Scene, Simulation, StepFailed, StepRecord  # noqa: E402
from . import identify  # noqa: E402  (pfem.identify.fit: material parameters from measured curves)

__all__ = ["Body", "Contact", "DruckerPrager", "J2Plastic", "LinearElastic", "Output", "Refinement", "RemeshShortcuts", "Rigid", "Scene", "Simulation", "StepFailed", "StepRecord", "on_rank0", "plot_von_mises", "read_series", "write_history_csv"]
__version__ = "0.1.0"
