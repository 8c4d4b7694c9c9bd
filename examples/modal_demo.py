"""Modal demo: the modal-structure toolkit on a fairing-like demo (no CFD).

(This was the project's first quickstart; the end-to-end main job is now
``examples/quickstart.py``.)

What it does, in a few seconds:

1. builds a fairing-like demo :class:`~fsi_core.structure.modal.ModalModel`:
   a half-shell (cone + cylinder, axis +x, nose at x = 0, occupying y <= 0)
   with four mass-orthonormalised *demo* mode shapes (torsion, breathing,
   bending, second breathing) at the paper's frequencies 2.2, 5.8, 9.1 and
   11.5 Hz. The shapes are analytic stand-ins, not an FE analysis (the
   fairing-structure issue supplies real ones);
2. interpolates the mode shapes from the structural nodes to the centres of a
   finer "aerodynamic" surface grid with the thin-plate spline (Eq. 10-18);
3. applies a documented **demo load** (no CFD yet): a steady Newtonian
   pressure ``p = q_dyn * 2 sin^2(psi)`` on the convex side facing the flow
   at alpha = 90 deg (its generalized force by Eq. 9 gives the static
   offset), plus a quasi-steady aerodynamic damping per mode,
   ``F_i = F_static,i - 2 zeta_aero,i omega_i qdot_i``, with ``zeta_aero``
   chosen to show the three classes: mode 1 negative (the paper's first-mode
   divergence), mode 3 cancelling the structural damping (critical), modes 2
   and 4 positive;
4. releases the structure from rest with a small initial generalized
   velocity and integrates Eq. 8 with classical RK4 (dt = 0.005 s), the force
   evaluated at the current state and held over each step (weak coupling);
5. prints the response summary and the logarithmic decay rate (Eq. 23) and
   class per mode next to the value the demo damping implies, and writes a
   plot to ``--out`` (default ``./modal_demo_out/``).

Run::

    python examples/modal_demo.py --out modal_demo_out
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from pathlib import Path

import numpy as np

from fsi_core import code_version
from fsi_core.analysis import decay_summary, dominant_frequency, modal_decay_rates
from fsi_core.interpolation import make_operator
from fsi_core.structure.integrators import simulate
from fsi_core.structure.loads import GeneralizedForceOperator
from fsi_core.structure.modal import ModalModel

log = logging.getLogger("modal_demo")

# Paper Sec. 3.1 / Fig. 5: first four elastic modes of the fairing.
FREQUENCIES_HZ = (2.2, 5.8, 9.1, 11.5)
MODE_NAMES = ("torsion", "breathing", "bending", "breathing-2")
STRUCTURAL_DAMPING = 0.005  # modal damping ratio of every mode (demo value)
# Demo aerodynamic damping ratios per mode (see the module docstring).
ZETA_AERO = (-0.012, 0.010, -STRUCTURAL_DAMPING, 0.004)

LENGTH, RADIUS, NOSE = 10.0, 2.6, 4.0  # [m] total length, cylinder radius, cone length
SHELL_MASS = 900.0  # [kg] demo half-shell mass, spread uniformly over the surface
Q_DYN = 800.0  # [Pa] dynamic pressure of the paper's baseline case (Sec. 4.1)


def half_shell(nx: int, npsi: int, cell_centres: bool = False):
    """Points on the half-shell surface, with area weights and unit normals.

    Surface: radius r(x) = R min(1, x / NOSE) (cone then cylinder), angle
    psi in [0, pi] with y = -r sin(psi) <= 0, z = r cos(psi). With
    ``cell_centres`` the points are the centres of an nx x npsi grid of
    patches (the "aerodynamic faces"), else the grid nodes.

    Returns (points (n, 3), area (n,), outward normal (n, 3), psi (n,)).
    """
    x_edges = np.linspace(0.05 * NOSE, LENGTH, nx + (1 if cell_centres else 0))
    p_edges = np.linspace(0.0, np.pi, npsi + (1 if cell_centres else 0))
    if cell_centres:
        xs, ps = 0.5 * (x_edges[:-1] + x_edges[1:]), 0.5 * (p_edges[:-1] + p_edges[1:])
        dx, dp = np.diff(x_edges)[0], np.diff(p_edges)[0]
    else:
        xs, ps = x_edges, p_edges
        dx, dp = x_edges[1] - x_edges[0], p_edges[1] - p_edges[0]
    xx, pp = np.meshgrid(xs, ps, indexing="ij")
    xx, pp = xx.ravel(), pp.ravel()
    r = RADIUS * np.minimum(1.0, xx / NOSE)
    slope = np.where(xx < NOSE, RADIUS / NOSE, 0.0)  # dr/dx
    pts = np.stack([xx, -r * np.sin(pp), r * np.cos(pp)], axis=1)
    # outward normal of r(x): proportional to (-dr/dx, e_r), e_r = (0, -sin psi, cos psi)
    n = np.stack([-slope, -np.sin(pp), np.cos(pp)], axis=1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    area = r * dp * dx * np.sqrt(1.0 + slope**2)
    return pts, area, n, pp


def build_demo_model(nx: int = 24, npsi: int = 12) -> ModalModel:
    """Fairing-like demo modal model (analytic shapes, M-orthonormalised)."""
    pts, area, _, psi = half_shell(nx, npsi)
    x = pts[:, 0] / LENGTH
    e_r = np.stack([np.zeros_like(psi), -np.sin(psi), np.cos(psi)], axis=1)
    e_t = np.stack([np.zeros_like(psi), -np.cos(psi), -np.sin(psi)], axis=1)  # d e_r / d psi
    raw = np.stack([
        x[:, None] * e_t,                                        # torsion about the axis
        (x * np.cos(2 * psi))[:, None] * e_r,                    # breathing: edges open/close
        (x**2)[:, None] * np.array([0.0, 1.0, 0.0]),             # bending in the y direction
        (x * (1 - x) * 4 * np.cos(3 * psi))[:, None] * e_r,      # second breathing
    ])
    # lumped mass per node, proportional to its surface area; M-orthonormalise
    # (modified Gram-Schmidt in the mass inner product <a, b> = sum m_n a_n . b_n)
    mass = SHELL_MASS * area / area.sum()
    shapes = []
    for v in raw:
        for u in shapes:
            v = v - np.sum(mass[:, None] * v * u) * u
        shapes.append(v / math.sqrt(np.sum(mass[:, None] * v * v)))
    return ModalModel(
        node_coords=pts, frequencies_hz=FREQUENCIES_HZ, damping_ratios=STRUCTURAL_DAMPING,
        mode_shapes=np.array(shapes), mode_names=MODE_NAMES,
        metadata={"source": "examples/modal_demo.py demo shapes (analytic, not FE)",
                  "shell_mass_kg": SHELL_MASS, "units": "SI"},
    )


def demo_static_force(model: ModalModel, nx: int = 60, npsi: int = 30) -> tuple[np.ndarray, dict]:
    """Generalized force (Eq. 9) of a steady Newtonian pressure on finer aero faces.

    The mode shapes are carried to the face centres by the thin-plate spline
    (built once, applied to all modes at once).
    """
    centres, area, n_out, psi = half_shell(nx, npsi, cell_centres=True)
    t0 = time.perf_counter()
    op = make_operator(model.node_coords, centres, kernel="tps")
    phi_faces = op.apply_modes(model.mode_shapes)
    t_tps = time.perf_counter() - t0
    cp = 2.0 * np.sin(psi) ** 2  # Newtonian Cp on the convex side facing the flow (+y)
    gf = GeneralizedForceOperator(phi_faces, area, normal=-n_out)  # normals into the structure
    f_static = gf(Q_DYN * cp)
    return f_static, {"n_faces": int(centres.shape[0]), "tps_build_apply_s": t_tps}


def run(out: Path, duration: float = 12.0, dt: float = 0.005, qdot0: float = 0.01,
        t_start: float = 1.0, plot: bool = True) -> dict:
    t_wall = time.perf_counter()
    model = build_demo_model()
    f_static, info = demo_static_force(model)
    omega = model.omega
    c_aero = 2.0 * np.asarray(ZETA_AERO) * omega

    def demo_load(t, q, qdot):
        # quasi-steady demo load: steady part + aerodynamic damping (no CFD)
        return f_static - c_aero * qdot

    t = np.arange(0.0, duration + 0.5 * dt, dt)
    res = simulate(model, t, demo_load, q0=np.zeros(model.n_modes),
                   qdot0=np.full(model.n_modes, qdot0), scheme="rk4")
    results = modal_decay_rates(t, res.q, t_start=t_start, on_error="record")
    zeta_net = STRUCTURAL_DAMPING + np.asarray(ZETA_AERO)
    delta_expected = -2 * np.pi * zeta_net / np.sqrt(1 - zeta_net**2)
    disp = np.einsum("tm,mnk->tnk", res.q[::10], model.mode_shapes)
    summary = {
        "code_version": code_version(),
        "n_nodes": model.n_nodes, **info,
        "dt": dt, "n_steps": int(t.size - 1), "scheme": res.scheme, "diverged": res.diverged,
        "mode_names": list(model.mode_names),
        "mode_frequencies_hz": model.frequencies_hz.tolist(),
        "static_generalized_force": f_static.tolist(),
        "static_offset_q": (f_static / model.stiffness).tolist(),
        "max_abs_q": np.nanmax(np.abs(res.q), axis=0).tolist(),
        "max_nodal_displacement_m": float(np.nanmax(np.linalg.norm(disp, axis=2))),
        "response_frequency_hz": [dominant_frequency(t[t >= t_start], res.q[t >= t_start, i])
                                  for i in range(model.n_modes)],
        **decay_summary(results),
        "delta_expected": delta_expected.tolist(),
        "wall_s": time.perf_counter() - t_wall,
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "modal_demo_summary.json").write_text(json.dumps(summary, indent=1) + "\n")

    print(f"fairing-fsi modal demo ({summary['code_version']})")
    print(f"demo half-shell: {model.n_nodes} structural nodes, {info['n_faces']} aero faces "
          f"(TPS build + apply {info['tps_build_apply_s']:.2f} s)")
    print(f"free response from qdot0 = {qdot0} per mode, RK4, dt = {dt} s, {t.size - 1} steps, "
          f"q_dyn = {Q_DYN:g} Pa demo load")
    print(f"max nodal displacement {summary['max_nodal_displacement_m']:.4g} m")
    print(f"{'mode':>4} {'name':<12} {'f [Hz]':>7} {'f_resp':>7} {'F_static':>10} {'max|q|':>9} "
          f"{'delta':>9} {'+-':>8} {'expected':>9}  class")
    for i in range(model.n_modes):
        r = results[i]
        print(f"{i + 1:>4} {model.mode_names[i]:<12} {model.frequencies_hz[i]:>7.2f} "
              f"{summary['response_frequency_hz'][i]:>7.3f} {f_static[i]:>10.4g} "
              f"{summary['max_abs_q'][i]:>9.3g} "
              f"{r.delta:>9.4f} {r.stderr:>8.1e} {delta_expected[i]:>9.4f}  {r.cls}")
    print("expected: -2 pi zeta_net / sqrt(1 - zeta_net^2) of the continuous demo system; at dt = "
          f"{dt} s the held (weakly coupled) damping force shifts delta by O(dt)")
    if plot:
        path = _plot(out, t, res.q, results, model)
        print(f"plot: {path}")
    print(f"summary: {out / 'modal_demo_summary.json'}  ({summary['wall_s']:.2f} s)")
    return summary


def _plot(out: Path, t, q, results, model) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(model.n_modes, 1, figsize=(9, 2.1 * model.n_modes), sharex=True)
    for i, ax in enumerate(np.atleast_1d(axes)):
        r = results[i]
        ax.plot(t, q[:, i], lw=0.8, color="C0")
        if r.peaks.size:
            tp = r.peaks[:, 0]
            n = (tp - tp[0]) * r.frequency_hz
            env = r.peaks[0, 1] * np.exp(r.delta * n)
            ax.plot(tp, r.offset + env, "--", color="C3", lw=1.0)
            ax.plot(tp, r.offset - env, "--", color="C3", lw=1.0)
            ax.axvspan(*r.window, color="0.92", zorder=-1)
        ax.set_ylabel(f"q{i + 1}")
        ax.set_title(f"mode {i + 1} ({model.mode_names[i]}, {model.frequencies_hz[i]:.1f} Hz): "
                     f"delta = {r.delta:+.4f} +- {r.stderr:.1e} per cycle, {r.cls}", fontsize=9)
    np.atleast_1d(axes)[-1].set_xlabel("t [s]")
    fig.tight_layout()
    path = out / "modal_demo_response.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("modal_demo_out"), help="output folder")
    ap.add_argument("--duration", type=float, default=12.0, help="simulated time [s]")
    ap.add_argument("--dt", type=float, default=0.005, help="time step [s]")
    ap.add_argument("--no-plot", action="store_true", help="skip the plot")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    run(args.out, duration=args.duration, dt=args.dt, plot=not args.no_plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
