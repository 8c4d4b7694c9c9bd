"""The fairing studies' run plan (the paper's Sections 4-6) and the reference dataset's run list.

Every fairing study of the paper and the shipped reference dataset are sweeps
of the ``"fairing"`` runner over flight conditions on the coarse preset. This
module holds them as sweep-spec dicts (the data layer's spec format,
``data/FORMAT.md``); :mod:`data.study` runs them into **one** working dataset,
so a condition needed by two studies is the same config, hence the same run
id, and runs once: e.g. Ma 0.6 / 800 Pa / 90 deg is a point of the stability
map, of Fig. 20 and the coarse grid of the grid study.

Studies (all at T = 220 K, beta = 0, coarse mesh, free response unless noted)

=============  ===============================================================
``reference``  the shipped dataset: forced motion at Mach {0.2, 0.4, 0.6,
               0.85} x alpha {0, 45, 90} deg, q = 800 Pa, plus a second dynamic
               pressure (500 Pa) at Ma 0.6 / 45 deg (scaling check); free
               responses at q = 800 Pa at the held-out conditions Mach {0.3,
               0.5, 0.7} x alpha {20, 45, 70}
``map``        Fig. 21: Mach {0.2, 0.3, ..., 0.8, 0.85} x alpha {0, 20, 45, 70,
               90}, q = 800 Pa (its alpha = 45 column is Fig. 18)
``fig17``      delta vs Mach at q = 600 Pa, alpha = 90 deg
``fig20``      delta vs q at Ma 0.6, alpha = 90: q = 400 ... 1200 Pa
``fig19``      delta vs q at Ma 0.4, alpha = 45: q = 400 ... 1200 Pa
``thickness``  Figs. 22-23: Ma 0.6, 600 Pa, 90 deg, tau 1.0 / 1.2 / 1.5 / 1.8
``grid``       Table 3 / Fig. 7: Ma 0.6, 800 Pa, 90 deg on size factors 1.26,
               1.0 (coarse), 0.79; plus coarse with 20 inner iterations
=============  ===============================================================

Flutter studies (issues 11 and 13): one **identification run** per (Mach,
alpha) gives the motion-induced GAF response H(i w)/q and the buffet spectrum
(:func:`fsi_core.analysis.identify_gaf_from_record`), so the flutter dynamic
pressure, the damping at every q and every thickness factor come from the
eigenvalues without another run (:func:`identification_run`):

=================  ===========================================================
``flutter_map``    Fig. 21 as q_f(Mach, alpha): identification runs at Mach
                   {0.2, ..., 0.85} x alpha {0, 20, 45, 70, 90}; the coarse
                   Mach grid {0.2, 0.4, 0.6, 0.8} first (``FLUTTER_MACHS_FIRST``)
``flutter_repeat`` the same identification with another multisine
                   realisation (``seed``) at ``REPEAT_POINTS``: reproducibility
``flutter_linear`` the same with twice the amplitude at ``LINEARITY_POINTS``
``flutter_grid``   the grid study at ``GRID_POINTS`` on size factors
                   ``FLUTTER_GRID_FACTORS`` (refinement ratio >= 1.5)
``flutter_timestep`` identification at ``TIMESTEP_POINTS`` with the time steps,
                   inner-iteration caps and inner solvers ``TIMESTEP_VARIANTS``
                   (issue 12's time-step and inner-convergence study)
``flutter_free``   free responses with the lag-free predictor and a large
                   release (``FREE_RELEASE_ETA`` and half it: an ensemble of
                   two and the linearity check) at ``FREE_POINTS``, and the
                   paper's held force at ``BIAS_POINTS`` (the coupling bias)
=================  ===========================================================
"""

from __future__ import annotations

import copy

__all__ = ["MACHS", "ALPHAS", "Q_SWEEP", "TAUS", "MAP_Q", "TEMPERATURE", "ORDER", "reference_points",
           "study_specs", "select", "cost_weight", "identification_run", "identification_bands",
           "flutter_specs", "FLUTTER_ORDER", "MODE_FREQUENCIES_HZ", "TIMESTEP_POINTS",
           "TIMESTEP_VARIANTS"]

#: Mach numbers of the studies (the paper's band 0.2-0.85 in steps of 0.1).
MACHS = [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.85]
ALPHAS = [0.0, 20.0, 45.0, 70.0, 90.0]
Q_SWEEP = [400.0, 600.0, 800.0, 1000.0, 1200.0]
TAUS = [1.0, 1.2, 1.5, 1.8]
MAP_Q = 800.0
TEMPERATURE = 220.0
#: Forced-motion training grid of the reference dataset and the held-out free responses.
TRAIN_MACHS = [0.2, 0.4, 0.6, 0.85]
TRAIN_ALPHAS = [0.0, 45.0, 90.0]
HELD_OUT = [(m, a) for m in (0.3, 0.5, 0.7) for a in (20.0, 45.0, 70.0)]
SCALING_POINT = (0.6, 45.0, 500.0)
#: Grid study: condition and size factors (coarse = 1; each step ~2x the near-field cells).
GRID_CONDITION = (0.6, 800.0, 90.0)
GRID_FACTORS = [1.26, 1.0, 0.79]

ORDER = ("reference", "map", "fig17", "fig20", "fig19", "thickness", "grid")


def _base(kind: str = "free_response") -> dict:
    return {
        "mesh": {"preset": "coarse"},
        "flight": {"temperature": TEMPERATURE, "beta_deg": 0.0},
        "run": {"kind": kind},
    }


def _spec(name: str, description: str, points: list[dict], base: dict | None = None) -> dict:
    return {
        "sweep": {"name": name, "runner": "fairing", "description": description},
        "base": base or _base(),
        "points": points,
    }


def _p(mach, alpha, q, **extra) -> dict:
    return {"mach": float(mach), "alpha_deg": float(alpha), "q_dyn": float(q), **extra}


def reference_points() -> dict:
    """The reference run list built from the constants above (a test checks it equals the TOML)."""
    pts = [_p(m, a, MAP_Q, kind="forced_motion") for m in TRAIN_MACHS for a in TRAIN_ALPHAS]
    pts.append(_p(*SCALING_POINT[:2], SCALING_POINT[2], kind="forced_motion"))
    pts += [_p(m, a, MAP_Q, kind="free_response") for m, a in HELD_OUT]
    return _spec(
        "fairing_reference",
        "reference dataset: forced motion (all modes) on a Mach x alpha grid, a second q for the "
        "scaling check, free responses at held-out conditions; coarse mesh",
        pts,
        base={
            "mesh": {"preset": "coarse"},
            "flight": {"temperature": TEMPERATURE, "beta_deg": 0.0},
        },
    )


def study_specs() -> dict:
    """All study specs by name (see the module docstring)."""
    g_m, g_q, g_a = GRID_CONDITION
    grid_pts = [_p(g_m, g_a, g_q, **{"mesh.size_factor": f}) for f in GRID_FACTORS if f != 1.0]
    grid_pts += [_p(g_m, g_a, g_q), _p(g_m, g_a, g_q, **{"solver.time.inner_iterations": 20})]
    return {
        "reference": reference_points(),
        "map": _spec(
            "fairing_map",
            "Fig. 21 safe/critical/dangerous map, q = 800 Pa",
            [_p(m, a, MAP_Q) for m in MACHS for a in ALPHAS],
        ),
        "fig17": _spec(
            "fairing_fig17",
            "Fig. 17 delta vs Mach, q = 600 Pa, alpha = 90 deg",
            [_p(m, 90.0, 600.0) for m in MACHS],
        ),
        "fig20": _spec(
            "fairing_fig20",
            "Fig. 20 delta vs q, Ma 0.6, alpha = 90 deg",
            [_p(0.6, 90.0, q) for q in Q_SWEEP],
        ),
        "fig19": _spec(
            "fairing_fig19",
            "Fig. 19 delta vs q, Ma 0.4, alpha = 45 deg",
            [_p(0.4, 45.0, q) for q in Q_SWEEP],
        ),
        "thickness": _spec(
            "fairing_thickness",
            "Figs. 22-23 thickness factor, Ma 0.6, 600 Pa, 90 deg",
            [_p(0.6, 90.0, 600.0, tau=t) for t in TAUS],
        ),
        "grid": _spec(
            "fairing_grid", "Table 3 / Fig. 7 grid study, Ma 0.6, 800 Pa, 90 deg", grid_pts
        ),
    }


def _copy(spec):
    return copy.deepcopy(spec) if isinstance(spec, dict) else spec


# ---------------------------------------------------------------------------
# Flutter studies: identification runs
# ---------------------------------------------------------------------------

#: The default half-shell's first four elastic frequencies [Hz] (benchmarks/results/fairing_modes.json).
MODE_FREQUENCIES_HZ = (2.233, 5.946, 8.448, 11.764)
#: Band of full excitation power around each mode, as factors of its frequency: low enough
#: to bracket the mode below, high enough to hold it at every thickness factor of the
#: studies (the paper's shortcut raises every frequency by tau: x 1.8 at tau = 1.8).
IDENT_BAND_FACTORS = (0.7, 1.9)
#: Floor lines (at FLOOR_LEVEL of the band amplitude) over this range [Hz], so the rational
#: fit is constrained between and beyond the mode bands.
IDENT_FLOOR_HZ = (0.25, 25.0)
IDENT_FLOOR_LEVEL = 0.2
#: Multisine period [s] (line spacing 0.25 Hz, four inputs zippered: 1 Hz per input) and the
#: number of periods recorded (the first is the raised-cosine start-up, discarded).
IDENT_PERIOD_S = 4.0
IDENT_PERIODS = 5
#: Peak physical displacement per mode [m] of the identification motion.
IDENT_DISPLACEMENT = 0.05
#: Identification studies' points.
FLUTTER_MACHS_FIRST = [0.2, 0.4, 0.6, 0.8]
REPEAT_POINTS = [(0.4, 45.0), (0.6, 90.0), (0.8, 70.0), (0.6, 0.0), (0.2, 90.0), (0.6, 45.0)]
LINEARITY_POINTS = [(0.6, 90.0), (0.4, 45.0)]
GRID_POINTS = [(0.4, 45.0), (0.6, 90.0), (0.8, 70.0)]
#: Size factors of the flutter grid study: coarse, medium (h ratio 1.59), fine (1.58 again).
FLUTTER_GRID_FACTORS = [1.0, 0.63, 0.4]
#: Free responses: released at 1 % of the fairing length per unit mode scale (10x the old
#: default) and at half that (an ensemble of two, and the amplitude-linearity check), with
#: the lag-free force predictor. Twice the release is out of reach: the four modes released
#: at 2 % reach the default amplitude limit (0.45 m) within 0.2 s, before any growth shows
#: (measured at Ma 0.6 / 90 and Ma 0.8 / 70 deg).
FREE_RELEASE_ETA = 1e-2
FREE_POINTS = [(0.4, 45.0), (0.6, 90.0), (0.8, 70.0), (0.2, 0.0), (0.6, 0.0), (0.2, 90.0)]
BIAS_POINTS = [(0.6, 90.0), (0.4, 45.0)]
#: Time-step / inner-convergence study of the identification (issue 12): the condition where the
#: free-response decay rate moved with the step, and the variants (dt [s], inner-iteration cap,
#: inner solver; None = the preset's).
TIMESTEP_POINTS = [(0.2, 90.0)]
TIMESTEP_VARIANTS = [(0.01, None, None), (0.005, None, None), (0.0025, None, None),
                     (0.005, 20, None), (0.005, 40, None), (0.005, None, "newton_krylov"),
                     (0.01, None, "newton_krylov")]
FLUTTER_ORDER = ("flutter_map", "flutter_repeat", "flutter_linear", "flutter_grid", "flutter_free",
                 "flutter_timestep")


def identification_bands(frequencies_hz=MODE_FREQUENCIES_HZ, factors=IDENT_BAND_FACTORS) -> list:
    """``[[f_low, f_high], ...]`` of full excitation power, one band per mode."""
    lo, hi = factors
    return [[round(lo * f, 4), round(hi * f, 4)] for f in frequencies_hz]


def identification_run(*, period_s: float = IDENT_PERIOD_S, n_periods: int = IDENT_PERIODS,
                       displacement: float = IDENT_DISPLACEMENT, seed: int = 1, dt: float = 0.005,
                       frequencies_hz=MODE_FREQUENCIES_HZ) -> dict:
    """The ``run`` section of one identification run (forced periodic multisine, all modes).

    ``n_periods`` periods of ``period_s`` (the first is the start-up ramp) at time
    step ``dt``; every mode driven at once on its own lines (zippered), power in a band
    around each mode (:data:`IDENT_BAND_FACTORS`) and a floor over :data:`IDENT_FLOOR_HZ`.
    """
    steps = period_s / dt
    if abs(steps - round(steps)) > 1e-9 * steps:
        raise ValueError(f"period_s = {period_s!r}: not a whole number of steps of dt = {dt!r}")
    return {
        "kind": "forced_motion", "dt": float(dt), "n_steps": int(round(steps)) * int(n_periods),
        "excitation": {"signal": "periodic_multisine", "period_s": float(period_s),
                       "displacement": float(displacement),
                       "bands_hz": identification_bands(frequencies_hz),
                       "band_hz": list(IDENT_FLOOR_HZ), "floor_level": IDENT_FLOOR_LEVEL,
                       "ramp_periods": 1.0, "seed": int(seed)},
    }


def _ident_base(**run) -> dict:
    return {"mesh": {"preset": "coarse"}, "flight": {"temperature": TEMPERATURE, "beta_deg": 0.0},
            "run": identification_run(**run)}


def flutter_specs(machs=MACHS) -> dict:
    """The flutter studies' sweep specs by name (see the module docstring)."""
    ma = [_p(m, a, MAP_Q) for m in machs for a in ALPHAS]
    first = [p for p in ma if p["mach"] in FLUTTER_MACHS_FIRST]
    rest = [p for p in ma if p["mach"] not in FLUTTER_MACHS_FIRST]
    free_base = {"mesh": {"preset": "coarse"}, "flight": {"temperature": TEMPERATURE, "beta_deg": 0.0},
                 "coupling": {"predictor": "force_linear"},
                 "run": {"kind": "free_response", "release_eta": FREE_RELEASE_ETA}}
    free = [_p(m, a, MAP_Q, **{"run.release_eta": k * FREE_RELEASE_ETA})
            for m, a in FREE_POINTS for k in (0.5, 1.0)]
    free += [_p(m, a, MAP_Q, **{"coupling.predictor": "none"}) for m, a in BIAS_POINTS]
    step = []
    for m, a in TIMESTEP_POINTS:
        for dt, inner, solver in TIMESTEP_VARIANTS:
            extra = {}
            if dt != 0.005:
                extra = {"run.dt": dt, "run.n_steps": int(round(IDENT_PERIOD_S / dt)) * IDENT_PERIODS}
            if inner is not None:
                extra["solver.time.inner_iterations"] = inner
            if solver is not None:
                extra["solver.time.inner_solver"] = solver
            step.append(_p(m, a, MAP_Q, **extra))
    return {
        "flutter_map": _spec("fairing_flutter_map", "identification runs on the Fig. 21 grid, q = 800 Pa "
                             "(coarse Mach grid first)", first + rest, base=_ident_base()),
        "flutter_repeat": _spec("fairing_flutter_repeat", "identification with a second multisine "
                                "realisation (reproducibility)",
                                [_p(m, a, MAP_Q) for m, a in REPEAT_POINTS], base=_ident_base(seed=2)),
        "flutter_linear": _spec("fairing_flutter_linear", "identification at twice the amplitude "
                                "(linearity)", [_p(m, a, MAP_Q) for m, a in LINEARITY_POINTS],
                                base=_ident_base(displacement=2 * IDENT_DISPLACEMENT)),
        "flutter_grid": _spec("fairing_flutter_grid", "identification on finer meshes (grid study)",
                              [_p(m, a, MAP_Q, **{"mesh.size_factor": f}) for m, a in GRID_POINTS
                               for f in FLUTTER_GRID_FACTORS if f != 1.0], base=_ident_base()),
        "flutter_free": _spec("fairing_flutter_free", "free responses (lag-free predictor, large "
                              "release, two signs) and the held-force coupling bias", free,
                              base=free_base),
        "flutter_timestep": _spec("fairing_flutter_timestep", "identification at time steps "
                                  "0.01 / 0.005 / 0.0025 s, with 20 and 40 inner iterations and "
                                  "with Newton-Krylov (time-step and inner-convergence study)", step, base=_ident_base()),
    }


#: Physical steps of the reference run of :func:`cost_weight`: one coarse identification run.
REFERENCE_STEPS = int(round(IDENT_PERIOD_S / 0.005)) * IDENT_PERIODS


def cost_weight(cfg: dict) -> float:
    """Cost relative to one coarse identification run (10 inner iterations, 4000 steps).

    Near-field cells ~ size_factor^-3 (the far field, ~40 % of a coarse mesh, is not
    refined), inner iterations + 1 residual evaluations per step, and physical steps.
    """
    from .mesh import PRESETS

    m = cfg["mesh"]
    f = m["size_factor"] if m.get("size_factor") is not None else PRESETS[m["preset"]]
    inner = cfg["solver"]["time"]["inner_iterations"]
    steps = cfg["run"].get("n_steps") or REFERENCE_STEPS
    return (0.4 + 0.6 * f**-3) * (inner + 1) / 11.0 * float(steps) / REFERENCE_STEPS


def select(spec, machs=None, alphas=None):
    """The spec with only its points at the given Mach numbers / angles (``None``: all).

    The run ids do not change (they come from each run's config), so a selected
    sweep fills the same dataset as the whole one.
    """
    if machs is None and alphas is None:
        return _copy(spec)
    if not isinstance(spec, dict):
        raise TypeError(f"{spec!r}: only the studies' point lists (spec dicts) can be selected")
    out = _copy(spec)
    out["points"] = [
        pt
        for pt in spec["points"]
        if (machs is None or any(abs(pt["mach"] - m) < 1e-9 for m in machs))
        and (alphas is None or any(abs(pt["alpha_deg"] - a) < 1e-9 for a in alphas))
    ]
    return out
