"""The fairing's flutter from one identification run: the eigen route on a run record.

An identification run (a forced periodic-multisine run, see
:func:`fsi_core.cases.fairing.studies.identification_run`) is turned into a
stability answer here, so that every study (the flutter points, the grid study,
the time-step study, the map) reads a run the same way:

1. identify the motion-induced GAF response per unit q, its noise, coherence
   and the buffet spectrum, and fit a stable state-space with its replicates
   (:func:`fsi_core.analysis.frf.identify_gaf_from_record`);
2. couple it to the run's modal structure (:func:`record_structure`:
   mass-normalised modes at the run's frequencies, so at its thickness factor,
   with a stated structural damping ratio) and sweep q
   (:func:`fsi_core.analysis.flutter.eigen_sweep`): per-mode decay rate per
   cycle and frequency with their intervals (:func:`damping_summary`), q_f with
   its interval and the flutter mode (:func:`flutter_summary`);
3. the weak coupling's hold lag on the identified system (mode-1 decay rate
   with the held force and with the ``force_linear`` predictor, minus the exact
   one);
4. free responses at identified conditions judged against the eigen route with
   intervals calibrated on the identified system (:func:`free_response_agreement`);
5. where the buffet peaks against each mode's frequency (:func:`buffet_summary`:
   the lock-in check);
6. optionally, q_f at other structural damping ratios, the thickness factor by
   the paper's shortcut and by the FE re-analysis (:func:`thickness_rows`,
   :class:`ThicknessReanalysis`) and the mode-1 aerodynamic damping and
   stiffness at one q (:func:`aero_mode`).

Values that are not finite (q_f beyond the swept range, an interval bound that
does not exist) are reported as ``None``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from fsi_core.analysis.calibration import (
    AeroelasticSystem,
    calibrate_decay,
    held_force_eigenvalues,
)
from fsi_core.analysis.flutter import ModalStructure, damping_measures, eigen_sweep
from fsi_core.analysis.frf import identify_gaf_from_record
from fsi_core.analysis.verdict import classify_interval

__all__ = [
    "Q_GRID",
    "Q_REPORT",
    "finite",
    "record_structure",
    "record_condition",
    "flutter_summary",
    "damping_summary",
    "aero_mode",
    "analyse_record",
    "thickness_rows",
    "buffet_summary",
    "ThicknessReanalysis",
    "free_response_agreement",
]

#: Dynamic pressures [Pa] of the q sweep (log-spaced; q_f outside it is a bound).
Q_GRID = np.geomspace(50.0, 20000.0, 80)
#: Dynamic pressures [Pa] at which the per-mode decay rates are reported.
Q_REPORT = (400.0, 700.0, 800.0, 1000.0, 1200.0)


def finite(x):
    """``float(x)``, or ``None`` for ``None`` and non-finite values (JSON-safe)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def record_structure(rec, damping: float = 0.0, tau: float = 1.0) -> ModalStructure:
    """Mass-normalised modes at the run's frequencies (its thickness factor already applied).

    ``tau`` scales them further by the paper's shortcut
    (:meth:`ModalStructure.with_thickness`).
    """
    w = 2.0 * np.pi * np.asarray(rec.summary["mode_frequencies_hz"], dtype=float)
    st = ModalStructure(
        np.eye(w.size), np.diag(w**2), damping_ratios=damping, meta={"source": f"run {rec.run_id}"}
    )
    return st.with_thickness(tau) if tau != 1.0 else st


def record_condition(rec) -> dict:
    """The flight condition and run settings that tell identification runs apart."""
    cfg = rec.config
    ex = cfg["run"]["excitation"] if cfg["run"].get("excitation") else {}
    return {
        "mach": cfg["flight"]["mach"],
        "alpha": cfg["flight"]["alpha_deg"],
        "q_run": cfg["flight"]["q_dyn"],
        "tau": cfg["structure"]["tau"],
        "temperature": cfg["flight"].get("temperature"),
        "dt": cfg["run"]["dt"],
        "seed": ex.get("seed"),
        "displacement": ex.get("displacement"),
        "size_factor": cfg["mesh"].get("size_factor"),
        "preset": cfg["mesh"]["preset"],
    }


def flutter_summary(fp) -> dict:
    """q_f [Pa], its interval, the flutter mode (1-based), status and bound of a sweep's flutter."""
    return {
        "q_flutter_pa": finite(fp.q_flutter),
        "q_flutter_ci": [finite(v) for v in (fp.q_flutter_ci or (None, None))],
        "mode": None if fp.mode is None else int(fp.mode) + 1,
        "status": fp.status,
        "bound": fp.bound,
        "frequency_hz": finite(fp.frequency_hz),
    }


def damping_summary(sweep, q: float) -> dict:
    """Per-mode decay rate per cycle and frequency at ``q``, their intervals and classes.

    ``class`` is :func:`fsi_core.analysis.verdict.classify_interval` of each
    mode's decay-rate interval (``undetermined`` when it straddles zero);
    ``None`` when the sweep has no replicates.
    """
    d = sweep.damping_at(q)
    ci = d.get("delta_ci")
    fci = d.get("frequency_ci")
    ci = None if ci is None else np.asarray(ci)
    fci = None if fci is None else np.asarray(fci)
    pairs = None if ci is None else list(zip(ci[0], ci[1], strict=True))
    return {
        "delta": [finite(v) for v in d["delta"]],
        "delta_ci": None if pairs is None else [[finite(a), finite(b)] for a, b in pairs],
        "frequency_hz": [finite(v) for v in d["frequency_hz"]],
        "frequency_ci": (
            None
            if fci is None
            else [[finite(a), finite(b)] for a, b in zip(fci[0], fci[1], strict=True)]
        ),
        "class": None if pairs is None else [str(classify_interval(a, b)) for a, b in pairs],
    }


def aero_mode(ident, st: ModalStructure, q: float, mode: int = 0) -> dict:
    """A mode's aerodynamic damping ratio and stiffness ratio at ``q`` from ``H_ii(i w_i)``.

    With mass-normalised modes ``eta'' + (C - q Im H / w) eta' + (K - q Re H) eta = 0`` at
    ``s = i w``: the aerodynamic damping ratio is ``-q Im H_ii / (2 w_i^2)`` (positive =
    damping) and the aerodynamic stiffness ratio ``-q Re H_ii / w_i^2`` (relative change of
    ``w_i^2``). The interval is the 2.5-97.5 % range over the identification's replicates
    (``None`` with fewer than two).
    """
    w = float(st.omega[mode])

    def both(model):
        h = complex(model.transfer(1j * w)[mode, mode])
        return -q * h.imag / (2.0 * w**2), -q * h.real / w**2

    z, k = both(ident.model)
    reps = np.array([both(m) for m in ident.replicates]) if ident.replicates else np.empty((0, 2))
    ci = np.percentile(reps, [2.5, 97.5], axis=0) if len(reps) >= 2 else np.full((2, 2), np.nan)
    return {
        "damping_ratio": finite(z),
        "damping_ratio_ci": [finite(ci[0, 0]), finite(ci[1, 0])],
        "stiffness_ratio": finite(k),
        "stiffness_ratio_ci": [finite(ci[0, 1]), finite(ci[1, 1])],
        "omega_rad_s": w,
    }


def buffet_summary(ident, rec) -> dict:
    """Where the buffet (the motion-independent GAF) has its spectral peak, per mode.

    ``peak_hz``: the frequency of the largest buffet auto-spectrum value of each
    mode's generalized force, above twice the spectral resolution (the lowest lines
    hold the slow drift of the run); ``peak_over_mode_frequency``: that over the
    mode's natural frequency (near 1: the buffet drives the mode at resonance, a
    lock-in candidate); ``strouhal_diameter``: ``f D / U`` with ``D`` the base
    diameter (from the reference area) and ``U`` the flight speed.
    """
    f = np.asarray(ident.buffet_frequencies_hz, dtype=float)
    psd = np.asarray(ident.buffet_psd, dtype=float)
    df = float(f[1] - f[0]) if f.size > 1 else math.nan
    sel = f > 2.0 * df
    if not sel.any():
        return {"frequency_resolution_hz": finite(df), "peak_hz": None}
    ref = rec.summary["reference"]
    d = 2.0 * math.sqrt(float(ref["area"]) / math.pi)
    u = float(ref["velocity"])
    fm = np.asarray(rec.summary["mode_frequencies_hz"], dtype=float)
    peak = [float(f[sel][int(np.argmax(psd[sel, i]))]) for i in range(psd.shape[1])]
    return {
        "frequency_resolution_hz": finite(df),
        "peak_hz": peak,
        "peak_over_mode_frequency": [finite(p / fm[i]) for i, p in enumerate(peak)],
        "strouhal_diameter": [finite(p * d / u) for p in peak],
        "mode_frequencies_hz": fm.tolist(),
        "diameter_m": d,
        "velocity_m_s": u,
    }


def _hold_bias(st, model, dt: float, q: float = 800.0) -> dict:
    """Mode-1 decay rate with the held force (``zero``) and ``force_linear``, minus the exact."""
    system = AeroelasticSystem(st.M, st.C, st.K, model, q)
    exact = system.eigenvalues()
    exact = exact[exact.imag > 0]
    e1 = exact[np.argmin(np.abs(exact.imag - st.omega[0]))]
    bias = {}
    for hold in ("zero", "linear"):
        lam = held_force_eigenvalues(system, dt, hold)
        lam = lam[lam.imag > 0]
        bias[hold] = finite(
            damping_measures(lam[np.argmin(np.abs(lam - e1))])["delta"]
            - damping_measures(e1)["delta"]
        )
    return bias


def analyse_record(
    rec,
    damping: float = 0.0,
    extra_damping=(0.01,),
    *,
    q_grid=Q_GRID,
    q_report=Q_REPORT,
    identify: dict | None = None,
) -> tuple[dict, tuple]:
    """The eigen-route flutter point of one identification run.

    ``damping``: the structural damping ratio of the headline sweep (0 = the
    paper's setting); ``extra_damping``: further ratios at which q_f is also
    reported (``q_flutter_by_damping``; with no structural damping a mode whose
    aerodynamic damping is negative grows at every q, so q_f is "below the
    range"). ``identify``: keywords of
    :func:`~fsi_core.analysis.frf.identify_gaf_from_record`.

    Returns ``(point, (identification, sweep, structure))``; ``point`` is a
    JSON-ready dict (condition, q_f and its interval, ``damping_at_q`` at every
    ``q_report``, coherence, fit report, hold bias at 800 Pa, run cost). Raises
    :class:`~fsi_core.analysis.frf.IdentificationError` for a run the
    identification refuses.
    """
    t0 = time.perf_counter()
    ident = identify_gaf_from_record(rec, **(identify or {}))
    st = record_structure(rec, damping)
    sweep = eigen_sweep(st, ident.model, q_grid, replicates=ident.replicates)
    fp = flutter_summary(sweep.flutter)
    by_damping = {}
    for z in extra_damping:
        fz = flutter_summary(
            eigen_sweep(
                record_structure(rec, z), ident.model, q_grid, replicates=ident.replicates
            ).flutter
        )
        by_damping[f"{z:g}"] = {
            "q_flutter_pa": fz["q_flutter_pa"],
            "q_flutter_ci": fz["q_flutter_ci"],
            "flutter_mode": fz["mode"],
            "status": fz["status"],
            "bound": fz["bound"],
        }
    bands = ident.frf.band_checks
    point = {
        **record_condition(rec),
        "run_id": rec.run_id,
        "q_flutter_by_damping": by_damping,
        "q_flutter_pa": fp["q_flutter_pa"],
        "q_flutter_ci": fp["q_flutter_ci"],
        "flutter_status": fp["status"],
        "flutter_bound": fp["bound"],
        "flutter_mode": fp["mode"],
        "flutter_frequency_hz": fp["frequency_hz"],
        "damping_at_q": {f"{q:g}": damping_summary(sweep, q) for q in q_report},
        "coherence_min": finite(min(b["coherence_mean"] for b in bands)),
        "band_checks": bands,
        "fit": {
            k: ident.fit_report.get(k)
            for k in ("n_poles", "z", "chi2_per_dof", "consistent_with_noise")
        },
        "nonlinear_ratio": finite(ident.frf.nonlinear_ratio),
        "buffet": buffet_summary(ident, rec),
        "structural_damping": damping,
        "hold_bias_mode1_800pa": _hold_bias(st, ident.model, rec.config["run"]["dt"]),
        "wall_s_run": finite(rec.summary.get("wall_s")),
        "cpu_s_run": finite(rec.summary.get("cpu_s")),
        "inner_convergence": rec.summary.get("inner_convergence"),
        "mode_scale": [float(v) for v in rec.summary["mode_scale"]],
        "length": float(rec.summary["reference"]["length"]),
        "analysis_s": time.perf_counter() - t0,
    }
    return point, (ident, sweep, st)


class ThicknessReanalysis:
    """The FE re-analysis of a thickened shell in a run's modal coordinates.

    The identified aerodynamics is written in the coordinates of the run's modes
    (tau = 1). The skin thickened by ``tau`` is re-assembled (membrane stiffness
    ~ tau, bending ~ tau^3, the stiffeners and non-structural mass unchanged:
    :func:`fsi_core.cases.fairing.structure.thickened`) and projected on those
    modes (Rayleigh-Ritz, :func:`fsi_core.structure.thickness.project_structure`):
    full ``M(tau)``, ``K(tau)`` that go with the same aerodynamics, against the
    shortcut's ``tau I``, ``tau^3 diag(w^2)``. The projected frequencies are upper
    bounds of the re-analysed model's lowest ones (``frequencies_hz``).

    Built once per structure (assembly and one eigen-solve, ~10 s on the default
    model) from a run of our FE model at tau = 1; raises ``ConfigError`` for a
    Nastran structure (no FE matrices to re-assemble), a run at tau != 1, or a
    run whose mode frequencies are not this model's (the structure model changed
    since the run).
    """

    def __init__(self, rec):
        from fsi_core.config import ConfigError

        from .config import FairingStructureSettings
        from .structure import FairingAssembler, fairing_modal_model, fairing_modes

        source = dict(rec.config.get("structure") or {}).get("source", "fe")
        if source != "fe":
            raise ConfigError(
                f"run {rec.run_id}: structure.source = {source!r}: the FE "
                "re-analysis needs the fairing's own FE model ('fe')"
            )
        st = FairingStructureSettings.from_dict(dict(rec.config["structure"]), name="structure")
        if float(st.tau) != 1.0:
            raise ConfigError(
                f"run {rec.run_id}: structure.tau = {st.tau!r}: the re-analysis "
                "thickens a run made at tau = 1"
            )
        m = int(st.n_modes)
        self.base = st.model.replace(tau=1.0, n_modes=m)
        self.assembler = FairingAssembler(self.base)
        fe0 = self.assembler.fe_model(self.base)
        sol0 = fairing_modes(fe0, m)
        phi = np.array(sol0.shapes[:, :m])
        # the run's own modes: same frequencies, and each shape of the same sign
        f_run = np.asarray(rec.summary["mode_frequencies_hz"], dtype=float)
        if not np.allclose(sol0.frequencies_hz[:m], f_run, rtol=1e-6):
            raise ConfigError(
                f"run {rec.run_id}: its mode frequencies {f_run.tolist()} Hz are "
                f"not this FE model's {sol0.frequencies_hz[:m].tolist()} Hz: the "
                "structure model changed since the run"
            )
        run_shapes = fairing_modal_model(self.base).mode_shapes
        mine = fe0.translations(phi)
        sign = np.sign([float(np.sum(mine[i] * run_shapes[i])) for i in range(m)])
        self.basis = phi * np.where(sign == 0, 1.0, sign)[None, :]
        self._cache = {}

    def matrices(self, tau: float):
        """``(M(tau), K(tau))`` projected on the run's modes (``tau = 1``: ``I``, ``diag(w^2)``)."""
        from fsi_core.structure.thickness import project_structure

        from .structure import thickened

        tau = float(tau)
        if tau not in self._cache:
            fe = self.assembler.fe_model(thickened(self.base, tau))
            self._cache[tau] = project_structure(fe.M, fe.K, self.basis)
        return self._cache[tau]

    def structure(self, tau: float, damping: float = 0.0) -> ModalStructure:
        Mp, Kp = self.matrices(tau)
        return ModalStructure(
            Mp, Kp, damping_ratios=damping, meta={"thickness": "reanalysis", "tau": float(tau)}
        )

    def frequencies_hz(self, tau: float) -> list:
        return self.structure(tau).frequencies_hz.tolist()


def thickness_rows(
    rec,
    ident,
    taus,
    zetas,
    *,
    q_grid=Q_GRID,
    q_damping: float = 800.0,
    sweeps: dict | None = None,
    reanalysis: ThicknessReanalysis | None = None,
) -> list:
    """q_f per thickness factor and structural damping ratio, by the shortcut and the FE.

    One row per ``(method, tau, zeta)``: :func:`flutter_summary` of the sweep with
    the run's structure thickened by ``tau`` and damping ``zeta``, plus the per-mode
    decay rates at ``q_damping`` for ``zeta`` 0 and the structure's frequencies.
    ``method`` ``"shortcut"``: the paper's scaling (:func:`record_structure`);
    ``"reanalysis"`` (when ``reanalysis`` is given): the FE re-analysis projected on
    the run's modes (:class:`ThicknessReanalysis`). ``sweeps``: shortcut sweeps already
    made, keyed by ``(tau, zeta)``, reused as they are.
    """
    cond = record_condition(rec)
    rows = []
    methods = ("shortcut",) if reanalysis is None else ("shortcut", "reanalysis")
    for method in methods:
        for tau in taus:
            for z in zetas:
                sw = (sweeps or {}).get((tau, z)) if method == "shortcut" else None
                if sw is None:
                    st = (
                        record_structure(rec, z, tau)
                        if method == "shortcut"
                        else reanalysis.structure(tau, z)
                    )
                    sw = eigen_sweep(st, ident.model, q_grid, replicates=ident.replicates)
                row = {
                    "mach": cond["mach"],
                    "alpha": cond["alpha"],
                    "method": method,
                    "tau": tau,
                    "zeta": z,
                    **flutter_summary(sw.flutter),
                    "structure_frequencies_hz": sw.structure.frequencies_hz.tolist(),
                    "run_id": rec.run_id,
                }
                if z == 0.0:
                    row[f"damping_{q_damping:g}"] = damping_summary(sw, q_damping)
                rows.append(row)
    return rows


def _primary(points, c):
    """The identified point a free response at condition ``c`` is judged against: same
    Mach, alpha, thickness and mesh; the free response's time step if identified there,
    else the finest; then the first realisation."""
    match = [
        p
        for p in points
        if abs(p["mach"] - c["mach"]) < 1e-9
        and abs(p["alpha"] - c["alpha"]) < 1e-9
        and p["tau"] == c["tau"]
        and p["preset"] == c["preset"]
        and p["size_factor"] == c["size_factor"]
    ]
    return (
        min(match, key=lambda p: (abs(p["dt"] - c["dt"]) > 1e-12, p["dt"], p["seed"] or 0))
        if match
        else None
    )


def free_response_agreement(free_records, points, objs, n_samples: int) -> dict:
    """Free responses at identified conditions, judged with calibrated intervals, against the
    eigen route.

    ``free_records``: completed free-response records (others are skipped);
    ``points``, ``objs``: the :func:`analyse_record` results of the identification
    runs (``objs[i] = (identification, sweep, structure)`` of ``points[i]``).

    Each free response's delta per mode gets its interval from
    :func:`calibrate_decay` on the identified system at the run's q, with the
    buffet measured in the identification run, the run's own release, time step
    and length: ``delta - bias +- 2 stderr``. A decisive verdict (the interval
    excludes 0) agrees when its sign is the sign of the eigen route's delta at that
    q; ``fraction_class_equal`` also asks the eigen route's own interval to be
    decisive the same way.
    """
    from fsi_core.analysis.verdict import DEFAULT_K_SIGMA, mode_verdicts

    rows = []
    for rec in free_records:
        if rec.kind != "free_response" or getattr(rec, "status", "completed") != "completed":
            continue
        c = record_condition(rec)
        p = _primary(points, c)
        if p is None:
            continue
        ident, _, st = objs[points.index(p)]
        s = rec.summary
        q = c["q_run"]
        system = AeroelasticSystem(st.M, st.C, st.K, ident.model, q)
        eig = system.eigenvalues()
        eig = eig[eig.imag > 0]
        lam = [eig[np.argmin(np.abs(eig.imag - w))] for w in st.omega]
        eig_delta = [finite(damping_measures(v)["delta"]) for v in lam]
        d = p["damping_at_q"].get(f"{q:g}")
        eig_class = d["class"] if d else None
        qdot0 = np.asarray(s["release_qdot0"], dtype=float)
        dt, n = float(rec.config["run"]["dt"]), int(rec.config["run"]["n_steps"])
        delta = np.asarray(s.get("delta"), dtype=float)
        cal_rows, cls = [], []
        for i in range(st.n_modes):
            cal = calibrate_decay(
                system,
                ident.buffet_frequencies_hz,
                ident.buffet_csd_at(q),
                dt=dt,
                n_steps=n,
                mode=i,
                etadot0=qdot0,
                n_samples=n_samples,
                seed=i,
            )
            centre = delta[i] - cal.bias
            lo, hi = centre - DEFAULT_K_SIGMA * cal.stderr, centre + DEFAULT_K_SIGMA * cal.stderr
            cls.append(str(classify_interval(lo, hi)))
            cal_rows.append(
                {
                    "delta_ci": [finite(lo), finite(hi)],
                    "bias": finite(cal.bias),
                    "stderr": finite(cal.stderr),
                    "inflation": finite(cal.inflation),
                    "delta_model": finite(cal.delta_model),
                }
            )
        naive = list(mode_verdicts(s.get("class"), s.get("delta"), s.get("delta_stderr")))
        eci = d["delta_ci"] if d else None
        overlap = [
            None
            if eci is None or eci[i][0] is None
            else bool(
                cal_rows[i]["delta_ci"][0] <= eci[i][1] and eci[i][0] <= cal_rows[i]["delta_ci"][1]
            )
            for i in range(st.n_modes)
        ]
        rows.append(
            {
                "mach": c["mach"],
                "alpha": c["alpha"],
                "q": q,
                "run_id": rec.run_id,
                "predictor": rec.config["coupling"].get("predictor"),
                "release_eta": rec.config["run"].get("release_eta"),
                "identification_run": p["run_id"],
                "dt_free": c["dt"],
                "dt_identification": p["dt"],
                "free_delta": [finite(v) for v in delta],
                "free_class": cls,
                "calibrated": cal_rows,
                "free_class_naive": naive,
                "free_stderr_naive": s.get("delta_stderr"),
                "eigen_delta": eig_delta,
                "eigen_class": eig_class,
                "eigen_delta_ci": eci,
                "intervals_overlap": overlap,
            }
        )
    judged = [
        r for r in rows if r["predictor"] != "none"
    ]  # the held force is the bias check, not the check
    decisive = [
        (r, i)
        for r in judged
        for i, k in enumerate(r["free_class"])
        if k in ("convergent", "divergent")
    ]
    sign = [(r["free_class"][i] == "divergent") == (r["eigen_delta"][i] > 0) for r, i in decisive]
    equal = [
        r["eigen_class"] is not None and r["free_class"][i] == r["eigen_class"][i]
        for r, i in decisive
    ]
    ov = [v for r in judged for v in r["intervals_overlap"] if v is not None]
    same = [r for r in judged if abs(r["dt_free"] - r["dt_identification"]) < 1e-12]
    ov_same = [v for r in same for v in r["intervals_overlap"] if v is not None]
    mode1 = [(r, 0) for r in judged if r["free_class"][0] in ("convergent", "divergent")]
    sign1 = [(r["free_class"][0] == "divergent") == (r["eigen_delta"][0] > 0) for r, _ in mode1]
    return {
        "fraction": (float(np.mean(sign)) if sign else None),
        "n_decisive": len(decisive),
        "n_judged": sum(len(r["free_class"]) for r in judged),
        "fraction_class_equal": (float(np.mean(equal)) if equal else None),
        "fraction_intervals_overlap": (float(np.mean(ov)) if ov else None),
        "same_dt": {
            "n_runs": len(same),
            "fraction_intervals_overlap": (float(np.mean(ov_same)) if ov_same else None),
        },
        "mode1": {
            "fraction": (float(np.mean(sign1)) if sign1 else None),
            "n_decisive": len(mode1),
            "n_runs": len(judged),
        },
        "points": rows,
        "note": "free responses (lag-free predictor) of the dataset at identified conditions, "
        "every "
        "mode: delta - bias +- 2 stderr calibrated by Monte Carlo on the identified system at "
        "the run's q under the buffet measured in the identification run, with the run's "
        "release, step and length; a decisive verdict agrees when its sign is the sign of the "
        "eigen route's delta at that q; fraction_class_equal asks the eigen route's interval "
        "to be decisive the same way; fraction_intervals_overlap: the free response's calibrated "
        "interval and the eigen route's overlap (a quantitative check beyond the sign), also "
        "over the runs whose time step is the identification's (same_dt); runs "
        "with the held force (predictor none) are the coupling-bias check and are not counted"
        + ("" if rows else "; none in this dataset yet"),
    }
