"""Plan a fairing recovery from a saved ROM and a dataset (paper Sect. 6; edit the settings below).

Run::

    python examples/plan.py --rom models/volterra.npz --modal models/fairing_modes.npz \\
        --dataset data/reference --out plan_report

What it does:

1. loads the stability predictor: the saved ROM file(s) (``rom.load_model``; give ``--rom``
   twice, e.g. Volterra and neural, to use their spread as the uncertainty) around the
   fairing's modal model (``ModalModel.load``), as ``rom.ROMStabilityPredictor``; the static
   temperature of each (Mach, q) condition comes from the standard atmosphere
   (``StandardAtmosphere1976.temperature_from_mach_q``);
2. builds the drag model Cd(alpha, Mach) from the dataset's runs table (column ``cd``) and its
   reference area from the run records, and the vehicle (mass, skin mass that scales with tau)
   from the runs' structural model (``Vehicle.from_record``), with the mass-proportional cost
   weights scaled to it (``CostWeights.for_mass``);
3. plans with each of the paper's methods alone and combined (Table 4, with costs), iterating
   plan -> trajectory -> plan until the plan is consistent with its own descent;
4. writes the report folder: ``report.md``, ``path.png`` (Fig. 25), ``danger_map.png``
   (Fig. 24), ``delta_path.png`` (Fig. 26, ROM only until verified) and ``summary.json``.

Re-verification with the full solver and the ROM-refit loop: ``examples/verify_plan.py``.
Settings can also come from a TOML file (``--config``) with ``[descent]`` and ``[planner]``
tables (keys as in :class:`planner.DescentConfig` / :class:`planner.PlannerConfig`).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

from planner import (
    CostWeights,
    DescentConfig,
    DragModel,
    PlannerConfig,
    RecoveryPlanner,
    comparison_markdown,
    comparison_table,
    write_report,
)
from planner.atmosphere import StandardAtmosphere1976
from planner.descent import InitialState, Vehicle

log = logging.getLogger("plan")

# --------------------------------------------------------------------------------------------
# Settings a user edits (or override them with --config case.toml)
# --------------------------------------------------------------------------------------------
# The vehicle's mass and the skin mass that scales with tau are taken from the structural model
# of the dataset's runs (Vehicle.from_record, see with_structure below); the defaults of Vehicle
# are the default FE fairing's (2057.6 kg, skins 1924.3 kg; planner.descent docstring).
NATURAL_ALPHA_DEG = 90.0  # the attitude flown without control (an assumption: planner.descent)
DESCENT = DescentConfig(
    vehicle=Vehicle(natural_alpha_deg=NATURAL_ALPHA_DEG),
    initial=InitialState(altitude_m=110e3, speed_m_s=2000.0, flight_path_angle_deg=20.0),
)
PLANNER = PlannerConfig(
    mach_edges=(0.85, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2),  # the paper's band, 7 segments
    angles_deg=(0.0, 20.0, 45.0, 70.0, 90.0),  # the paper's angles of attack
    taus=(1.0, 1.2, 1.5, 1.8),  # the paper's thickness factors
    max_angle_change_deg=50.0,
    margin=0.01,
    k_sigma=2.0,  # delta + 2 sigma <= -0.01 per cycle
    # kg-equivalent weights; the attitude and chute terms scale with the vehicle mass
    # (CostWeights.for_mass, applied to the dataset's vehicle in with_structure)
    weights=CostWeights(added_mass_per_kg=1.0),
)
METHOD = "combined"  # the plan to report: "combined", "thicken", "attitude", "chute" or "none"


def load_predictor(rom_paths, modal_path, atmosphere):
    """The ROM stability predictor (interfaces.md) from saved ROM files and the modal model."""
    try:
        import rom
        from fsi_core.structure.modal import ModalModel
    except ImportError as exc:  # pragma: no cover - depends on the installation
        sys.exit(
            f"cannot import the ROM layer ({exc}); train and save a ROM first "
            "(examples/train_rom.py)"
        )
    for p in rom_paths:
        if not Path(p).exists():
            sys.exit(f"ROM file {p!r} does not exist (train and save one first)")
    if not Path(modal_path).exists():
        sys.exit(f"modal model {modal_path!r} does not exist")
    roms = [rom.load_model(p) for p in rom_paths]
    modal = ModalModel.load(modal_path)
    sigma = "both" if len(roms) > 1 else "ensemble"
    return rom.ROMStabilityPredictor(
        roms, modal, temperature=atmosphere.temperature_from_mach_q, sigma=sigma
    )


def with_structure(descent, planner_cfg, dataset_path, *, keep_vehicle=False, keep_weights=False):
    """The descent and planner settings with the vehicle of the dataset's structural model.

    The mass and the thickness-scaled skin mass come from the ``structure.model`` section of the
    first completed run (:meth:`planner.Vehicle.from_record`); the mass-proportional cost
    weights are rescaled to that mass (:meth:`planner.CostWeights.for_mass`) unless
    ``keep_weights``. ``keep_vehicle`` (a ``[descent.vehicle]`` table given) keeps the vehicle.
    """
    import data

    veh = descent.vehicle
    if not keep_vehicle:
        ds = data.Dataset(dataset_path)
        runs = ds.runs
        done = runs[runs["status"] == "completed"] if "status" in runs.columns else runs
        for rid in done["run_id"]:
            rec = ds.record(rid)
            if "model" in ((rec.config or {}).get("structure") or {}):
                veh = Vehicle.from_record(
                    rec,
                    natural_alpha_deg=veh.natural_alpha_deg,
                    reference_area_m2=veh.reference_area_m2,
                )
                break
        else:
            log.warning("no run of %s carries a structure model; using %s", dataset_path, veh)
        descent = descent.replace(vehicle=veh)
    if not keep_weights:
        w = planner_cfg.weights
        planner_cfg = planner_cfg.replace(
            weights=CostWeights.for_mass(
                veh.mass_kg,
                added_mass_per_kg=w.added_mass_per_kg,
                chute_mach_per_unit=w.chute_mach_per_unit,
            )
        )
    return descent, planner_cfg


def load_drag(dataset_path):
    """Cd(alpha, Mach) from the dataset's completed runs."""
    try:
        import data
    except ImportError as exc:  # pragma: no cover
        sys.exit(f"cannot import the data layer ({exc})")
    if not Path(dataset_path).exists():
        sys.exit(f"dataset {dataset_path!r} does not exist")
    return DragModel.from_dataset(data.Dataset(dataset_path))


def load_settings(path):
    """``(descent, planner config, parsed TOML)`` from ``--config`` (or the defaults above)."""
    descent, planner_cfg, case = DESCENT, PLANNER, {}
    if path:
        import tomllib

        with open(path, "rb") as fh:
            case = tomllib.load(fh)
        if "descent" in case:
            descent = DescentConfig.from_dict(case["descent"], name="descent")
        if "planner" in case:
            planner_cfg = PlannerConfig.from_dict(case["planner"], name="planner")
    return descent, planner_cfg, case


def add_input_arguments(ap: argparse.ArgumentParser, dataset_help: str) -> None:
    """The inputs every planning script takes: ROM file(s), modal model, dataset."""
    ap.add_argument(
        "--rom", action="append", required=True, help="saved ROM file (repeat for several families)"
    )
    ap.add_argument(
        "--modal", required=True, help="modal model file of the fairing (ModalModel.save)"
    )
    ap.add_argument("--dataset", required=True, help=dataset_help)


def setup_logging(verbose: bool) -> None:
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_input_arguments(ap, "dataset folder (data.Dataset) with drag coefficients")
    ap.add_argument("--config", help="TOML file with [descent] and/or [planner] tables")
    ap.add_argument("--method", default=METHOD, help="which plan to report (default: %(default)s)")
    ap.add_argument("--out", default="plan_report", help="report folder")
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    setup_logging(args.verbose)

    descent, planner_cfg, case = load_settings(args.config)
    descent, planner_cfg = with_structure(
        descent,
        planner_cfg,
        args.dataset,
        keep_vehicle="vehicle" in case.get("descent", {}),
        keep_weights="weights" in case.get("planner", {}),
    )
    v = descent.vehicle
    print(
        f"vehicle: {v.mass_kg:.1f} kg, {v.shell_mass_kg:.1f} kg of it scales with tau "
        f"(+{v.added_mass(1.5):.0f} kg at 1.5)"
    )

    stages = {}
    t0 = time.perf_counter()
    atmosphere = StandardAtmosphere1976()
    predictor = load_predictor(args.rom, args.modal, atmosphere)
    drag = load_drag(args.dataset)
    stages["load"] = time.perf_counter() - t0
    print(f"drag model: {drag}")

    t0 = time.perf_counter()
    planner = RecoveryPlanner(predictor, drag, descent, planner_cfg)
    results = planner.compare()
    stages["plan"] = time.perf_counter() - t0
    rows = comparison_table(results)
    print(comparison_markdown(rows))
    chosen = {r.method: r for r in results}.get(args.method)
    if chosen is None:
        sys.exit(f"--method {args.method!r}: not one of {[r.method for r in results]}")
    print(chosen.message)

    t0 = time.perf_counter()
    folder = write_report(
        args.out,
        chosen,
        predictor=predictor,
        comparison=results,
        stage_seconds=stages,
        settings=planner_cfg,
    )
    stages["report"] = time.perf_counter() - t0
    summary = json.loads((folder / "summary.json").read_text())
    summary["stage_seconds"] = stages
    (folder / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"report: {folder}/report.md  (stages: "
        + ", ".join(f"{k} {v:.1f} s" for k, v in stages.items())
        + ")"
    )
    return 0 if chosen.feasible else 2


if __name__ == "__main__":
    raise SystemExit(main())
