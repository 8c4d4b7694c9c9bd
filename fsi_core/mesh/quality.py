"""Mesh quality report: volumes, skewness, aspect ratio, non-orthogonality.

Definitions (OpenFOAM ``checkMesh`` style):

* non-orthogonality of a face: angle between its unit normal and the vector
  joining the left and right cell centroids (boundary faces: left centroid to
  face centre), in degrees;
* skewness of an interior face: distance from the face centre to the point
  where the centroid-centroid line pierces the face plane, over the centroid
  distance;
* aspect ratio of a cell: longest over shortest edge (for a 2-D mesh the edges
  along the extrusion are left out).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import kernels
from .topology import EDGE_TEMPLATES, N_TEMPLATE_EDGES

__all__ = ["MeshQuality", "mesh_quality"]


@dataclasses.dataclass(frozen=True)
class MeshQuality:
    """Summary of the mesh quality; ``*_at`` fields are the worst cell/face ids."""

    n_cells: int
    n_faces: int
    total_volume: float
    min_volume: float
    min_volume_at: int
    max_volume: float
    max_skewness: float
    max_skewness_at: int
    max_aspect_ratio: float
    max_aspect_ratio_at: int
    max_non_orthogonality_deg: float
    max_non_orthogonality_at: int
    mean_non_orthogonality_deg: float
    min_subvolume_ratio: float

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def __str__(self) -> str:
        return (f"cells {self.n_cells}, faces {self.n_faces}, volume {self.total_volume:.6g}\n"
                f"  min volume {self.min_volume:.3e} (cell {self.min_volume_at}), "
                f"max/min volume {self.max_volume / self.min_volume:.3g}\n"
                f"  max skewness {self.max_skewness:.3f} (face {self.max_skewness_at})\n"
                f"  max aspect ratio {self.max_aspect_ratio:.3g} (cell {self.max_aspect_ratio_at})\n"
                f"  non-orthogonality max {self.max_non_orthogonality_deg:.2f} deg "
                f"(face {self.max_non_orthogonality_at}), mean {self.mean_non_orthogonality_deg:.2f} deg")


def mesh_quality(mesh) -> MeshQuality:
    """Compute the :class:`MeshQuality` of ``mesh`` at its current node positions."""
    nonorth = np.empty(mesh.n_faces)
    skew = np.empty(mesh.n_faces)
    kernels.face_quality(mesh.face_left, mesh.face_right, mesh.face_normal, mesh.face_centre,
                         mesh.cell_centroid, nonorth, skew)
    aspect = np.empty(mesh.n_cells)
    kernels.cell_edge_aspect(mesh.cell_type, mesh.cell_node_ptr, mesh.cell_node_idx,
                             EDGE_TEMPLATES, N_TEMPLATE_EDGES, mesh.nodes,
                             2 if mesh.ndim == 2 else -1, aspect)
    vol, vmin = mesh.cell_volume_check()
    # non-orthogonality statistics over interior faces (boundary faces left out: their
    # centroid-to-face vector is not a flux direction of the interior scheme)
    inner = nonorth[: mesh.n_interior] if mesh.n_interior else nonorth
    iv = int(np.argmin(mesh.cell_volume))
    isk = int(np.argmax(skew))
    iar = int(np.argmax(aspect))
    ino = int(np.argmax(inner))
    return MeshQuality(
        n_cells=mesh.n_cells, n_faces=mesh.n_faces,
        total_volume=float(mesh.cell_volume.sum()),
        min_volume=float(mesh.cell_volume[iv]), min_volume_at=iv,
        max_volume=float(mesh.cell_volume.max()),
        max_skewness=float(skew[isk]), max_skewness_at=isk,
        max_aspect_ratio=float(aspect[iar]), max_aspect_ratio_at=iar,
        max_non_orthogonality_deg=float(inner[ino]), max_non_orthogonality_at=ino,
        mean_non_orthogonality_deg=float(inner.mean()),
        min_subvolume_ratio=float(np.min(vmin / np.where(vol > 0, vol, np.inf))),
    )
