"""pfem-dolfinx: the Particle Finite Element Method for solid mechanics on DOLFINx 0.11.

Oliver, Cante, Weyler, González, Hernández, "Particle finite element methods in solid
mechanics problems", Computational Plasticity, Springer 2007.
"""
import dolfinx_solver  # noqa: F401  (must be imported before dolfinx: sets up PETSc/MPI libs)
