"""fsi_core.mesh: the face-based unstructured mesh shared by the CFD solver and
the mesh deformation (see the mesh contract), its geometry kernels, readers,
generators, quality report and renumbering."""

from .generate import box, channel, extrude_2d, rectangle
from .mesh import HEX, PRISM, PYRAMID, TET, Mesh, MeshError, Patch

__all__ = ["Mesh", "Patch", "MeshError", "TET", "PYRAMID", "PRISM", "HEX",
           "box", "rectangle", "channel", "extrude_2d"]
