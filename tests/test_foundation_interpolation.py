"""TPS / RBF interpolation (Eq. 10-18) generalised to 3-D vector fields."""

import numpy as np
import pytest

from fsi_core.config import ConfigError
from fsi_core.interpolation import (
    InterpolationSettings,
    RBFInterpolator,
    make_operator,
    mean_distance,
    rbf_kernels,
)

KERNELS = rbf_kernels.names()

# The saddle systems below (p <= ~1100) have condition numbers up to ~1e7, so
# exactness checks (affine reproduction, interpolation of the nodes, identities
# between the operator forms) are held to 1e-8 relative: eps * cond with margin.
EXACT_RTOL = 1e-8


def kernel_options(name, size=1.0):
    """Support radius for compact kernels: 0.75 of the domain size (nonstationary)."""
    return {"support_radius": 0.75 * size} if rbf_kernels.get(name).needs_support else {}


def rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q


def cylinder_shell(nth, nx, radius=1.0, length=2.0, offset=False):
    """Half-cylinder surface (a 3-D, non-planar shell), optionally the cell-centre grid."""
    th, xs = np.linspace(0, np.pi, nth), np.linspace(0, length, nx)
    if offset:
        th, xs = 0.5 * (th[:-1] + th[1:]), 0.5 * (xs[:-1] + xs[1:])
    tt, xx = np.meshgrid(th, xs, indexing="ij")
    return np.stack([xx.ravel(), -radius * np.sin(tt.ravel()), radius * np.cos(tt.ravel())], axis=1)


def plate(n, offset=False):
    s = np.linspace(0.0, 1.0, n)
    if offset:
        s = 0.5 * (s[:-1] + s[1:])
    xx, yy = np.meshgrid(s, s, indexing="ij")
    return np.stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)], axis=1)


def affine_field(x):
    a0 = np.array([1.0, -2.0, 0.5])
    a = np.array([[2.0, -1.0, 0.5], [0.3, 0.0, 1.0], [-1.0, 4.0, 2.0]])
    return a0 + x @ a.T


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("lam", [0.0, 0.5])
def test_reproduces_affine_vector_field_exactly(kernel, lam):
    rng = np.random.default_rng(0)
    src = np.concatenate([cylinder_shell(12, 10), rng.uniform(-1, 1, (50, 3))])
    tgt = rng.uniform(-1.5, 2.5, (400, 3))  # including points outside the hull
    op = make_operator(src, tgt, kernel, regularization=lam, **kernel_options(kernel, 2.0))
    assert op.interp.rank == 3
    got = op.apply(affine_field(src))
    ref = affine_field(tgt)
    assert np.allclose(got, ref, rtol=EXACT_RTOL, atol=EXACT_RTOL * np.abs(ref).max())


@pytest.mark.parametrize("kernel", KERNELS)
def test_planar_set_tilted_plate(kernel):
    """A flat plate in a tilted plane: the 3-D affine block would be singular;
    the plane's own coordinates are used, affine in-plane fields are exact and
    the nodes are interpolated."""
    rot, shift = rotation(1), np.array([3.0, -1.0, 2.0])
    src = plate(12) @ rot.T + shift
    tgt = plate(12, offset=True) @ rot.T + shift
    op = make_operator(src, tgt, kernel, **kernel_options(kernel))
    assert op.interp.rank == 2
    ref = affine_field(tgt)
    assert np.allclose(op.apply(affine_field(src)), ref, rtol=EXACT_RTOL, atol=EXACT_RTOL * np.abs(ref).max())
    v = np.random.default_rng(2).normal(size=(src.shape[0], 3))
    assert np.allclose(op.interp(src, v), v, rtol=EXACT_RTOL, atol=EXACT_RTOL)


@pytest.mark.parametrize("kernel", KERNELS)
def test_interpolates_control_points_for_lambda_zero(kernel):
    rng = np.random.default_rng(3)
    src = cylinder_shell(15, 12) + rng.normal(scale=0.01, size=(180, 3))
    v = rng.normal(size=(src.shape[0], 4))
    interp = RBFInterpolator(src, kernel, **kernel_options(kernel, 2.0))
    assert np.allclose(interp(src, v), v, rtol=EXACT_RTOL, atol=EXACT_RTOL * np.abs(v).max())


@pytest.mark.parametrize("kernel", KERNELS)
def test_regularisation_smooths_and_alpha_is_eq14(kernel):
    rng = np.random.default_rng(4)
    src = rng.uniform(0, 1, (120, 3))
    v = rng.normal(size=120)
    resid = []
    for lam in (0.0, 0.01, 0.1, 1.0):
        interp = RBFInterpolator(src, kernel, regularization=lam, **kernel_options(kernel))
        resid.append(np.abs(interp(src, v) - v).max())
        if lam > 0:
            brute = np.linalg.norm(src[:, None] - src[None], axis=2).mean()  # (1/p^2) sum_ij
            assert interp.alpha == pytest.approx(brute, rel=1e-12)
            assert interp.alpha_method == "exact"
    assert resid[0] < EXACT_RTOL * np.abs(v).max()
    assert np.all(np.diff(resid) > 0), resid  # smoothing grows with lambda


def test_alpha_sampled_estimate_for_large_sets():
    rng = np.random.default_rng(5)
    x = rng.uniform(0, 1, (1200, 3))
    exact, how = mean_distance(x)
    assert how == "exact"
    est, how = mean_distance(x, exact_max=500, n_samples=200_000, seed=1)
    assert how == "sampled"
    # relative standard error of the sample mean ~ CV / sqrt(n), CV ~ 0.4 for a
    # cube: 0.4 / sqrt(2e5) ~ 1e-3; 5e-3 is five standard errors
    assert est == pytest.approx(exact, rel=5e-3)


# Observed interior convergence on uniform plate grids h = 1/8, 1/16, 1/32 for the
# field sin(2x) cos(1.5y). Known rates on grids (Buhmann, Radial Basis Functions,
# 2003, Ch. 4): thin-plate spline O(h^4), r (order-1 polyharmonic) O(h^3);
# Wendland C2 with a fixed support (nonstationary) converges faster still, until
# ill-conditioning. The assertions ask for 85 % of those rates (the finest pair is
# still pre-asymptotic at the 10 % level); over the whole plate the boundary
# limits every kernel to ~h^1..h^2, checked as plain convergence (rate > 0.9).
MIN_INTERIOR_RATE = {"tps": 3.4, "polyharmonic": 2.5, "wendland_c2": 3.4}


@pytest.mark.parametrize("kernel", KERNELS)
def test_smooth_field_converges_with_refinement(kernel):
    def field(x):
        return np.sin(2 * x[:, 0]) * np.cos(1.5 * x[:, 1])

    err_in, err_all = [], []
    for n in (9, 17, 33):
        src, tgt = plate(n), plate(n, offset=True)
        interior = np.all((tgt[:, :2] > 0.25) & (tgt[:, :2] < 0.75), axis=1)
        op = make_operator(src, tgt, kernel, **kernel_options(kernel, 2.0))
        e = np.abs(op.apply(field(src)) - field(tgt))
        err_in.append(e[interior].max())
        err_all.append(e.max())
    rate_in = np.log2(err_in[-2] / err_in[-1])
    rates_all = np.log2(np.array(err_all[:-1]) / np.array(err_all[1:]))
    assert rate_in >= MIN_INTERIOR_RATE.get(kernel, 1.0), (kernel, err_in, rate_in)
    assert np.all(rates_all > 0.9), (kernel, err_all, rates_all)


def test_planar_tps_equals_paper_formulation():
    """For points in the plane z = 0 the operator is the paper's TPS (Eq. 11-18
    with P = [1, x, y], W_ii = alpha^2 lambda, alpha of Eq. 14), solved directly."""
    rng = np.random.default_rng(6)
    src = np.concatenate([rng.uniform(0, 2, (80, 2)), np.zeros((80, 1))], axis=1)
    tgt = np.concatenate([rng.uniform(-0.5, 2.5, (50, 2)), np.zeros((50, 1))], axis=1)
    v = rng.normal(size=80)
    lam = 0.05

    def u(r):
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(r > 0, r**2 * np.log(r), 0.0)  # Eq. 13

    d = np.linalg.norm(src[:, None, :2] - src[None, :, :2], axis=2)
    alpha = d.sum() / 80**2  # Eq. 14
    p = np.concatenate([np.ones((80, 1)), src[:, :2]], axis=1)  # Eq. 15
    lmat = np.block([[u(d) + np.eye(80) * alpha**2 * lam, p], [p.T, np.zeros((3, 3))]])  # Eq. 11-12
    sol = np.linalg.solve(lmat, np.concatenate([v, np.zeros(3)]))
    w, a = sol[:80], sol[80:]
    dt = np.linalg.norm(tgt[:, None, :2] - src[None, :, :2], axis=2)
    ref = a[0] + a[1] * tgt[:, 0] + a[2] * tgt[:, 1] + u(dt) @ w  # Eq. 18
    got = make_operator(src, tgt, "tps", regularization=lam).apply(v)
    assert np.allclose(got, ref, rtol=EXACT_RTOL, atol=EXACT_RTOL * np.abs(ref).max())


def test_sparse_wendland_matches_dense_solution():
    """The sparse KD-tree / Schur-complement path equals a dense solve of the same system."""
    rng = np.random.default_rng(7)
    src = cylinder_shell(20, 15)
    tgt = rng.uniform(-1, 2, (60, 3))
    radius = 0.8
    op = make_operator(src, tgt, "wendland_c2", support_radius=radius, regularization=0.01)
    assert op.storage == "sparse" and op.interp.nnz_per_row < 0.5 * src.shape[0]
    kern = op.interp.kernel
    pb = op.interp.poly_basis
    n, k = src.shape[0], op.interp.n_poly
    w = kern(np.linalg.norm(src[:, None] - src[None], axis=2)) + np.eye(n) * op.interp.alpha**2 * 0.01
    lmat = np.block([[w, pb(src)], [pb(src).T, np.zeros((k, k))]])
    v = np.sin(src[:, 0]) + src[:, 1] * src[:, 2]
    sol = np.linalg.solve(lmat, np.concatenate([v, np.zeros(k)]))
    ref = kern(np.linalg.norm(tgt[:, None] - src[None], axis=2)) @ sol[:n] + pb(tgt) @ sol[n:]
    assert np.allclose(op.apply(v), ref, rtol=EXACT_RTOL, atol=EXACT_RTOL * np.abs(ref).max())


@pytest.mark.parametrize("kernel", KERNELS)
def test_operator_forms_modes_and_virtual_work(kernel):
    """apply_modes == component-wise apply == explicit H; H^T conserves virtual
    work; stored and on-the-fly evaluation agree."""
    rng = np.random.default_rng(8)
    src = cylinder_shell(10, 9)
    tgt = cylinder_shell(14, 12, offset=True) * 1.01
    opts = kernel_options(kernel, 2.0)
    op = make_operator(src, tgt, kernel, **opts)
    shapes = rng.normal(size=(3, src.shape[0], 3))
    phi_t = op.apply_modes(shapes)
    assert phi_t.shape == (3, tgt.shape[0], 3)
    h = op.matrix()
    for i in range(3):
        for c in range(3):
            col = op.apply(shapes[i, :, c])
            assert np.allclose(phi_t[i, :, c], col, rtol=EXACT_RTOL, atol=EXACT_RTOL)
            assert np.allclose(h @ shapes[i, :, c], col, rtol=EXACT_RTOL, atol=EXACT_RTOL)
    face_forces = rng.normal(size=(tgt.shape[0], 3))
    nodal = op.transfer_forces(face_forces)
    for i in range(3):
        work_fluid = np.sum(phi_t[i] * face_forces)
        work_struct = np.sum(shapes[i] * nodal)
        assert work_fluid == pytest.approx(work_struct, rel=EXACT_RTOL)
    assert np.allclose(nodal, h.T @ face_forces, rtol=EXACT_RTOL, atol=EXACT_RTOL * np.abs(nodal).max())
    if not rbf_kernels.get(kernel).compact:
        fly = make_operator(src, tgt, kernel, dense_limit=1, **opts)
        assert fly.storage == "on-the-fly"
        assert np.allclose(fly.apply_modes(shapes), phi_t, rtol=EXACT_RTOL, atol=EXACT_RTOL)
        assert np.allclose(fly.transfer_forces(face_forces), nodal, rtol=EXACT_RTOL,
                           atol=EXACT_RTOL * np.abs(nodal).max())


def test_degenerate_inputs_give_clear_errors():
    rng = np.random.default_rng(9)
    x = rng.uniform(0, 1, (20, 3))
    dup = np.concatenate([x, x[[3, 7]]])
    with pytest.raises(ConfigError, match=r"duplicate control points.*\(3, 20\), \(7, 21\)"):
        RBFInterpolator(dup)
    line = np.outer(np.linspace(0, 1, 10), [1.0, 2.0, 3.0])
    with pytest.raises(ConfigError, match="collinear"):
        RBFInterpolator(line)
    with pytest.raises(ConfigError, match="at least 3"):
        RBFInterpolator(x[:2])
    bad = x.copy()
    bad[5, 1] = np.nan
    with pytest.raises(ConfigError, match=r"centres: non-finite value nan at index \(5, 1\)"):
        RBFInterpolator(bad)
    with pytest.raises(ConfigError, match="support_radius"):
        RBFInterpolator(x, "wendland_c2")
    with pytest.raises(ConfigError, match="unknown"):
        RBFInterpolator(x, "gaussian")
    with pytest.raises(ConfigError, match="regularization"):
        RBFInterpolator(x, regularization=-1.0)
    with pytest.raises(ConfigError, match="values"):
        make_operator(x, x).apply(np.zeros(19))


def test_settings_from_toml(tmp_path):
    case = tmp_path / "case.toml"
    case.write_text('[interpolation]\nkernel = "wendland_c2"\nsupport_radius = 0.5\nregularization = 1e-3\n')
    s = InterpolationSettings.from_toml(case, section="interpolation")
    interp = RBFInterpolator(np.random.default_rng(0).uniform(0, 1, (30, 3)), settings=s)
    assert interp.kernel.support_radius == 0.5 and interp.alpha > 0
    case.write_text('[interpolation]\nkernel = "tps"\nradius = 0.5\n')
    with pytest.raises(ConfigError, match="unknown key 'radius'"):
        InterpolationSettings.from_toml(case, section="interpolation")


@pytest.mark.parametrize("kernel", [k for k in KERNELS if not rbf_kernels.get(k).compact])
def test_projected_cholesky_equals_full_lu(kernel):
    """The null-space/Cholesky factorisation solves the same saddle system as
    an LU of the full (p + r + 1) matrix (the fallback), incl. r2 != 0 (H^T)."""
    rng = np.random.default_rng(10)
    src = rng.uniform(-1, 1, (300, 3))
    interp = RBFInterpolator(src, kernel, regularization=0.05)
    assert interp._dense_mode == "cholesky"
    r1, r2 = rng.normal(size=(300, 2)), rng.normal(size=(interp.n_poly, 2))
    x1, x2 = interp.solve_saddle(r1, r2)
    interp._factorise_dense_lu()
    y1, y2 = interp.solve_saddle(r1, r2)
    assert interp._dense_mode == "lu"
    assert np.allclose(x1, y1, rtol=EXACT_RTOL, atol=EXACT_RTOL * np.abs(y1).max())
    assert np.allclose(x2, y2, rtol=EXACT_RTOL, atol=EXACT_RTOL * np.abs(y2).max())
