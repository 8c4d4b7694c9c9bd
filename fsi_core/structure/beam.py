"""Two-node 3-D Euler-Bernoulli frame element with rigid offsets (eccentric stiffeners).

Local axes: x' along the element (node 1 -> node 2), z' the given orientation
vector made orthogonal to x' (for a stiffener: the shell normal), y' = z' x x'.
Section properties: area A, second moments I_y' (bending in the x'-z' plane,
i.e. out of the skin for a stiffener), I_z' (bending in the x'-y' plane, in the
skin's tangent plane), torsion constant J. DOFs per node, in local axes,
``[u, v, w, theta_x, theta_y, theta_z]``.

Stiffness and consistent mass are the classical cubic-Hermite / linear
matrices (Przemieniecki, *Theory of Matrix Structural Analysis*, 1968, Eq. 5.x
and 11.x): axial EA/L, torsion GJ/L, bending 12EI/L^3, 6EI/L^2, 4EI/L, 2EI/L;
mass rho A L/420 [156, 22L, 54, -13L; ...], rho A L/6 [2 1; 1 2] axially and
rho I_p L/6 [2 1; 1 2] in torsion (I_p = I_y' + I_z').

An eccentric beam whose centroid sits at ``e`` from the node (a stiffener on
the inner side of the skin) is attached by a rigid link:
``u_c = u_n + theta_n x e`` (small rotations), i.e.
``[u_c; th_c] = [[I, -[e]x], [0, I]] [u_n; th_n]``; the element matrices in
node DOFs are ``T_o^T K T_o`` (Nastran CBAR/CBEAM offsets WA/WB do the same).
"""

from __future__ import annotations

import numpy as np

__all__ = ["frame_element_matrices", "rectangle_section", "box_section"]


def rectangle_section(depth: float, width: float) -> dict:
    """Solid rectangle: depth along z' (normal to the skin), width along y'.

    J by the series approximation of Roark (Young & Budynas, *Roark's Formulas*,
    Table 10.7 case 4): ``J = a b^3 [1/3 - 0.21 (b/a)(1 - b^4 / (12 a^4))]`` with
    a >= b the long and short sides.
    """
    a, b = max(depth, width), min(depth, width)
    J = a * b**3 * (1.0 / 3.0 - 0.21 * (b / a) * (1.0 - b**4 / (12.0 * a**4)))
    return {"area": depth * width, "i_y": width * depth**3 / 12.0, "i_z": depth * width**3 / 12.0,
            "torsion": J}


def box_section(depth: float, width: float, wall: float) -> dict:
    """Thin-walled rectangular tube (closed box) of uniform wall thickness.

    J by Bredt's formula, ``J = 4 A_m^2 / (s / t)`` with the mid-line area
    ``A_m = (b - t)(d - t)`` and perimeter ``s = 2 (b - t + d - t)``.
    """
    if not 0 < 2 * wall < min(depth, width):
        raise ValueError(f"box wall {wall!r} must be below half of min(depth, width) = {min(depth, width) / 2!r}")
    di, wi = depth - 2 * wall, width - 2 * wall
    am = (width - wall) * (depth - wall)
    s = 2.0 * ((width - wall) + (depth - wall))
    return {"area": depth * width - di * wi, "i_y": (width * depth**3 - wi * di**3) / 12.0,
            "i_z": (depth * width**3 - di * wi**3) / 12.0, "torsion": 4.0 * am**2 * wall / s}


def _skew(e):
    S = np.zeros(e.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -e[..., 2], e[..., 1]
    S[..., 1, 0], S[..., 1, 2] = e[..., 2], -e[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -e[..., 1], e[..., 0]
    return S


def frame_element_matrices(X1, X2, zdir, E, G, rho, area, i_y, i_z, torsion, offset1=None, offset2=None):
    """Global stiffness and consistent mass (nb, 12, 12) of frame elements.

    Parameters
    ----------
    X1, X2 : (nb, 3) node coordinates
    zdir : (nb, 3) orientation vector of the local z' axis (need not be unit or
        orthogonal to the element; it must not be parallel to it)
    E, G, rho : float or (nb,) material
    area, i_y, i_z, torsion : float or (nb,) section properties (see module doc)
    offset1, offset2 : (nb, 3) or None
        Rigid offsets from node to beam centroid at each end, global axes.

    Returns
    -------
    K, M : (nb, 12, 12) in global axes, node DOFs [u(3), theta(3)] x 2.
    """
    X1 = np.asarray(X1, dtype=float)
    X2 = np.asarray(X2, dtype=float)
    nb = X1.shape[0]
    o1 = np.zeros((nb, 3)) if offset1 is None else np.asarray(offset1, dtype=float)
    o2 = np.zeros((nb, 3)) if offset2 is None else np.asarray(offset2, dtype=float)
    # The element runs between the centroids (offset ends).
    d = (X2 + o2) - (X1 + o1)
    L = np.linalg.norm(d, axis=1)
    if np.any(L <= 0):
        raise ValueError(f"beam element {int(np.flatnonzero(L <= 0)[0])} has zero length")
    ex = d / L[:, None]
    z = np.asarray(zdir, dtype=float)
    z = z - np.einsum("ij,ij->i", z, ex)[:, None] * ex
    zn = np.linalg.norm(z, axis=1)
    if np.any(zn < 1e-8):
        raise ValueError(f"beam element {int(np.flatnonzero(zn < 1e-8)[0])}: orientation vector parallel to the axis")
    ez = z / zn[:, None]
    ey = np.cross(ez, ex)
    Lam = np.stack([ex, ey, ez], axis=1)  # rows: local axes

    def bc(v):
        return np.broadcast_to(np.asarray(v, dtype=float), (nb,))

    E, G, rho, A, Iy, Iz, J = (bc(v) for v in (E, G, rho, area, i_y, i_z, torsion))
    K = np.zeros((nb, 12, 12))
    M = np.zeros((nb, 12, 12))
    # axial (u1, u2) and torsion (thx1, thx2)
    for (i, j), k, m in (((0, 6), E * A / L, rho * A * L / 6.0), ((3, 9), G * J / L, rho * (Iy + Iz) * L / 6.0)):
        K[:, i, i] += k
        K[:, j, j] += k
        K[:, i, j] -= k
        K[:, j, i] -= k
        M[:, i, i] += 2 * m
        M[:, j, j] += 2 * m
        M[:, i, j] += m
        M[:, j, i] += m
    one = np.ones(nb)
    # bending in x'-y' (v, thz): coupling sign +, and in x'-z' (w, thy): sign -
    for dofs, EI, s in (((1, 5, 7, 11), E * Iz, 1.0), ((2, 4, 8, 10), E * Iy, -1.0)):
        kb = (EI / L**3)[:, None, None] * np.stack([
            np.stack([12 * one, s * 6 * L, -12 * one, s * 6 * L], -1),
            np.stack([s * 6 * L, 4 * L**2, -s * 6 * L, 2 * L**2], -1),
            np.stack([-12 * one, -s * 6 * L, 12 * one, -s * 6 * L], -1),
            np.stack([s * 6 * L, 2 * L**2, -s * 6 * L, 4 * L**2], -1),
        ], axis=1)
        mb = (rho * A * L / 420.0)[:, None, None] * np.stack([
            np.stack([156 * one, s * 22 * L, 54 * one, -s * 13 * L], -1),
            np.stack([s * 22 * L, 4 * L**2, s * 13 * L, -3 * L**2], -1),
            np.stack([54 * one, s * 13 * L, 156 * one, -s * 22 * L], -1),
            np.stack([-s * 13 * L, -3 * L**2, -s * 22 * L, 4 * L**2], -1),
        ], axis=1)
        ix = np.array(dofs)
        K[:, ix[:, None], ix[None, :]] += kb
        M[:, ix[:, None], ix[None, :]] += mb
    # local -> global rotation, T = blockdiag(Lam x 4)
    T = np.zeros((nb, 12, 12))
    for a in range(4):
        T[:, 3 * a:3 * a + 3, 3 * a:3 * a + 3] = Lam
    Tt = np.swapaxes(T, 1, 2)
    Kg = Tt @ K @ T
    Mg = Tt @ M @ T
    if offset1 is not None or offset2 is not None:
        To = np.tile(np.eye(12), (nb, 1, 1))
        To[:, 0:3, 3:6] = -_skew(o1)
        To[:, 6:9, 9:12] = -_skew(o2)
        Tot = np.swapaxes(To, 1, 2)
        Kg = Tot @ Kg @ To
        Mg = Tot @ Mg @ To
    return Kg, Mg
