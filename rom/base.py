"""The ROM estimator base class and the registry of ROM families.

Every family follows scikit-learn's estimator contract:

* ``__init__`` only stores hyper-parameters (``get_params`` / ``set_params`` /
  ``sklearn.base.clone`` work);
* :meth:`GAFModel.fit` validates its input (run records, a ``data.Dataset``, a
  dataset path or :class:`~rom.scaling.AeroSequence` objects), turns it into
  non-dimensional sequences (:mod:`rom.scaling`), learns the attributes shared
  by all families (names ending in ``_``), calls the family's ``_fit`` and
  returns ``self``;
* :meth:`GAFModel.predict`, :meth:`GAFModel.predict_coefficients`,
  :meth:`GAFModel.stepper` and :meth:`GAFModel.simulate` refuse an unfitted
  model with :class:`sklearn.exceptions.NotFittedError`.

A family implements ``_fit(seqs)``, ``_predict(seq) -> (n_members, nt, m)``
(non-dimensional coefficients for one sequence), ``_stepper(mach, alpha, ds)``
(the same model advanced one step at a time, for coupling) and
``_get_state`` / ``_set_state`` for its file. Shared learned attributes:

``n_modes_``          number of modes (inputs = outputs)
``conditions_``       (n_cond, 2) training conditions (Mach, alpha_deg)
``hull_``             :class:`~rom.hull.ConditionHull` of the conditions
``eta_scale_``        (m,) RMS of ``eta`` over the training data
``eta_dot_scale_``    (m,) RMS of ``eta'``
``eta_max_``          (m,) max ``|eta|`` in training (amplitude envelope)
``coeff_scale_``      (m,) standard deviation of ``C`` about each run's mean
``ds_train_``         median reduced time step of the training runs
``n_train_runs_``     number of training runs; ``train_run_ids_`` their ids
``ref_length_``       reference length L of the coefficients [m]
``ref_area_``         reference area S of the coefficients [m^2]

Ensembles: a family holds ``n_members_`` parameter sets. ``central`` says how
the point prediction is formed ("first": member 0 is the fit to all data and
members 1.. are bootstrap refits; "mean": the members' mean). The 1-sigma
uncertainty ``sigma`` is the standard deviation over the ensemble members
(ddof = 1; members 1.. for "first"), zero for a single member.

The stepping protocol (used by :mod:`rom.coupled`)::

    st = model.stepper(mach (B,), alpha_deg (B,), ds (B,))
    C0 = st.start(eta0, eta_dot0)     # arrays (K, B, m) -> (K, B, m); K = st.n_members
    C1 = st.step(eta1, eta_dot1)      # state advanced from sample n-1 to n

``start`` puts the aerodynamic state at rest at ``eta0`` (the flow converged
with the structure frozen there), so the static part is in ``C0``.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from fsi_core import code_version
from fsi_core.config import ConfigError
from fsi_core.registry import Registry

from . import io as rom_io
from .hull import ConditionHull, check_trusted
from .metrics import nrmse
from .scaling import AeroSequence, group_by_condition, sequences_from

__all__ = ["GAFModel", "families", "load_model"]

log = logging.getLogger(__name__)

#: Registry of ROM families (``families.get("volterra")`` is a class).
families = Registry("ROM family")


class GAFModel(BaseEstimator):
    """Base class of the GAF reduced-order models (see the module docstring)."""

    #: Registry key of the family.
    name = ""
    #: File suffix of the family's container (".npz" or ".pt").
    file_suffix = ".npz"
    #: How members combine into the point prediction: "first" or "mean".
    central = "first"

    # -- fitting ---------------------------------------------------------------
    def fit(self, X, y=None, *, kinds=None):
        """Identify the model from training runs.

        Parameters
        ----------
        X
            Run records (list), a ``data.Dataset``, a dataset path, or
            :class:`~rom.scaling.AeroSequence` objects. Runs must have
            histories ``t``, ``q``, ``qdot``, ``gaf`` and the summary keys
            ``reference`` and ``mode_scale`` (Interfaces documentation).
        y : None
            Unused (the targets are the runs' GAF histories).
        kinds : iterable of str, optional
            Run kinds to train on (default: all, e.g. forced motion and free response).

        Returns
        -------
        self
        """
        if y is not None:
            raise ConfigError("fit(X, y): y must be None; the GAF histories in X are the targets")
        self._check_policy()
        seqs = sequences_from(X, kinds=kinds)
        self._fit_common(seqs)
        self._fit(seqs)
        return self

    def _check_policy(self):
        pol = getattr(self, "extrapolation", "warn")
        if pol not in ("warn", "error", "ignore"):
            raise ConfigError(
                f"{type(self).__name__}.extrapolation = {pol!r}: "
                "must be one of ['warn', 'error', 'ignore']"
            )

    def _fit_common(self, seqs: list[AeroSequence]) -> None:
        if not seqs:
            raise ConfigError(
                f"{type(self).__name__}.fit: no usable training runs "
                "(completed runs with t, q, qdot and gaf histories)"
            )
        m = {sq.n_modes for sq in seqs}
        if len(m) != 1:
            raise ConfigError(
                f"{type(self).__name__}.fit: runs have different mode counts {sorted(m)}"
            )
        betas = sorted({round(sq.beta_deg, 6) for sq in seqs})
        if len(betas) > 1:
            raise ConfigError(
                f"{type(self).__name__}.fit: runs have sideslip angles {betas} deg; a ROM is "
                "parametric in (Mach, alpha) only, so train one per sideslip"
            )
        for sq in seqs:
            if sq.coeff is None:
                raise ConfigError(f"run {sq.run_id!r}: no GAF history to train on")
        conds, _ = group_by_condition(seqs)
        eta = np.concatenate([sq.eta for sq in seqs])
        etad = np.concatenate([sq.eta_dot for sq in seqs])
        dev = np.concatenate([sq.coeff - sq.coeff.mean(axis=0) for sq in seqs])

        def rms(a):
            r = np.sqrt(np.mean(a**2, axis=0))
            return np.where(r > 0, r, 1.0)

        self.n_modes_ = m.pop()
        self.conditions_ = conds
        self.hull_ = ConditionHull(conds)
        self.eta_scale_ = rms(eta)
        self.eta_dot_scale_ = rms(etad)
        self.eta_max_ = np.abs(eta).max(axis=0)
        self.coeff_scale_ = rms(dev)
        self.ds_train_ = float(np.median([sq.ds for sq in seqs]))
        self.n_train_runs_ = len(seqs)
        self.train_run_ids_ = [sq.run_id for sq in seqs]
        for name in ("length", "area"):
            vals = np.array([getattr(sq, name) for sq in seqs])
            if not np.allclose(vals, vals[0], rtol=1e-9, atol=0.0):
                raise ConfigError(
                    f"{type(self).__name__}.fit: runs use different reference {name}s "
                    f"{sorted(set(vals.tolist()))}; the coefficients would not be comparable"
                )
        self.ref_length_ = float(seqs[0].length)
        self.ref_area_ = float(seqs[0].area)

    def _fit(self, seqs: list[AeroSequence]) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    # -- prediction --------------------------------------------------------------
    @property
    def n_members_(self) -> int:
        check_is_fitted(self)
        return self._n_members()

    def _n_members(self) -> int:  # pragma: no cover - abstract
        raise NotImplementedError

    def _combine(self, members: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Central prediction and 1-sigma spread over the member axis (axis 0)."""
        k = members.shape[0]
        if k == 0:
            raise ConfigError("the model has no members")
        if self.central == "first":
            centre = members[0]
            boot = members[1:]
        else:
            centre = members.mean(axis=0)
            boot = members
        sigma = boot.std(axis=0, ddof=1) if boot.shape[0] >= 2 else np.zeros_like(centre)
        return centre, sigma

    def trusted(self, mach, alpha_deg) -> np.ndarray:
        """Bool array: condition inside the convex hull of the training conditions."""
        check_is_fitted(self)
        return self.hull_.contains(mach, alpha_deg)

    def _check_conditions(self, mach, alpha_deg) -> np.ndarray:
        return check_trusted(
            self.hull_, mach, alpha_deg, self.extrapolation, what=f"{type(self).__name__}"
        )

    def _as_sequences(self, X) -> tuple[list[AeroSequence], bool]:
        check_is_fitted(self)
        single = (
            not isinstance(X, (list, tuple))
            and not hasattr(X, "runs")
            and not isinstance(X, (str, Path))
        )
        seqs = sequences_from(X, require_gaf=False)
        for sq in seqs:
            if sq.n_modes != self.n_modes_:
                raise ConfigError(
                    f"run {sq.run_id!r} has {sq.n_modes} modes; the model has {self.n_modes_}"
                )
        return seqs, single

    def predict_coefficients(self, X, *, return_std: bool = False):
        """Non-dimensional GAF coefficients ``C(s)`` for the motion of each run.

        ``X`` as in :meth:`fit` (its GAFs, if any, are ignored). Returns one
        (nt, m) array per run (a single array for a single run); with
        ``return_std`` also the ensemble 1-sigma.
        """
        check_is_fitted(self)
        seqs, single = self._as_sequences(X)
        out, sig = [], []
        for sq in seqs:
            self._check_conditions(sq.mach, sq.alpha_deg)
            c, s = self._combine(self._predict(sq))
            out.append(c)
            sig.append(s)
        if single:
            out, sig = out[0], sig[0]
        return (out, sig) if return_std else out

    def predict(self, X, *, return_std: bool = False):
        """Dimensional GAF histories ``F = q_dyn S s C`` for the motion of each run."""
        seqs, single = self._as_sequences(X)
        c, s = self.predict_coefficients(seqs, return_std=True)
        f = [sq.gaf(ci) for sq, ci in zip(seqs, c, strict=True)]
        fs = [sq.gaf(si) for sq, si in zip(seqs, s, strict=True)]
        if single:
            f, fs = f[0], fs[0]
        return (f, fs) if return_std else f

    def nrmse(self, X) -> float:
        """Mean GAF NRMSE over the runs in ``X`` (see :func:`rom.metrics.nrmse`)."""
        seqs, _ = self._as_sequences(X)
        pred = self.predict_coefficients(seqs)
        return float(np.mean([nrmse(p, sq.coeff).mean() for p, sq in zip(pred, seqs, strict=True)]))

    # -- coupling ------------------------------------------------------------------
    def stepper(self, mach, alpha_deg, ds):
        """Step-by-step evaluator at B conditions (see the module docstring)."""
        check_is_fitted(self)
        mach, alpha_deg, ds = (
            np.atleast_1d(np.asarray(v, dtype=float)) for v in (mach, alpha_deg, ds)
        )
        mach, alpha_deg, ds = np.broadcast_arrays(mach, alpha_deg, ds)
        if np.any(~(ds > 0)):
            raise ConfigError(f"reduced time step ds = {ds[~(ds > 0)][0]!r}: must be > 0")
        self._check_conditions(mach, alpha_deg)
        return self._stepper(mach.ravel(), alpha_deg.ravel(), ds.ravel())

    def _stepper(self, mach, alpha_deg, ds):  # pragma: no cover - abstract
        raise NotImplementedError

    def simulate(
        self, model, *, mach, alpha_deg, q_dyn, temperature, t, q0=None, qdot0=None, tau=1.0, **kw
    ):
        """ROM-coupled response of Eq. 8 (see :func:`rom.coupled.simulate_rom`)."""
        check_is_fitted(self)
        from .coupled import simulate_rom

        return simulate_rom(
            self,
            model,
            mach=mach,
            alpha_deg=alpha_deg,
            q_dyn=q_dyn,
            temperature=temperature,
            t=t,
            q0=q0,
            qdot0=qdot0,
            tau=tau,
            **kw,
        )

    # -- files -----------------------------------------------------------------------
    def _common_state(self) -> tuple[dict, dict]:
        meta = {
            "family": self.name,
            "hyper_parameters": self.get_params(deep=False),
            "code_version": code_version(),
            "n_modes": self.n_modes_,
            "ds_train": self.ds_train_,
            "n_train_runs": self.n_train_runs_,
            "train_run_ids": list(self.train_run_ids_),
            "ref_length": self.ref_length_,
            "ref_area": self.ref_area_,
        }
        arrays = {
            "conditions": self.conditions_,
            "eta_scale": self.eta_scale_,
            "eta_dot_scale": self.eta_dot_scale_,
            "eta_max": self.eta_max_,
            "coeff_scale": self.coeff_scale_,
        }
        return meta, arrays

    def _set_common_state(self, meta: dict, arrays: dict) -> None:
        self.n_modes_ = int(meta["n_modes"])
        self.conditions_ = np.asarray(arrays["conditions"], dtype=float).reshape(-1, 2)
        self.hull_ = ConditionHull(self.conditions_)
        self.eta_scale_ = arrays["eta_scale"]
        self.eta_dot_scale_ = arrays["eta_dot_scale"]
        self.eta_max_ = arrays["eta_max"]
        self.coeff_scale_ = arrays["coeff_scale"]
        self.ds_train_ = float(meta["ds_train"])
        self.n_train_runs_ = int(meta["n_train_runs"])
        self.train_run_ids_ = list(meta["train_run_ids"])
        self.ref_length_ = float(meta["ref_length"])
        self.ref_area_ = float(meta["ref_area"])

    def save(self, path) -> Path:
        """Write the model to ``path`` (suffix forced to the family's, see :mod:`rom.io`)."""
        check_is_fitted(self)
        path = Path(path)
        if path.suffix != self.file_suffix:
            path = path.with_suffix(self.file_suffix)
        meta, arrays = self._common_state()
        return self._write(path, meta, arrays)

    def _write(self, path: Path, meta: dict, arrays: dict) -> Path:
        m2, a2 = self._get_state()
        meta.update(m2)
        arrays.update(a2)
        return rom_io.write_npz(path, meta, arrays)

    @classmethod
    def load(cls, path) -> "GAFModel":
        """Read a file written by :meth:`save` (any family when called on the base class)."""
        path = Path(path)
        meta = rom_io.read_meta(path)
        from . import load_families

        fam = load_families().get(meta.get("family", ""))
        if cls is not GAFModel and not issubclass(fam, cls):
            raise ConfigError(
                f"ROM file {str(path)!r} holds family {meta['family']!r}, not {cls.name!r}"
            )
        return fam._read(path)

    @classmethod
    def _read(cls, path: Path) -> "GAFModel":
        meta, arrays = rom_io.read_npz(path)
        obj = cls(**meta["hyper_parameters"])
        obj._set_common_state(meta, arrays)
        obj._set_state(meta, arrays)
        return obj

    def _get_state(self) -> tuple[dict, dict]:  # pragma: no cover - abstract
        raise NotImplementedError

    def _set_state(self, meta: dict, arrays: dict) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


def load_model(path) -> GAFModel:
    """Load any ROM file (the family is read from the file)."""
    return GAFModel.load(path)
