"""ROM-coupled stability: the planner's stability predictor and dense stability maps.

:class:`ROMStabilityPredictor` implements the stability-predictor interface
of the Interfaces documentation::

    n_modes: int
    predict_delta(mach, alpha_deg, q_dyn, tau) -> (delta, sigma)   # shapes S + (n_modes,)
    trusted(mach, alpha_deg) -> bool array of shape S

For every condition it runs the full solver's run procedure with the ROM in
place of CFD (:func:`rom.coupled.simulate_rom`: same integrator and weak
coupling, structure scaled to the thickness factor, released from the same
initial perturbation) and judges each mode with
:func:`fsi_core.analysis.decay_rate` (Eq. 23), exactly as a full-solver run
is judged. All conditions (and all ensemble members) are marched together:
one compiled kernel runs the coupled loop of every row of a batch
(:class:`rom.coupled.MarchPlan`), and one
:func:`fsi_core.analysis.decay_rates_batch` call judges all their modes, so a
condition costs milliseconds (``benchmarks/rom_speed.py``).

Uncertainty ``sigma`` (1-sigma, per cycle), chosen by ``sigma=``:

``"ensemble"`` (default)
    standard deviation of delta over the ensemble members of the first ROM
    (bootstrap refits for Volterra, seeds for neural: :mod:`rom.base`); zero
    for a single-member ROM.
``"family"``
    standard deviation (ddof = 1) of the point deltas of the ROMs given (e.g.
    Volterra and neural): the model-form disagreement.
``"both"``
    ``sqrt(ensemble^2 + family^2)``.

The point delta is the first ROM's (its central member). A mode the analysis
cannot judge gives NaN (class "undetermined"); a response stopped by the
amplitude guard gives the measured growth, or ``+inf``, and is divergent.
The predictor also returns classes (:meth:`predict`): the verdict of
:mod:`fsi_core.analysis.verdict` on the first ROM's point delta, ``delta ± 2
sqrt(sigma_e^2 + s_fit^2)`` with its ensemble spread ``sigma_e`` and the decay
fit's standard error ``s_fit`` (:func:`rom.coupled.ensemble_verdict`).

The ROM knows no temperature: the velocity (hence the reduced time) comes
from ``temperature`` (a number, or a callable ``T(mach, q_dyn)`` such as a
standard-atmosphere lookup along the descent).
"""

from __future__ import annotations

import logging
import time

import numpy as np

from fsi_core.analysis import DecayOptions
from fsi_core.config import ConfigError
from fsi_core.progress import progress
from fsi_core.structure.modal import ModalModel

from .coupled import DEFAULT_AMPLITUDE_GUARD, ensemble_verdict, judge_histories, simulate_rom

__all__ = ["ROMStabilityPredictor", "stability_map"]

log = logging.getLogger(__name__)


class ROMStabilityPredictor:
    """Stability predictor backed by ROM-coupled simulations (see the module docstring).

    Parameters
    ----------
    roms : GAFModel or sequence of GAFModel
        Fitted ROMs; the first gives the point delta.
    model : ModalModel
        Structure at thickness factor 1.
    temperature : float or callable
        Static temperature [K], or ``T(mach, q_dyn)``.
    duration, dt : float
        Simulated time and step [s] (the full solver's run length and step).
    scheme, hold : str
        Integrator and force hold (as the full solver).
    q0, qdot0 : array_like, optional
        Initial perturbation in generalized coordinates (m,); default: the
        full-solver-like release of :func:`rom.coupled.simulate_rom`.
    sigma : {"ensemble", "family", "both"}
    decay_options : dict, optional
        :class:`fsi_core.analysis.DecayOptions` fields, the same as those
        judging the full-solver runs.
    transient_fraction : float
        Judge delta after this fraction of the record (the full solver's
        ``analysis.transient_fraction``), unless ``decay_options`` sets ``t_start``.
    amplitude_guard : float
        See :func:`rom.coupled.simulate_rom`.
    batch_size : int
        Conditions marched together.
    n_jobs : int
        Processes for the decay analysis (a third to three quarters of the
        cost of a dense map, ``benchmarks/rom_speed.py``: one decay analysis
        per condition, member and mode); 1 (default) analyses in this process.
    """

    def __init__(
        self,
        roms,
        model: ModalModel,
        *,
        temperature=220.0,
        duration: float = 5.0,
        dt: float = 0.005,
        scheme: str = "rk4",
        hold: str = "zero",
        q0=None,
        qdot0=None,
        sigma: str = "ensemble",
        decay_options: dict | None = None,
        transient_fraction: float = 0.25,
        amplitude_guard: float = DEFAULT_AMPLITUDE_GUARD,
        batch_size: int = 256,
        n_jobs: int = 1,
    ):
        self.roms = list(roms) if isinstance(roms, (list, tuple)) else [roms]
        if not self.roms:
            raise ConfigError("ROMStabilityPredictor: no ROM given")
        m = {r.n_modes_ for r in self.roms}
        if len(m) != 1 or model.n_modes not in m:
            raise ConfigError(
                f"ROMStabilityPredictor: ROM mode counts {sorted(m)} and model "
                f"mode count {model.n_modes} differ"
            )
        if sigma not in ("ensemble", "family", "both"):
            raise ConfigError(f"sigma = {sigma!r}: must be one of ['ensemble', 'family', 'both']")
        if sigma in ("family", "both") and len(self.roms) < 2:
            raise ConfigError(f"sigma = {sigma!r} needs at least two ROMs (families)")
        if not (duration > 0 and dt > 0 and duration / dt >= 16):
            raise ConfigError(f"duration = {duration!r}, dt = {dt!r}: need duration > 16 dt > 0")
        self.model = model
        self.temperature = temperature
        self.duration = float(duration)
        self.dt = float(dt)
        self.scheme = scheme
        self.hold = hold
        self.q0 = q0
        self.qdot0 = qdot0
        self.sigma = sigma
        opts = dict(decay_options or {})
        if not (0.0 <= transient_fraction < 1.0):
            raise ConfigError(f"transient_fraction = {transient_fraction!r}: must lie in [0, 1)")
        opts.setdefault("t_start", transient_fraction * self.duration)
        self.decay_options = DecayOptions(**opts)
        self.amplitude_guard = amplitude_guard
        self.batch_size = int(batch_size)
        if int(n_jobs) < 1:
            raise ConfigError(f"n_jobs = {n_jobs!r}: must be >= 1")
        self.n_jobs = int(n_jobs)
        self.last_wall_s = 0.0

    @property
    def n_modes(self) -> int:
        return int(self.model.n_modes)

    @property
    def time(self) -> np.ndarray:
        return np.arange(int(round(self.duration / self.dt)) + 1) * self.dt

    def trusted(self, mach, alpha_deg) -> np.ndarray:
        """Inside the training hull of every ROM (bool array of the broadcast shape)."""
        out = self.roms[0].trusted(mach, alpha_deg)
        for r in self.roms[1:]:
            out = out & r.trusted(mach, alpha_deg)
        return out

    def _temperature(self, mach, q_dyn):
        if callable(self.temperature):
            return np.asarray(self.temperature(mach, q_dyn), dtype=float)
        return np.full(np.shape(mach), float(self.temperature))

    def _deltas(self, rom, mach, alpha, q, tau, temp, t, show):
        """Delta, its standard error and tripped flags per (member, condition, mode): (K, B, m)."""
        K = rom.n_members_
        B, m = mach.shape[0], self.n_modes
        delta = np.empty((K, B, m))
        stderr = np.empty((K, B, m))
        tripped = np.empty((K, B, m), dtype=bool)
        chunks = range(0, B, self.batch_size)
        for a in progress(
            chunks, desc=f"ROM stability ({rom.name})", disable=None if show else True
        ):
            sl = slice(a, a + self.batch_size)
            res = simulate_rom(
                rom,
                self.model,
                mach=mach[sl],
                alpha_deg=alpha[sl],
                q_dyn=q[sl],
                temperature=temp[sl],
                tau=tau[sl],
                t=t,
                q0=self.q0,
                qdot0=self.qdot0,
                scheme=self.scheme,
                hold=self.hold,
                amplitude_guard=self.amplitude_guard,
                record=("q",),
            )
            nb = res.q.shape[2]
            qh = res.q.reshape(t.shape[0], K * nb, m)
            d, e, tr = self._classify(t, qh, res.n_valid.reshape(-1), res.tripped.reshape(-1, m))
            delta[:, sl] = d.reshape(K, nb, m)
            stderr[:, sl] = e.reshape(K, nb, m)
            tripped[:, sl] = tr.reshape(K, nb, m)
        return delta, stderr, tripped

    def _classify(self, t, q, n_valid, tripped):
        """Decay analysis of rows (nt, N, m) -> delta, stderr, tripped (N, m); ``n_jobs``
        processes if asked."""
        N = q.shape[1]
        keys = ("delta", "stderr", "tripped")
        if self.n_jobs == 1 or N < 2 * self.n_jobs:
            j = judge_histories(t, q, n_valid=n_valid, tripped=tripped, options=self.decay_options)
            return tuple(j[k] for k in keys)
        from concurrent.futures import ProcessPoolExecutor

        parts = np.array_split(np.arange(N), self.n_jobs)
        with ProcessPoolExecutor(max_workers=self.n_jobs) as pool:
            futs = [
                pool.submit(
                    judge_histories,
                    t,
                    np.ascontiguousarray(q[:, p]),
                    n_valid=n_valid[p],
                    tripped=tripped[p],
                    options=self.decay_options,
                )
                for p in parts
            ]
            js = [f.result() for f in futs]
        return tuple(np.concatenate([j[k] for j in js]) for k in keys)

    def predict(self, mach, alpha_deg, q_dyn, tau=1.0, *, show_progress: bool = False) -> dict:
        """Delta, sigma, class per mode and trust, all of the broadcast shape S (+ (n_modes,)).

        Returns ``{"delta", "sigma", "class", "trusted", "family_delta"}``;
        ``family_delta`` has a leading axis over the ROMs.
        """
        t0 = time.perf_counter()
        arrs = np.broadcast_arrays(
            *(np.asarray(v, dtype=float) for v in (mach, alpha_deg, q_dyn, tau))
        )
        shape = arrs[0].shape
        mach_, alpha_, q_, tau_ = (a.ravel() for a in arrs)
        temp = self._temperature(mach_, q_).ravel()
        t = self.time
        m = self.n_modes
        fam_delta, fam_sigma, fam_cls = [], [], []
        for rom in self.roms:
            d, e, tr = self._deltas(rom, mach_, alpha_, q_, tau_, temp, t, show_progress)
            ev = ensemble_verdict(d, e, tr, rom.central, self.decay_options.k_sigma)
            fam_delta.append(ev["delta"])
            fam_sigma.append(ev["sigma"])
            fam_cls.append(ev["class"])
        fam_delta = np.array(fam_delta)
        delta = fam_delta[0]
        ens = fam_sigma[0]
        if self.sigma == "ensemble":
            sigma = ens
        else:
            with np.errstate(invalid="ignore"):
                fam = np.std(fam_delta, axis=0, ddof=1)
            sigma = fam if self.sigma == "family" else np.sqrt(ens**2 + fam**2)
        self.last_wall_s = time.perf_counter() - t0
        return {
            "delta": delta.reshape(shape + (m,)),
            "sigma": sigma.reshape(shape + (m,)),
            "class": fam_cls[0].reshape(shape + (m,)),
            "trusted": self.trusted(mach_, alpha_).reshape(shape),
            "family_delta": fam_delta.reshape((len(self.roms),) + shape + (m,)),
        }

    def predict_delta(self, mach, alpha_deg, q_dyn, tau=1.0):
        """``(delta, sigma)``, each of shape S + (n_modes,) (Interfaces documentation)."""
        out = self.predict(mach, alpha_deg, q_dyn, tau)
        return out["delta"], out["sigma"]


def stability_map(
    predictor: ROMStabilityPredictor,
    mach,
    alpha_deg,
    q_dyn,
    tau=(1.0,),
    *,
    show_progress: bool = False,
) -> dict:
    """Delta, sigma and class on the full grid mach x alpha x q x tau.

    Returns a dict with the axes (``mach``, ``alpha_deg``, ``q_dyn``, ``tau``),
    arrays ``delta``, ``sigma`` (nM, nA, nQ, nT, m), ``class``, ``trusted``
    (nM, nA, nQ, nT) and ``wall_s``.
    """
    axes = [np.atleast_1d(np.asarray(v, dtype=float)) for v in (mach, alpha_deg, q_dyn, tau)]
    grid = np.meshgrid(*axes, indexing="ij")
    t0 = time.perf_counter()
    out = predictor.predict(*grid, show_progress=show_progress)
    return {
        "mach": axes[0],
        "alpha_deg": axes[1],
        "q_dyn": axes[2],
        "tau": axes[3],
        "delta": out["delta"],
        "sigma": out["sigma"],
        "class": out["class"],
        "trusted": out["trusted"],
        "wall_s": time.perf_counter() - t0,
    }
