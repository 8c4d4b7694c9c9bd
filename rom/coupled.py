r"""ROM-coupled aeroelastic response: the modal equations (Eq. 8) with a ROM in place of CFD.

The loop is the full solver's weak (staggered) scheme (Interfaces documentation): at step
n the aerodynamic force :math:`F_n` is computed with the structure at
:math:`(q_n, \dot q_n)`, then the structure is advanced from :math:`t_n` to
:math:`t_{n+1}` by the same integrator as the full solver
(:func:`fsi_core.structure.integrators.make_integrator`, ``step(q, qdot, dt,
f0, f1)``) with ``f0 = F_n`` and ``f1 = F_n`` (``hold="zero"``) or the
predictor ``f1 = 2 F_n - F_{n-1}`` (``hold="linear"``).

With a ROM the force is :math:`F_i = q_\infty S_\mathrm{ref}\, s_i\, C_i[\eta]`,
:math:`\eta_i = s_i q_i / L`, :math:`\eta'_i = s_i \dot q_i / V`
(:mod:`rom.scaling`); the structure may be any thickness factor (the modal
model scaled by :func:`fsi_core.structure.thickness.scale_thickness`) and any
dynamic pressure. Everything is batched: rows are (ensemble member,
condition) pairs marched together, so a dense stability map is a few hundred
vectorised steps.

Fast path: a ROM stepper with a ``march(plan)`` method (both families have
one) runs the whole loop in one compiled kernel (:mod:`rom.kernels`) over all
rows, using the integrator's one-step map (``coefficients(dt)``: every
registered scheme is a linear one-step map, so this is the same step as
``integ.step`` up to round-off); ``fused=False`` forces the step-by-step
loop, which works with any force stepper.

A response that leaves the ROM's amplitude range (``|eta|`` beyond
``amplitude_guard`` times the training envelope: the ROM would extrapolate in
amplitude, as the full solver's mesh would eventually invert) or becomes
non-finite is stopped and reported (``status``), never raised; the decay
analysis then classifies what was recorded, and a stopped row is divergent.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from fsi_core.cfd.gas import AIR, GasModel
from fsi_core.config import ConfigError
from fsi_core.structure.integrators import make_integrator
from fsi_core.structure.modal import ModalModel
from fsi_core.structure.thickness import scale_thickness

from .scaling import mode_scale

__all__ = [
    "CoupledResult",
    "ROMForces",
    "simulate_coupled",
    "simulate_rom",
    "classify_histories",
    "judge_histories",
    "ensemble_verdict",
    "nan_spread",
    "MarchPlan",
    "default_qdot0",
    "DEFAULT_AMPLITUDE_GUARD",
    "modal_model_from_record",
    "simulate_like",
]

log = logging.getLogger(__name__)

#: A ROM-coupled response is stopped when |eta| exceeds this multiple of the
#: largest |eta| seen in training (amplitude extrapolation).
DEFAULT_AMPLITUDE_GUARD = 20.0


@dataclass
class CoupledResult:
    """Histories of a batched coupled simulation.

    Attributes
    ----------
    t : (nt,) ndarray
    q, qdot, force : (nt, K, B, m) ndarray or None
        Generalized displacement, velocity and the aerodynamic force used at
        each step (NaN after a row was stopped); None when not recorded.
    n_valid : (K, B) ndarray of int
        Number of valid samples per row.
    status : (K, B) ndarray of str
        ``"completed"``, ``"amplitude_limit"`` or ``"non_finite"``.
    tripped : (K, B, m) ndarray of bool
        The modes whose amplitude (or non-finite value) stopped the row.
    """

    t: np.ndarray
    q: np.ndarray | None
    qdot: np.ndarray | None
    force: np.ndarray | None
    n_valid: np.ndarray
    status: np.ndarray
    tripped: np.ndarray


_STATUS_NAMES = np.array(["completed", "amplitude_limit", "non_finite"], dtype=object)


@dataclass
class MarchPlan:
    """Everything a fused ROM march (``stepper.march(plan)``) needs, and its outputs.

    Rows ``r = k B + b`` (member k, condition b). Structure: the integrator's
    one-step map ``phi`` (B, m, 2, 2), ``g0``, ``g1`` (B, m, 2); initial state
    ``q0``, ``v0`` (R, m); guard ``lim`` (R, m) when ``has_lim``; the
    dimensional wrapper (:class:`ROMForces`): shape scales ``s`` (B, m),
    ``length``, ``inv_v`` (B,), ``scale_f = q_dyn S s`` (B, m). Outputs (filled
    by the kernel): ``out_q``, ``out_v``, ``out_f`` (nt, R, m; NaN-filled, or
    (1, 1, 1) dummies when not recorded), ``n_valid``, ``status`` (R,),
    ``tripped`` (R, m).
    """

    phi: np.ndarray
    g0: np.ndarray
    g1: np.ndarray
    q0: np.ndarray
    v0: np.ndarray
    lim: np.ndarray
    has_lim: bool
    s: np.ndarray
    length: float
    inv_v: np.ndarray
    scale_f: np.ndarray
    hold_linear: bool
    nt: int
    record: tuple
    out_q: np.ndarray
    out_v: np.ndarray
    out_f: np.ndarray
    n_valid: np.ndarray
    status: np.ndarray
    tripped: np.ndarray

    def structure_args(self) -> tuple:
        return (self.phi, self.g0, self.g1, self.q0, self.v0, self.lim, self.has_lim, self.s,
                self.length, self.inv_v, self.scale_f)

    def output_args(self) -> tuple:
        return ("q" in self.record, "qdot" in self.record, "force" in self.record, self.out_q,
                self.out_v, self.out_f, self.n_valid, self.status, self.tripped)


def _fused_march(forces, integ, t, dt, q, v, lim, hold, record) -> CoupledResult:
    """The whole coupling loop in one compiled kernel (see the module docstring)."""
    K, B, m = q.shape
    R, nt = K * B, t.shape[0]
    integ.check_step(dt)  # the scheme's stability warning, as integ.step would give it
    phi, g0, g1 = (np.ascontiguousarray(np.broadcast_to(a, (1, B, m) + a.shape[3:])[0])
                   for a in integ.coefficients(dt))

    def hist(name):
        return np.full((nt, R, m), np.nan) if name in record else np.zeros((1, 1, 1))

    plan = MarchPlan(
        phi=phi, g0=g0, g1=g1, q0=np.ascontiguousarray(q.reshape(R, m)),
        v0=np.ascontiguousarray(v.reshape(R, m)),
        lim=np.zeros((R, m)) if lim is None else np.ascontiguousarray(lim.reshape(R, m)),
        has_lim=lim is not None, s=forces.s_rows, length=forces.length, inv_v=forces.inv_v_rows,
        scale_f=forces.scale_f_rows, hold_linear=hold == "linear", nt=nt, record=tuple(record),
        out_q=hist("q"), out_v=hist("qdot"), out_f=hist("force"),
        n_valid=np.empty(R, dtype=np.int64), status=np.empty(R, dtype=np.int64),
        tripped=np.zeros((R, m), dtype=bool),
    )
    forces.march(plan)
    out = {"q": plan.out_q, "qdot": plan.out_v, "force": plan.out_f}
    return CoupledResult(
        t=t,
        q=out["q"].reshape(nt, K, B, m) if "q" in record else None,
        qdot=out["qdot"].reshape(nt, K, B, m) if "qdot" in record else None,
        force=out["force"].reshape(nt, K, B, m) if "force" in record else None,
        n_valid=plan.n_valid.reshape(K, B),
        status=_STATUS_NAMES[plan.status].reshape(K, B),
        tripped=plan.tripped.reshape(K, B, m),
    )


def default_qdot0(model: ModalModel, length: float, eta_amplitude: float = 1e-3) -> np.ndarray:
    """Initial generalized velocity giving each mode a free amplitude ``eta ~ eta_amplitude``.

    ``qdot0_i = eta_amplitude omega_i L / s_i``: the same physical motion
    (about ``eta_amplitude L``) whatever the thickness factor.
    """
    return eta_amplitude * model.omega * length / mode_scale(model)


def simulate_coupled(
    forces,
    stiffness,
    damping,
    t,
    *,
    q0,
    qdot0,
    scheme: str = "rk4",
    hold: str = "zero",
    mass=None,
    q_limit=None,
    record=("q", "qdot", "force"),
    fused: bool = True,
) -> CoupledResult:
    """March Eq. 8 with a force stepper in the weak coupling order.

    Parameters
    ----------
    forces
        Object with ``n_members`` (K), ``start(q, qdot) -> F`` and
        ``step(q, qdot) -> F`` on arrays (K, B, m) (a :class:`ROMForces`, or the
        synthetic truth's stepper).
    stiffness, damping : (B, m) array_like
        ``omega^2`` and ``2 zeta omega`` per condition.
    t : (nt,) array_like
        Uniform time grid [s].
    q0, qdot0 : array_like broadcastable to (K, B, m)
        Initial state (the flow is at rest at ``q0``).
    scheme : str
        Integrator name (:data:`fsi_core.structure.integrators.integrators`).
    hold : {"zero", "linear"}
        Force over a step: held (paper) or linearly extrapolated predictor.
    mass : (B, m) array_like, optional
        Generalized masses (default 1).
    q_limit : array_like broadcastable to (K, B, m), optional
        Stop a row when any ``|q_i| > q_limit_i``.
    record : tuple of str
        Histories to keep (``"q"``, ``"qdot"``, ``"force"``).
    fused : bool
        Use the stepper's compiled ``march`` when it has one (default); False
        runs the step-by-step loop (the reference the fused kernels are tested
        against).
    """
    if hold not in ("zero", "linear"):
        raise ConfigError(f"hold = {hold!r}: must be one of ['zero', 'linear']")
    t = np.asarray(t, dtype=float)
    nt = t.shape[0]
    if nt < 2:
        raise ConfigError("t: need at least two times")
    dts = np.diff(t)
    dt = float(dts[0])
    if not (dt > 0 and np.allclose(dts, dt, rtol=1e-9, atol=0.0)):
        raise ConfigError("t: the coupled simulation needs a uniform, increasing time grid")
    k_ = np.asarray(stiffness, dtype=float)
    B, m = k_.shape
    K = int(forces.n_members)
    shape = (K, B, m)
    mu = np.ones((B, m)) if mass is None else np.asarray(mass, dtype=float)
    integ = make_integrator(scheme, (k_[None], np.asarray(damping, dtype=float)[None], mu[None]))
    q = np.broadcast_to(np.asarray(q0, dtype=float), shape).copy()
    v = np.broadcast_to(np.asarray(qdot0, dtype=float), shape).copy()
    lim = None if q_limit is None else np.broadcast_to(np.asarray(q_limit, dtype=float), shape)
    if set(record) - {"q", "qdot", "force"}:
        raise ConfigError(f"record = {record!r}: names must be among 'q', 'qdot', 'force'")
    if fused and getattr(forces, "march", None) is not None:
        return _fused_march(forces, integ, t, dt, q, v, lim, hold, record)
    hist = {name: np.full((nt,) + shape, np.nan) for name in record}
    n_valid = np.full((K, B), nt, dtype=np.int64)
    status = np.full((K, B), "completed", dtype=object)
    active = np.ones((K, B), dtype=bool)
    tripped = np.zeros(shape, dtype=bool)
    f_prev = None
    for n in range(nt):
        with np.errstate(over="ignore", invalid="ignore"):
            f = forces.start(q, v) if n == 0 else forces.step(q, v)
        bad_mode = ~np.isfinite(f) | ~np.isfinite(q)
        if lim is not None:
            with np.errstate(invalid="ignore"):
                bad_mode |= np.abs(q) > lim
        stop = np.any(bad_mode, axis=-1) & active
        if np.any(stop):
            tripped[stop] = bad_mode[stop]
            over = stop & np.all(np.isfinite(q), axis=-1) & np.all(np.isfinite(f), axis=-1)
            status[stop & over] = "amplitude_limit"
            status[stop & ~over] = "non_finite"
            n_valid[stop] = n
            active &= ~stop
        if "q" in hist:
            hist["q"][n][active] = q[active]
        if "qdot" in hist:
            hist["qdot"][n][active] = v[active]
        if "force" in hist:
            hist["force"][n][active] = f[active]
        if n == nt - 1 or not active.any():
            break
        # stopped rows: freeze them at rest so they cannot overflow the batch
        f = np.where(active[..., None], f, 0.0)
        f1 = f if (hold == "zero" or f_prev is None) else 2.0 * f - f_prev
        f_prev = f
        with np.errstate(over="ignore", invalid="ignore"):
            q, v = integ.step(q, v, dt, f, f1)
        q = np.where(active[..., None], q, 0.0)
        v = np.where(active[..., None], v, 0.0)
    return CoupledResult(
        t=t,
        q=hist.get("q"),
        qdot=hist.get("qdot"),
        force=hist.get("force"),
        n_valid=n_valid,
        status=status,
        tripped=tripped,
    )


class ROMForces:
    """Dimensional force stepper around a ROM's non-dimensional stepper.

    ``eta = s q / L``, ``eta' = s qdot / V``; ``F = q_dyn S s C`` per row.
    """

    def __init__(self, rom_stepper, mode_scale, q_dyn, velocity, length, area):
        self.rom = rom_stepper
        self.n_members = rom_stepper.n_members
        self.s = np.asarray(mode_scale, dtype=float)[None]  # (1, B, m)
        self.scale_f = (np.asarray(q_dyn, dtype=float)[:, None] * area * self.s[0])[None]
        self.inv_v = 1.0 / np.asarray(velocity, dtype=float)[None, :, None]
        self.length = float(length)
        # the fused march (MarchPlan) takes the per-condition arrays
        self.s_rows = np.ascontiguousarray(self.s[0])
        self.inv_v_rows = np.ascontiguousarray(self.inv_v[0, :, 0])
        self.scale_f_rows = np.ascontiguousarray(self.scale_f[0])
        self.march = getattr(rom_stepper, "march", None)

    def _nd(self, q, qdot):
        return q * self.s / self.length, qdot * self.s * self.inv_v

    def start(self, q, qdot):
        return self.scale_f * self.rom.start(*self._nd(q, qdot))

    def step(self, q, qdot):
        return self.scale_f * self.rom.step(*self._nd(q, qdot))


def _broadcast_conditions(mach, alpha_deg, q_dyn, temperature, tau):
    arrs = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (mach, alpha_deg, q_dyn, temperature, tau))
    )
    shape = arrs[0].shape
    for name, a in zip(("mach", "alpha_deg", "q_dyn", "temperature", "tau"), arrs, strict=True):
        if not np.all(np.isfinite(a)):
            raise ConfigError(f"{name}: non-finite value")
        if name != "alpha_deg" and np.any(a <= 0):
            raise ConfigError(f"{name} = {a[a <= 0].ravel()[0]!r}: must be > 0")
    return shape, [a.ravel() for a in arrs]


def structures_for(model: ModalModel, tau: np.ndarray):
    """Per-row stiffness, damping, mass and shape scale for thickness factors ``tau`` (B,)."""
    if not isinstance(model, ModalModel):
        raise ConfigError(f"model: expected a ModalModel, got {type(model).__name__}")
    base = model if model.is_mass_normalised else model.mass_normalised()
    uniq, inv = np.unique(tau, return_inverse=True)
    per = [base if u == 1.0 else scale_thickness(base, float(u)) for u in uniq]
    k = np.array([p.stiffness for p in per])[inv]
    c = np.array([p.damping for p in per])[inv]
    mu = np.array([p.generalized_masses for p in per])[inv]
    s = np.array([mode_scale(p) for p in per])[inv]
    om = np.array([p.omega for p in per])[inv]
    return k, c, mu, s, om


def simulate_rom(
    rom,
    model: ModalModel,
    *,
    mach,
    alpha_deg,
    q_dyn,
    temperature=None,
    velocity=None,
    t,
    q0=None,
    qdot0=None,
    tau=1.0,
    scheme: str = "rk4",
    hold: str = "zero",
    amplitude_guard: float = DEFAULT_AMPLITUDE_GUARD,
    record=("q", "qdot", "force"),
    gas: GasModel = AIR,
    fused: bool = True,
) -> CoupledResult:
    """ROM-coupled response at a batch of flight conditions.

    Parameters
    ----------
    rom : GAFModel
        A fitted ROM (any family).
    model : ModalModel
        Structure at thickness factor 1 (mass-normalised internally: ``q`` are
        the mass-normalised generalized coordinates).
    mach, alpha_deg, q_dyn, temperature, tau : array_like
        Flight conditions and thickness factors; they broadcast to a batch
        shape S (rows are flattened in C order). ``velocity`` may be given
        instead of ``temperature`` (then it must broadcast too).
    t : (nt,) array_like
        Uniform time grid [s] (the full solver's: e.g. ``0.005 s`` steps).
    q0, qdot0 : array_like, optional
        Initial state, broadcast to (B, m); default ``q0 = 0`` and
        ``qdot0 = default_qdot0`` (each mode released with a velocity giving
        ``eta ~ 1e-3``; pass the full solver's perturbation to compare runs).
    scheme, hold : str
        Integrator and force hold, as the full solver.
    amplitude_guard : float
        Stop a row when ``|eta_i| > amplitude_guard * eta_max_i`` (training envelope).
    fused : bool
        March in the ROM's compiled kernel (default); False: the step-by-step
        loop of :func:`simulate_coupled` (the reference of the kernels' tests).
    gas : GasModel
        Gas of the velocity ``V = M sqrt(gamma R T)`` from ``temperature`` (default
        :data:`fsi_core.cfd.gas.AIR`, the CFD's).

    Returns
    -------
    CoupledResult
        Arrays with K = ``rom.n_members_`` members and B = prod(S) rows.
    """
    if temperature is None and velocity is None:
        raise ConfigError("simulate_rom: give temperature (or velocity)")
    tt = 1.0 if temperature is None else temperature
    shape, (mach, alpha, q, temp, tau) = _broadcast_conditions(mach, alpha_deg, q_dyn, tt, tau)
    B = mach.shape[0]
    if velocity is None:
        vel = mach * gas.sound_speed(temp)  # V = M sqrt(gamma R T)
    else:
        vel = np.broadcast_to(np.asarray(velocity, dtype=float), shape).ravel()
        if np.any(~(vel > 0)):
            raise ConfigError("velocity: must be > 0")
    if model.n_modes != rom.n_modes_:
        raise ConfigError(f"model has {model.n_modes} modes; the ROM has {rom.n_modes_}")
    k, c, mu, s, om = structures_for(model, tau)
    t = np.asarray(t, dtype=float)
    dt = float(t[1] - t[0])
    L, S = rom.ref_length_, rom.ref_area_
    st = rom.stepper(mach, alpha, dt * vel / L)
    forces = ROMForces(st, s, q, vel, L, S)
    q0 = (
        np.zeros((B, model.n_modes))
        if q0 is None
        else np.broadcast_to(np.asarray(q0, float), (B, model.n_modes))
    )
    if qdot0 is None:
        qdot0 = 1e-3 * om * L / s
    qdot0 = np.broadcast_to(np.asarray(qdot0, dtype=float), (B, model.n_modes))
    qlim = None
    if amplitude_guard is not None and math.isfinite(amplitude_guard):
        qlim = (amplitude_guard * np.maximum(rom.eta_max_, 1e-12))[None, :] * L / s  # (B, m)
    return simulate_coupled(
        forces,
        k,
        c,
        t,
        q0=q0[None],
        qdot0=qdot0[None],
        scheme=scheme,
        hold=hold,
        mass=mu,
        q_limit=None if qlim is None else qlim[None],
        record=record,
        fused=fused,
    )


def judge_histories(t, q, *, n_valid=None, tripped=None, **decay_kw) -> dict:
    """Delta, standard error, class and fit window per row and mode, as arrays.

    All ``N m`` signals are judged in one :func:`fsi_core.analysis.decay_rates_batch`
    call (the same analysis as ``decay_rate(t[:n], q[:n, r, i])`` for each). A
    mode that cannot be analysed is NaN / ``"undetermined"``; a mode that
    stopped its row (``tripped``: amplitude guard or non-finite state) blew up,
    so it is ``"divergent"``, with delta ``+inf`` where the fit on the
    recorded part cannot give a positive rate.

    Parameters
    ----------
    t : (nt,) array_like
    q : (nt, m) or (nt, N, m) array_like
        Histories (NaN after a stopped row's last valid sample).
    n_valid : (N,) array_like, optional
        Valid samples per row (from :class:`CoupledResult`).
    tripped : (N, m) array_like of bool, optional
    **decay_kw
        ``options=`` and/or :class:`fsi_core.analysis.DecayOptions` fields.

    Returns
    -------
    dict
        ``delta``, ``stderr`` (N, m) float, ``class`` (N, m) object (the verdicts of
        :mod:`fsi_core.analysis.verdict`; ``"divergent"`` where tripped), ``tripped``
        (N, m) bool, ``window`` (N, m, 2) float (NaN where not analysed), ``error``
        (N, m) object.
    """
    from fsi_core.analysis import decay_rates_batch

    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    if q.ndim == 2:
        q = q[:, None, :]
    nt, N, m = q.shape
    nv = np.full(N, nt) if n_valid is None else np.asarray(n_valid).ravel()
    if nv.shape != (N,):
        raise ConfigError(f"n_valid: expected {N} values, got shape {np.shape(n_valid)}")
    trip = (
        np.zeros((N, m), dtype=bool)
        if tripped is None
        else np.asarray(tripped, dtype=bool).reshape(N, m)
    )
    X = np.ascontiguousarray(q.transpose(1, 2, 0).reshape(N * m, nt))  # signal r m + i
    res = decay_rates_batch(t, X, n_valid=np.repeat(nv.astype(np.int64), m), on_error="record",
                            **decay_kw)
    delta = res.delta.reshape(N, m).copy()
    cls = res.cls.reshape(N, m).copy()
    for r, i in zip(*np.nonzero(trip), strict=True):
        cls[r, i] = "divergent"
        if not (math.isfinite(delta[r, i]) and delta[r, i] > 0):
            delta[r, i] = math.inf
    if log.isEnabledFor(logging.DEBUG):
        for j, why in enumerate(res.error):
            if why is not None:
                log.debug("decay_rate failed on row %d mode %d: %s", j // m, j % m, why)
    return {
        "delta": delta,
        "stderr": res.stderr.reshape(N, m),
        "class": cls,
        "tripped": trip,
        "window": res.window.reshape(N, m, 2),
        "error": np.array(res.error, dtype=object).reshape(N, m),
    }


def nan_spread(x):
    """Standard deviation (ddof 1) over axis 0 ignoring NaN members; NaN where fewer than two
    are left (``np.nanstd`` without its degrees-of-freedom warning)."""
    ok = ~np.isnan(x)
    n = ok.sum(axis=0)
    with np.errstate(invalid="ignore"):
        mean = np.where(ok, x, 0.0).sum(axis=0) / np.maximum(n, 1)
        var = (np.where(ok, x - mean, 0.0) ** 2).sum(axis=0) / np.maximum(n - 1, 1)
    return np.where(n >= 2, np.sqrt(var), np.nan)


def ensemble_verdict(delta, stderr, tripped, central: str, k: float | None = None) -> dict:
    """Point delta, ensemble spread and verdict of a ROM ensemble's judged responses.

    Parameters
    ----------
    delta, stderr : (K, ..., m) array_like
        Delta and its decay-fit standard error per member (:func:`judge_histories`).
    tripped : (K, ..., m) array_like of bool
        Members whose response stopped on that mode (amplitude guard, non-finite state).
    central : {"first", "mean"}
        The ROM's point prediction (:mod:`rom.base`): member 0, or the members' mean.
    k : float, optional
        Interval half-width in standard errors (default
        :data:`fsi_core.analysis.verdict.DEFAULT_K_SIGMA`).

    Returns
    -------
    dict
        ``delta`` (...,m): the point delta; ``sigma``: the spread (ddof 1) over the
        members (members 1.. for "first"; 0 for a single member); ``stderr``: the decay
        fit's standard error of the point delta (member 0's; for "mean" the RMS over the
        members); ``class``: the verdict (:func:`fsi_core.analysis.verdict.classify_estimate`)
        of ``delta ± k sqrt(sigma^2 + stderr^2)``, and ``"divergent"`` where the point
        prediction blew up (member 0 tripped for "first", any member for "mean", or
        ``delta = +inf``).
    """
    from fsi_core.analysis.verdict import DEFAULT_K_SIGMA, classify_estimate

    d = np.asarray(delta, dtype=float)
    se = np.asarray(stderr, dtype=float)
    trip = np.asarray(tripped, dtype=bool)
    if central == "mean":
        centre, boot = d.mean(axis=0), d
        with np.errstate(invalid="ignore"):
            se_c = np.sqrt(np.mean(se**2, axis=0))
        blown = trip.any(axis=0)
    else:
        centre, boot, se_c, blown = d[0], d[1:], se[0], trip[0]
    sig = nan_spread(boot) if boot.shape[0] >= 2 else np.zeros_like(centre)
    with np.errstate(invalid="ignore"):
        total = np.sqrt(np.where(np.isnan(sig), 0.0, sig) ** 2 + se_c**2)
    cls = classify_estimate(centre, total, DEFAULT_K_SIGMA if k is None else k)
    cls = np.where(blown | np.isposinf(centre), "divergent", cls).astype(object)
    return {"delta": centre, "sigma": sig, "stderr": se_c, "class": cls}


def classify_histories(t, q, *, n_valid=None, status=None, tripped=None, **decay_kw) -> list[dict]:
    """Delta and class per mode of displacement histories, via ``fsi_core.analysis``.

    Parameters
    ----------
    t : (nt,) array_like
    q : (nt, m) or (nt, N, m) array_like
        Histories (NaN after a stopped row's last valid sample).
    n_valid : (N,) array_like, optional
        Valid samples per row (from :class:`CoupledResult`).
    tripped : (N, m) array_like of bool, optional
        Modes that stopped their row (amplitude guard or non-finite state):
        they blew up, so they are ``"divergent"``; where the decay fit on the
        recorded part cannot give a positive rate their delta is ``+inf``.
    status : (N,) array_like, optional
        Row status (kept for the caller's bookkeeping; the classification uses
        ``tripped``).

    Returns
    -------
    list of dict (one per row)
        ``delta``, ``delta_stderr``, ``class`` (lists per mode), ``window``
        (``[start, end]`` per mode, None where the analysis failed). See
        :func:`judge_histories` for the arrays.
    """
    j = judge_histories(t, q, n_valid=n_valid, tripped=tripped, **decay_kw)
    N, m = j["delta"].shape
    out = []
    for r in range(N):
        win = [None if j["error"][r, i] is not None else [float(w) for w in j["window"][r, i]]
               for i in range(m)]
        out.append({
            "delta": [float(d) for d in j["delta"][r]],
            "delta_stderr": [float(d) for d in j["stderr"][r]],
            "class": [str(c) for c in j["class"][r]],
            "window": win,
        })
    return out


def modal_model_from_record(rec) -> ModalModel:
    """The structure of a run, reduced to what the ROM-coupled Eq. 8 needs.

    A ROM-coupled simulation uses only the natural frequencies, the modal
    damping ratios and the shape scales ``s_i`` (the aerodynamics enters
    through ``eta = s q / L``); this builds a one-node :class:`ModalModel` with
    exactly those (shapes ``s_i e_x``) from the record: summary
    ``mode_frequencies_hz`` (at the run's thickness factor) and ``mode_scale``,
    damping from the summary's ``mode_damping_ratios`` (the structure the run used, FE or
    Nastran), else config ``structure.damping_ratios`` or ``structure.model.damping_ratio``
    (0 when absent, as the fairing default).
    Use it with ``tau = 1`` (the frequencies are already the run's).
    """
    rid = str(rec.run_id)
    summ, st = rec.summary, rec.config.get("structure") or {}
    for key in ("mode_frequencies_hz", "mode_scale"):
        if key not in summ:
            raise ConfigError(
                f"run {rid!r}: summary has no {key!r} (needed to rebuild the structure)"
            )
    f = np.asarray(summ["mode_frequencies_hz"], dtype=float)
    s = np.asarray(summ["mode_scale"], dtype=float)
    if summ.get("mode_damping_ratios") is not None:  # what the run's structure used
        zeta = np.broadcast_to(np.asarray(summ["mode_damping_ratios"], dtype=float), f.shape)
    elif st.get("damping_ratios") is not None:  # a resolved config holds the key as None
        zeta = np.broadcast_to(np.asarray(st["damping_ratios"], dtype=float), f.shape)
    else:  # records written before the summary kept the damping
        zeta = np.full(f.shape, float((st.get("model") or {}).get("damping_ratio", 0.0)))
    shapes = np.zeros((f.size, 1, 3))
    shapes[:, 0, 0] = s
    return ModalModel(
        node_coords=np.zeros((1, 3)),
        frequencies_hz=f,
        damping_ratios=zeta,
        mode_shapes=shapes,
        mode_names=tuple(summ.get("mode_names") or ()),
        metadata={"source": f"reduced from run {rid}", "tau": (st.get("tau") or 1.0)},
    )


def simulate_like(
    rom,
    rec,
    *,
    model: ModalModel | None = None,
    scheme: str = "rk4",
    hold: str = "zero",
    amplitude_guard: float = DEFAULT_AMPLITUDE_GUARD,
    **decay_kw,
) -> dict:
    """Replay a free-response run with the ROM in place of CFD and judge it the same way.

    Same flight condition and velocity (summary ``reference``), same structure
    (``model`` at the run's thickness factor, or :func:`modal_model_from_record`),
    same release (the state at the first sample: a run record's clock starts
    at the release, :meth:`fsi_core.coupling.run.CoupledSimulation.release`;
    ``summary["t_release"]`` is the CFD clock's time then, frozen phase
    included, not a record time), same time grid, and delta judged from the
    same window start (``summary["window"][0]``, else a quarter of the record).

    Returns ``{"t", "q" (nt, K, m), "delta", "stderr", "class", "tripped", "result"}`` with
    ``delta``/``stderr``/``class``/``tripped`` of shape (K, m) over the ROM's members
    (:func:`ensemble_verdict` forms the ROM's point delta and verdict from them).
    """
    from .scaling import sequence_from_record

    sq = sequence_from_record(rec, require_gaf=False)
    h = rec.histories
    t_all = np.asarray(h["t"], dtype=float)
    i0 = 0
    t = t_all - t_all[0]
    mm = modal_model_from_record(rec) if model is None else model
    res = simulate_rom(
        rom,
        mm,
        mach=sq.mach,
        alpha_deg=sq.alpha_deg,
        q_dyn=sq.q_dyn,
        velocity=sq.velocity,
        t=t,
        q0=h["q"][i0],
        qdot0=h["qdot"][i0],
        tau=1.0,
        scheme=scheme,
        hold=hold,
        amplitude_guard=amplitude_guard,
        record=("q", "force"),
    )
    win = rec.summary.get("window")
    t_start = (float(win[0]) - t_all[i0]) if win else 0.25 * float(t[-1])
    decay_kw.setdefault("t_start", max(t_start, 0.0))
    K = res.q.shape[1]
    j = judge_histories(
        t, res.q[:, :, 0, :], n_valid=res.n_valid[:, 0], tripped=res.tripped[:, 0], **decay_kw
    )
    return {
        "t": t,
        "q": res.q[:, :, 0, :],
        "delta": j["delta"].reshape(K, -1),
        "stderr": j["stderr"].reshape(K, -1),
        "class": j["class"].reshape(K, -1),
        "tripped": j["tripped"].reshape(K, -1),
        "result": res,
    }
