"""Flow-field and surface output through meshio (ParaView opens every file written here).

* :class:`SnapshotWriter` -- a time series of volume snapshots: one ``.vtu`` per
  snapshot plus a ParaView collection ``NAME.pvd`` (moving meshes fine), or one
  XDMF/HDF5 time series (``format="xdmf"``, static meshes only: XDMF stores the
  geometry once).
* :func:`write_surface` -- wall patches as a surface mesh with pressure,
  pressure coefficient, traction and (viscous) shear per face.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ..config import ConfigError

__all__ = ["SnapshotWriter", "write_surface"]


class SnapshotWriter:
    """Writes snapshots of a :class:`~fsi_core.cfd.solver.FlowSolver` into ``directory``.

    Parameters
    ----------
    directory : path
    name : str
        File stem: ``NAME_000123.vtu`` and ``NAME.pvd`` (or ``NAME.xdmf``).
    format : {"vtu", "xdmf"}
    """

    def __init__(self, directory, name: str = "flow", format: str = "vtu"):
        if format not in ("vtu", "xdmf"):
            raise ConfigError(f"SnapshotWriter.format = {format!r}: must be 'vtu' or 'xdmf'")
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.name = name
        self.format = format
        self._entries: list[tuple[float, str]] = []
        self._xdmf = None
        self._nodes0 = None

    def write(self, solver) -> Path:
        """Write the solver's current fields at its current time."""
        t = float(solver.time)
        if self.format == "vtu":
            fname = f"{self.name}_{solver.step_count:06d}_{solver.iteration:06d}.vtu"
            path = self.directory / fname
            solver.write_vtk(path)
            self._entries.append((t, fname))
            self._write_pvd()
            return path
        import meshio

        if self._xdmf is None:
            self._nodes0 = solver.mesh.nodes.copy()
            m = solver.to_meshio()
            self._xdmf = meshio.xdmf.TimeSeriesWriter(str(self.directory / f"{self.name}.xdmf"))
            self._xdmf.__enter__()
            self._xdmf.write_points_cells(m.points, m.cells)
        elif not np.array_equal(solver.mesh.nodes, self._nodes0):
            raise ConfigError(
                "SnapshotWriter(format='xdmf'): the mesh moved; XDMF time series "
                "store one geometry, use format='vtu' for moving meshes"
            )
        m = solver.to_meshio()
        self._xdmf.write_data(t, cell_data=m.cell_data)
        return self.directory / f"{self.name}.xdmf"

    def _write_pvd(self) -> None:
        lines = [
            '<?xml version="1.0"?>',
            '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
            "  <Collection>",
        ]
        for t, f in self._entries:
            lines.append(
                f'    <DataSet timestep="{t:.12g}" group="" part="0" file={quoteattr(f)}/>'
            )
        lines += ["  </Collection>", "</VTKFile>", ""]
        tmp = self.directory / f"{self.name}.pvd.tmp"
        tmp.write_text("\n".join(lines))
        tmp.replace(self.directory / f"{self.name}.pvd")

    def close(self) -> None:
        if self._xdmf is not None:
            self._xdmf.__exit__(None, None, None)
            self._xdmf = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def write_surface(solver, path, patch_names=None) -> Path:
    """Write wall patches as a surface mesh (``.vtu``/``.vtk``/...) with per-face
    ``pressure``, ``cp``, ``traction`` (gauge) and ``shear``."""
    from ..mesh.io import patches_to_meshio

    loads = solver.wall_loads(patch_names)
    names = solver.wall_patches() if patch_names is None else list(patch_names)
    nf = solver.mesh.n_faces
    fs = solver.freestream
    p = np.zeros(nf)
    p[loads.faces] = loads.pressure
    cp = np.zeros(nf)
    cp[loads.faces] = (loads.pressure - fs.pressure) / fs.q_dyn
    tr = np.zeros((nf, 3))
    tr[loads.faces] = loads.traction
    sh = np.zeros((nf, 3))
    sh[loads.faces] = loads.shear
    m = patches_to_meshio(
        solver.mesh, names, face_data={"pressure": p, "cp": cp, "traction": tr, "shear": sh}
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    m.write(path)
    return path
