"""Benchmark of the TPS/RBF interpolation operator: build and apply times.

Structural points on a half-cylinder shell (radius 2.6 m, length 10 m, the
size of the fairing's cylindrical part) are interpolated onto the cell centres
of a finer grid on the same surface (the "aerodynamic faces": 2e4, 5e4 and
2e5 of them for 1e3, 1e4 and 1e5 structural points), as the coupling loop
does once per run:

* ``build``: duplicate/planarity checks, assembly and factorisation of the
  (p + 4) saddle system (dense LU for global kernels, sparse LU + Schur
  complement for Wendland C2);
* ``operator``: target evaluation matrix (dense, sparse, or on the fly);
* ``apply_modes``: four vector mode shapes (12 right-hand sides) at the targets;
* ``transpose``: force transfer ``H^T`` of a (n_t, 3) force field.

Cases: p = 1e3 (all kernels), 1e4 (all kernels; the global ones dense),
1e5 (Wendland C2 only: a dense 1e5 system needs 80 GB). The Wendland support
radius is 4 node spacings (its accuracy then saturates: stationary compact
RBFs do not converge under refinement), plus 8 and 12 spacings at p = 1e4. The accuracy of each
case is the error of interpolating the smooth field
``sin(pi x / L) cos(psi) + 0.1 x`` (max and RMS over the targets).

Writes ``benchmarks/results/interpolation.json`` and ``interpolation.png``.
Timings come from a shared 2-core machine: each is the median of ``--repeat``
runs (1 for the large cases) and is noisy at the 20-50 % level.

Run: ``python benchmarks/interpolation.py`` (about 3-6 minutes).
"""

from __future__ import annotations

import argparse
import logging
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import figure_path, write_result  # noqa: E402

from fsi_core.interpolation import RBFInterpolator, rbf_kernels  # noqa: E402
from fsi_core.progress import progress  # noqa: E402

RADIUS, LENGTH = 2.6, 10.0
#: aerodynamic wall faces for each structural point count: a fairing surface mesh
#: has 1e4-2e5 wall faces whatever the FE model's node count
TARGETS = {1000: 20_000, 10_000: 50_000, 100_000: 200_000}
SUPPORT_FACTOR = 4.0  # Wendland support radius in structural node spacings


def shell_points(n: int, offset: bool = False):
    """About n points on the half-cylinder surface (structured grid, or its cell centres)."""
    h = np.sqrt(np.pi * RADIUS * LENGTH / n)
    nth, nx = max(3, int(round(np.pi * RADIUS / h))), max(3, int(round(LENGTH / h)))
    if offset:
        nth, nx = nth + 1, nx + 1
    th, xs = np.linspace(0.0, np.pi, nth), np.linspace(0.0, LENGTH, nx)
    if offset:
        th, xs = 0.5 * (th[:-1] + th[1:]), 0.5 * (xs[:-1] + xs[1:])
    tt, xx = np.meshgrid(th, xs, indexing="ij")
    pts = np.stack([xx.ravel(), -RADIUS * np.sin(tt.ravel()), RADIUS * np.cos(tt.ravel())], axis=1)
    return pts, h


def field(x):
    psi = np.arctan2(-x[:, 1], x[:, 2])
    return np.sin(np.pi * x[:, 0] / LENGTH) * np.cos(psi) + 0.1 * x[:, 0]


def run_case(kernel: str, n_src: int, repeat: int, rng, support_factor: float = SUPPORT_FACTOR) -> dict:
    src, h = shell_points(n_src)
    tgt_n = TARGETS.get(n_src, 5 * n_src)
    tgt, _ = shell_points(tgt_n, offset=True)
    opts = {"support_radius": support_factor * h} if rbf_kernels.get(kernel).needs_support else {}
    shapes = rng.normal(size=(4, src.shape[0], 3))
    forces = rng.normal(size=(tgt.shape[0], 3))
    names = ("build", "operator", "apply_modes", "transpose")
    times = {k: [] for k in names}
    cpu = {k: [] for k in names}

    def clock():
        return time.perf_counter(), time.process_time()

    for _ in range(repeat):
        c0 = clock()
        interp = RBFInterpolator(src, kernel, **opts)
        c1 = clock()
        op = interp.operator(tgt)
        c2 = clock()
        op.apply_modes(shapes)
        c3 = clock()
        op.transfer_forces(forces)
        c4 = clock()
        for k, a, b in zip(names, (c0, c1, c2, c3), (c1, c2, c3, c4)):
            times[k].append(b[0] - a[0])
            cpu[k].append(b[1] - a[1])
    err = op.apply(field(src)) - field(tgt)
    out = {
        "kernel": kernel, "n_sources": int(src.shape[0]), "n_targets": int(tgt.shape[0]),
        "node_spacing_m": h, "support_radius_m": opts.get("support_radius"),
        "support_in_spacings": support_factor if opts else None,
        "storage": op.storage, "nnz_per_row": getattr(interp, "nnz_per_row", None),
        "repeats": repeat,
        **{f"{k}_s": statistics.median(v) for k, v in times.items()},
        **{f"{k}_cpu_s": statistics.median(v) for k, v in cpu.items()},
        "max_error": float(np.abs(err).max()), "rms_error": float(np.sqrt(np.mean(err**2))),
    }
    out["build_plus_apply_s"] = out["build_s"] + out["operator_s"] + out["apply_modes_s"]
    return out


def plot(cases, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    default = [c for c in cases if c["support_in_spacings"] in (None, SUPPORT_FACTOR)]
    for j, kernel in enumerate(sorted({c["kernel"] for c in default})):
        cs = sorted((c for c in default if c["kernel"] == kernel), key=lambda c: c["n_sources"])
        n = [c["n_sources"] for c in cs]
        a1.loglog(n, [c["build_s"] for c in cs], "o-", color=f"C{j}", label=f"{kernel} build")
        a1.loglog(n, [c["operator_s"] + c["apply_modes_s"] for c in cs], "s--", color=f"C{j}",
                  label=f"{kernel} operator + 4 modes")
        a2.loglog(n, [c["max_error"] for c in cs], "o-", color=f"C{j}", label=f"{kernel} max")
        a2.loglog(n, [c["rms_error"] for c in cs], "s--", color=f"C{j}", label=f"{kernel} rms")
    for c in cases:
        if c["support_in_spacings"] not in (None, SUPPORT_FACTOR):
            a2.annotate(f"R={c['support_in_spacings']:g}h", (c["n_sources"], c["max_error"]), fontsize=7)
            a2.plot(c["n_sources"], c["max_error"], "kx")
    a1.set_xlabel("structural points p (targets 2e4, 5e4, 2e5)")
    a1.set_ylabel("time [s] (shared 2-core machine)")
    a1.legend(fontsize=7)
    a1.grid(True, which="both", alpha=0.3)
    a2.set_xlabel("structural points p")
    a2.set_ylabel("interpolation error of a smooth field")
    a2.legend(fontsize=7)
    a2.grid(True, which="both", alpha=0.3)
    fig.suptitle("TPS/RBF interpolation operator on a half-cylinder shell")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="TPS/RBF interpolation benchmark")
    ap.add_argument("--repeat", type=int, default=3, help="repeats of the small cases (median)")
    ap.add_argument("--quick", action="store_true", help="only p = 1e3 (smoke run)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    rng = np.random.default_rng(0)
    plan = [(k, 1000, args.repeat, SUPPORT_FACTOR) for k in rbf_kernels.names()]
    if not args.quick:
        plan += [(k, 10_000, 1, SUPPORT_FACTOR) for k in rbf_kernels.names()]
        # accuracy / cost of the compact kernel against its support radius
        plan += [("wendland_c2", 10_000, 1, f) for f in (8.0, 12.0)]
        plan += [("wendland_c2", 100_000, 1, SUPPORT_FACTOR)]
    # warm-up: compile the numba kernels outside the timings
    warm = shell_points(50)[0]
    for dense_limit in (10**9, 1):
        op = RBFInterpolator(warm, dense_limit=dense_limit).operator(shell_points(60, True)[0])
        op.transfer_forces(np.ones((op.shape[0], 3)))
        op.apply(np.ones(warm.shape[0]))
    cases = []
    for kernel, n, rep, fac in progress(plan, desc="interpolation cases"):
        c = run_case(kernel, n, rep, rng, fac)
        print(f"{kernel:>13} p={c['n_sources']:>6} nt={c['n_targets']:>6} build {c['build_s']:8.3f} s  "
              f"operator {c['operator_s']:7.3f} s  4 modes {c['apply_modes_s']:7.3f} s  H^T {c['transpose_s']:7.3f} s  "
              f"(build CPU {c['build_cpu_s']:.3f} s)  max err {c['max_error']:.2e}  ({c['storage']}"
              + (f", R = {fac:g} h" if c["support_radius_m"] else "") + ")", flush=True)
        cases.append(c)
    payload = {
        "cases": cases,
        "setup": {"surface": f"half-cylinder R = {RADIUS} m, L = {LENGTH} m", "targets_for_sources": TARGETS,
                  "wendland_support_in_spacings": SUPPORT_FACTOR, "fields_applied": "4 vector modes (12 RHS)",
                  "timing": "wall-clock (*_s) and process CPU time summed over threads (*_cpu_s), median of "
                            "repeats, on a shared 2-core machine (load average ~7 during the run: wall "
                            "times are several times the CPU times); numba kernels warmed up first"},
    }
    path = write_result("interpolation", payload)
    plot(cases, figure_path("interpolation"))
    print(f"wrote {path} and {figure_path('interpolation')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
