"""fsi_core.mesh: the face-based unstructured mesh shared by the CFD solver and
the mesh deformation (see the mesh contract), its geometry kernels, readers,
generators, quality report and renumbering.

* :class:`Mesh` (contract container), :class:`Patch`, :class:`MeshError`
* :func:`read` / :func:`from_meshio` (meshio: gmsh .msh 2.2/4.1, VTK, ...),
  :func:`to_meshio`, :func:`patches_to_meshio`, :func:`write`
* structured generators :func:`box`, :func:`rectangle`, :func:`channel`,
  :func:`extrude_2d`; gmsh cases in :mod:`fsi_core.mesh.gmsh_cases`
* :func:`mesh_quality` (``mesh.quality()``), :func:`renumber` (``mesh.renumber()``)
"""

from .generate import box, channel, extrude_2d, rectangle
from .io import from_meshio, patches_to_meshio, read, to_meshio, write
from .mesh import HEX, PRISM, PYRAMID, TET, Mesh, MeshError, Patch
from .quality import MeshQuality, mesh_quality
from .renumber import renumber

__all__ = ["Mesh", "Patch", "MeshError", "TET", "PYRAMID", "PRISM", "HEX",
           "box", "rectangle", "channel", "extrude_2d", "read", "from_meshio", "to_meshio",
           "patches_to_meshio", "write", "MeshQuality", "mesh_quality", "renumber"]
