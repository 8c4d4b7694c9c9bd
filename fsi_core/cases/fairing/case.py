"""The fairing FSI case (paper Sections 3-6): one coupled run -> RunRecord.

``run(config) -> RunRecord`` runs one coupled CFD-CSD simulation of the
falling half-shell fairing: the CFD mesh of :mod:`fsi_core.cases.fairing.mesh`
(baffle in a 50 m sphere), a free-free modal model - our FE model of
:mod:`fsi_core.cases.fairing.structure` (first four elastic modes) or the user's
Nastran normal-modes solution (``structure.source = "nastran"``) - and the
coupling loop of :func:`fsi_core.coupling.run.run_coupled` (TPS interface,
mesh deformation, weak RK4 coupling), with a run procedure and solver settings
chosen once for every flight condition. The data layer knows it as the runner
``"fairing"`` (``data/runners.py``); :func:`resolve_config` (also
``run.resolve_config``) fills every default, so the run id covers them.

Config
------
The typed :class:`~fsi_core.cases.fairing.config.FairingConfig`: sections
``flight``, ``structure``, ``mesh``, ``solver``, ``interface``, ``coupling``,
``analysis``, ``run``, ``output`` (plus ``runner`` and ``meta``). The case's
defaults - Euler equations with slip walls, Roe with the Venkatakrishnan limiter
at K = 0.05, dual time stepping with 10 inner LU-SGS iterations, reference area
``pi R^2`` / length ``L`` / point ``(L/2, 0, 0)``, monitor point ``(L, 0, R)``,
the run procedure (150 steady iterations, 60 frozen steps, 1000 steps of
0.005 s, release ``eta0 = 1e-3``, forced motion by random multisines in
0.2-20 Hz at 0.02 m) - are stated, with their reasons, in
:mod:`fsi_core.cases.fairing.config` ("Defaults policy").

A Nastran model
---------------
``structure = {source = "nastran", nastran = {bdf = "...", results = "...",
modes = [...], units = {length = "mm", mass = "t"}}, geometry = {...}}``
(:class:`fsi_core.structure.nastran.NastranSource`): the files enter the run id
by their content hash, not their path; tau is applied by the paper's shortcut
(the FE re-analysis needs our FE model). The model's grid points must lie on the
fairing's wall (the CFD mesh is built on ``structure.geometry``, in the
fairing's axes: x from the nose tip to the base, half-shell in y <= 0):
:func:`structure_wall_fit` checks it before a run. The record's
``summary["structure"]`` names the files and hashes, units, the Nastran modes
used and their frequencies.

Reference quantities (coefficients ``cd``, ``cl``, ``cm``)
----------------------------------------------------------
``cd`` is the force along the flow direction ``d``, ``cl`` along ``(-sin a,
cos a, 0)``, ``cm`` the moment about +z over ``q S L`` (the wind axes of the
project's Interfaces documentation, *Conventions*), all averaged over the judging window.
"""

from __future__ import annotations

import copy
import logging
import time
from pathlib import Path

import numpy as np

from ...cfd.gas import FlightCondition, GasModel
from ...config import ConfigError
from ...coupling.record import RunRecord
from .config import (
    ESSENTIAL_HISTORIES,
    FLIGHT_DEFAULTS,
    RANGES,
    SECTIONS,
    FairingConfig,
    FairingStructureSettings,
    fairing_flight,
    monitor_point,
    resolve,
)

__all__ = [
    "FlightCondition",
    "FLIGHT_DEFAULTS",
    "fairing_flight",
    "TABLE2",
    "table2",
    "FairingCase",
    "FairingConfig",
    "monitor_point",
    "default_config",
    "resolve_config",
    "run",
    "structure_model",
    "structure_wall_fit",
    "write_structure_snapshots",
    "RANGES",
    "SECTIONS",
    "ESSENTIAL_HISTORIES",
]

log = logging.getLogger(__name__)


#: Working conditions of Table 2 of the paper (angle of attack 0; Figs. 10-13 also use 70 and 90).
TABLE2 = {
    1: fairing_flight({"mach": 0.5, "q_dyn": 700.0, "temperature": 218.6}),
    2: fairing_flight({"mach": 0.6, "q_dyn": 1000.0, "temperature": 220.0}),
}


def table2(condition: int, alpha_deg: float = 0.0, beta_deg: float = 0.0) -> dict:
    """The ``flight`` section of working condition 1 or 2 of Table 2 at the given angles."""
    if condition not in TABLE2:
        raise ConfigError(
            f"condition = {condition!r}: Table 2 has working conditions {sorted(TABLE2)}"
        )
    return (
        TABLE2[condition]
        .replace(alpha_deg=float(alpha_deg), beta_deg=float(beta_deg))
        .record_dict()
    )


def default_config() -> dict:
    """A complete fairing config at the defaults (Table 2 working condition 1, alpha = 0)."""
    return resolve_config({"flight": table2(1)})


def resolve_config(config: dict) -> dict:
    """Every default of a fairing run filled in (idempotent); invalid input raises ConfigError.

    ``FairingConfig.from_dict(config).to_dict()`` with the case's defaults
    (:mod:`fsi_core.cases.fairing.config`). Accepts the data layer's top-level
    ``"runner"`` entry (kept as given) and a free-form ``"meta"`` table; any other
    top-level key must be one of :data:`SECTIONS`.
    """
    return resolve(config)


# ---------------------------------------------------------------------------
# The case
# ---------------------------------------------------------------------------


def structure_model(structure):
    """The modal model of a resolved ``structure`` section (tau applied per ``thickness``).

    ``structure`` is the section's table or a
    :class:`~fsi_core.cases.fairing.config.FairingStructureSettings`. Returns
    ``(model, info)``: the :class:`~fsi_core.structure.modal.ModalModel` with
    ``n_modes`` elastic modes and a dict of provenance (the record's
    ``summary["structure"]``): for our FE model the method and mass, for a Nastran
    source the files and their hashes, the units, the Nastran modes used and the
    normalisation; the frequencies (at the run's tau) for both.
    """
    from ...structure.thickness import scale_thickness
    from .structure import fairing_modal_model

    st = structure
    if not isinstance(st, FairingStructureSettings):
        st = FairingStructureSettings.from_dict(dict(structure), name="structure")
    tau = float(st.tau)
    if st.source == "nastran":
        full = st.nastran.model()
        if st.n_modes > full.n_modes:
            raise ConfigError(
                f"structure.n_modes = {st.n_modes}: the Nastran model has only {full.n_modes} "
                f"elastic modes (modes {full.metadata['nastran_modes']} at or above "
                f"rigid_tol_hz = {st.nastran.rigid_tol_hz!r} Hz)"
            )
        model = full.select(range(st.n_modes))
        if tau != 1.0:
            model = scale_thickness(model, tau)
        meta = full.metadata
        info = {
            "source": "nastran",
            "bdf": meta["bdf"],
            "bdf_includes": meta["bdf_includes"],
            "results": meta["results"],
            "subcase": meta["subcase"],
            "units": meta["units"],
            "nastran_modes": meta["nastran_modes"][: st.n_modes],
            "normalisation": meta["normalisation"],
            "frequencies_hz_tau1": full.frequencies_hz[: st.n_modes].tolist(),
            "damping_ratio": st.nastran.damping_ratio,
            "thickness": "shortcut",
            "tau": tau,
            "frequencies_hz": model.frequencies_hz.tolist(),
        }
        return model, info
    base = st.model.replace(tau=1.0, n_modes=st.n_modes)
    if st.thickness == "reanalysis" and tau != 1.0:
        model = fairing_modal_model(base.replace(tau=tau))
    else:
        model = fairing_modal_model(base)
        if tau != 1.0:
            model = scale_thickness(model, tau)
    info = {
        "source": "fe",
        "thickness": st.thickness,
        "tau": tau,
        "mass_kg": model.metadata.get("mass_kg"),
        "frequencies_hz": model.frequencies_hz.tolist(),
    }
    return model, info


#: Fit of the structural nodes to the CFD wall (:func:`structure_wall_fit`): the largest gap
#: allowed, in units of a sampling spacing ``h``. On a triangulated surface a point lies within
#: about the centroid spacing of a face centre (both ~ edge / sqrt(3)), so a model on the wall
#: stays near 1 (0.47 measured for our FE model on the tiny mesh: 0.456 m against h = 0.482 m);
#: the failures the check is for - another length unit (x 1000), another origin or axes (metres
#: off), a model of a part of the shell - are off by far more.
WALL_FIT_SPACINGS = 2.0


def structure_wall_fit(model, mesh, patches) -> dict:
    """How the structural nodes sit on the CFD wall; raises ConfigError when they do not.

    The TPS interface interpolates the mode shapes from the structural nodes to the
    wall-face centres of ``patches`` (and its transpose carries the loads back), which
    is valid only where both sample the same surface:

    * every structural node lies within ``WALL_FIT_SPACINGS h_wall`` of a wall-face
      centre, ``h_wall`` the wall's coarsest sampling (the largest nearest-neighbour
      distance of its face centres: the wall is the mesh's, so it has no outliers);
    * every wall-face centre lies within ``WALL_FIT_SPACINGS max(h_wall, h_node)`` of a
      structural node, ``h_node`` the 95th percentile of the nodes' nearest-neighbour
      distances (a coarser structural model leaves wider gaps for the TPS to bridge; a
      part of the wall that the model does not cover would be extrapolation).

    Returns the figures (metres): ``max_node_to_wall``, ``max_wall_to_node``,
    ``node_spacing``, ``wall_spacing``, ``tolerance`` (on-wall) and ``cover_tolerance``.
    """
    from scipy.spatial import cKDTree

    faces = mesh.faces_of(list(patches))
    xs = np.asarray(model.node_coords, dtype=float)
    # a baffle's faces come in pairs (one per side) at one centre: sample the surface once
    xw = np.unique(np.asarray(mesh.face_centre[faces], dtype=float).round(9), axis=0)
    if xw.shape[0] < 2 or xs.shape[0] < 2:
        raise ConfigError(
            f"structure: {xs.shape[0]} structural node(s) and {xw.shape[0]} wall face(s) on "
            f"{list(patches)}: the interface needs at least 2 of each"
        )
    tw, ts = cKDTree(xw), cKDTree(xs)
    d_node, i_face = tw.query(xs)
    d_wall, _ = ts.query(xw)
    h_node = float(np.quantile(ts.query(xs, k=2)[0][:, 1], 0.95))
    h_wall = float(tw.query(xw, k=2)[0][:, 1].max())
    tol = WALL_FIT_SPACINGS * h_wall
    tol_cover = WALL_FIT_SPACINGS * max(h_node, h_wall)
    fit = {
        "max_node_to_wall": float(d_node.max()),
        "max_wall_to_node": float(d_wall.max()),
        "node_spacing": h_node,
        "wall_spacing": h_wall,
        "tolerance": tol,
        "cover_tolerance": tol_cover,
    }
    hint = (
        "check the model's length unit (structure.nastran.units) and that it uses the "
        "fairing's axes (x from the nose tip to the base, half-shell in y <= 0) and the "
        "geometry of structure.geometry"
    )
    if fit["max_node_to_wall"] > tol:
        k = int(np.argmax(d_node))
        raise ConfigError(
            f"structure: node {int(model.node_ids[k])} at {xs[k].round(4).tolist()} is "
            f"{d_node[k]:.4g} m from the CFD wall {list(patches)} (tolerance {tol:.3g} m = "
            f"{WALL_FIT_SPACINGS:g} x the wall's face spacing); {hint}"
        )
    if fit["max_wall_to_node"] > tol_cover:
        k = int(np.argmax(d_wall))
        raise ConfigError(
            f"structure: the CFD wall {list(patches)} at {xw[k].round(4).tolist()} is "
            f"{d_wall[k]:.4g} m from the nearest structural node (tolerance "
            f"{tol_cover:.3g} m): the model does not cover the wall; {hint}"
        )
    return fit


class FairingCase:
    """The pieces of one fairing run: resolved config, CFD mesh, modal model.

    Parameters
    ----------
    config : dict
        A (partial) fairing config; resolved with :func:`resolve_config`.
    mesh, model : optional
        Prebuilt mesh / modal model (e.g. shared between runs of a script);
        by default they are built (and cached on disk) from the config.

    Examples
    --------
    >>> case = FairingCase({"flight": table2(2, alpha_deg=90.0)})  # doctest: +SKIP
    >>> record = case.run()                                          # doctest: +SKIP
    """

    def __init__(self, config: dict, *, mesh=None, model=None):
        from .mesh import fairing_mesh

        #: the typed config (:class:`~fsi_core.cases.fairing.config.FairingConfig`)
        self.settings = FairingConfig.from_dict(config, name="config")
        #: the resolved config (the record's ``config``)
        self.config = self.settings.to_dict()
        c = self.config
        self.flight = self.settings.flight
        #: the CFD's gas: the flight condition's derived state uses the same constants
        self.gas = GasModel(c["solver"]["gas"]["gamma"], c["solver"]["gas"]["gas_constant"])
        t0 = time.perf_counter()
        if model is None:
            model, self.model_info = structure_model(self.settings.structure)
        else:  # the caller's model: the record says so (its config's structure was not built)
            self.model_info = {
                "source": "given to FairingCase",
                "frequencies_hz": model.frequencies_hz.tolist(),
            }
        self.model = model
        self.model_s = time.perf_counter() - t0
        self.geometry = self.settings.structure.fairing_geometry
        self.mesh_settings = self.settings.mesh
        t0 = time.perf_counter()
        self.mesh = mesh if mesh is not None else fairing_mesh(self.mesh_settings)
        self.mesh_s = time.perf_counter() - t0
        #: the structural nodes on the CFD wall (:func:`structure_wall_fit`; raises if not;
        #: None for a run in vacuo, ``interface.load_patches = []``)
        patches = self.settings.interface.load_patches
        self.wall_fit = (
            structure_wall_fit(self.model, self.mesh, ("fairing",) if patches is None else patches)
            if patches is None or len(patches)
            else None
        )

    # -- coupling case ---------------------------------------------------------
    def release_velocity(self) -> np.ndarray:
        """``qdot0_i = eta0 omega_i L / s_i`` (the defaults policy of
        :mod:`~fsi_core.cases.fairing.config`), or the config's ``run.qdot0``."""
        from ...coupling.interface import mode_scale

        r = self.config["run"]
        if r["release_eta"] is None:
            return np.asarray(r["qdot0"], dtype=float)
        L = self.config["solver"]["reference"]["length"]
        return r["release_eta"] * self.model.omega * L / mode_scale(self.model)

    def case_config(self, *, directory=None, checkpoint_every: int = 0, show_progress=None) -> dict:
        """The :class:`fsi_core.coupling.settings.CaseConfig` table of this run."""
        c = self.config
        run_d = {k: v for k, v in c["run"].items() if k != "release_eta"}
        if c["run"]["release_eta"] is not None:
            run_d["qdot0"] = self.release_velocity().tolist()
        run_d.update(
            directory=None if directory is None else str(directory),
            checkpoint_every=int(checkpoint_every),
            show_progress=show_progress,
        )
        solver = copy.deepcopy(c["solver"])
        out = c["output"]
        if out["flow_every"]:
            solver["output"] = {
                "directory": str(Path(out["directory"]) / "flow"),
                "vtk_every": int(out["flow_every"]),
            }
        return {
            "flight": c["flight"],
            "mesh": {"preset": c["mesh"]["preset"]},
            "structure": {
                "builder": "fsi_core.cases.fairing.case:structure_model",
                "tau": 1.0,
                "n_modes": c["structure"]["n_modes"],
            },
            "solver": solver,
            "interface": c["interface"],
            "coupling": c["coupling"],
            "run": run_d,
            "analysis": c["analysis"],
        }

    def run(self, *, directory=None, checkpoint_every: int = 0, show_progress=None) -> RunRecord:
        """Run the case; returns the RunRecord (config = the resolved fairing config).

        ``directory`` keeps coupled checkpoints (every ``checkpoint_every``
        steps; a run with a checkpoint there resumes) and the state of a
        divergent run; these execution options are not part of the run's
        identity.
        """
        from ...coupling.run import run_coupled

        t0 = time.perf_counter()
        rec = run_coupled(
            self.mesh,
            self.model,
            self.case_config(
                directory=directory, checkpoint_every=checkpoint_every, show_progress=show_progress
            ),
        )
        coupled_s = float(rec.summary.get("wall_s", time.perf_counter() - t0))
        t1 = time.perf_counter()
        self._finish(rec)
        post = time.perf_counter() - t1
        rec.summary["case_s"] = {
            "mesh": self.mesh_s,
            "model": self.model_s,
            "coupled": coupled_s,
            "post": post,
        }
        rec.summary["wall_s"] = self.mesh_s + self.model_s + (time.perf_counter() - t0)
        return rec

    def _finish(self, rec: RunRecord) -> None:
        """Fairing summary: PSD of the monitor point, mesh/structure provenance, snapshots."""
        from ...analysis import AnalysisError, dominant_frequency, psd

        c = self.config
        rec.config = copy.deepcopy(c)
        s = dict(rec.summary)
        s["flight_derived"] = self.flight.derived(self.gas)
        s["reynolds"] = self.flight.reynolds(c["solver"]["reference"]["length"], self.gas)
        s["reference"] = {
            **s.get("reference", {}),
            "moment_point": c["solver"]["reference"]["point"],
            "area_definition": "pi R^2 (base circle)",
            "length_definition": "fairing length L",
        }
        s["mesh"] = {
            "n_cells": int(self.mesh.n_cells),
            "n_nodes": int(self.mesh.n_nodes),
            "sizes": self.mesh_settings.sizes(),
        }
        s["structure"] = {
            **self.model_info,
            "n_structural_nodes": int(self.model.n_nodes),
            "wall_fit": self.wall_fit,
        }
        if rec.kind == "free_response":
            s["release_qdot0"] = self.release_velocity().tolist()
        h = rec.histories
        if "monitor_displacement" in h and h["t"].shape[0] >= 16:
            t, x = h["t"], h["monitor_displacement"]
            t0 = s.get("window", [0.0])[0]
            sel = t >= t0
            try:
                spectra = [psd(t[sel], x[sel, k]) for k in range(3)]
                f = spectra[0][0]
                s["monitor_psd"] = {
                    "frequency_hz": f.tolist(),
                    "psd": [p[1].tolist() for p in spectra],
                    "components": ["x", "y", "z"],
                    "units": "m^2/Hz",
                    "window": [float(t[sel][0]), float(t[sel][-1])],
                }
                s["monitor_frequency_hz"] = [
                    dominant_frequency(t[sel], x[sel, k]) for k in range(3)
                ]
            except (AnalysisError, ValueError) as exc:
                s["monitor_psd"] = {"error": str(exc)}
        out = c["output"]
        if out["structure_snapshots"] and "q" in h and h["q"].shape[0] > 2:
            try:
                s["snapshots"] = write_structure_snapshots(
                    Path(out["directory"]) / "structure",
                    self.model,
                    self._structure_mesh(),
                    h["t"],
                    h["q"],
                    n_frames=int(out["structure_snapshots"]),
                    scale=out["snapshot_scale"],
                    frequency_hz=float(self.model.frequencies_hz[out["snapshot_mode"] - 1]),
                )
            except (OSError, ConfigError) as exc:
                s["snapshots"] = {"error": f"{type(exc).__name__}: {exc}"}
        if out["flow_every"]:
            s["flow_snapshots"] = str(Path(out["directory"]) / "flow")
        if out["histories"] == "essential":
            rec.histories = {k: v for k, v in rec.histories.items() if k in ESSENTIAL_HISTORIES}
        rec.summary = s

    def _structure_mesh(self):
        """The structural shell mesh the modal model lives on (regenerated; nodes checked)."""
        from .geometry import mesh_half_shell

        st = self.settings.structure.model  # FE source only (FairingConfig refuses the others)
        shell = mesh_half_shell(st.geometry, st.mesh_size)
        if shell.nodes.shape != self.model.node_coords.shape or not np.allclose(
            shell.nodes, self.model.node_coords, atol=1e-9 * st.geometry.total_length
        ):
            raise ConfigError(
                "structure snapshots: the regenerated shell mesh does not match the modal "
                "model's nodes (structure mesh changed?)"
            )
        return shell


def write_structure_snapshots(
    directory,
    model,
    shell,
    t,
    q,
    *,
    n_frames: int = 9,
    scale=None,
    frequency_hz: float | None = None,
) -> dict:
    """Deformed structure over the last cycle of the response (Fig. 15), as a VTU series + PVD.

    Frames at ``t_end - T + k T / n_frames``, ``k = 1..n_frames`` (1/9 T ... T
    for 9 frames) with ``T = 1 / frequency_hz`` (default: mode 1), ``q``
    linearly interpolated in time; the physical displacement ``z = Phi q``
    (Eq. 6) is stored as the point field ``displacement`` and the points are
    moved by ``scale * z`` (default: a scale that makes the largest
    displacement 5 % of the fairing length, for visibility; the factor is in
    the returned dict and the field is unscaled).
    """
    import meshio

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    f = float(model.frequencies_hz[0]) if frequency_hz is None else float(frequency_hz)
    period = 1.0 / f
    if t[-1] - t[0] < period:
        raise ConfigError(
            f"structure snapshots: the record ({t[-1] - t[0]:.3g} s) is shorter than one cycle "
            f"({period:.3g} s)"
        )
    times = t[-1] - period + period * np.arange(1, n_frames + 1) / n_frames
    qs = np.stack([np.interp(times, t, q[:, i]) for i in range(q.shape[1])], axis=1)
    disp = np.einsum("km,mnj->knj", qs, model.mode_shapes)
    zmax = float(np.linalg.norm(disp, axis=2).max())
    length = float(np.ptp(model.node_coords[:, 0]))
    if scale is None:
        scale = 0.05 * length / zmax if zmax > 0 else 1.0
    files = []
    for k in range(n_frames):
        pts = model.node_coords + scale * disp[k]
        m = meshio.Mesh(
            pts,
            [("triangle", shell.triangles)],
            point_data={"displacement": disp[k], "magnitude": np.linalg.norm(disp[k], axis=1)},
            cell_data={"region": [shell.tri_region.astype(np.int32)]},
        )
        path = directory / f"structure_{k + 1:02d}.vtu"
        m.write(path)
        files.append(path.name)
    pvd = directory / "structure.pvd"
    rows = "\n".join(
        f'    <DataSet timestep="{tt:.6f}" file="{fn}"/>'
        for tt, fn in zip(times, files, strict=True)
    )
    pvd.write_text(
        f'<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
        f"{rows}\n  </Collection>\n</VTKFile>\n"
    )
    return {
        "directory": str(directory),
        "pvd": pvd.name,
        "files": files,
        "times": times.tolist(),
        "scale": float(scale),
        "max_displacement_m": zmax,
        "period_s": period,
    }


def run(config: dict) -> RunRecord:
    """The data layer's ``"fairing"`` runner: resolve, build, run, return the RunRecord."""
    return FairingCase(config).run()


run.resolve_config = resolve_config
