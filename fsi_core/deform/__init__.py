"""fsi_core.deform: spring-analogy mesh deformation (paper Eq. 19-21) as a sparse
SPD solve, with modal precomputation and an incremental option."""

from .spring import (
    DeformError,
    MeshInvertedError,
    SpringConfig,
    SpringDeformer,
    jacobi_sweeps,
    preconditioners,
    spring_laplacian,
)

__all__ = ["SpringDeformer", "SpringConfig", "MeshInvertedError", "DeformError",
           "preconditioners", "jacobi_sweeps", "spring_laplacian"]
