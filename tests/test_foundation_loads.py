"""Generalized force (Eq. 9) with vector mode shapes."""

import numpy as np
import pytest

from fsi_core.config import ConfigError
from fsi_core.structure.loads import (
    GeneralizedForceOperator,
    face_traction,
    face_velocity,
    generalized_force,
    load_power,
)

# All checks are exact linear algebra on O(1..1e3) numbers: 1e-12 relative is
# a few hundred ulps of accumulated round-off.
RTOL = 1e-12


def test_hand_computed_two_faces_two_modes():
    normal = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    area = np.array([2.0, 0.5])
    p = np.array([3.0, -4.0])
    tau = np.array([[0.0, 0.0, 0.0], [0.0, 10.0, 0.0]])
    phi = np.array([[[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]],
                    [[1.0, 2.0, 3.0], [0.0, -1.0, 0.0]]])
    t = face_traction(p, normal, tau)
    assert np.array_equal(t, [[0.0, 0.0, 3.0], [-4.0, 10.0, 0.0]])
    # F0 = (0,0,1).(0,0,3) 2 + (1,0,0).(-4,10,0) 0.5 = 6 - 2
    # F1 = (1,2,3).(0,0,3) 2 + (0,-1,0).(-4,10,0) 0.5 = 18 - 5
    assert np.allclose(generalized_force(phi, t, area), [4.0, 13.0], rtol=RTOL)
    op = GeneralizedForceOperator(phi, area, normal)
    assert np.allclose(op(p, tau), [4.0, 13.0], rtol=RTOL)
    assert np.allclose(op.from_traction(t), [4.0, 13.0], rtol=RTOL)
    # gauge pressure: a uniform p_ref shifts F by -p_ref sum phi.n S
    shift = np.einsum("mfk,fk,f->m", phi, normal, area)
    assert np.allclose(op(p, tau, p_ref=1.5), np.array([4.0, 13.0]) - 1.5 * shift, rtol=RTOL)


def cube_triangles(side=2.0):
    """Closed cube surface [-s/2, s/2]^3 as 12 triangles; returns centres,
    areas and unit normals pointing *into* the cube (into the structure)."""
    h = side / 2
    v = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = []
    for a, b, c, d in quads:
        tris += [(a, b, c), (a, c, d)]
    tris = np.array(tris)
    p0, p1, p2 = v[tris[:, 0]], v[tris[:, 1]], v[tris[:, 2]]
    s = 0.5 * np.cross(p1 - p0, p2 - p0)
    centre = (p0 + p1 + p2) / 3
    # orient inward: the area vector must point toward the cube centre
    sign = -np.sign(np.einsum("fk,fk->f", s, centre))
    s *= sign[:, None]
    area = np.linalg.norm(s, axis=1)
    return centre, area, s / area[:, None]


def test_archimedes_on_closed_surface():
    """Hydrostatic p = -rho g z on a closed cube: the translation mode e_z feels
    the buoyancy +rho g V, a uniform pressure gives nothing, and the rotation
    mode about z (phi = e_z x x) feels no moment. Linear p is integrated exactly
    by the face-centre rule on flat faces."""
    centre, area, normal = cube_triangles(side=2.0)
    rho_g = 9810.0
    nf = centre.shape[0]
    translations = np.broadcast_to(np.eye(3)[:, None, :], (3, nf, 3))
    rot_z = np.cross(np.array([0.0, 0.0, 1.0]), centre)[None]
    phi = np.concatenate([translations, rot_z])
    op = GeneralizedForceOperator(phi, area, normal)
    f = op(-rho_g * centre[:, 2])
    assert np.allclose(f, [0.0, 0.0, rho_g * 8.0, 0.0], rtol=RTOL, atol=RTOL * rho_g * 8)
    assert np.allclose(op(np.full(nf, 1e5)), 0.0, atol=RTOL * 1e5 * area.sum())


def test_baffle_pressure_difference():
    """A shell wetted on both sides: the two wall faces at one location have
    opposite normals, and F = phi . n (p_a - p_b) S."""
    n = np.array([[0.0, 1.0, 0.0]])
    normal = np.concatenate([n, -n])
    area = np.array([0.3, 0.3])
    phi = np.array([[[0.2, 0.7, -0.1]] * 2])
    p_a, p_b = 1200.0, 800.0
    f = generalized_force(phi, face_traction([p_a, p_b], normal), area)
    assert f[0] == pytest.approx(0.7 * (p_a - p_b) * 0.3, rel=RTOL)


def test_virtual_work_identity_random():
    """F . qdot equals the power of the face loads on the modal velocity field."""
    rng = np.random.default_rng(7)
    m, nf = 5, 400
    phi = rng.normal(size=(m, nf, 3))
    normal = rng.normal(size=(nf, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    area = rng.uniform(0.01, 0.1, nf)
    p = rng.normal(1e5, 2e3, nf)
    tau = rng.normal(size=(nf, 3)) * 10
    qdot = rng.normal(size=m)
    t = face_traction(p, normal, tau, p_ref=1e5)
    f = generalized_force(phi, t, area)
    power = load_power(t, area, face_velocity(phi, qdot))
    assert f @ qdot == pytest.approx(power, rel=RTOL)
    op = GeneralizedForceOperator(phi, area, normal)
    assert np.allclose(op(p, tau, p_ref=1e5), f, rtol=1e-11, atol=1e-11 * np.abs(f).max())
    # matches the explicit per-face sum of Eq. 9
    ref = np.array([sum(phi[i, k] @ t[k] * area[k] for k in range(nf)) for i in range(m)])
    assert np.allclose(f, ref, rtol=1e-11)


def test_bad_shapes_and_values():
    phi = np.zeros((2, 3, 3))
    with pytest.raises(ConfigError, match="traction"):
        generalized_force(phi, np.zeros((4, 3)), np.ones(3))
    with pytest.raises(ConfigError, match=r"area\[1\]"):
        generalized_force(phi, np.zeros((3, 3)), [1.0, -1.0, 1.0])
    with pytest.raises(ConfigError, match="phi_faces"):
        generalized_force(np.zeros((2, 3)), np.zeros((3, 3)), np.ones(3))
    with pytest.raises(ConfigError, match="normals"):
        GeneralizedForceOperator(phi, np.ones(3))(np.zeros(3))
    with pytest.raises(ConfigError, match="non-finite"):
        face_traction([1.0, np.nan, 0.0], np.zeros((3, 3)))
