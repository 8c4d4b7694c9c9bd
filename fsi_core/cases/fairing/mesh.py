"""CFD volume mesh of the fairing half-shell: an embedded baffle in a spherical far field.

The fluid domain of the paper (Section 3.2, Fig. 6): a sphere of radius 50 m
around the fairing, tetrahedra, refined near the shell and in its wake. The
half-shell is the *same* gmsh OCC geometry the structural model is meshed from
(:func:`fsi_core.cases.fairing.geometry.add_half_shell`), meshed here a second time
with CFD sizes, so the structural and aerodynamic meshes are non-matching as in
the paper. The shell has zero thickness and is wetted on both sides: its
surfaces are fragmented into the sphere volume and become the **baffle** patch
``fairing`` (two wall faces per triangle, one per side; see the mesh contract),
the sphere is the patch ``farfield``.

Size field (all lengths scale with the shell radius R, then with the preset's
``size_factor`` f)::

    h(x) = min( h_far,
                h_surface + g_body * d_shell(x),            near the shell
                h_edge    + g_body * d_edges(x),            free edges, base rim
                h_wake (1 + t / L) + g_wake * max(0, r_wake(x) - R_wake) )   wake

with ``h_surface = 0.3 R f``, ``h_edge = 0.6 h_surface`` (the separation
edges and the base rim, where the flow separates from the sharp shell edges),
``h_wake = 2 h_surface``, far-field size ``h_far = 8 R`` and the gradings
``g_body = g_wake = 0.35`` (size increase per metre of distance; they
are *not* scaled by f, so a finer preset refines the inner region, as the
paper's Table 3 refined mainly the inner sphere, while the far field keeps its
grading).

Wake direction
--------------
The wake follows the flow, whose direction depends on the angle of attack and
sideslip. The wake region is the fairing's axis swept downstream: the union of
segments ``a_k + t d``, ``t in [0, L_wake]``, from points ``a_k`` spaced about
R along the axis, with ``d`` the flow direction (the flow-direction convention:
``d = (cos a cos b, sin a cos b, sin b)``) and ``L_wake = 2 L``; ``t`` and
``r_wake`` are the downstream and radial distances to the nearest segment
(``gmsh`` MathEval field, evaluated in closed form). **The flow direction is a
mesh parameter** (``wake_alpha_deg``, ``wake_beta_deg``): the fairing case sets
it to the run's angle of attack, so each angle of attack has its own mesh
(cached). One mesh for several directions is made by listing several angles
(the wake region is then the union; more cells).

Presets (``size_factor``): ``tiny`` 2.0 (tests, ~10 k cells), ``coarse`` 1.0
(the embedded default, ~17 k cells, 718 shell triangles per side: a 5 s FSI
run at dt = 0.005 s costs about 5 CPU-minutes, measured in
``benchmarks/results/fairing_status.md``), ``medium`` 0.63 (about 3x the cells
of coarse), ``baseline`` 0.25 and ``fine`` 0.2 (for users with more cores; the
paper's baseline had 1.88 M cells). Cell counts are printed by ``python -m
fsi_core.cases.fairing.mesh --preset NAME``. The coarse sizes (0.45 m on the shell,
12 m at the far field, grading 0.35) were chosen for cost: the quickstart
re-verifies a plan with several full-solver runs within its 20-minute budget;
``benchmarks/fairing_grid_study.py`` measures what that costs in accuracy.

Determinism and caching
-----------------------
gmsh runs with one thread (:func:`~fsi_core.mesh.gmsh_cases.gmsh_session`), so
the same settings give the same mesh. :func:`fairing_mesh` caches the gmsh
file under the user cache folder (``$FSI_CACHE_DIR/mesh`` or
``$XDG_CACHE_HOME/fairing-fsi/mesh``, default ``~/.cache/fairing-fsi/mesh``),
keyed by the resolved settings, the gmsh version and a hash of this module's
and the geometry's source; the file is written atomically (temporary file +
rename), so parallel workers may build the same mesh at once. Nothing is
written into the repository.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...cfd.gas import flow_direction
from ...config import Config, ConfigError, in_range, positive
from .geometry import FairingGeometry, add_half_shell
from ...mesh.gmsh_cases import gmsh_session, mesh_from_gmsh_model
from ...mesh.io import read
from ...mesh.mesh import Mesh

__all__ = [
    "PRESETS",
    "FairingMeshSettings",
    "build_fairing_mesh",
    "fairing_mesh",
    "mesh_cache_dir",
    "cache_key",
    "mesh_report",
    "MESH_VERSION",
    "BAFFLE",
    "FARFIELD",
]

log = logging.getLogger(__name__)

#: Bumped when the mesh construction changes in a way the source hash would not show.
MESH_VERSION = 1
#: Patch names of the shell (baffle) and the far-field sphere.
BAFFLE = "fairing"
FARFIELD = "farfield"

#: Preset name -> size factor f (all near-field sizes are multiplied by f).
PRESETS = {"tiny": 2.0, "coarse": 1.0, "medium": 0.63, "baseline": 0.25, "fine": 0.2}


@dataclass(frozen=True)
class FairingMeshSettings(Config):
    """Settings of the fairing CFD mesh (TOML section ``[mesh]`` of a fairing run).

    Parameters
    ----------
    preset : str
        One of :data:`PRESETS`; sets the size factor unless ``size_factor`` is given.
    size_factor : float or None
        Multiplies every near-field size (surface, edges, wake); overrides the preset.
    farfield_radius : float
        Radius of the far-field sphere [m] (paper: 50 m), centred on the
        fairing's mid-length point on the axis.
    wake_alpha_deg : tuple of float
        Angles of attack whose wakes are refined (see the module docstring).
    wake_beta_deg : float
        Sideslip angle of those wakes.
    surface_size, edge_ratio, wake_ratio, farfield_size : float
        ``h_surface / (R f)``, ``h_edge / h_surface``, ``h_wake / h_surface``,
        ``h_far / R``.
    body_grading, wake_grading : float
        Size increase per metre away from the shell / from the wake core.
    wake_length, wake_radius : float
        Wake length in fairing lengths and core radius in shell radii.
    optimize : bool
        gmsh tetrahedron optimisation (``Mesh.Optimize``) after meshing.
    geometry : FairingGeometry
        The half-shell (must be the structural model's geometry).
    """

    preset: str = "coarse"
    size_factor: float | None = field(default=None, metadata={"check": positive})
    farfield_radius: float = field(default=50.0, metadata={"check": positive})
    wake_alpha_deg: tuple[float, ...] = (0.0,)
    wake_beta_deg: float = field(default=0.0, metadata={"check": in_range(-90.0, 90.0)})
    surface_size: float = field(default=0.3, metadata={"check": positive})
    edge_ratio: float = field(default=0.6, metadata={"check": in_range(0.05, 1.0)})
    wake_ratio: float = field(default=2.0, metadata={"check": in_range(0.5, 20.0)})
    farfield_size: float = field(default=8.0, metadata={"check": positive})
    body_grading: float = field(default=0.35, metadata={"check": in_range(0.02, 1.0)})
    wake_grading: float = field(default=0.35, metadata={"check": in_range(0.02, 1.0)})
    wake_length: float = field(default=2.0, metadata={"check": in_range(0.0, 100.0)})
    wake_radius: float = field(default=1.2, metadata={"check": positive})
    optimize: bool = True
    geometry: FairingGeometry = field(default_factory=FairingGeometry)

    def check(self) -> None:
        if self.preset not in PRESETS:
            raise ConfigError(
                f"FairingMeshSettings.preset = {self.preset!r}: must be one of {list(PRESETS)}"
            )
        for a in self.wake_alpha_deg:
            if not (math.isfinite(a) and -180.0 <= a <= 180.0):
                raise ConfigError(
                    f"FairingMeshSettings.wake_alpha_deg = {self.wake_alpha_deg!r}: "
                    f"angle {a!r} must lie in [-180, 180] deg"
                )
        if not self.wake_alpha_deg:
            raise ConfigError(
                "FairingMeshSettings.wake_alpha_deg = (): give at least one flow direction"
            )
        g = self.geometry
        # the sphere must hold the fairing with room to spare (at least 2 fairing lengths
        # from the centre): a far-field boundary closer than that reflects the flow's
        # disturbance back onto the body
        if self.farfield_radius < 2.0 * g.total_length:
            raise ConfigError(
                f"FairingMeshSettings.farfield_radius = {self.farfield_radius!r}: must be "
                f">= 2 fairing lengths ({2.0 * g.total_length:g} m)"
            )
        if self.h_surface > 0.6 * g.shell_radius:
            raise ConfigError(
                f"FairingMeshSettings: surface size {self.h_surface:.4g} m (size_factor "
                f"{self.factor:g}) exceeds 0.6 shell radii ({0.6 * g.shell_radius:g} m); "
                "the shell's curvature would not be represented"
            )
        if self.h_far < self.h_surface:
            raise ConfigError(
                f"FairingMeshSettings.farfield_size = {self.farfield_size!r}: far-field size "
                f"{self.h_far:.4g} m is below the surface size {self.h_surface:.4g} m"
            )

    # -- resolved sizes ----------------------------------------------------------
    @property
    def factor(self) -> float:
        return float(self.size_factor) if self.size_factor is not None else PRESETS[self.preset]

    @property
    def h_surface(self) -> float:
        return self.surface_size * self.geometry.shell_radius * self.factor

    @property
    def h_edge(self) -> float:
        return self.edge_ratio * self.h_surface

    @property
    def h_wake(self) -> float:
        return self.wake_ratio * self.h_surface

    @property
    def h_far(self) -> float:
        return self.farfield_size * self.geometry.shell_radius

    @property
    def centre(self) -> tuple[float, float, float]:
        """Centre of the far-field sphere: mid-length on the fairing axis."""
        return (0.5 * self.geometry.total_length, 0.0, 0.0)

    def sizes(self) -> dict:
        """The resolved mesh sizes [m] (for reports and provenance)."""
        return {
            "factor": self.factor,
            "surface": self.h_surface,
            "edge": self.h_edge,
            "wake": self.h_wake,
            "farfield": self.h_far,
            "wake_length": self.wake_length * self.geometry.total_length,
            "wake_radius": self.wake_radius * self.geometry.shell_radius,
        }


def _wake_expression(s: FairingMeshSettings) -> str:
    """gmsh MathEval expression of the wake size (module docstring), one term per segment."""
    g = s.geometry
    L, R = g.total_length, g.shell_radius
    lw = s.wake_length * L
    rw = s.wake_radius * R
    n_seg = max(2, int(math.ceil(L / R)) + 1)
    starts = np.linspace(0.0, L, n_seg)

    def num(v: float) -> str:  # gmsh's expression parser reads no exponent notation
        return f"({float(v):.12f})"

    terms = []
    for alpha in s.wake_alpha_deg:
        dx, dy, dz = (num(v) for v in flow_direction(alpha, s.wake_beta_deg))
        for x0 in starts:
            px = f"(x-{num(x0)})"
            # t: downstream distance of the foot point on the segment a_k + t d, t in [0, lw]
            t = f"Min({num(lw)},Max(0,{px}*{dx}+y*{dy}+z*{dz}))"
            r = f"Sqrt(({px}-{t}*{dx})^2+(y-{t}*{dy})^2+(z-{t}*{dz})^2)"
            terms.append(
                f"{num(s.h_wake)}*(1+{t}/{num(L)})+{num(s.wake_grading)}*Max(0,{r}-{num(rw)})"
            )
    expr = terms[0]
    for term in terms[1:]:
        expr = f"Min({expr},{term})"
    return expr


def build_fairing_mesh(
    settings: FairingMeshSettings | None = None, *, save=None, renumber: bool = True
) -> Mesh:
    """Generate the fairing CFD mesh with gmsh (no cache; see :func:`fairing_mesh`).

    Parameters
    ----------
    settings : FairingMeshSettings, optional
    save : path, optional
        Keep the gmsh ``.msh`` file (4.1, binary) there.
    renumber : bool
        Reverse Cuthill-McKee renumbering of cells and nodes (locality).

    Returns
    -------
    Mesh
        Patches ``fairing`` (baffle, both sides) and ``farfield``.
    """
    s = FairingMeshSettings() if settings is None else settings
    g = s.geometry
    with gmsh_session("fairing_cfd") as gmsh:
        occ = gmsh.model.occ
        ents = add_half_shell(g, physical_groups=False)
        cx, cy, cz = s.centre
        sphere = occ.addSphere(cx, cy, cz, s.farfield_radius)
        # embed the open shell in the sphere: fragment makes the volume conform to it
        _, mapping = occ.fragment([(3, sphere)], [(2, t) for t in ents.surfaces])
        occ.synchronize()
        vols = sorted({t for d, t in mapping[0] if d == 3})
        shell = sorted({t for m in mapping[1:] for d, t in m if d == 2})
        far = sorted(t for _, t in gmsh.model.getEntities(2) if t not in shell)
        if len(vols) != 1 or not shell or not far:
            raise ConfigError(
                f"fairing mesh: unexpected topology after embedding the shell "
                f"({len(vols)} volumes, {len(shell)} shell and {len(far)} far-field surfaces)"
            )
        # free boundary curves of the shell: separation edges and base rim (one surface each)
        edge_curves = []
        for _, c in gmsh.model.getEntities(1):
            up, _ = gmsh.model.getAdjacencies(1, c)
            on_shell = [u for u in up if u in shell]
            if len(on_shell) == 1 and not any(u in far for u in up):
                edge_curves.append(c)
        gmsh.model.addPhysicalGroup(3, vols, name="fluid")
        gmsh.model.addPhysicalGroup(2, shell, name=BAFFLE)
        gmsh.model.addPhysicalGroup(2, far, name=FARFIELD)

        f = gmsh.model.mesh.field
        fields = []
        d_shell = f.add("Distance")
        f.setNumbers(d_shell, "SurfacesList", shell)
        f.setNumber(d_shell, "Sampling", 40)
        t_shell = f.add("Threshold")
        f.setNumber(t_shell, "InField", d_shell)
        f.setNumber(t_shell, "SizeMin", s.h_surface)
        f.setNumber(t_shell, "SizeMax", s.h_far)
        f.setNumber(t_shell, "DistMin", 0.0)
        f.setNumber(t_shell, "DistMax", (s.h_far - s.h_surface) / s.body_grading)
        fields.append(t_shell)
        if edge_curves:
            d_edge = f.add("Distance")
            f.setNumbers(d_edge, "CurvesList", edge_curves)
            f.setNumber(d_edge, "Sampling", max(50, int(4 * g.total_length / s.h_edge)))
            t_edge = f.add("Threshold")
            f.setNumber(t_edge, "InField", d_edge)
            f.setNumber(t_edge, "SizeMin", s.h_edge)
            f.setNumber(t_edge, "SizeMax", s.h_far)
            f.setNumber(t_edge, "DistMin", 0.0)
            f.setNumber(t_edge, "DistMax", (s.h_far - s.h_edge) / s.body_grading)
            fields.append(t_edge)
        if s.wake_length > 0:
            wake = f.add("MathEval")
            f.setString(wake, "F", f"Min({s.h_far:.12f},{_wake_expression(s)})")
            fields.append(wake)
        fmin = f.add("Min")
        f.setNumbers(fmin, "FieldsList", fields)
        f.setAsBackgroundMesh(fmin)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.Algorithm", 6)  # Frontal-Delaunay surfaces
        gmsh.option.setNumber("Mesh.Algorithm3D", 1)  # Delaunay tetrahedra
        gmsh.option.setNumber("Mesh.Optimize", 1 if s.optimize else 0)
        gmsh.option.setNumber("Mesh.ElementOrder", 1)
        gmsh.model.mesh.generate(3)
        return mesh_from_gmsh_model(baffles=[BAFFLE], renumber=renumber, save=save)


# ---------------------------------------------------------------------------
# Cache
# ---------------------------------------------------------------------------

_SOURCES = (Path(__file__), Path(__file__).resolve().parent / "geometry.py")


def _source_hash() -> str:
    h = hashlib.sha256()
    for p in _SOURCES:
        h.update(Path(p).read_bytes())
    return h.hexdigest()[:16]


def mesh_cache_dir() -> Path:
    """User cache folder of fairing meshes (``$FSI_CACHE_DIR/mesh`` or the XDG cache)."""
    if os.environ.get("FSI_CACHE_DIR"):
        return Path(os.environ["FSI_CACHE_DIR"]) / "mesh"
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "fairing-fsi" / "mesh"


def cache_key(settings: FairingMeshSettings) -> str:
    """Hash of the resolved settings, the gmsh version and the generator's source."""
    import gmsh

    payload = json.dumps(
        {
            "settings": settings.to_dict(),
            "mesh_version": MESH_VERSION,
            "gmsh": getattr(gmsh, "__version__", "?"),
            "source": _source_hash(),
        },
        sort_keys=True,
    )
    return hashlib.sha256(payload.encode()).hexdigest()[:24]


def fairing_mesh(
    settings: FairingMeshSettings | dict | None = None,
    *,
    cache: bool = True,
    cache_dir: str | Path | None = None,
) -> Mesh:
    """The fairing CFD mesh for ``settings``, from the user cache when it is there.

    Parameters
    ----------
    settings : FairingMeshSettings or dict, optional
        A dict is validated with :meth:`FairingMeshSettings.from_dict`.
    cache : bool
        Read/write the cached ``.msh`` file (see the module docstring).
    cache_dir : path, optional
        Overrides :func:`mesh_cache_dir`.
    """
    s = _settings(settings)
    if not cache:
        return build_fairing_mesh(s)
    folder = Path(cache_dir) if cache_dir is not None else mesh_cache_dir()
    key = cache_key(s)
    path = folder / f"fairing-{s.preset}-{key}.msh"
    if path.exists():
        try:
            return read(path, baffles=[BAFFLE])
        except Exception as exc:  # noqa: BLE001 - a damaged cache file is rebuilt
            log.warning("ignoring damaged mesh cache %s (%s)", path, exc)
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / f".{path.stem}.{os.getpid()}.tmp.msh"
    try:
        mesh = build_fairing_mesh(s, save=tmp)
        os.replace(tmp, path)
        (folder / f"{path.stem}.json").write_text(
            json.dumps(
                {
                    "settings": s.to_dict(),
                    "sizes": s.sizes(),
                    "n_cells": mesh.n_cells,
                    "mesh_hash": mesh.hash(),
                },
                indent=1,
                sort_keys=True,
            )
        )
    finally:
        if tmp.exists():
            tmp.unlink()
    log.info("fairing mesh %s: %d cells, cached as %s", s.preset, mesh.n_cells, path)
    return mesh


def _settings(settings) -> FairingMeshSettings:
    if settings is None:
        return FairingMeshSettings()
    if isinstance(settings, FairingMeshSettings):
        return settings
    if isinstance(settings, dict):
        return FairingMeshSettings.from_dict(settings, name="mesh")
    raise ConfigError(
        f"mesh settings: expected FairingMeshSettings or dict, got {type(settings).__name__}"
    )


def mesh_report(mesh: Mesh, settings: FairingMeshSettings | None = None) -> str:
    """Text report: cell counts, patch sizes, far-field radius, baffle closure, quality."""
    s = FairingMeshSettings() if settings is None else settings
    q = mesh.quality()
    lines = [
        f"fairing mesh (preset {s.preset}, size factor {s.factor:g}, wake alpha "
        f"{list(s.wake_alpha_deg)} deg): {mesh.n_cells} cells, {mesh.n_nodes} nodes, "
        f"{mesh.n_faces} faces"
    ]
    sz = s.sizes()
    lines.append(
        "  sizes [m]: " + ", ".join(f"{k} {v:.3g}" for k, v in sz.items() if k != "factor")
    )
    fb = mesh.patch(BAFFLE)
    ff = mesh.patch(FARFIELD)
    area = mesh.face_area[fb.start : fb.stop].sum() / 2.0
    lines.append(
        f"  baffle '{BAFFLE}': {fb.size} faces ({fb.size // 2} per side), wetted area per side "
        f"{area:.4g} m^2 (exact {s.geometry.area():.4g})"
    )
    r = np.linalg.norm(mesh.face_centre[ff.start : ff.stop] - np.asarray(s.centre), axis=1)
    lines.append(
        f"  far field '{FARFIELD}': {ff.size} faces, radius {r.min():.4g}..{r.max():.4g} m "
        f"(sphere {s.farfield_radius:g} m)"
    )
    lines.append("  " + str(q).replace("\n", "\n  "))
    return "\n".join(lines)


def main(argv=None) -> int:
    """``python -m fsi_core.cases.fairing.mesh --preset coarse --alpha 90 [--vtk out.vtu]``."""
    p = argparse.ArgumentParser(
        prog="python -m fsi_core.cases.fairing.mesh", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("--preset", default="coarse", choices=list(PRESETS))
    p.add_argument("--size-factor", type=float, default=None)
    p.add_argument(
        "--alpha", type=float, nargs="+", default=[0.0], help="wake angle(s) of attack [deg]"
    )
    p.add_argument("--beta", type=float, default=0.0, help="wake sideslip [deg]")
    p.add_argument("--vtk", default=None, help="write the volume mesh (.vtu) here")
    p.add_argument("--surface-vtk", default=None, help="write the baffle and far field (.vtu) here")
    p.add_argument("--no-cache", action="store_true")
    args = p.parse_args(argv)
    try:
        s = FairingMeshSettings(
            preset=args.preset,
            size_factor=args.size_factor,
            wake_alpha_deg=tuple(args.alpha),
            wake_beta_deg=args.beta,
        )
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    import time

    t0 = time.perf_counter()
    mesh = fairing_mesh(s, cache=not args.no_cache)
    print(mesh_report(mesh, s))
    print(f"  built/read in {time.perf_counter() - t0:.1f} s")
    if args.vtk:
        mesh.to_meshio().write(args.vtk)
    if args.surface_vtk:
        from ...mesh.io import patches_to_meshio

        patches_to_meshio(mesh).write(args.surface_vtk)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
