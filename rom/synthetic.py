r"""A known aerodynamic system for developing and testing the ROMs without CFD.

Everything here is *dimensional* and built the way the full solver builds its
loads, so that the non-dimensional scaling of :mod:`rom.scaling` is a
prediction that the tests check, not an assumption:

* :func:`synthetic_shell` - a half-cylinder shell (axis +x, nose at x = 0,
  half-shell on y <= 0 as in the Interfaces documentation) with lumped masses and smooth,
  mass-orthonormalised vector mode shapes at the paper's frequencies
  (2.2, 5.8, 9.1, 11.5 Hz ...): a :class:`~fsi_core.structure.modal.ModalModel`
  plus the wetted panels (node areas and normals).
* :class:`SyntheticAero` - panel aerodynamics. The local normal displacement
  and velocity of panel f are :math:`w_f = n_f \cdot z_f / L` and
  :math:`w'_f = n_f \cdot \dot z_f / V` (reduced time :math:`s = tV/L`); the
  pressure coefficient is

  .. math:: c_{p,f} = c_{p0,f} + k_0 (G_s w)_f + k_1 w'_f
            + \sum_k k_{2,k} (G_l \xi_k)_f + \kappa\, w_f^2, \qquad
            \xi_k' = -b_k \xi_k + w'

  (static part, advective quasi-steady stiffness, local piston-like damping,
  Roger-type aerodynamic lags :math:`p/(p+b_k)`, a mild local quadratic term),
  with gains smooth in (Mach, alpha): a Prandtl-Glauert factor, and a loss of
  damping near Mach 0.4 at alpha <= 45 deg and near Mach 0.6-0.8 at alpha >= 45
  deg (mimicking the paper's danger zones). :math:`G_s, G_l` are Gaussian
  panel-coupling kernels skewed downstream along the flow direction, so the
  modal GAF matrices are coupled and non-symmetric. The wall pressure
  :math:`p = q_\infty c_p` is turned into GAFs by Eq. 9 with
  :class:`fsi_core.structure.loads.GeneralizedForceOperator` (normals into the
  structure).
* Its exact non-dimensional modal form (:meth:`SyntheticAero.modal_system`):
  :math:`C = C_0 + D\eta + E\eta' + \sum_k R_k \chi_k + N(\eta,\eta)`,
  :math:`\chi_k' = -b_k\chi_k + \eta'`, and the GAF matrix
  :math:`H(ik) = D + ikE + \sum_k R_k\, ik/(ik + b_k)`.
* Forced-motion signals (:func:`excitation`: the full solver's generator,
  :data:`fsi_core.coupling.signals.excitations`: band-limited random multisine,
  swept sine, smoothed 3211, harmonic, periodic multisine; all modes at once) and
  run records (:func:`forced_motion_record`, :func:`free_response_record`,
  :func:`synthetic_records`) in the full solver's RunRecord layout, marked
  ``solver.kind = "synthetic"`` so they are never mistaken for CFD.

Time stepping follows the full solver: the aerodynamic state advances once
per physical step with the surface motion linear in time over the step (the
exact first-order-hold update of the lag states), and in free response the
loads of step n use the structure at step n (weak coupling, Interfaces documentation).
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from fsi_core.cfd.gas import flow_direction
from fsi_core.config import ConfigError
from fsi_core.coupling.record import RunRecord
from fsi_core.coupling.signals import excitation as signal_excitation
from fsi_core.coupling.signals import excitations
from fsi_core.structure.loads import GeneralizedForceOperator
from fsi_core.structure.modal import ModalModel
from fsi_core.structure.thickness import scale_thickness

from .coupled import classify_histories, default_qdot0, simulate_coupled
from .scaling import flight_reference, mode_scale

__all__ = [
    "SyntheticShell",
    "SyntheticAero",
    "synthetic_shell",
    "excitation",
    "EXCITATIONS",
    "forced_motion_record",
    "free_response_record",
    "identification_record",
    "buffet_force",
    "synthetic_records",
    "default_qdot0",
]

#: Names of the forced-motion signals of :func:`excitation`: the full solver's registry.
EXCITATIONS = tuple(excitations.names())


# ---------------------------------------------------------------------------
# Structure
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SyntheticShell:
    """A synthetic half-shell: modal model plus wetted panels at its nodes.

    Attributes
    ----------
    model : ModalModel
        Reference structure (thickness factor 1), mass-normalised shapes.
    normal_out : (n, 3) ndarray
        Outward unit normals of the shell at the nodes.
    panel_area : (n, 3) ndarray
        Wetted area per node [m^2].
    length, ref_area : float
        Reference length and area of the aerodynamic coefficients.
    """

    model: ModalModel
    normal_out: np.ndarray
    panel_area: np.ndarray
    length: float
    ref_area: float

    @property
    def nodes(self) -> np.ndarray:
        return self.model.node_coords


def synthetic_shell(
    n_modes: int = 4,
    *,
    n_x: int = 9,
    n_theta: int = 8,
    radius: float = 1.5,
    length: float = 9.0,
    mass: float = 900.0,
    frequencies_hz=(2.2, 5.8, 9.1, 11.5, 14.3, 17.6),
    damping_ratio: float = 0.01,
    ref_area: float | None = None,
) -> SyntheticShell:
    """Half-cylinder shell with smooth, mass-orthonormal vector modes.

    Nodes: x in [0, length] (axis +x), angle theta in [0, pi] with
    y = -R sin(theta), z = R cos(theta) (half-shell on y <= 0). Lumped nodal
    masses ``mass / n``. Mode shapes are smooth normal/tangential patterns
    (torsion-like, breathing, bending ...) made orthonormal in the mass inner
    product by Gram-Schmidt. ``ref_area`` defaults to the projected area
    ``2 R L``.
    """
    if not (1 <= n_modes <= len(frequencies_hz)):
        raise ConfigError(f"n_modes = {n_modes!r}: must be in [1, {len(frequencies_hz)}]")
    xi = np.linspace(0.0, 1.0, n_x)
    th = np.linspace(0.0, np.pi, n_theta)
    X, T = np.meshgrid(xi, th, indexing="ij")
    X, T = X.ravel(), T.ravel()
    nodes = np.column_stack([X * length, -radius * np.sin(T), radius * np.cos(T)])
    n_out = np.column_stack([np.zeros_like(T), -np.sin(T), np.cos(T)])
    t_hat = np.column_stack([np.zeros_like(T), -np.cos(T), -np.sin(T)])
    # trapezoidal nodal areas on the (x, theta) grid
    wx = np.full(n_x, 1.0 / (n_x - 1))
    wx[[0, -1]] *= 0.5
    wt = np.full(n_theta, np.pi / (n_theta - 1))
    wt[[0, -1]] *= 0.5
    area = (np.outer(wx, wt).ravel()) * length * radius
    patterns = [
        ((X - 0.5) * np.cos(T) * 0.8, (X - 0.5)),  # torsion-like
        (np.cos(2 * T) * (1.0 - 0.3 * X), 0.2 * np.sin(2 * T)),  # breathing
        (np.sin(np.pi * X) * (1.0 + 0.5 * np.cos(T)), 0.1 * X),
        (np.cos(np.pi * X) * np.cos(2 * T), 0.15 * np.cos(T)),
        (np.sin(2 * np.pi * X) * np.cos(T), 0.1 * np.sin(T)),
        (np.cos(2 * np.pi * X) * np.cos(3 * T), 0.1 * X * np.cos(T)),
    ][:n_modes]
    m_node = mass / nodes.shape[0]
    shapes = []
    for w, u in patterns:
        v = w[:, None] * n_out + u[:, None] * t_hat
        for s in shapes:  # mass-weighted Gram-Schmidt
            v = v - m_node * np.sum(v * s) * s
        v = v / math.sqrt(m_node * np.sum(v * v))
        shapes.append(v)
    model = ModalModel(
        node_coords=nodes,
        frequencies_hz=np.asarray(frequencies_hz[:n_modes], float),
        damping_ratios=damping_ratio,
        mode_shapes=np.array(shapes),
        mode_names=tuple(
            ["torsion", "breathing", "bending-1", "mixed-1", "bending-2", "mixed-2"][:n_modes]
        ),
        metadata={"source": "rom.synthetic.synthetic_shell", "tau": 1.0},
    )
    return SyntheticShell(
        model=model,
        normal_out=n_out,
        panel_area=area,
        length=float(length),
        ref_area=float(2 * radius * length if ref_area is None else ref_area),
    )


# ---------------------------------------------------------------------------
# Aerodynamics
# ---------------------------------------------------------------------------


class SyntheticAero:
    """Panel-level synthetic aerodynamics of a :class:`SyntheticShell` (module docstring).

    Parameters
    ----------
    shell : SyntheticShell
    lag_poles : sequence of float
        Reduced-frequency poles ``b_k`` of the aerodynamic lags.
    damping_gain : float
        Positive (damping) part of the local damping gain ``k1``.
    damping_loss : float
        Depth of the loss of damping in the danger zones (``k1`` drops by this).
    stiffness_gain : float
        Quasi-steady stiffness gain ``k0``.
    lag_gains : sequence of float
        Gains ``k2`` of the lags (scaled with Mach/alpha, see :meth:`gains`).
    quadratic_gain : float
        Gain ``kappa`` of the local quadratic term (``kappa w^2`` is a few per
        cent of ``k0 w`` at ``w ~ 1e-3``).
    coupling_length, lag_coupling_length : float
        Widths [m] of the panel-coupling kernels.
    """

    def __init__(
        self,
        shell: SyntheticShell,
        *,
        lag_poles=(0.25, 1.2),
        damping_gain: float = 1.2,
        damping_loss: float = 8.0,
        stiffness_gain: float = 1.5,
        lag_gains=(-0.8, 0.5),
        quadratic_gain: float = 40.0,
        coupling_length: float = 2.0,
        lag_coupling_length: float = 1.5,
    ):
        if len(lag_poles) != len(lag_gains):
            raise ConfigError(
                f"lag_poles {lag_poles!r} and lag_gains {lag_gains!r} differ in length"
            )
        self.shell = shell
        self.lag_poles = np.asarray(lag_poles, dtype=float)
        self.damping_gain = float(damping_gain)
        self.damping_loss = float(damping_loss)
        self.stiffness_gain = float(stiffness_gain)
        self.lag_gains = np.asarray(lag_gains, dtype=float)
        self.quadratic_gain = float(quadratic_gain)
        self.coupling_length = float(coupling_length)
        self.lag_coupling_length = float(lag_coupling_length)

    # -- parameters of (Mach, alpha) --------------------------------------------
    def gains(self, mach: float, alpha_deg: float) -> dict:
        """Panel-model gains at a condition (smooth in Mach and alpha)."""
        if not (0.0 < mach < 0.95):
            raise ConfigError(
                f"mach = {mach!r}: the synthetic aerodynamics is defined for 0 < M < 0.95"
            )
        pg = 1.0 / math.sqrt(1.0 - mach**2)  # Prandtl-Glauert factor
        sa = math.sin(math.radians(alpha_deg))
        lo = math.exp(-(((mach - 0.4) / 0.15) ** 2)) / (1.0 + math.exp((alpha_deg - 50.0) / 20.0))
        hi = math.exp(-(((mach - 0.7) / 0.18) ** 2)) / (1.0 + math.exp(-(alpha_deg - 40.0) / 20.0))
        return {
            "k0": self.stiffness_gain * pg * (0.6 + 0.4 * sa),
            "k1": self.damping_gain * pg * (1.0 + 0.5 * sa) - self.damping_loss * (lo + hi),
            "k2": self.lag_gains
            * pg
            * np.array(
                [1.0 + 0.3 * mach, sa + 0.2][: self.lag_gains.size]
                + [1.0] * max(0, self.lag_gains.size - 2)
            ),
            "kappa": self.quadratic_gain * pg,
            "cp0": -0.8 * pg * (self.shell.normal_out @ flow_direction(alpha_deg)) - 0.2 * mach,
        }

    def _kernel(self, alpha_deg, width) -> np.ndarray:
        x = self.shell.nodes
        d = x[:, None, :] - x[None, :, :]
        along = d @ flow_direction(alpha_deg)
        g = np.exp(-np.sum(d * d, axis=2) / width**2) * (1.0 + 0.6 * np.tanh(along / width))
        return g / g.sum(axis=1, keepdims=True)

    def kernels(self, alpha_deg) -> tuple[np.ndarray, np.ndarray]:
        """Panel-coupling kernels (G_s, G_l) for the flow direction at ``alpha_deg``."""
        return self._kernel(alpha_deg, self.coupling_length), self._kernel(
            alpha_deg, self.lag_coupling_length
        )

    # -- dimensional evaluation ----------------------------------------------------
    def _operators(self, model: ModalModel):
        if model.n_nodes != self.shell.nodes.shape[0] or not np.allclose(
            model.node_coords, self.shell.nodes
        ):
            raise ConfigError("SyntheticAero: the modal model's nodes are not the shell's panels")
        if not model.is_mass_normalised:
            raise ConfigError("SyntheticAero: the modal model must have mass-normalised shapes")
        pn = np.einsum("mfk,fk->mf", model.mode_shapes, self.shell.normal_out)  # (m, nf)
        gfo = GeneralizedForceOperator(
            model.mode_shapes, self.shell.panel_area, normal=-self.shell.normal_out
        )
        return pn, gfo.pressure_matrix

    def gaf(self, t, q, qdot, model: ModalModel, *, mach, alpha_deg, q_dyn, velocity) -> np.ndarray:
        """GAF history (nt, m) of a prescribed motion (forced motion), Eq. 9.

        The lag states start at rest (the flow converged with the structure
        frozen at ``q[0]``) and follow the motion linearly interpolated
        between samples.
        """
        t = np.asarray(t, dtype=float)
        L = self.shell.length
        pn, gp = self._operators(model)
        w = np.asarray(q) @ pn / L  # local normal displacement / L
        wd = np.asarray(qdot) @ pn / velocity  # d w / d s
        g = self.gains(mach, alpha_deg)
        gs, gl = self.kernels(alpha_deg)
        ds = float(t[1] - t[0]) * velocity / L
        cp = g["cp0"][None, :] + g["k0"] * w @ gs.T + g["k1"] * wd + g["kappa"] * w**2
        for b, k2 in zip(self.lag_poles, g["k2"], strict=True):
            phi = math.exp(-b * ds)
            # exact FOH update of xi' = -b xi + w' over one step:
            # xi_n = phi xi_{n-1} + g0 u_{n-1} + g1 u_n
            g1 = (1.0 - (1.0 - phi) / (b * ds)) / b
            g0 = (1.0 - phi) / b - g1
            # lfilter starts from xi_{-1} = 0, u_{-1} = 0 (so xi_0 = g1 u_0); at rest xi_0 = 0
            xi = lfilter([g1, g0], [1.0, -phi], wd, axis=0) - _impulse_start(
                phi, g1, wd[0], t.shape[0]
            )
            cp = cp + k2 * xi @ gl.T
        return q_dyn * cp @ gp.T

    def stepper(self, models, *, mach, alpha_deg, q_dyn, velocity, dt) -> "_SyntheticStepper":
        """Dimensional step-by-step loads for a batch of conditions (free response)."""
        return _SyntheticStepper(self, models, mach, alpha_deg, q_dyn, velocity, dt)

    # -- exact non-dimensional modal form -------------------------------------------
    def modal_system(self, mach: float, alpha_deg: float, model: ModalModel) -> dict:
        """Non-dimensional modal system: C0, D, E, R (per lag), b, N (quadratic).

        ``C = C0 + D eta + E eta' + sum_k R_k chi_k + sum_ab N_iab eta_a eta_b``,
        ``chi_k' = -b_k chi_k + eta'``, with ``eta = s q / L`` and ``C = F/(q_dyn S s)``.
        """
        pn, _ = self._operators(model)
        s = mode_scale(model)
        P = pn / s[:, None]  # unit-shape normal components
        a = self.shell.panel_area
        S = self.shell.ref_area
        g = self.gains(mach, alpha_deg)
        gs, gl = self.kernels(alpha_deg)
        PA = P * a[None, :]
        return {
            "C0": -(PA @ g["cp0"]) / S,
            "D": -g["k0"] * (PA @ gs @ P.T) / S,
            "E": -g["k1"] * (PA @ P.T) / S,
            "R": np.array([-k2 * (PA @ gl @ P.T) / S for k2 in g["k2"]]),
            "b": self.lag_poles.copy(),
            "N": -g["kappa"] * np.einsum("if,af,bf->iab", PA, P, P) / S,
        }

    def frequency_response(self, mach, alpha_deg, model, k) -> np.ndarray:
        """Exact GAF matrix ``H(ik) = D + ik E + sum_k R_k ik/(ik + b_k)``: (nk, m, m)."""
        sysm = self.modal_system(mach, alpha_deg, model)
        k = np.atleast_1d(np.asarray(k, dtype=float))
        H = sysm["D"][None].astype(complex) + 1j * k[:, None, None] * sysm["E"][None]
        for R, b in zip(sysm["R"], sysm["b"], strict=True):
            H = H + R[None] * (1j * k / (1j * k + b))[:, None, None]
        return H

    def statespace(self, mach: float, alpha_deg: float, model: ModalModel, velocity: float):
        """The exact motion-induced GAF per unit q as an :class:`~fsi_core.analysis.statespace.AeroStateSpace`.

        Dimensional, in physical time at ``velocity`` (the linear part of
        :meth:`modal_system`; the quadratic term is not in it). With
        ``eta = s q / L``, ``p = s_lap L / V`` and the lag of ``eta'``
        written on ``eta``, ``R ik / (ik + b) = R - b R / (ik + b)``:
        ``H(s) = Sd [D + sum R_k + E p - sum_k b_k R_k (p + b_k)^-1] Lqi``
        with ``Sd = diag(S s_i)``, ``Lqi = diag(s_j / L)``; states
        ``x_kj' = (V / L)(-b_k x_kj + s_j q_j / L)``. The truth the
        identification and the ROMs are checked against.
        """
        from fsi_core.analysis.statespace import AeroStateSpace

        v = float(velocity)
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"velocity = {velocity!r}: must be > 0 [m/s]")
        sysm = self.modal_system(mach, alpha_deg, model)
        m = model.n_modes
        L, S = self.shell.length, self.shell.ref_area
        s = mode_scale(model)
        Sd = np.diag(S * s)
        Lqi = np.diag(s / L)
        r = v / L
        nl = sysm["b"].shape[0]
        A = np.zeros((nl * m, nl * m))
        B = np.zeros((nl * m, m))
        C = np.zeros((m, nl * m))
        D0 = sysm["D"] + sysm["R"].sum(axis=0) if nl else sysm["D"].copy()
        for k, (R, b) in enumerate(zip(sysm["R"], sysm["b"], strict=True)):
            sl = slice(k * m, (k + 1) * m)
            A[sl, sl] = -r * b * np.eye(m)
            B[sl] = r * Lqi
            C[:, sl] = -b * Sd @ R
        return AeroStateSpace(A=A, B=B, C=C, D0=Sd @ D0 @ Lqi, D1=Sd @ sysm["E"] @ Lqi / r,
                              D2=np.zeros((m, m)),
                              meta={"mach": float(mach), "alpha_deg": float(alpha_deg),
                                    "velocity": v, "source": "rom.synthetic.SyntheticAero (exact)"})

    def coupled_eigenvalues(
        self, model: ModalModel, *, mach, alpha_deg, q_dyn, velocity
    ) -> np.ndarray:
        """Eigenvalues [1/s] of the linearised coupled system (Eq. 8 with this aerodynamics).

        State ``(q, qdot, chi_1..chi_K)``; ``eta = s q / L``, ``eta' = s qdot / V``,
        ``d chi / dt = (V / L)(-b chi + eta')``.
        """
        sysm = self.modal_system(mach, alpha_deg, model)
        m = model.n_modes
        L, S = self.shell.length, self.shell.ref_area
        s = mode_scale(model)
        Sd = np.diag(s)
        Fq = q_dyn * S * Sd  # F = Fq C
        nl = sysm["b"].shape[0]
        n = 2 * m + nl * m
        A = np.zeros((n, n))
        A[:m, m : 2 * m] = np.eye(m)
        A[m : 2 * m, :m] = -np.diag(model.stiffness) + Fq @ sysm["D"] @ Sd / L
        A[m : 2 * m, m : 2 * m] = -np.diag(model.damping) + Fq @ sysm["E"] @ Sd / velocity
        for k, (R, b) in enumerate(zip(sysm["R"], sysm["b"], strict=True)):
            sl = slice(2 * m + k * m, 2 * m + (k + 1) * m)
            A[m : 2 * m, sl] = Fq @ R
            A[sl, sl] = -(velocity / L) * b * np.eye(m)
            A[sl, m : 2 * m] = (velocity / L) * Sd / velocity
        return np.linalg.eigvals(A)

    def exact_delta(self, model: ModalModel, *, mach, alpha_deg, q_dyn, velocity) -> np.ndarray:
        """Log decay rate per cycle of each structural mode from the coupled eigenvalues.

        For the eigenvalue ``lambda = sigma + i omega_d`` nearest to mode i's
        natural frequency, ``delta = 2 pi sigma / omega_d`` (Eq. 23 for one
        damped sinusoid).
        """
        lam = self.coupled_eigenvalues(
            model, mach=mach, alpha_deg=alpha_deg, q_dyn=q_dyn, velocity=velocity
        )
        osc = lam[lam.imag > 1e-9]
        out = np.empty(model.n_modes)
        for i, w in enumerate(model.omega):
            j = np.argmin(np.abs(osc.imag - w))
            out[i] = 2 * np.pi * osc[j].real / osc[j].imag
        return out


def _impulse_start(phi, g1, u0, nt):
    """Correction making ``lfilter`` start from rest at sample 0.

    ``lfilter`` with zero initial conditions gives ``xi_0 = g1 u_0``; the
    state at rest is ``xi_0 = 0``, so subtract the free response of that
    initial value, ``phi^n g1 u_0``.
    """
    return (phi ** np.arange(nt))[:, None] * (g1 * u0)[None, :]


class _SyntheticStepper:
    """Batched dimensional loads of :class:`SyntheticAero` for the coupling loop (K = 1)."""

    n_members = 1

    def __init__(self, aero: SyntheticAero, models, mach, alpha_deg, q_dyn, velocity, dt):
        mach, alpha_deg, q_dyn, velocity = (
            np.atleast_1d(np.asarray(v, dtype=float)) for v in (mach, alpha_deg, q_dyn, velocity)
        )
        B = mach.shape[0]
        models = list(models) if isinstance(models, (list, tuple)) else [models] * B
        if len(models) != B:
            raise ConfigError(f"{len(models)} modal models for {B} conditions")
        self.aero = aero
        L = aero.shell.length
        ops = [aero._operators(mm) for mm in models]
        self.pn = np.array([o[0] for o in ops])  # (B, m, nf)
        self.gp = np.array([o[1] for o in ops])  # (B, m, nf)
        gains = [aero.gains(float(mm), float(aa)) for mm, aa in zip(mach, alpha_deg, strict=True)]
        kern = [aero.kernels(float(aa)) for aa in alpha_deg]
        self.cp0 = np.array([g["cp0"] for g in gains])  # (B, nf)
        self.k0 = np.array([g["k0"] for g in gains])
        self.k1 = np.array([g["k1"] for g in gains])
        self.k2 = np.array([g["k2"] for g in gains])  # (B, nl)
        self.kappa = np.array([g["kappa"] for g in gains])
        self.gs = np.array([k[0] for k in kern])  # (B, nf, nf)
        self.gl = np.array([k[1] for k in kern])
        self.q_dyn = q_dyn
        self.L = L
        self.V = velocity
        ds = dt * velocity / L  # (B,)
        b = aero.lag_poles[None, :]  # (1, nl)
        self.phi = np.exp(-b * ds[:, None])
        self.g1 = (1.0 - (1.0 - self.phi) / (b * ds[:, None])) / b
        self.g0 = (1.0 - self.phi) / b - self.g1
        self.xi = None
        self.wd_prev = None

    def _loads(self, q, qdot):
        # q, qdot: (1, B, m)
        w = np.einsum("kbm,bmf->kbf", q, self.pn) / self.L
        wd = np.einsum("kbm,bmf->kbf", qdot, self.pn) / self.V[None, :, None]
        return w, wd

    def _force(self, w, wd):
        cp = (
            self.cp0[None]
            + self.k0[None, :, None] * np.einsum("bfg,kbg->kbf", self.gs, w)
            + self.k1[None, :, None] * wd
            + self.kappa[None, :, None] * w**2
        )
        lag = np.einsum("bl,kblf->kbf", self.k2, np.einsum("bfg,kblg->kblf", self.gl, self.xi))
        cp = cp + lag
        return self.q_dyn[None, :, None] * np.einsum("kbf,bmf->kbm", cp, self.gp)

    def start(self, q, qdot):
        w, wd = self._loads(q, qdot)
        self.xi = np.zeros(w.shape[:2] + (self.phi.shape[1],) + w.shape[2:])  # (1, B, nl, nf)
        self.wd_prev = wd
        return self._force(w, wd)

    def step(self, q, qdot):
        w, wd = self._loads(q, qdot)
        ph, g0, g1 = (a[None, :, :, None] for a in (self.phi, self.g0, self.g1))
        self.xi = ph * self.xi + g0 * self.wd_prev[:, :, None, :] + g1 * wd[:, :, None, :]
        self.wd_prev = wd
        return self._force(w, wd)


# ---------------------------------------------------------------------------
# Forced-motion signals
# ---------------------------------------------------------------------------


def excitation(
    kind: str, t, n_modes: int, omega_band=None, *, seed: int = 0, ramp_fraction: float = 0.1,
    **options,
):
    """Forced-motion signals for all modes at once, unit peak, with exact derivatives.

    The full solver's generator: :func:`fsi_core.coupling.signals.excitation` (every
    kind of its registry :data:`fsi_core.coupling.signals.excitations`), with the band
    given as a circular frequency band ``omega_band`` [rad/s] (``band_hz = omega / 2 pi``).

    Parameters
    ----------
    kind : str
        A name in :data:`fsi_core.coupling.signals.excitations` (e.g. ``"random"``,
        ``"chirp"``, ``"3211"``, ``"harmonic"``, ``"periodic_multisine"``).
    t : (nt,) array_like
        Times [s], starting at 0.
    omega_band : (float, float), optional
        Circular frequency band [rad/s] (the signal's ``band_hz``).
    seed, ramp_fraction
        As in :mod:`fsi_core.coupling.signals`.
    **options
        Further options of the signal (``frequency_hz``, ``period_s``, ``bands_hz`` ...).

    Returns
    -------
    x, xdot : (nt, n_modes) ndarray
    """
    if omega_band is not None:
        lo, hi = map(float, omega_band)
        if not (0 < lo < hi):
            raise ConfigError(f"omega_band = {omega_band!r}: need 0 < low < high")
        options["band_hz"] = (lo / (2.0 * np.pi), hi / (2.0 * np.pi))
    return signal_excitation(
        kind, t, n_modes, seed=seed, ramp_fraction=ramp_fraction, **options
    )


# ---------------------------------------------------------------------------
# Run records
# ---------------------------------------------------------------------------


def _run_id(config: dict) -> str:
    return (
        "syn-"
        + hashlib.sha1(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()[:16]
    )


def _config(
    kind,
    shell,
    model,
    *,
    mach,
    q_dyn,
    temperature,
    alpha_deg,
    tau,
    dt,
    n_steps,
    run_extra,
    aero: SyntheticAero,
):
    return {
        "flight": {
            "mach": float(mach),
            "q_dyn": float(q_dyn),
            "temperature": float(temperature),
            "alpha_deg": float(alpha_deg),
            "beta_deg": 0.0,
        },
        "structure": {
            "tau": float(tau),
            "n_modes": int(model.n_modes),
            "source": "synthetic",
            "damping_ratios": model.damping_ratios.tolist(),
        },
        "mesh": {"preset": "synthetic"},
        "solver": {
            "kind": "synthetic",
            "model": "rom.synthetic.SyntheticAero",
            "lag_poles": aero.lag_poles.tolist(),
            "damping_gain": aero.damping_gain,
            "damping_loss": aero.damping_loss,
            "stiffness_gain": aero.stiffness_gain,
            "lag_gains": aero.lag_gains.tolist(),
            "quadratic_gain": aero.quadratic_gain,
        },
        "run": {"kind": kind, "dt": float(dt), "n_steps": int(n_steps), **run_extra},
    }


def _summary(shell, model, ref, wall_s, extra=None):
    out = {
        "reference": ref,
        "mode_scale": mode_scale(model).tolist(),
        "mode_frequencies_hz": model.frequencies_hz.tolist(),
        "mode_names": list(model.mode_names),
        "wall_s": float(wall_s),
        "synthetic": True,
    }
    out.update(extra or {})
    return out


def forced_motion_record(
    aero: SyntheticAero,
    *,
    mach: float,
    q_dyn: float,
    alpha_deg: float,
    temperature: float = 220.0,
    tau: float = 1.0,
    duration: float = 5.0,
    dt: float = 0.005,
    signal: str = "random",
    amplitude: float = 2e-3,
    band=(0.05, 8.0),
    seed: int = 0,
    noise: float = 0.0,
    n_modes: int | None = None,
    signal_options: dict | None = None,
) -> RunRecord:
    """A forced-motion run of the synthetic system.

    ``amplitude`` is the peak of ``eta = s q / L`` per mode (so the physical
    motion is the same for every tau and dynamic pressure); ``band`` is the
    excitation band in reduced frequency ``omega L / V``. ``noise`` adds white
    noise of that fraction of each mode's GAF standard deviation (the CFD's
    own unsteadiness), seeded. ``signal`` is any kind of the full solver's
    :data:`fsi_core.coupling.signals.excitations`; ``signal_options`` its further
    options (e.g. ``frequency_hz`` of ``"harmonic"``), recorded in the config.
    """
    shell = aero.shell
    model = scale_thickness(shell.model, tau) if tau != 1.0 else shell.model
    if n_modes is not None:
        model = model.select(range(n_modes))
    t0 = time.perf_counter()
    ref = flight_reference(mach, q_dyn, temperature, length=shell.length, area=shell.ref_area)
    V, L = ref["velocity"], shell.length
    n_steps = int(round(duration / dt))
    t = np.arange(n_steps + 1) * dt
    opts = dict(signal_options or {})
    x, xd = excitation(
        signal, t, model.n_modes, (band[0] * V / L, band[1] * V / L), seed=seed, **opts
    )
    s = mode_scale(model)
    q = x * (amplitude * L / s)
    qdot = xd * (amplitude * L / s)
    gaf = aero.gaf(t, q, qdot, model, mach=mach, alpha_deg=alpha_deg, q_dyn=q_dyn, velocity=V)
    if noise > 0:
        rng = np.random.default_rng(seed + 7919)
        gaf = gaf + noise * gaf.std(axis=0) * rng.standard_normal(gaf.shape)
    extra = {
        "excitation": {
            "signal": signal,
            "amplitude_eta": amplitude,
            "band_reduced": list(band),
            "seed": seed,
            "noise": noise,
            **({"options": opts} if opts else {}),
        }
    }
    cfg = _config(
        "forced_motion",
        shell,
        model,
        mach=mach,
        q_dyn=q_dyn,
        temperature=temperature,
        alpha_deg=alpha_deg,
        tau=tau,
        dt=dt,
        n_steps=n_steps,
        run_extra=extra,
        aero=aero,
    )
    return RunRecord(
        run_id=_run_id(cfg),
        kind="forced_motion",
        config=cfg,
        mesh_hash="synthetic",
        code_version="synthetic",
        histories={"t": t, "q": q, "qdot": qdot, "gaf": gaf},
        summary=_summary(shell, model, ref, time.perf_counter() - t0),
    )


def free_response_record(
    aero: SyntheticAero,
    *,
    mach: float,
    q_dyn: float,
    alpha_deg: float,
    temperature: float = 220.0,
    tau: float = 1.0,
    duration: float = 5.0,
    dt: float = 0.005,
    qdot0=None,
    scheme: str = "rk4",
    hold: str = "zero",
    n_modes: int | None = None,
    amplitude_limit: float = 0.05,
    transient_fraction: float = 0.25,
    **decay_kw,
) -> RunRecord:
    """A free-response run of the synthetic system coupled with the modal equations.

    The coupling loop is :func:`rom.coupled.simulate_coupled` (the same weak
    scheme and integrator as the full solver and the ROM); delta and class per
    mode come from ``fsi_core.analysis.decay_rate`` (``decay_kw`` passed on),
    judged after the first ``transient_fraction`` of the record as the full
    solver's runs are (``analysis.transient_fraction``).
    """
    shell = aero.shell
    model = scale_thickness(shell.model, tau) if tau != 1.0 else shell.model
    if n_modes is not None:
        model = model.select(range(n_modes))
    t0 = time.perf_counter()
    ref = flight_reference(mach, q_dyn, temperature, length=shell.length, area=shell.ref_area)
    n_steps = int(round(duration / dt))
    t = np.arange(n_steps + 1) * dt
    qd0 = (
        default_qdot0(model, shell.length)
        if qdot0 is None
        else np.broadcast_to(np.asarray(qdot0, dtype=float), (model.n_modes,))
    )
    st = aero.stepper(
        model, mach=mach, alpha_deg=alpha_deg, q_dyn=q_dyn, velocity=ref["velocity"], dt=dt
    )
    # stop at |eta| = amplitude_limit (a physical displacement of that fraction of L): the
    # analogue of the full solver's mesh inversion, ending a divergent run as a result
    q_limit = amplitude_limit * shell.length / mode_scale(model)
    res = simulate_coupled(
        st,
        model.stiffness[None],
        model.damping[None],
        t,
        q0=np.zeros((1, model.n_modes)),
        qdot0=qd0[None],
        scheme=scheme,
        hold=hold,
        mass=model.generalized_masses[None],
        q_limit=q_limit,
    )
    wall = time.perf_counter() - t0
    n_ok = int(res.n_valid[0, 0])
    decay_kw.setdefault("t_start", transient_fraction * float(t[-1]))
    dec = classify_histories(t, res.q[:, 0, 0], n_valid=[n_ok], tripped=res.tripped[0], **decay_kw)[
        0
    ]
    status = "completed" if res.status[0, 0] == "completed" else "mesh_inverted"
    extra = {
        "delta": dec["delta"],
        "delta_stderr": dec["delta_stderr"],
        "class": dec["class"],
        "window": [float(decay_kw["t_start"]), float(t[n_ok - 1])],
        "delta_window": dec["window"],
    }
    run_extra = {"excitation": {"qdot0": qd0.tolist()}, "scheme": scheme, "hold": hold}
    cfg = _config(
        "free_response",
        shell,
        model,
        mach=mach,
        q_dyn=q_dyn,
        temperature=temperature,
        alpha_deg=alpha_deg,
        tau=tau,
        dt=dt,
        n_steps=n_steps,
        run_extra=run_extra,
        aero=aero,
    )
    hist = {
        "t": t[:n_ok],
        "q": res.q[:n_ok, 0, 0],
        "qdot": res.qdot[:n_ok, 0, 0],
        "gaf": res.force[:n_ok, 0, 0],
    }
    return RunRecord(
        run_id=_run_id(cfg),
        kind="free_response",
        config=cfg,
        mesh_hash="synthetic",
        code_version="synthetic",
        status=status,
        reason=""
        if status == "completed"
        else "synthetic: |eta| exceeded amplitude_limit (the analogue of a mesh inversion)",
        histories=hist,
        summary=_summary(shell, model, ref, wall, extra),
    )


def buffet_force(t, model: ModalModel, *, q_dyn: float, area: float, level, seed: int = 0,
                 peak_hz: float | None = None, peak_damping: float = 0.15,
                 correlation: float = 0.5) -> np.ndarray:
    """Motion-independent coloured force (buffet) on each mode [GAF], seeded.

    Per mode ``i`` the coefficient ``c_i(t)`` is white noise through a
    resonant second-order filter ``2 zeta w s / (s^2 + 2 zeta w s + w^2)``
    centred on ``peak_hz`` (default: mode 1's natural frequency, as the
    fairing's buffet, whose spectrum is red and peaks on mode 1) plus a
    first-order low-pass of the same corner (the red part), discretised by the
    bilinear transform; the white sources of different modes share a fraction
    ``correlation`` (the buffet of different modes is correlated). Each
    ``c_i`` is scaled to the RMS ``level[i]`` (coefficient units,
    ``F = q_dyn S s C``), and ``F_i = q_dyn S s_i c_i``.

    Parameters
    ----------
    t : (nt,) array_like
        Uniform times [s].
    level : float or (m,) array_like
        RMS of the buffet coefficient of each mode (0: none).
    """
    from scipy.signal import bilinear

    t = np.asarray(t, dtype=float)
    m = model.n_modes
    lev = np.broadcast_to(np.asarray(level, dtype=float), (m,))
    if np.any(~np.isfinite(lev)) or np.any(lev < 0):
        raise ConfigError(f"level = {level!r}: buffet RMS levels must be finite and >= 0")
    if not 0.0 <= correlation <= 1.0:
        raise ConfigError(f"correlation = {correlation!r}: must lie in [0, 1]")
    dt = float(t[1] - t[0])
    w = 2.0 * np.pi * (float(model.frequencies_hz[0]) if peak_hz is None else float(peak_hz))
    z = float(peak_damping)
    rng = np.random.default_rng(seed)
    common = rng.standard_normal(t.shape[0])
    own = rng.standard_normal((t.shape[0], m))
    white = math.sqrt(correlation) * common[:, None] + math.sqrt(1.0 - correlation) * own
    b2, a2 = bilinear([2.0 * z * w, 0.0], [1.0, 2.0 * z * w, w * w], fs=1.0 / dt)
    b1, a1 = bilinear([w], [1.0, w], fs=1.0 / dt)
    c = lfilter(b2, a2, white, axis=0) + 0.5 * lfilter(b1, a1, white, axis=0)
    c = c / np.maximum(c.std(axis=0), 1e-300) * lev[None, :]
    return float(q_dyn) * float(area) * mode_scale(model)[None, :] * c


def identification_record(
    aero: SyntheticAero,
    *,
    mach: float,
    q_dyn: float,
    alpha_deg: float,
    temperature: float = 220.0,
    tau: float = 1.0,
    dt: float = 0.005,
    period_s: float | None = None,
    n_periods: int = 4,
    ramp_periods: float = 1.0,
    band_fraction: float = 0.3,
    floor_level: float = 0.2,
    amplitude: float = 2e-3,
    buffet=0.0,
    seed: int = 0,
    n_modes: int | None = None,
) -> RunRecord:
    """A periodic-multisine forced-motion run of the synthetic system plus buffet (issue 11's input).

    The motion is the ``"periodic_multisine"`` excitation of
    :mod:`fsi_core.coupling.signals` (lines concentrated in a band
    ``[1 - band_fraction, 1 + band_fraction] f_i`` around every mode, a floor
    of ``floor_level`` from half the lowest to 1.5 times the highest natural
    frequency, zippered inputs), of peak ``eta = s q / L`` equal to
    ``amplitude`` per mode, over ``ramp_periods`` start-up periods plus
    ``n_periods`` periods; the GAF is the synthetic aerodynamics' response
    (:meth:`SyntheticAero.gaf`, quadratic term included) plus the buffet of
    :func:`buffet_force` (``buffet``: its RMS per mode as a fraction of that
    mode's motion-driven GAF standard deviation over the record). The
    period defaults to the shortest whole number of steps that puts 3 lines
    of every input in the narrowest band. The record's ``run.excitation``
    holds what :func:`fsi_core.analysis.frf.identify_gaf_from_record` reads.
    """
    from fsi_core.coupling.signals import excitation as signal_excitation

    shell = aero.shell
    model = scale_thickness(shell.model, tau) if tau != 1.0 else shell.model
    if n_modes is not None:
        model = model.select(range(n_modes))
    m = model.n_modes
    if not 0.0 < band_fraction < 1.0:
        raise ConfigError(f"band_fraction = {band_fraction!r}: must lie in (0, 1)")
    if int(n_periods) != n_periods or n_periods < 2:
        raise ConfigError(f"n_periods = {n_periods!r}: the noise is measured between periods, need >= 2")
    t0 = time.perf_counter()
    ref = flight_reference(mach, q_dyn, temperature, length=shell.length, area=shell.ref_area)
    V, L = ref["velocity"], shell.length
    f = model.frequencies_hz
    bands = [[float((1.0 - band_fraction) * fi), float((1.0 + band_fraction) * fi)] for fi in f]
    if period_s is None:
        width = min(b[1] - b[0] for b in bands)
        period_s = dt * math.ceil(3.0 * m / width / dt)
    n_steps = int(round((math.ceil(ramp_periods) + int(n_periods)) * period_s / dt))
    t = np.arange(n_steps + 1) * dt
    band_hz = [0.5 * float(f.min()), 1.5 * float(f.max())]
    x, xd = signal_excitation("periodic_multisine", t, m, period_s=float(period_s), bands_hz=bands,
                              band_hz=band_hz, floor_level=floor_level, ramp_periods=ramp_periods,
                              seed=seed)
    s = mode_scale(model)
    q = x * (amplitude * L / s)
    qdot = xd * (amplitude * L / s)
    gaf = aero.gaf(t, q, qdot, model, mach=mach, alpha_deg=alpha_deg, q_dyn=q_dyn, velocity=V)
    rel = np.broadcast_to(np.asarray(buffet, dtype=float), (m,))
    if np.any(rel > 0):
        # levels relative to the motion-driven GAF of each mode (its std over the record)
        level = rel * gaf.std(axis=0) / (q_dyn * shell.ref_area * s)
        gaf = gaf + buffet_force(t, model, q_dyn=q_dyn, area=shell.ref_area, level=level,
                                 seed=seed + 104729)
    extra = {
        "excitation": {
            "signal": "periodic_multisine",
            "period_s": float(period_s),
            "bands_hz": bands,
            "band_hz": band_hz,
            "floor_level": float(floor_level),
            "ramp_periods": float(ramp_periods),
            "n_periods": int(n_periods),
            "amplitude_eta": float(amplitude),
            "buffet_relative": rel.tolist(),
            "seed": int(seed),
        }
    }
    cfg = _config("forced_motion", shell, model, mach=mach, q_dyn=q_dyn, temperature=temperature,
                  alpha_deg=alpha_deg, tau=tau, dt=dt, n_steps=n_steps, run_extra=extra, aero=aero)
    return RunRecord(
        run_id=_run_id(cfg),
        kind="forced_motion",
        config=cfg,
        mesh_hash="synthetic",
        code_version="synthetic",
        histories={"t": t, "q": q, "qdot": qdot, "gaf": gaf},
        summary=_summary(shell, model, ref, time.perf_counter() - t0),
    )


def synthetic_records(
    aero: SyntheticAero,
    conditions,
    *,
    q_dyn=(800.0,),
    taus=(1.0,),
    signals=("random",),
    temperature: float = 220.0,
    duration: float = 5.0,
    dt: float = 0.005,
    free_response: bool = False,
    seed: int = 0,
    noise: float = 0.0,
    amplitude: float = 2e-3,
    band=(0.05, 8.0),
    n_modes: int | None = None,
) -> list[RunRecord]:
    """Forced-motion (and optionally free-response) records over a grid.

    One forced-motion run per (condition, q_dyn, tau, signal) with seeds that
    differ between runs; with ``free_response`` also one free response per
    (condition, q_dyn, tau).
    """
    recs = []
    k = 0
    for mach, alpha in conditions:
        for q in q_dyn:
            for tau in taus:
                for sig in signals:
                    recs.append(
                        forced_motion_record(
                            aero,
                            mach=mach,
                            q_dyn=q,
                            alpha_deg=alpha,
                            temperature=temperature,
                            tau=tau,
                            duration=duration,
                            dt=dt,
                            signal=sig,
                            seed=seed + k,
                            noise=noise,
                            amplitude=amplitude,
                            band=band,
                            n_modes=n_modes,
                        )
                    )
                    k += 1
                if free_response:
                    recs.append(
                        free_response_record(
                            aero,
                            mach=mach,
                            q_dyn=q,
                            alpha_deg=alpha,
                            temperature=temperature,
                            tau=tau,
                            duration=duration,
                            dt=dt,
                            n_modes=n_modes,
                        )
                    )
    return recs
