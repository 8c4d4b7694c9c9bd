"""Flat-facet thin-shell triangle: ANDES "OPT" membrane with drilling rotations + DKT bending.

Element (vectorised over all triangles: batched numpy matmul / einsum)
---------------------------------------------------------
Each three-node triangle is flat. In its local frame (e1 along edge 1-2,
e3 the right-hand normal, e2 = e3 x e1) the 18 DOFs are, per node,
``[u, v, w, theta_x, theta_y, theta_z]`` (translations and right-hand
rotations). Membrane and bending are uncoupled in the local frame:

* **Membrane** (u, v, theta_z): the optimal ANDES membrane triangle with corner
  drilling freedoms ("OPT"), Felippa, *A study of optimal membrane triangles
  with drilling freedoms*, CMAME 192 (2003) 2125-2168, Eq. (4.x)-(5.x):
  ``K = K_b + K_h`` with the basic (constant-stress) stiffness
  ``K_b = L E L^T / V`` (alpha_b = 3/2) and the higher-order stiffness
  ``K_h = T_thu^T [3/4 beta_0 V (Q4^T E_n Q4 + Q5^T E_n Q5 + Q6^T E_n Q6)] T_thu``
  with ``E_n = T_e^T E T_e``, beta_1..9 = (1, 2, 1, 0, 1, -1, -1, -1, -2) and
  beta_0 = max((1 - 4 nu^2)/2, 0.01) (the isotropic optimum). It passes the
  patch test, is exact for in-plane bending of rectangular meshes and gives
  the drilling rotation real stiffness, so no artificial drilling spring is
  needed.
* **Bending** (w, theta_x, theta_y): the Discrete Kirchhoff Triangle, Batoz,
  Bathe & Ho, IJNME 15 (1980) 1771-1812. The normal rotations
  ``beta = (beta_x, beta_y) = (theta_y, -theta_x)`` are quadratic (six-node
  shape functions N_1..N_6); the mid-side values are eliminated by the discrete
  Kirchhoff constraints on each edge ij of length l (tangent s, normal n):
  ``beta_s,k = -3/(2 l) (w_j - w_i) - (beta_s,i + beta_s,j)/4`` (cubic w along
  the edge) and ``beta_n,k = (beta_n,i + beta_n,j)/2`` (linear normal rotation).
  Curvatures ``kappa = (beta_x,x, beta_y,y, beta_x,y + beta_y,x)`` are integrated
  with the 3-point rule, exact for the quadratic integrand.
* **Mass**: consistent mass of the linearly interpolated translations
  (``rho t A / 12 (1 + delta_ij)`` per direction) plus rotary inertia
  ``rho t^3 / 12`` on the same interpolation for all three rotations (the
  drilling inertia keeps M positive definite; it is ~ (t/h)^2 smaller than
  the translational mass). Both blocks are isotropic, so they are invariant
  under the local-to-global rotation.

Stiffness is linear in t (membrane) and cubic in t (bending):
``K(t) = t K_m1 + t^3 K_b1``, which :func:`shell_unit_matrices` exposes so that
thickness studies re-assemble without recomputing the elements.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "triangle_frames",
    "plane_stress_matrix",
    "opt_membrane_stiffness",
    "dkt_curvature_matrix",
    "dkt_bending_stiffness",
    "shell_unit_matrices",
    "shell_mass_unit_matrices",
    "MEMBRANE_DOFS",
    "BENDING_DOFS",
]

#: Positions of the membrane DOFs (u, v, theta_z) and bending DOFs (w, theta_x,
#: theta_y) of node a inside the 18-DOF local element vector (6 DOFs per node).
MEMBRANE_DOFS = np.array([6 * a + k for a in range(3) for k in (0, 1, 5)])
BENDING_DOFS = np.array([6 * a + k for a in range(3) for k in (2, 3, 4)])

# 3-point interior Gauss rule on the unit triangle (degree 2), area coordinates (L2, L3).
_GAUSS_XI = np.array([1 / 6, 2 / 3, 1 / 6])
_GAUSS_ETA = np.array([1 / 6, 1 / 6, 2 / 3])
_GAUSS_W = np.array([1 / 3, 1 / 3, 1 / 3])  # fractions of the element area


def triangle_frames(X: np.ndarray):
    """Local frames and in-plane coordinates of flat triangles.

    Parameters
    ----------
    X : (ne, 3, 3) float
        Node coordinates per element.

    Returns
    -------
    R : (ne, 3, 3) float
        Rows are the local axes e1, e2, e3 (global -> local: ``u_loc = R u``).
    xy : (ne, 3, 2) float
        Local in-plane coordinates of the three nodes (node 1 at the origin).
    area : (ne,) float
    """
    d12 = X[:, 1] - X[:, 0]
    d13 = X[:, 2] - X[:, 0]
    n = np.cross(d12, d13)
    nn = np.linalg.norm(n, axis=1)
    if np.any(nn <= 1e-14 * np.einsum("ij,ij->i", d12, d12)):
        bad = int(np.flatnonzero(nn <= 1e-14 * np.einsum("ij,ij->i", d12, d12))[0])
        raise ValueError(f"triangle {bad} is degenerate (zero area)")
    e1 = d12 / np.linalg.norm(d12, axis=1)[:, None]
    e3 = n / nn[:, None]
    e2 = np.cross(e3, e1)
    R = np.stack([e1, e2, e3], axis=1)
    rel = X - X[:, :1]
    xy = np.einsum("eaj,ekj->eak", rel, R[:, :2])
    return R, xy, 0.5 * nn


def _congruence(T: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Batched T^T K T (batched matmul; einsum with three operands would not factorise)."""
    return np.swapaxes(T, -1, -2) @ K @ T


def plane_stress_matrix(E, nu) -> np.ndarray:
    """Isotropic plane-stress matrix E/(1-nu^2) [[1,nu,0],[nu,1,0],[0,0,(1-nu)/2]], broadcast over E, nu."""
    E = np.asarray(E, dtype=float)
    nu = np.asarray(nu, dtype=float)
    E, nu = np.broadcast_arrays(E, nu)
    c = E / (1.0 - nu**2)
    C = np.zeros(E.shape + (3, 3))
    C[..., 0, 0] = C[..., 1, 1] = c
    C[..., 0, 1] = C[..., 1, 0] = c * nu
    C[..., 2, 2] = c * 0.5 * (1.0 - nu)
    return C


def opt_membrane_stiffness(xy: np.ndarray, C: np.ndarray, nu) -> np.ndarray:
    """ANDES OPT membrane stiffness per unit thickness (Felippa 2003).

    Parameters
    ----------
    xy : (ne, 3, 2) local node coordinates
    C : (ne, 3, 3) or (3, 3) plane-stress matrix
    nu : (ne,) or float, Poisson ratio (sets the isotropic optimum beta_0)

    Returns
    -------
    (ne, 9, 9) stiffness on DOFs (u1, v1, thz1, u2, v2, thz2, u3, v3, thz3) for t = 1.
    """
    ne = xy.shape[0]
    C = np.broadcast_to(C, (ne, 3, 3))
    x1, x2, x3 = xy[:, 0, 0], xy[:, 1, 0], xy[:, 2, 0]
    y1, y2, y3 = xy[:, 0, 1], xy[:, 1, 1], xy[:, 2, 1]
    x12, x21, x13, x31, x23, x32 = x1 - x2, x2 - x1, x1 - x3, x3 - x1, x2 - x3, x3 - x2
    y12, y21, y13, y31, y23, y32 = y1 - y2, y2 - y1, y1 - y3, y3 - y1, y2 - y3, y3 - y2
    A = 0.5 * (y21 * x13 - x21 * y13)
    l21, l32, l13 = x21**2 + y21**2, x32**2 + y32**2, x13**2 + y13**2
    ab = 1.5  # alpha_b of OPT
    h = 1.0
    z = np.zeros(ne)
    # Lumping matrix L (9 x 3), Felippa (2003) Eq. (4.9) with alpha_b.
    L = np.stack([
        np.stack([y23, z, x32], -1),
        np.stack([z, x32, y23], -1),
        np.stack([ab * y23 * (y13 - y21) / 6, ab * x32 * (x31 - x12) / 6, ab * (x31 * y13 - x12 * y21) / 3], -1),
        np.stack([y31, z, x13], -1),
        np.stack([z, x13, y31], -1),
        np.stack([ab * y31 * (y21 - y32) / 6, ab * x13 * (x12 - x23) / 6, ab * (x12 * y21 - x23 * y32) / 3], -1),
        np.stack([y12, z, x21], -1),
        np.stack([z, x21, y12], -1),
        np.stack([ab * y12 * (y32 - y13) / 6, ab * x21 * (x23 - x31) / 6, ab * (x23 * y32 - x31 * y13) / 3], -1),
    ], axis=1) * (h / 2)
    V = A * h
    Kb = (L @ C @ np.swapaxes(L, 1, 2)) / V[:, None, None]
    # Deviatoric corner rotations theta_i - theta_0 (theta_0 = CST rotation): T_thu (3 x 9).
    A4 = 4 * A
    T = np.zeros((ne, 3, 9))
    for r in range(3):
        T[:, r, 0], T[:, r, 1] = x32, y32
        T[:, r, 3], T[:, r, 4] = x13, y13
        T[:, r, 6], T[:, r, 7] = x21, y21
        T[:, r, 3 * r + 2] = A4
    T /= A4[:, None, None]
    # Natural-strain to Cartesian-strain transformation T_e (3 x 3).
    Te = np.stack([
        np.stack([y23 * y13 * l21, y31 * y21 * l32, y12 * y32 * l13], -1),
        np.stack([x23 * x13 * l21, x31 * x21 * l32, x12 * x32 * l13], -1),
        np.stack([(y23 * x31 + x32 * y13) * l21, (y31 * x12 + x13 * y21) * l32,
                  (y12 * x23 + x21 * y32) * l13], -1),
    ], axis=1) / (4 * A**2)[:, None, None]
    b1, b2, b3, b4, b5, b6, b7, b8, b9 = 1.0, 2.0, 1.0, 0.0, 1.0, -1.0, -1.0, -1.0, -2.0
    inv = np.stack([1 / l21, 1 / l32, 1 / l13], -1)[:, :, None]  # row scaling

    def Q(rows):
        return (2 * A / 3)[:, None, None] * np.broadcast_to(np.array(rows, dtype=float), (ne, 3, 3)) * inv

    Q1 = Q([[b1, b2, b3], [b4, b5, b6], [b7, b8, b9]])
    Q2 = Q([[b9, b7, b8], [b3, b1, b2], [b6, b4, b5]])
    Q3 = Q([[b5, b6, b4], [b8, b9, b7], [b2, b3, b1]])
    Q4, Q5, Q6 = 0.5 * (Q1 + Q2), 0.5 * (Q2 + Q3), 0.5 * (Q3 + Q1)
    En = _congruence(Te, C)
    nu = np.broadcast_to(np.asarray(nu, dtype=float), (ne,))
    beta0 = np.maximum(0.5 * (1.0 - 4.0 * nu**2), 0.01)
    Kq = sum(_congruence(q, En) for q in (Q4, Q5, Q6))
    Kq *= (0.75 * beta0 * V)[:, None, None]
    Kh = _congruence(T, Kq)
    return Kb + Kh


def _quadratic_shape_derivatives(xi, eta):
    """d N_a / d(xi, eta) for the 6-node triangle, nodes 1..3 corners, 4..6 on edges 23, 31, 12."""
    L1 = 1.0 - xi - eta
    # dL/dxi = (-1, 1, 0), dL/deta = (-1, 0, 1)
    dxi = np.array([-(4 * L1 - 1), 4 * xi - 1, 0.0, 4 * eta, -4 * eta, 4 * (L1 - xi)])
    deta = np.array([-(4 * L1 - 1), 0.0, 4 * eta - 1, 4 * xi, 4 * (L1 - eta), -4 * xi])
    return dxi, deta


def _dkt_node_rotations(xy):
    """G (ne, 6, 2, 9): beta at the 3 corners and 3 mid-sides as linear maps of the 9 DOFs."""
    ne = xy.shape[0]
    G = np.zeros((ne, 6, 2, 9))
    for i in range(3):  # corners: beta_x = theta_y, beta_y = -theta_x
        G[:, i, 0, 3 * i + 2] = 1.0
        G[:, i, 1, 3 * i + 1] = -1.0
    for k, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):
        d = xy[:, j] - xy[:, i]
        ln = np.linalg.norm(d, axis=1)
        s = d / ln[:, None]
        n = np.stack([s[:, 1], -s[:, 0]], -1)
        # beta . s and beta . n at a corner, as rows over the 9 DOFs
        gs = np.zeros((ne, 9))
        gn = np.zeros((ne, 9))
        for c in (i, j):
            gs[:, 3 * c + 2] += -0.25 * s[:, 0]
            gs[:, 3 * c + 1] += 0.25 * s[:, 1]
            gn[:, 3 * c + 2] += 0.5 * n[:, 0]
            gn[:, 3 * c + 1] += -0.5 * n[:, 1]
        # beta_s,k = -3/(2l)(w_j - w_i) - (beta_s,i + beta_s,j)/4 ; beta_n,k = (beta_n,i + beta_n,j)/2
        gs[:, 3 * i] += 1.5 / ln
        gs[:, 3 * j] += -1.5 / ln
        G[:, 3 + k] = s[:, :, None] * gs[:, None, :] + n[:, :, None] * gn[:, None, :]
    return G


def dkt_curvature_matrix(xy: np.ndarray, xi: float, eta: float, G=None) -> np.ndarray:
    """DKT curvature-displacement matrix B (ne, 3, 9) at area coordinates (L2, L3) = (xi, eta)."""
    if G is None:
        G = _dkt_node_rotations(xy)
    dxi, deta = _quadratic_shape_derivatives(xi, eta)
    # Jacobian of x = x1 + xi x21 + eta x31: J = [[x21, y21], [x31, y31]]
    J = np.stack([xy[:, 1] - xy[:, 0], xy[:, 2] - xy[:, 0]], axis=1)
    Jinv = np.linalg.inv(J)
    dN = np.einsum("eij,ja->eia", Jinv, np.stack([dxi, deta]))  # (ne, 2, 6): d/dx, d/dy
    dbeta = np.einsum("eda,eabk->edbk", dN, G)  # [d/dx or d/dy, beta_x or beta_y, dof]
    B = np.empty((xy.shape[0], 3, 9))
    B[:, 0] = dbeta[:, 0, 0]
    B[:, 1] = dbeta[:, 1, 1]
    B[:, 2] = dbeta[:, 1, 0] + dbeta[:, 0, 1]
    return B


def dkt_bending_stiffness(xy: np.ndarray, Db: np.ndarray) -> np.ndarray:
    """DKT bending stiffness (ne, 9, 9) on DOFs (w, theta_x, theta_y) per node.

    ``Db`` is the bending rigidity matrix (ne, 3, 3) or (3, 3), e.g.
    ``t^3/12 * plane_stress_matrix(E, nu)``.
    """
    ne = xy.shape[0]
    Db = np.broadcast_to(Db, (ne, 3, 3))
    G = _dkt_node_rotations(xy)
    x21, y21 = xy[:, 1, 0] - xy[:, 0, 0], xy[:, 1, 1] - xy[:, 0, 1]
    x31, y31 = xy[:, 2, 0] - xy[:, 0, 0], xy[:, 2, 1] - xy[:, 0, 1]
    A = 0.5 * (x21 * y31 - x31 * y21)
    K = np.zeros((ne, 9, 9))
    for xi, eta, w in zip(_GAUSS_XI, _GAUSS_ETA, _GAUSS_W):
        B = dkt_curvature_matrix(xy, xi, eta, G)
        K += (w * A)[:, None, None] * _congruence(B, Db)
    return K


def _embed(Kloc9, dofs, ne):
    K = np.zeros((ne, 18, 18))
    K[:, dofs[:, None], dofs[None, :]] = Kloc9
    return K


def _to_global(Kloc, R):
    """Rotate an 18 x 18 local matrix to global axes: K_g = T^T K_l T, T = blockdiag(R x 6)."""
    ne = R.shape[0]
    T = np.zeros((ne, 18, 18))
    for a in range(6):
        T[:, 3 * a:3 * a + 3, 3 * a:3 * a + 3] = R
    return _congruence(T, Kloc)


def shell_unit_matrices(X: np.ndarray, E, nu):
    """Global element stiffness parts for unit thickness.

    Parameters
    ----------
    X : (ne, 3, 3) node coordinates per element
    E, nu : float or (ne,) Young's modulus and Poisson ratio

    Returns
    -------
    Km1, Kb1 : (ne, 18, 18) float
        Membrane and bending stiffness in global axes such that the element
        stiffness is ``t Km1 + t^3 Kb1``.
    area : (ne,) float
    """
    R, xy, area = triangle_frames(X)
    ne = X.shape[0]
    C = plane_stress_matrix(np.broadcast_to(E, (ne,)), np.broadcast_to(nu, (ne,)))
    Km = _embed(opt_membrane_stiffness(xy, C, nu), MEMBRANE_DOFS, ne)
    Kb = _embed(dkt_bending_stiffness(xy, C / 12.0), BENDING_DOFS, ne)
    return _to_global(Km, R), _to_global(Kb, R), area


def shell_mass_unit_matrices(area: np.ndarray):
    """Translational and rotary consistent mass parts (ne, 18, 18) per unit (rho t) and (rho t^3/12).

    The element mass is ``rho t Mt1 + rho t^3 / 12 Mr1``; both are invariant under rotation.
    """
    ne = area.shape[0]
    base = (np.ones((3, 3)) + np.eye(3)) / 12.0  # integral N_a N_b dA / A for linear N
    Mt = np.zeros((ne, 18, 18))
    Mr = np.zeros((ne, 18, 18))
    for k in range(3):
        idx = np.array([6 * a + k for a in range(3)])
        Mt[:, idx[:, None], idx[None, :]] = area[:, None, None] * base
        idx = idx + 3
        Mr[:, idx[:, None], idx[None, :]] = area[:, None, None] * base
    return Mt, Mr
