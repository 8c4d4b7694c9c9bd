"""The fairing case's typed config: errors name field and value, resolution as the hand merge did.

``resolve_config`` is ``FairingConfig.from_dict(config).to_dict()`` with the case's defaults
policy. It replaced a hand merge (``fsi_core/cases/fairing/case.py`` before this config
existed); the literal expectations below are that merge's resolved dicts for a few configs,
recorded with the hand merge as committed at 95a10fb (they equal those of 6a0461d's case.py
but for the solver fields added since), so the resolution - and the run ids of existing
datasets - stays what it was.

They hold every leaf the hand merge resolved that the fairing sets (its defaults policy, the
user's input) or that differed from the generic sections' own defaults; every other leaf of
the resolved config must be the generic section's default *now* (:func:`_generic_defaults`),
so the expectations do not go stale when a generic section gains a field.
"""

from __future__ import annotations

import copy
import dataclasses

import pytest

from data.schema import run_id_for, settings_hash
from fsi_core.cases.fairing.case import default_config, resolve_config, table2
from fsi_core.cases.fairing.config import (
    FairingConfig,
    FairingOutputSettings,
    FairingRunSettings,
    FairingStructureSettings,
)
from fsi_core.cases.fairing.mesh import FairingMeshSettings
from fsi_core.cfd import SolverSettings
from fsi_core.cfd.gas import FlightCondition
from fsi_core.config import Config, ConfigError
from fsi_core.coupling.settings import (
    AnalysisSettings,
    CouplingSettings,
    InterfaceSettings,
    RunSettings,
)

OLD_BASE = {
    "flight": {
        "alpha_deg": 0.0,
        "beta_deg": 0.0,
        "mach": 0.5,
        "q_dyn": 700.0,
        "temperature": 218.6,
    },
    "interface": {
        "fixed_patches": ["farfield"],
        "load_patches": ["fairing"],
        "monitor_point": [9.0, 0.0, 1.5],
        "moving_patches": ["fairing"],
    },
    "mesh": {
        "body_grading": 0.35,
        "edge_ratio": 0.6,
        "farfield_radius": 50.0,
        "farfield_size": 8.0,
        "optimize": True,
        "preset": "coarse",
        "size_factor": None,
        "surface_size": 0.3,
        "wake_alpha_deg": [0.0],
        "wake_beta_deg": 0.0,
        "wake_grading": 0.35,
        "wake_length": 2.0,
        "wake_radius": 1.2,
        "wake_ratio": 2.0,
    },
    "output": {
        "directory": None,
        "flow_every": 0,
        "histories": "essential",
        "snapshot_mode": 1,
        "snapshot_scale": None,
        "structure_snapshots": 0,
    },
    "run": {
        "dt": 0.005,
        "frozen_steps": 60,
        "kind": "free_response",
        "max_displacement": 0.45,
        "n_steps": 1000,
        "release_eta": 0.001,
        "steady_iterations": 150,
        "steady_orders": 3.0,
    },
    "solver": {
        "boundaries": {"fairing": "slip_wall", "farfield": "farfield"},
        "gas": {"gamma": 1.4, "gas_constant": 287.058, "viscosity": "inviscid"},
        "numerics": {
            "entropy_fix": 0.1,
            "limiter": "venkatakrishnan",
            "order": 2,
            "riemann": "roe",
            "venkat_k": 0.05,
        },
        "reference": {"area": 7.0685834705770345, "length": 9.0, "point": [4.5, 0.0, 0.0]},
        "time": {
            "cfl": 5.0,
            "cfl_max": 20.0,
            "cfl_ramp_iterations": 50,
            "inner_iterations": 10,
            "inner_orders": 2.0,
            "inner_solver": "lusgs",
            "min_inner_iterations": 2,
            "pseudo_cfl": 20.0,
            "pseudo_cfl_start": 5.0,
            "scheme": "dual_time",
            "sgs_limiter_updates": 1,
        },
    },
    "structure": {
        "model": {
            "damping_ratio": 0.0,
            "edge_longeron": {
                "depth": 0.0409,
                "offset": "inside",
                "shape": "box",
                "wall": 0.003408333333333333,
                "width": 0.0409,
            },
            "geometry": {
                "head_shape": "cone",
                "nose_radius": 1.0,
                "ring_frames": [4.0, 5.25, 6.5, 7.75, 9.0],
                "shell_length": 5.0,
                "shell_radius": 1.5,
                "stringer_angles_deg": [],
                "stringer_start": None,
                "total_length": 9.0,
            },
            "head_material": {
                "density": 3200.0,
                "poisson_ratio": 0.33,
                "youngs_modulus": 69000000000.0,
            },
            "head_thickness": 0.0126,
            "mesh_size": 0.1,
            "ring_frame": {
                "depth": 0.0682,
                "offset": "inside",
                "shape": "rectangle",
                "wall": None,
                "width": 0.02046,
            },
            "shell_material": {
                "density": 2500.0,
                "poisson_ratio": 0.33,
                "youngs_modulus": 15000000000.0,
            },
            "shell_thickness": 0.0223,
            "stiffener_material": {
                "density": 3200.0,
                "poisson_ratio": 0.33,
                "youngs_modulus": 69000000000.0,
            },
            "stringer": None,
        },
        "n_modes": 4,
        "tau": 1.0,
        "thickness": "shortcut",
    },
}

OLD_PATCHES = {
    "tiny_free": {
        "flight": {"alpha_deg": 90.0, "mach": 0.6, "q_dyn": 1000.0, "temperature": 220.0},
        "mesh": {"preset": "tiny", "wake_alpha_deg": [90.0]},
        "output": {"directory": "/tmp/snaps", "snapshot_mode": 4, "structure_snapshots": 3},
        "run": {"frozen_steps": 2, "n_steps": 20, "steady_iterations": 10},
        "runner": "fairing",
        "structure": {"model": {"mesh_size": 0.3}, "tau": 1.5},
    },
    "forced_partial_excitation": {
        "flight": {"alpha_deg": 90.0},
        "mesh": {"preset": "tiny", "wake_alpha_deg": [90.0]},
        "run": {
            "excitation": {
                "amplitude": None,
                "band_hz": [20.0, 60.0],
                "displacement": 0.01,
                "frequency_hz": None,
                "modes": None,
                "phases": None,
                "ramp_fraction": 0.1,
                "seed": 0,
                "signal": "random",
            },
            "kind": "forced_motion",
            "release_eta": None,
        },
    },
    "forced_amplitude": {
        "flight": {"alpha_deg": 45.0, "mach": 0.4, "q_dyn": 800.0, "temperature": 220.0},
        "mesh": {"wake_alpha_deg": [45.0]},
        "run": {
            "excitation": {
                "amplitude": [0.1, 0.2, 0.1, 0.05],
                "band_hz": [0.2, 20.0],
                "displacement": None,
                "frequency_hz": None,
                "modes": None,
                "phases": None,
                "ramp_fraction": 0.1,
                "seed": 3,
                "signal": "random",
            },
            "kind": "forced_motion",
            "release_eta": None,
        },
    },
    "reference_forced": {
        "flight": {"mach": 0.2, "q_dyn": 800.0, "temperature": 220.0},
        "run": {
            "excitation": {
                "amplitude": None,
                "band_hz": [0.2, 20.0],
                "displacement": 0.02,
                "frequency_hz": None,
                "modes": None,
                "phases": None,
                "ramp_fraction": 0.1,
                "seed": 0,
                "signal": "random",
            },
            "kind": "forced_motion",
            "release_eta": None,
        },
        "runner": "fairing",
    },
    "qdot0_reanalysis": {
        "analysis": {"transient_fraction": 0.3},
        "coupling": {"predictor": "displacement_second_order"},
        "flight": {
            "alpha_deg": 20.0,
            "beta_deg": 5.0,
            "mach": 0.7,
            "q_dyn": 600.0,
            "temperature": 230.0,
        },
        "interface": {"deformation": "spring"},
        "mesh": {"wake_alpha_deg": [20.0], "wake_beta_deg": 5.0},
        "meta": {"note": "x"},
        "run": {"n_steps": 50, "qdot0": [0.01, 0.0, 0.0], "release_eta": None},
        "solver": {"numerics": {"venkat_k": 0.1}, "time": {"inner_iterations": 20}},
        "structure": {"n_modes": 3, "tau": 1.2, "thickness": "reanalysis"},
    },
    "steady": {
        "flight": {"alpha_deg": 70.0, "mach": 0.85, "q_dyn": 800.0, "temperature": 220.0},
        "mesh": {"preset": "tiny", "wake_alpha_deg": [60.0, 80.0]},
        "run": {"kind": "steady", "release_eta": None},
    },
    "free_release_eta": {
        "flight": {"mach": 0.3, "q_dyn": 800.0, "temperature": 220.0},
        "output": {"histories": "all"},
        "run": {"max_displacement": 0.3, "release_eta": 0.002},
    },
}
CONFIGS = {
    "default_wc1": {"flight": {"mach": 0.5, "q_dyn": 700.0, "temperature": 218.6}},
    "tiny_free": {
        "runner": "fairing",
        "flight": {"mach": 0.6, "q_dyn": 1000.0, "temperature": 220.0, "alpha_deg": 90.0},
        "mesh": {"preset": "tiny"},
        "structure": {"tau": 1.5, "model": {"mesh_size": 0.3}},
        "run": {"steady_iterations": 10, "frozen_steps": 2, "n_steps": 20},
        "output": {"structure_snapshots": 3, "snapshot_mode": 4, "directory": "/tmp/snaps"},
    },
    "forced_partial_excitation": {
        "flight": {"mach": 0.5, "q_dyn": 700.0, "temperature": 218.6, "alpha_deg": 90.0},
        "mesh": {"preset": "tiny"},
        "run": {
            "kind": "forced_motion",
            "excitation": {"band_hz": [20.0, 60.0], "displacement": 0.01},
        },
    },
    "forced_amplitude": {
        "flight": {"mach": 0.4, "temperature": 220.0, "alpha_deg": 45.0, "q_dyn": 800.0},
        "run": {
            "kind": "forced_motion",
            "excitation": {"amplitude": [0.1, 0.2, 0.1, 0.05], "seed": 3},
        },
    },
    "reference_forced": {
        "runner": "fairing",
        "mesh": {"preset": "coarse"},
        "flight": {
            "temperature": 220.0,
            "beta_deg": 0.0,
            "mach": 0.2,
            "alpha_deg": 0.0,
            "q_dyn": 800.0,
        },
        "run": {"kind": "forced_motion"},
    },
    "qdot0_reanalysis": {
        "flight": {
            "mach": 0.7,
            "q_dyn": 600.0,
            "temperature": 230.0,
            "alpha_deg": 20.0,
            "beta_deg": 5.0,
        },
        "structure": {"tau": 1.2, "thickness": "reanalysis", "n_modes": 3},
        "run": {"qdot0": [0.01, 0.0, 0.0], "n_steps": 50},
        "solver": {"numerics": {"venkat_k": 0.1}, "time": {"inner_iterations": 20}},
        "interface": {"deformation": "spring"},
        "coupling": {"predictor": "displacement_second_order"},
        "analysis": {"transient_fraction": 0.3},
        "meta": {"note": "x"},
    },
    "steady": {
        "flight": {"mach": 0.85, "q_dyn": 800.0, "temperature": 220.0, "alpha_deg": 70.0},
        "mesh": {"preset": "tiny", "wake_alpha_deg": [60.0, 80.0]},
        "run": {"kind": "steady"},
    },
    "free_release_eta": {
        "flight": {"mach": 0.3, "q_dyn": 800.0, "temperature": 220.0},
        "run": {"release_eta": 0.002, "max_displacement": 0.3},
        "output": {"histories": "all"},
    },
}

_MISSING = object()


def _field_defaults(cls, drop=()) -> dict:
    out = {}
    for f in dataclasses.fields(cls):
        if f.name in drop:
            continue
        if f.default is not dataclasses.MISSING:
            v = f.default
        elif f.default_factory is not dataclasses.MISSING:
            v = f.default_factory()
        else:
            continue
        out[f.name] = (
            v.to_dict() if isinstance(v, Config) else (list(v) if isinstance(v, tuple) else v)
        )
    return out


def _generic_defaults() -> dict:
    """The generic sections' own defaults (the leaves the fairing leaves alone)."""
    solver = _field_defaults(SolverSettings, drop=("freestream", "output"))
    for k in ("mode", "dt"):
        solver["time"].pop(k)
    return {
        "solver": solver,
        "interface": InterfaceSettings().to_dict(),
        "coupling": CouplingSettings().to_dict(),
        "analysis": AnalysisSettings().to_dict(),
        "run": _field_defaults(
            RunSettings,
            drop=("checkpoint_every", "directory", "resume", "show_progress", "initial_state"),
        ),
    }


def _merged(base: dict, patch: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in patch.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merged(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _leaves(d, path=()):
    if isinstance(d, dict) and d:
        for k, v in d.items():
            yield from _leaves(v, (*path, k))
    else:
        yield path, d


def _get(d, path):
    for k in path:
        if not isinstance(d, dict) or k not in d:
            return _MISSING
        d = d[k]
    return d


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_resolution_is_the_hand_merge(name):
    expected = _merged(OLD_BASE, OLD_PATCHES.get(name, {}))
    got = resolve_config(copy.deepcopy(CONFIGS[name]))
    generic = _generic_defaults()
    # every leaf the hand merge set is the same
    for path, value in _leaves(expected):
        assert _get(got, path) == value, (name, path)
    # every other leaf is a generic section's own default (and nothing else appears)
    for path, value in _leaves(got):
        if _get(expected, path) is _MISSING:
            assert path[0] in generic, (name, path)
            assert _get(generic[path[0]], path[1:]) == value, (name, path, value)
    assert set(got) == set(expected) | set(generic)
    # idempotent, and the run id is that of the resolved config
    assert resolve_config(got) == got
    assert run_id_for(resolve_config(got)) == run_id_for(got)


def test_the_typed_config_holds_typed_sections():
    cfg = FairingConfig.from_dict(CONFIGS["tiny_free"])
    for name, cls in (
        ("flight", FlightCondition),
        ("structure", FairingStructureSettings),
        ("mesh", FairingMeshSettings),
        ("solver", SolverSettings),
        ("interface", InterfaceSettings),
        ("coupling", CouplingSettings),
        ("run", FairingRunSettings),
        ("analysis", AnalysisSettings),
        ("output", FairingOutputSettings),
    ):
        assert isinstance(getattr(cfg, name), cls), name
    assert isinstance(cfg.run, RunSettings)  # the coupled run settings, minus execution options
    assert cfg.to_dict() == resolve_config(CONFIGS["tiny_free"])
    # the solver holds the flight's free stream and the run's step; its table leaves them out
    assert cfg.solver.freestream == cfg.flight and cfg.solver.time.dt == cfg.run.dt == 0.005
    assert cfg.mesh.geometry == cfg.structure.model.geometry
    # sections built apart must describe one case
    other = cfg.flight.replace(mach=0.7)
    with pytest.raises(ConfigError, match="solver.freestream: differs from"):
        cfg.replace(flight=other)
    assert default_config() == resolve_config({"flight": table2(1)})


@pytest.mark.parametrize(
    "section, table, words",
    [
        ("structure", {"tau": 0.1}, "structure.tau = 0.1: thickness factor must lie in [0.2, 5]"),
        ("structure", {"tau": True}, "structure.tau: expected a number, got True"),
        ("structure", {"tau": "thick"}, "structure.tau: expected a number, got 'thick'"),
        ("structure", {"n_modes": 0}, "structure.n_modes = 0: must be an integer in [1, 20]"),
        ("structure", {"n_modes": 2.5}, "structure.n_modes: expected an integer, got 2.5"),
        ("structure", {"thickness": "guess"}, "structure.thickness = 'guess': must be 'shortcut'"),
        ("structure", {"modes": [1]}, "structure: unknown key 'modes'"),
        ("structure", {"model": {"tau": 2.0}}, "structure.model.tau: set it as structure.tau"),
        (
            "structure",
            {"model": {"mesh_size": -1}},
            "structure.model.mesh_size = -1.0: must be > 0",
        ),
        (
            "structure",
            {"model": {"geometry": {"head_shape": "dome"}}},
            "structure.model.geometry.head_shape = 'dome'",
        ),
        ("structure", {"geometry": {}}, "structure.geometry: only a Nastran source takes it"),
        ("mesh", {"preset": "huge"}, "mesh.preset = 'huge'"),
        ("mesh", {"geometry": {}}, "mesh.geometry: the CFD mesh uses the structure's geometry"),
        ("mesh", {"farfield_radius": 10.0}, "mesh.farfield_radius = 10.0: must be >= 2 fairing"),
        ("solver", {"freestream": {}}, "solver.freestream: the free stream comes from [flight]"),
        ("solver", {"output": {}}, "solver.output: the flow's VTK output is set in [output]"),
        ("solver", {"time": {"dt": 0.01}}, "solver.time.dt: set by the run"),
        ("solver", {"time": 3}, "solver.time = 3: expected a table"),
        ("solver", {"numerics": {"riemann": "nope"}}, "solver.numerics.riemann = 'nope'"),
        ("solver", {"numerics": {"venkat_k": -1.0}}, "solver.numerics.venkat_k = -1.0"),
        ("interface", {"deformation": "magic"}, "interface.deformation = 'magic'"),
        (
            "interface",
            {"monitor_point": [1.0, 2.0]},
            "interface.monitor_point: expected 3 elements",
        ),
        ("coupling", {"scheme": "loose"}, "coupling.scheme = 'loose'"),
        ("analysis", {"transient_fraction": 1.5}, "analysis.transient_fraction = 1.5"),
        ("run", {"kind": "wobble"}, "run.kind = 'wobble'"),
        ("run", {"dt": -0.01}, "run.dt = -0.01: must be > 0"),
        ("run", {"n_steps": -3}, "run.n_steps = -3: must be >= 0"),
        ("run", {"directory": "/tmp/x"}, "run.directory: an execution option"),
        ("run", {"release_eta": -1e-3}, "run.release_eta = -0.001: must be a number > 0"),
        ("run", {"release_eta": 1e-3, "qdot0": [0.1, 0, 0, 0]}, "run.release_eta and run.qdot0"),
        (
            "run",
            {"kind": "rigid", "release_eta": 2e-3},
            "run.release_eta = 0.002: only a free response is released (kind = 'rigid')",
        ),
        (
            "run",
            {"kind": "forced_motion", "excitation": {"band_hz": [20.0, 0.2]}},
            "run.excitation.band_hz = [20.0, 0.2]: must be [f_low, f_high]",
        ),
        ("run", {"kind": "forced_motion", "excitation": 5}, "run.excitation = 5: expected a table"),
        ("run", {"excitation": {"displacement": 0.01}}, "run.excitation: only a forced-motion run"),
        ("output", {"histories": "some"}, "output.histories = 'some': must be 'essential'"),
        (
            "output",
            {"snapshot_mode": 5},
            "output.snapshot_mode = 5: must be a mode number in [1, 4]",
        ),
        ("output", {"flow_every": -2}, "output.flow_every = -2: must be >= 0"),
        ("output", {"structure_snapshots": 9}, "output.directory = None: VTK snapshots need a"),
        ("output", {"pictures": 1}, "output: unknown key 'pictures'"),
    ],
)
def test_errors_name_the_field_and_the_value(section, table, words):
    with pytest.raises(ConfigError, match=_literal(words)):
        resolve_config({"flight": table2(1), section: table})


@pytest.mark.parametrize(
    "config, words",
    [
        ({"flight": table2(1), "solvers": {}}, "config: unknown section 'solvers'"),
        ({"flight": table2(1), "run": 5}, "config.run = 5: expected a table"),
        ({"mesh": {"preset": "tiny"}}, "config.flight: missing"),
        ({"flight": {"mach": 4.0}}, "flight.mach = 4.0: must lie in [0.05, 3]"),
        ({"flight": {"mach": 0.5, "density": 1.0}}, "flight.density = 1.0: the fairing case"),
        ([1, 2], "config: expected a table (dict), got list"),
    ],
)
def test_top_level_errors_name_the_field_and_the_value(config, words):
    with pytest.raises(ConfigError, match=_literal(words)):
        resolve_config(config)


def _literal(words: str) -> str:
    import re

    return re.escape(words)


def test_a_setting_at_its_neutral_default_does_not_change_the_run_id():
    """A setting added after runs were stored (fsi_core.coupling.record.NEUTRAL_DEFAULTS)
    leaves the identity of a config that holds its neutral value unchanged, so stored runs
    keep their ids; another value is a different run."""
    cfg = resolve_config(default_config())
    assert cfg["solver"]["time"]["initial_guess"] == "previous"
    without = copy.deepcopy(cfg)
    del without["solver"]["time"]["initial_guess"]
    assert run_id_for(cfg) == run_id_for(without)
    assert settings_hash(cfg) == settings_hash(without)
    other = copy.deepcopy(cfg)
    other["solver"]["time"]["initial_guess"] = "extrapolate"
    assert run_id_for(other) != run_id_for(cfg)
    assert settings_hash(other) != settings_hash(cfg)
