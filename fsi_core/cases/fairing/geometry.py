"""Parametric fairing half-shell: profile, analytic measures, gmsh OCC model and structural mesh.

Axis and orientation convention (Interfaces docs, *Conventions*; picture written by
``benchmarks/fairing_modes.py`` to ``benchmarks/results/fairing_convention.png``)
------------------------------------------------------------------------------------
* The fairing axis is the +x axis. The nose tip is at x = 0, the base (the open
  end that sat on the launcher) at x = L = ``total_length``; the flow at
  alpha = 0 meets the nose first.
* One clamshell half occupies y <= 0. The separation plane (the plane in which
  the two halves were joined) is y = 0; the open, concave side faces +y, so at
  alpha = 90 deg the flow (+y) meets the convex outer surface.
* A point of the surface is written with the circumferential angle ``phi``
  measured from +z toward -y: ``(x, -r(x) sin(phi), r(x) cos(phi))`` with
  ``phi`` in [0, 180] deg; phi = 0 and phi = 180 deg are the two free
  separation edges (z > 0 and z < 0), phi = 90 deg is the crown (y = -r).
  The half-shell is mirror-symmetric about the plane z = 0.

Profile
-------
The meridian r(x) is a spherical nose cap of radius ``nose_radius`` (tip at x = 0,
centre at x = nose_radius), a head of length ``total_length - shell_length``
("cone": a straight cone tangent to the cap that meets the cylinder at the
joint; "ogive": a tangent ogive, tangent to both cap and cylinder), then the
cylindrical shell of radius ``shell_radius`` and length ``shell_length``.
Every profile piece is a straight line or a circular arc, so lengths and the
areas of the half surface of revolution (``pi * integral r ds``) are closed form.

gmsh
----
:func:`add_half_shell` adds the half-shell surfaces to the *current* gmsh model
with the OCC kernel (the meridian is cut at every ring-frame / joint / stringer
start position and revolved sector by sector between stringer angles, so that
every stiffener is a model curve and the structural mesh is conforming to it);
the structural mesh is made by :func:`mesh_half_shell`. The CFD case
(fairing-case issue) calls :func:`add_half_shell` on its own model, embeds the
surfaces in a spherical far field and meshes them again (non-matching meshes,
as in the paper).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ...config import Config, ConfigError, positive

__all__ = [
    "FairingGeometry",
    "ProfileSegment",
    "HalfShellEntities",
    "ShellMesh",
    "add_half_shell",
    "mesh_half_shell",
    "REGIONS",
]

#: Material regions of the half shell, in the order of ``ShellMesh.tri_region`` codes.
REGIONS = ("head", "shell")


def _sorted_unique(name, values, lo, hi, *, lo_open=False, hi_open=False):
    vals = tuple(float(v) for v in values)
    for v in vals:
        bad_lo = v <= lo if lo_open else v < lo
        bad_hi = v >= hi if hi_open else v > hi
        if not math.isfinite(v) or bad_lo or bad_hi:
            left = "(" if lo_open else "["
            right = ")" if hi_open else "]"
            raise ConfigError(f"FairingGeometry.{name} = {vals!r}: value {v!r} outside {left}{lo}, {hi}{right}")
    if len(set(vals)) != len(vals):
        raise ConfigError(f"FairingGeometry.{name} = {vals!r}: duplicate values")
    return tuple(sorted(vals))


@dataclass(frozen=True)
class ProfileSegment:
    """One meridian piece between x0 and x1: a line, or a circular arc in the (x, r) plane."""

    kind: str  # "line" | "arc"
    x0: float
    r0: float
    x1: float
    r1: float
    centre: tuple[float, float] | None = None  # (x, r) centre of an arc
    radius: float | None = None

    def r(self, x):
        """Radius r(x) on this piece."""
        x = np.asarray(x, dtype=float)
        if self.kind == "line":
            return self.r0 + (x - self.x0) * (self.r1 - self.r0) / (self.x1 - self.x0)
        cx, cr = self.centre
        return cr + np.sqrt(np.maximum(self.radius**2 - (x - cx) ** 2, 0.0))

    def _angles(self):
        cx, cr = self.centre
        a0 = math.atan2(self.r0 - cr, self.x0 - cx)
        a1 = math.atan2(self.r1 - cr, self.x1 - cx)
        return a0, a1

    def length(self) -> float:
        if self.kind == "line":
            return math.hypot(self.x1 - self.x0, self.r1 - self.r0)
        a0, a1 = self._angles()
        return self.radius * abs(a1 - a0)

    def moment(self) -> float:
        """integral of r ds along the piece (Pappus: half-surface area is pi times this)."""
        if self.kind == "line":
            return 0.5 * (self.r0 + self.r1) * self.length()
        # point = c + rho (cos a, sin a): r = c_r + rho sin a, ds = rho da
        a0, a1 = sorted(self._angles())
        rho = self.radius
        return rho * (self.centre[1] * (a1 - a0) - rho * (math.cos(a1) - math.cos(a0)))

    def split(self, x: float) -> tuple["ProfileSegment", "ProfileSegment"]:
        rx = float(self.r(x))
        return (ProfileSegment(self.kind, self.x0, self.r0, x, rx, self.centre, self.radius),
                ProfileSegment(self.kind, x, rx, self.x1, self.r1, self.centre, self.radius))


@dataclass(frozen=True)
class FairingGeometry(Config):
    """Dimensions of the fairing half-shell [m] and the positions of its stiffeners.

    Parameters
    ----------
    shell_radius : float
        Radius R of the cylindrical shell (paper: about 1.5 m).
    shell_length : float
        Length of the cylindrical shell (paper: 5 m).
    total_length : float
        Nose tip to base (paper: 9 m); the head is ``total_length - shell_length`` long.
    nose_radius : float
        Radius of the spherical nose cap (paper: "radius of the head about 1 m").
    head_shape : {"cone", "ogive"}
        Meridian of the head between the nose cap and the cylinder.
    ring_frames : tuple of float
        Axial positions x of ring frames (beam stiffeners along circumferential
        curves); each must lie on the head or shell behind the nose cap, x <= L.
    stringer_angles_deg : tuple of float
        Circumferential angles phi in (0, 180) deg of longitudinal stringers.
    stringer_start : float or None
        Stringers run from this x to the base; ``None`` = the head/shell joint.
    """

    shell_radius: float = field(default=1.5, metadata={"check": positive})
    shell_length: float = field(default=5.0, metadata={"check": positive})
    total_length: float = field(default=9.0, metadata={"check": positive})
    nose_radius: float = field(default=1.0, metadata={"check": positive})
    head_shape: str = field(default="cone")
    ring_frames: tuple[float, ...] = (4.0, 5.25, 6.5, 7.75, 9.0)
    stringer_angles_deg: tuple[float, ...] = ()
    stringer_start: float | None = None

    def check(self) -> None:
        if self.head_shape not in ("cone", "ogive"):
            raise ConfigError(f"FairingGeometry.head_shape = {self.head_shape!r}: must be one of ['cone', 'ogive']")
        R, rn, Lh = self.shell_radius, self.nose_radius, self.head_length
        if not self.shell_length < self.total_length:
            raise ConfigError(f"FairingGeometry.shell_length = {self.shell_length!r}: must be < total_length "
                              f"= {self.total_length!r} (the head needs a positive length)")
        if not rn < R:
            raise ConfigError(f"FairingGeometry.nose_radius = {rn!r}: must be < shell_radius = {R!r}")
        if not rn < Lh:
            raise ConfigError(f"FairingGeometry.nose_radius = {rn!r}: must be < head length "
                              f"total_length - shell_length = {Lh!r}")
        xt = self.nose_tangent_x
        if not 0.0 < xt < Lh:
            raise ConfigError(f"FairingGeometry: nose cap of radius {rn!r} cannot be joined tangentially to a "
                              f"{self.head_shape} head of length {Lh!r} and base radius {R!r}")
        object.__setattr__(self, "ring_frames", _sorted_unique(
            "ring_frames", self.ring_frames, xt, self.total_length, lo_open=True))
        object.__setattr__(self, "stringer_angles_deg", _sorted_unique(
            "stringer_angles_deg", self.stringer_angles_deg, 0.0, 180.0, lo_open=True, hi_open=True))
        if self.stringer_start is not None and not (xt < self.stringer_start < self.total_length):
            raise ConfigError(f"FairingGeometry.stringer_start = {self.stringer_start!r}: must lie in "
                              f"({xt:.6g}, {self.total_length!r})")

    # -- profile ---------------------------------------------------------------
    @property
    def head_length(self) -> float:
        return self.total_length - self.shell_length

    def _head_parameters(self):
        """Tangent point (x_t, r_t) of nose cap and head, plus the head piece's data."""
        R, rn, Lh = self.shell_radius, self.nose_radius, self.head_length
        if self.head_shape == "cone":
            # Cone line through (Lh, R) tangent to the circle of centre (rn, 0), radius rn:
            # R cos(th) - (Lh - rn) sin(th) = rn  (distance from centre to line = rn)
            d = Lh - rn
            th = math.acos(min(1.0, rn / math.hypot(R, d))) - math.atan2(d, R)
            return rn - rn * math.sin(th), rn * math.cos(th), {"half_angle": th}
        # Tangent ogive: arc of radius rho, centre (Lh, R - rho) (tangent to the cylinder),
        # internally tangent to the cap: |C_cap - C_ogive| = rho - rn.
        rho = ((Lh - rn) ** 2 + R**2 - rn**2) / (2.0 * (R - rn))
        ox, orr = Lh, R - rho
        vx, vr = rn - ox, 0.0 - orr
        n = math.hypot(vx, vr)
        return rn + rn * vx / n, rn * vr / n, {"rho": rho, "centre": (ox, orr)}

    @property
    def nose_tangent_x(self) -> float:
        """x of the tangent point between the nose cap and the head."""
        return self._head_parameters()[0]

    def base_profile(self) -> list[ProfileSegment]:
        """The three meridian pieces: nose cap (arc), head (line or arc), cylinder (line)."""
        R, rn, Lh, L = self.shell_radius, self.nose_radius, self.head_length, self.total_length
        xt, rt, hp = self._head_parameters()
        cap = ProfileSegment("arc", 0.0, 0.0, xt, rt, (rn, 0.0), rn)
        if self.head_shape == "cone":
            head = ProfileSegment("line", xt, rt, Lh, R)
        else:
            head = ProfileSegment("arc", xt, rt, Lh, R, hp["centre"], hp["rho"])
        return [cap, head, ProfileSegment("line", Lh, R, L, R)]

    @property
    def stringer_x0(self) -> float:
        return self.head_length if self.stringer_start is None else self.stringer_start

    def breakpoints(self) -> tuple[float, ...]:
        """x positions where the meridian is cut (piece ends, frames, stringer start)."""
        pts = {0.0, self.nose_tangent_x, self.head_length, self.total_length, *self.ring_frames}
        if self.stringer_angles_deg:
            pts.add(self.stringer_x0)
        xs = sorted(pts)
        tol = 1e-9 * self.total_length
        out = [xs[0]]
        for x in xs[1:]:
            if x - out[-1] > tol:
                out.append(x)
        return tuple(out)

    def profile(self) -> list[ProfileSegment]:
        """Meridian pieces cut at every breakpoint, ordered from the tip to the base."""
        segs = []
        cuts = self.breakpoints()
        for seg in self.base_profile():
            inner = [x for x in cuts if seg.x0 < x < seg.x1 and min(x - seg.x0, seg.x1 - x) > 1e-9]
            cur = seg
            for x in inner:
                a, cur = cur.split(x)
                segs.append(a)
            segs.append(cur)
        return segs

    def radius_at(self, x) -> np.ndarray:
        """Meridian radius r(x) for 0 <= x <= L (vectorised)."""
        x = np.asarray(x, dtype=float)
        out = np.full(x.shape, np.nan)
        for seg in self.base_profile():
            m = (x >= seg.x0) & (x <= seg.x1)
            out[m] = seg.r(x[m])
        return out

    def region_of_x(self, x) -> np.ndarray:
        """Region code (index into :data:`REGIONS`) of an axial position: head before the joint."""
        return np.where(np.asarray(x) < self.head_length, 0, 1)

    # -- analytic measures -------------------------------------------------------
    def area(self, region: str | None = None) -> float:
        """Exact area of the half surface (pi * integral r ds, Pappus), optionally one region."""
        if region is not None and region not in REGIONS:
            raise ConfigError(f"region = {region!r}: must be one of {list(REGIONS)}")
        segs = self.base_profile()
        pick = {"head": segs[:2], "shell": segs[2:], None: segs}[region]
        return math.pi * sum(s.moment() for s in pick)

    def meridian_length(self, x0: float = 0.0, x1: float | None = None) -> float:
        """Arc length of the meridian between x0 and x1 (default: tip to base)."""
        x1 = self.total_length if x1 is None else x1
        total = 0.0
        for seg in self.base_profile():
            a, b = max(seg.x0, x0), min(seg.x1, x1)
            if b - a > 1e-12:
                piece = seg
                if a > seg.x0:
                    piece = piece.split(a)[1]
                if b < piece.x1:
                    piece = piece.split(b)[0]
                total += piece.length()
        return total

    def ring_length(self, x: float) -> float:
        """Length of the half circle at axial position x: pi r(x)."""
        return math.pi * float(self.radius_at(x))


# ---------------------------------------------------------------------------
# gmsh model
# ---------------------------------------------------------------------------


@dataclass
class HalfShellEntities:
    """Tags of the model entities created by :func:`add_half_shell`.

    Attributes
    ----------
    head_surfaces, shell_surfaces : list of int
        Surface tags of the two material regions.
    ring_curves : dict float -> list of int
        Curve tags of the ring at each ring-frame position x.
    edge_curves : list of int
        Curve tags of the two free separation edges (phi = 0 and 180 deg).
    stringer_curves : dict float -> list of int
        Curve tags of each stringer (keyed by its angle in degrees).
    base_curves : list of int
        Curve tags of the base rim x = L.
    physical : dict str -> (dim, tag)
        Physical groups created ("head", "shell", "fairing", "ring_frames",
        "separation_edges", "stringers", "base"), empty if not requested.
    """

    head_surfaces: list
    shell_surfaces: list
    ring_curves: dict
    edge_curves: list
    stringer_curves: dict
    base_curves: list
    physical: dict = field(default_factory=dict)

    @property
    def surfaces(self) -> list:
        return list(self.head_surfaces) + list(self.shell_surfaces)


def _gmsh():
    import gmsh  # imported lazily: gmsh loads a shared library

    return gmsh


def add_half_shell(geometry: FairingGeometry, *, physical_groups: bool = True,
                   synchronize: bool = True) -> HalfShellEntities:
    """Add the half-shell surfaces to the current gmsh model (OCC kernel).

    Parameters
    ----------
    geometry : FairingGeometry
    physical_groups : bool
        Create the physical groups listed in :class:`HalfShellEntities`. A caller
        that goes on to boolean operations (``occ.fragment`` with a far-field
        volume renumbers entities) should pass ``False`` and name groups from
        the fragment map itself.
    synchronize : bool
        Synchronise the OCC model (needed before classification; always done).

    Returns
    -------
    HalfShellEntities
        Tags of surfaces per region and of stiffener curves.

    Notes
    -----
    gmsh must be initialised by the caller. The meridian is drawn in the x-z
    plane (y = 0, z = r >= 0) and revolved about +x by positive angles, which
    maps (x, 0, r) to (x, -r sin phi, r cos phi): the half y <= 0.
    """
    gmsh = _gmsh()
    occ = gmsh.model.occ
    L = geometry.total_length
    tol = 1e-7 * L

    point_tags = {}

    def pt(x, r):
        key = (round(x, 12), round(r, 12))
        if key not in point_tags:
            point_tags[key] = occ.addPoint(x, 0.0, r)
        return point_tags[key]

    curves = []
    centres = []
    for seg in geometry.profile():
        p0, p1 = pt(seg.x0, seg.r0), pt(seg.x1, seg.r1)
        if seg.kind == "line":
            curves.append(occ.addLine(p0, p1))
        else:
            c = occ.addPoint(seg.centre[0], 0.0, seg.centre[1])
            centres.append(c)
            curves.append(occ.addCircleArc(p0, c, p1))
    angles = [0.0, *[math.radians(a) for a in geometry.stringer_angles_deg], math.pi]
    surfaces = []
    for a0, a1 in zip(angles[:-1], angles[1:]):
        copies = occ.copy([(1, c) for c in curves])
        if a0 > 0.0:
            occ.rotate(copies, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, a0)
        out = occ.revolve(copies, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, a1 - a0)
        surfaces += [t for d, t in out if d == 2]
    # The generating curves and arc centres are not part of the shell.
    occ.remove([(1, c) for c in curves], recursive=True)
    occ.remove([(0, c) for c in centres])
    # Glue the sectors into one conforming shell (shared edges between sectors).
    occ.fragment([(2, s) for s in surfaces], [])
    occ.synchronize()

    model = gmsh.model
    surf_tags = [t for _, t in model.getEntities(2)]
    head, shell = [], []
    for s in surf_tags:
        xmin, _, _, xmax, _, _ = model.getBoundingBox(2, s)
        (head if xmax <= geometry.head_length + tol else shell).append(s)

    ring_curves = {x: [] for x in geometry.ring_frames}
    stringer_curves = {a: [] for a in geometry.stringer_angles_deg}
    edges, base = [], []
    for _, c in model.getEntities(1):
        xmin, ymin, zmin, xmax, ymax, zmax = model.getBoundingBox(1, c)
        if max(ymax - ymin, zmax - zmin, xmax - xmin) < tol:
            continue  # degenerate edge at the nose tip
        lo, hi = model.getParametrizationBounds(1, c)
        px, py, pz = model.getValue(1, c, [0.5 * (lo[0] + hi[0])])
        if xmax - xmin < tol:  # circumferential curve at constant x
            x = 0.5 * (xmin + xmax)
            for xr in ring_curves:
                if abs(x - xr) < tol:
                    ring_curves[xr].append(c)
            if abs(x - L) < tol:
                base.append(c)
            continue
        phi = math.degrees(math.atan2(-py, pz))  # meridional curve at constant phi
        if abs(phi) < 1e-4 or abs(phi - 180.0) < 1e-4:
            edges.append(c)
        else:
            for a in stringer_curves:
                if abs(phi - a) < 1e-4 and xmin >= geometry.stringer_x0 - tol:
                    stringer_curves[a].append(c)
    ents = HalfShellEntities(head, shell, ring_curves, edges, stringer_curves, base)
    if physical_groups:
        ph = {}
        ph["head"] = (2, model.addPhysicalGroup(2, head, name="head"))
        ph["shell"] = (2, model.addPhysicalGroup(2, shell, name="shell"))
        ph["fairing"] = (2, model.addPhysicalGroup(2, head + shell, name="fairing"))
        rings = [c for v in ring_curves.values() for c in v]
        if rings:
            ph["ring_frames"] = (1, model.addPhysicalGroup(1, rings, name="ring_frames"))
        ph["separation_edges"] = (1, model.addPhysicalGroup(1, edges, name="separation_edges"))
        strs = [c for v in stringer_curves.values() for c in v]
        if strs:
            ph["stringers"] = (1, model.addPhysicalGroup(1, strs, name="stringers"))
        ph["base"] = (1, model.addPhysicalGroup(1, base, name="base"))
        ents.physical = ph
    return ents


@dataclass(frozen=True)
class ShellMesh:
    """Structural triangle mesh of the half-shell with its stiffener lines.

    Attributes
    ----------
    nodes : (n, 3) float
        Node coordinates [m].
    triangles : (ne, 3) int
        Node indices, ordered so that the right-hand normal points outward
        (away from the enclosed body of revolution).
    tri_region : (ne,) int
        Region code per triangle (index into :data:`REGIONS`).
    lines : dict str -> (nl, 2) int
        Beam lines per stiffener kind: ``"ring"``, ``"edge"``, ``"stringer"``.
    line_tag : dict str -> (nl,) float
        Ring position x (rings), angle in degrees (stringers, edges) per line.
    mesh_size : float
        Target element size used [m].
    """

    nodes: np.ndarray
    triangles: np.ndarray
    tri_region: np.ndarray
    lines: dict
    line_tag: dict
    mesh_size: float

    @property
    def n_nodes(self) -> int:
        return self.nodes.shape[0]

    def area(self, region: int | None = None) -> float:
        """Area of the faceted mesh (all triangles, or one region code)."""
        X = self.nodes[self.triangles]
        a = 0.5 * np.linalg.norm(np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]), axis=1)
        return float(a.sum() if region is None else a[self.tri_region == region].sum())

    def line_length(self, kind: str) -> float:
        seg = self.nodes[self.lines[kind]]
        return float(np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1).sum()) if len(seg) else 0.0


def mesh_half_shell(geometry: FairingGeometry, mesh_size: float, *, algorithm: int = 6,
                    edge_longerons: bool = True) -> ShellMesh:
    """Mesh the half-shell with linear triangles (gmsh) and collect the stiffener lines.

    Parameters
    ----------
    geometry : FairingGeometry
    mesh_size : float
        Target element edge length [m].
    algorithm : int
        gmsh 2-D algorithm (6 = Frontal-Delaunay).
    edge_longerons : bool
        Collect the separation-edge lines (``lines["edge"]``).

    Returns
    -------
    ShellMesh
    """
    if not (isinstance(mesh_size, (int, float)) and math.isfinite(mesh_size) and mesh_size > 0):
        raise ConfigError(f"mesh_size = {mesh_size!r}: must be a finite number > 0")
    if mesh_size > geometry.shell_radius:
        raise ConfigError(f"mesh_size = {mesh_size!r}: larger than the shell radius "
                          f"{geometry.shell_radius!r}; the mesh would not represent the curvature")
    from ...mesh.gmsh_api import initialize

    gmsh = _gmsh()
    own = initialize()
    prev_model = gmsh.model.getCurrent() if not own else None
    name = f"fairing_half_shell_{id(geometry)}"
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add(name)
        ents = add_half_shell(geometry, physical_groups=False)
        gmsh.option.setNumber("Mesh.MeshSizeMax", mesh_size)
        gmsh.option.setNumber("Mesh.MeshSizeMin", 0.2 * mesh_size)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.Algorithm", algorithm)
        gmsh.model.mesh.setSize(gmsh.model.getEntities(0), mesh_size)
        gmsh.model.mesh.generate(2)
        tags, xyz, _ = gmsh.model.mesh.getNodes()
        xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
        tag_index = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
        tag_index[tags.astype(np.int64)] = np.arange(tags.size)

        tris, regs = [], []
        for code, surfs in enumerate((ents.head_surfaces, ents.shell_surfaces)):
            for s in surfs:
                etypes, _, enodes = gmsh.model.mesh.getElements(2, s)
                for et, en in zip(etypes, enodes):
                    if et != 2:
                        raise ConfigError(f"gmsh produced element type {et} on surface {s}; expected triangles")
                    t = tag_index[np.asarray(en, dtype=np.int64).reshape(-1, 3)]
                    tris.append(t)
                    regs.append(np.full(t.shape[0], code, dtype=np.int8))
        tris = np.concatenate(tris)
        regs = np.concatenate(regs)

        def lines_of(curve_map):
            segs, lab = [], []
            for key, cs in curve_map.items():
                for c in cs:
                    etypes, _, enodes = gmsh.model.mesh.getElements(1, c)
                    for et, en in zip(etypes, enodes):
                        seg = tag_index[np.asarray(en, dtype=np.int64).reshape(-1, 2)]
                        segs.append(seg)
                        lab.append(np.full(seg.shape[0], key, dtype=float))
            if not segs:
                return np.zeros((0, 2), dtype=np.int64), np.zeros(0)
            return np.concatenate(segs), np.concatenate(lab)

        ring, ring_x = lines_of(ents.ring_curves)
        strg, strg_a = lines_of(ents.stringer_curves)
        if edge_longerons:
            ez = {}
            for c in ents.edge_curves:
                lo, hi = gmsh.model.getParametrizationBounds(1, c)
                _, py, pz = gmsh.model.getValue(1, c, [0.5 * (lo[0] + hi[0])])
                ez.setdefault(0.0 if pz > 0 else 180.0, []).append(c)
            edge, edge_a = lines_of(ez)
        else:
            edge, edge_a = np.zeros((0, 2), dtype=np.int64), np.zeros(0)
    finally:
        gmsh.model.remove()
        if own:
            gmsh.finalize()
        elif prev_model:
            gmsh.model.setCurrent(prev_model)

    # Keep only nodes used by triangles (drops stray geometry points), compact numbering.
    used = np.unique(tris)
    remap = np.full(xyz.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    nodes = np.ascontiguousarray(xyz[used])
    tris = remap[tris]
    lines = {"ring": remap[ring], "edge": remap[edge], "stringer": remap[strg]}
    if any((v < 0).any() for v in lines.values()):
        raise ConfigError("mesh_half_shell: a stiffener line node is not a shell node (non-conforming mesh)")
    # Orient triangles outward: the body of revolution is convex, so (c - p) . n > 0
    # for every surface point c and any interior axis point p, e.g. (x_joint, 0, 0).
    X = nodes[tris]
    nrm = np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0])
    cen = X.mean(axis=1) - np.array([geometry.head_length, 0.0, 0.0])
    flip = np.einsum("ij,ij->i", nrm, cen) < 0
    tris[flip] = tris[flip][:, [1, 0, 2]]
    return ShellMesh(nodes=nodes, triangles=np.ascontiguousarray(tris, dtype=np.int64),
                     tri_region=regs, lines=lines,
                     line_tag={"ring": ring_x, "edge": edge_a, "stringer": strg_a},
                     mesh_size=float(mesh_size))
