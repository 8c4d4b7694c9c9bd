"""Mode-shape export: VTK files for ParaView (meshio) and matplotlib figures (Fig. 5-like, convention).

* :func:`write_modes_vtk` writes the structural mesh with one vector point field
  per mode (``mode_1`` ... in 1/sqrt(kg)) and its magnitude; in ParaView use
  *Warp By Vector* on a mode field to see the shape.
* :func:`plot_modes` draws the first modes as deformed, colour-coded surfaces,
  titled with frequency and type, like Fig. 5 of the paper.
* :func:`plot_convention` draws the axis / orientation / angle-of-attack
  convention of :mod:`fsi_core.structure.geometry`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .geometry import FairingGeometry
from .modal import ModalModel

__all__ = ["write_modes_vtk", "plot_modes", "plot_convention"]


def write_modes_vtk(path: str | Path, model: ModalModel, triangles: np.ndarray, lines: np.ndarray | None = None,
                    *, region: np.ndarray | None = None) -> Path:
    """Write the mesh and every mode shape of ``model`` to a VTK file (``.vtu`` or ``.vtk``).

    Parameters
    ----------
    path : path
    model : ModalModel
        Mode shapes on the mesh nodes (row order of ``node_coords``).
    triangles : (ne, 3) int
        Shell triangles (indices into the model's nodes).
    lines : (nl, 2) int, optional
        Stiffener lines, written as VTK line cells.
    region : (ne,) int, optional
        Region code per triangle (cell data ``region``).
    """
    import meshio

    path = Path(path)
    cells = [("triangle", np.asarray(triangles, dtype=np.int64))]
    cell_data = {}
    if lines is not None and len(lines):
        cells.append(("line", np.asarray(lines, dtype=np.int64)))
    if region is not None:
        rc = [np.asarray(region, dtype=np.int32)]
        if len(cells) > 1:
            rc.append(np.full(len(lines), -1, dtype=np.int32))
        cell_data["region"] = rc
    point_data = {"node_id": np.asarray(model.node_ids, dtype=np.int64)}
    for i in range(model.n_modes):
        point_data[f"mode_{i + 1}"] = np.asarray(model.mode_shapes[i])
        point_data[f"mode_{i + 1}_magnitude"] = np.linalg.norm(model.mode_shapes[i], axis=1)
    mesh = meshio.Mesh(points=np.asarray(model.node_coords), cells=cells, point_data=point_data,
                       cell_data=cell_data)
    mesh.field_data = {}
    meshio.write(path, mesh)
    return path


def _set_equal_3d(ax, pts):
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c, r = 0.5 * (lo + hi), 0.5 * (hi - lo).max()
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    try:
        ax.set_box_aspect((1, 1, 1))
    except AttributeError:  # pragma: no cover - old matplotlib
        pass


def plot_modes(model: ModalModel, triangles: np.ndarray, path: str | Path | None = None, *, n_modes: int = 4,
               amplitude: float = 0.08, paper_hz=None, view=(22, -58)):
    """Figure of the first ``n_modes`` modes: deformed skin coloured by |phi|.

    Parameters
    ----------
    model : ModalModel
    triangles : (ne, 3) int
    path : path, optional
        PNG to write.
    amplitude : float
        Largest displacement drawn, as a fraction of the model's length.
    paper_hz : sequence of float, optional
        Reference frequencies printed beside ours.
    view : (elev, azim)
        Camera angles in degrees.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    x = np.asarray(model.node_coords)
    tris = np.asarray(triangles)
    span = float(np.ptp(x, axis=0).max())
    n = min(n_modes, model.n_modes)
    ncol = 2 if n > 1 else 1
    nrow = int(math.ceil(n / ncol))
    fig = plt.figure(figsize=(6.2 * ncol, 4.6 * nrow))
    cmap = plt.get_cmap("jet")
    for i in range(n):
        ax = fig.add_subplot(nrow, ncol, i + 1, projection="3d")
        phi = np.asarray(model.mode_shapes[i])
        mag = np.linalg.norm(phi, axis=1)
        s = amplitude * span / mag.max()
        xd = x + s * phi
        val = mag[tris].mean(axis=1) / mag.max()
        poly = Poly3DCollection(xd[tris], facecolors=cmap(val), edgecolors="none", linewidths=0.0)
        ax.add_collection3d(poly)
        ax.plot(x[:, 0][::7], x[:, 1][::7], x[:, 2][::7], ",", color="0.6")
        _set_equal_3d(ax, np.vstack([x, xd]))
        ax.view_init(*view)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        name = model.mode_names[i] if model.mode_names else ""
        ref = f" (paper {paper_hz[i]:g} Hz)" if paper_hz is not None and i < len(paper_hz) else ""
        ax.set_title(f"({chr(97 + i)}) mode {i + 1}: {model.frequencies_hz[i]:.2f} Hz{ref}\n{name}", fontsize=10)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def plot_convention(geometry: FairingGeometry | None = None, path: str | Path | None = None):
    """Picture of the axis / orientation / flow-direction convention.

    Left: the half-shell in 3-D with the axes, the separation plane y = 0 and
    the edge / crown angles. Right: the x-y plane (seen from +z) with the
    free-stream direction ``d = (cos a cos b, sin a cos b, sin b)`` for
    alpha = 0 and alpha = 90 deg.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    g = FairingGeometry() if geometry is None else geometry
    L, R = g.total_length, g.shell_radius
    xs = np.linspace(0.0, L, 120)
    rs = g.radius_at(xs)
    ph = np.radians(np.linspace(0.0, 180.0, 37))
    X = np.repeat(xs[:, None], ph.size, 1)
    Y = -rs[:, None] * np.sin(ph)[None, :]
    Z = rs[:, None] * np.cos(ph)[None, :]
    fig = plt.figure(figsize=(14, 6.0))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.plot_surface(X, Y, Z, color="tab:blue", alpha=0.35, linewidth=0)
    for k in (0, 18, 36):
        ax.plot(X[:, k], Y[:, k], Z[:, k], color="k" if k in (0, 36) else "tab:red", lw=2 if k != 18 else 1.2)
    for xr in g.ring_frames:
        r = float(g.radius_at(xr))
        ax.plot(np.full(ph.size, xr), -r * np.sin(ph), r * np.cos(ph), color="0.25", lw=1)
    sx, sz = np.meshgrid(np.linspace(0, L, 2), np.linspace(-1.15 * R, 1.15 * R, 2))
    ax.plot_surface(sx, np.zeros_like(sx), sz, color="tab:green", alpha=0.15, linewidth=0)
    a = 0.35 * L
    for v, lab in (((a, 0, 0), "x"), ((0, a * 0.6, 0), "y"), ((0, 0, a * 0.6), "z")):
        ax.quiver(0, 0, 0, *v, color="k", arrow_length_ratio=0.12, lw=1.5)
        ax.text(1.08 * v[0], 1.08 * v[1], 1.08 * v[2], lab, fontsize=12)
    ax.text(-0.2, 0, -0.45 * R, "nose tip x = 0", fontsize=8)
    ax.text(L, 0, -1.45 * R, f"base x = L = {L:g} m", fontsize=8)
    ax.text(0.7 * L, 0, 1.2 * R, "edge phi = 0 (z > 0)", fontsize=8)
    ax.text(0.7 * L, 0, -1.3 * R, "edge phi = 180 deg (z < 0)", fontsize=8)
    ax.text(0.55 * L, -1.6 * R, 0.25 * R, "crown phi = 90 deg (y = -r)", fontsize=8, color="tab:red")
    ax.text(0.05 * L, 0.05, 1.35 * R, "separation plane y = 0", fontsize=8, color="tab:green")
    _set_equal_3d(ax, np.array([[0, -R, -R], [L, R, R]]))
    ax.view_init(20, -55)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("Half-shell: y <= 0, open side faces +y\npoint = (x, -r sin phi, r cos phi)", fontsize=10)

    ax2 = fig.add_subplot(1, 2, 2)
    ax2.fill_between(xs, -rs, 0.0, color="tab:blue", alpha=0.3, label="half-shell (seen from +z)")
    ax2.plot(xs, -rs, color="tab:blue")
    ax2.axhline(0.0, color="tab:green", lw=1.5, label="separation plane y = 0")
    # arrows end just upstream of the body, pointing along d
    for alpha, col, tip in ((0.0, "tab:orange", (-0.3, -0.55 * R)), (45.0, "tab:purple", (0.55 * L - 1.2, -R - 0.35)),
                            (90.0, "tab:red", (0.8 * L, -R - 0.15))):
        ar = math.radians(alpha)
        d = np.array([math.cos(ar), math.sin(ar)])
        tip = np.array(tip)
        start = tip - 2.6 * d
        ax2.annotate("", xy=tip, xytext=start, arrowprops=dict(arrowstyle="-|>", color=col, lw=2))
        off = {0.0: (-1.6, -0.45), 45.0: (-0.3, -0.45), 90.0: (0.25, 0.6)}[alpha]
        ax2.text(start[0] + off[0], start[1] + off[1], f"alpha = {alpha:g} deg", color=col, fontsize=9)
    ax2.annotate("", xy=(2.0, 0.0), xytext=(0.0, 0.0), arrowprops=dict(arrowstyle="->"))
    ax2.annotate("", xy=(0.0, 2.0), xytext=(0.0, 0.0), arrowprops=dict(arrowstyle="->"))
    ax2.text(2.05, 0.05, "x")
    ax2.text(0.05, 2.05, "y")
    ax2.set_aspect("equal")
    ax2.set_xlim(-5.0, L + 1.0)
    ax2.set_ylim(-R - 3.6, 2.8)
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("y [m]")
    ax2.legend(loc="upper right", fontsize=8)
    ax2.set_title("Free stream d = (cos a cos b, sin a cos b, sin b):\nalpha turns the flow from +x toward +y; "
                  "at alpha = 90 deg it meets the convex side", fontsize=10)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
