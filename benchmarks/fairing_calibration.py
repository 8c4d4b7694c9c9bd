"""How the default fairing thicknesses and stiffener sizes were chosen (reproducible search).

The paper (Section 3.2) gives the first four elastic frequencies of its
"shells with stiffeners" model, 2.2, 5.8, 9.1 and 11.5 Hz (mode 1 torsional,
mode 2 breathing), but not the thicknesses or stiffener sizes. This script
finds physical parameters of our model that reproduce them:

* **Free parameters** (searched in log space, bounds in brackets): cylindrical
  shell skin thickness t_s [4, 40] mm, head skin thickness t_h [2, 20] mm,
  ring-frame depth d_r [30, 250] mm (solid rectangle, width 0.3 d_r), and the
  separation-edge longeron size d_e [30, 250] mm (square box, wall d_e/12).
* **Fixed** (not tuned): geometry (R = 1.5 m, 5 m shell, 9 m total, 1 m nose
  radius, cone head, ring frames at x = 4, 5.25, 6.5, 7.75, 9 m), Table 1
  materials, stiffener material = the head's metal, inside offsets, default
  mesh size.
* **Objective**: least squares of ``ln(f_i / f_paper_i)``, i = 1..4
  (scipy ``least_squares``, trust-region reflective, forward differences with
  relative step 0.02, deterministic), from the start point t_s = 15 mm,
  t_h = 6 mm, d_r = d_e = 100 mm.
* **Acceptance**: every frequency within 15 % of the paper and mode 1
  classified "torsion", mode 2 "breathing" (``fsi_core.structure.classify``).
  The optimum is rounded to 0.1 mm and the rounded defaults are re-analysed;
  those are the values in ``FairingStructure``'s defaults.

Frequencies are never scaled: each evaluation is a full FE modal analysis.
Writes ``benchmarks/results/fairing_calibration.json``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import write_result  # noqa: E402

from fsi_core.structure.classify import classify_modes  # noqa: E402
from fsi_core.structure.fairing import (BeamSection, FairingAssembler, FairingStructure,  # noqa: E402
                                        fairing_modes)

TARGET_HZ = np.array([2.2, 5.8, 9.1, 11.5])
TARGET_TYPES = ("torsion", "breathing")
START = np.array([0.015, 0.006, 0.100, 0.100])  # t_s, t_h, d_r, d_e [m]
LOWER = np.array([0.004, 0.002, 0.030, 0.030])
UPPER = np.array([0.040, 0.020, 0.250, 0.250])
NAMES = ("shell_thickness_m", "head_thickness_m", "ring_frame_depth_m", "edge_longeron_size_m")


def config_of(params, base: FairingStructure) -> FairingStructure:
    ts, th, dr, de = (float(v) for v in params)
    return base.replace(shell_thickness=ts, head_thickness=th,
                        ring_frame=BeamSection(shape="rectangle", depth=dr, width=0.3 * dr),
                        edge_longeron=BeamSection(shape="box", depth=de, width=de, wall=de / 12.0))


def main() -> dict:
    base = FairingStructure()
    asm = FairingAssembler(base)
    history = []
    t0 = time.perf_counter()

    def evaluate(params):
        cfg = config_of(params, base)
        fe = asm.fe_model(cfg)
        sol = fairing_modes(fe, 4)
        return cfg, fe, sol

    def residual(logp):
        p = np.exp(logp)
        _, fe, sol = evaluate(p)
        f = sol.frequencies_hz
        history.append({"params": p.tolist(), "frequencies_hz": f.tolist(),
                        "mass_kg": fe.info["mass_kg"]["total"]})
        print(f"{len(history):3d} " + " ".join(f"{1e3 * v:7.2f}" for v in p) + " mm -> "
              + " ".join(f"{v:6.3f}" for v in f) + " Hz", flush=True)
        return np.log(f / TARGET_HZ)

    res = least_squares(residual, np.log(START), bounds=(np.log(LOWER), np.log(UPPER)),
                        diff_step=0.02, xtol=1e-4, ftol=1e-6)
    opt = np.exp(res.x)
    rounded = np.round(opt * 1e4) / 1e4  # 0.1 mm
    cfg, fe, sol = evaluate(rounded)
    labels = [m.label for m in classify_modes(fe.nodes, fe.translations(sol.shapes), fe.nodal_mass())]
    f = sol.frequencies_hz
    err = f / TARGET_HZ - 1.0
    ok = bool(np.all(np.abs(err) <= 0.15) and tuple(labels[:2]) == TARGET_TYPES)
    payload = {
        "frequencies_hz": f.tolist(),
        "target_hz": TARGET_HZ.tolist(),
        "relative_error": err.tolist(),
        "mode_types": labels,
        "accepted": ok,
        "defaults": {k: float(v) for k, v in zip(NAMES, rounded)},
        "optimum_unrounded": {k: float(v) for k, v in zip(NAMES, opt)},
        "start": {k: float(v) for k, v in zip(NAMES, START)},
        "bounds": {k: [float(a), float(b)] for k, a, b in zip(NAMES, LOWER, UPPER)},
        "section_rules": {"ring_frame": "solid rectangle, width = 0.3 depth",
                          "edge_longeron": "square box, wall = size / 12"},
        "mass_kg": fe.info["mass_kg"],
        "mesh_size_m": base.mesh_size,
        "n_evaluations": len(history),
        "optimizer": {"method": "scipy.optimize.least_squares (trf)", "status": int(res.status),
                      "message": str(res.message), "cost": float(res.cost)},
        "history": history,
        "config": cfg.to_dict(),
        "wall_s": time.perf_counter() - t0,
    }
    path = write_result("fairing_calibration", payload)
    print(f"defaults: {payload['defaults']}\nfrequencies {np.round(f, 3)} Hz, errors {np.round(100 * err, 1)} %, "
          f"types {labels}, accepted={ok}\nwrote {path}")
    return payload


if __name__ == "__main__":
    main()
