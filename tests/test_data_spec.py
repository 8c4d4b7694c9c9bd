"""Sweep specs: TOML parsing, expansion (product, zipped lists, points), validation errors."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from data import SweepSpec, run_id_for
from data.runners import resolve_runner, runner_reference, runners
from fsi_core.config import ConfigError

SPEC = """
[sweep]
name = "demo"
runner = "test_data_runners:oscillator"
description = "grid x zip x points"

[base]
run = { kind = "free_response", dt = 0.005, n_steps = 100 }
flight = { temperature = 220.0, q_dyn = 600.0 }
structure = { frequency_hz = 2.0 }

[grid]
mach = [0.4, 0.5, 0.6]
alpha_deg = { start = 0.0, stop = 90.0, step = 45.0 }

[zip]
tau = [1.0, 1.5]
"structure.damping_ratio" = [0.01, 0.02]

[[points]]
kind = "free_response"

[[points]]
kind = "forced_motion"
"run.excitation" = "chirp"
"""


def _spec(tmp_path, text=SPEC):
    p = tmp_path / "spec.toml"
    p.write_text(text)
    return SweepSpec.from_toml(p)


def test_expansion_is_the_product_of_grid_zip_and_points(tmp_path):
    spec = _spec(tmp_path)
    configs = spec.expand()
    assert len(configs) == 3 * 3 * 2 * 2
    got = {
        (
            c["flight"]["mach"],
            c["flight"]["alpha_deg"],
            c["structure"]["tau"],
            c["structure"]["damping_ratio"],
            c["run"]["kind"],
            c["run"].get("excitation"),
        )
        for c in configs
    }
    want = {
        (m, a, t, z, k, e)
        for m, a, (t, z), (k, e) in itertools.product(
            [0.4, 0.5, 0.6],
            [0.0, 45.0, 90.0],
            [(1.0, 0.01), (1.5, 0.02)],
            [("free_response", None), ("forced_motion", "chirp")],
        )
    }
    assert got == want
    for c in configs:  # base merged into every point, runner set, ids unique and reproducible
        assert c["runner"] == "test_data_runners:oscillator"
        assert c["flight"]["temperature"] == 220.0 and c["run"]["n_steps"] == 100
    assert len(set(spec.run_ids())) == len(configs)
    assert spec.run_ids() == _spec(tmp_path).run_ids()
    assert "grid x zip x points" in spec.source_text


def test_linspace_range_and_scalar_values(tmp_path):
    text = SPEC.replace(
        "alpha_deg = { start = 0.0, stop = 90.0, step = 45.0 }",
        "alpha_deg = { start = 0.0, stop = 0.3, num = 4 }\nbeta_deg = 5.0",
    )
    spec = _spec(tmp_path, text)
    alphas = sorted({c["flight"]["alpha_deg"] for c in spec.expand()})
    # rounded to 12 significant digits, so a range value hashes like the typed value 0.1
    assert alphas == [0.0, 0.1, 0.2, 0.3]
    assert {c["flight"]["beta_deg"] for c in spec.expand()} == {5.0}


def test_duplicates_are_removed_and_defaults_hashed():
    spec = SweepSpec.from_dict(
        {
            "sweep": {"name": "dups", "runner": "test_data_runners:with_defaults"},
            "base": {"run": {"kind": "steady"}, "flight": {"mach": 0.5}},
            "grid": {"alpha_deg": [0.0, 0.0, 10.0]},
        }
    )
    configs = spec.expand()
    assert len(configs) == 2
    # the runner's resolve_config hook ran before hashing: the default is part of the identity
    assert all(c["solver"]["cfl"] == 2.0 for c in configs)
    assert run_id_for(configs[0]) == spec.run_ids()[0]


def test_from_configs_for_explicit_points():
    from test_data_runners import base_config

    cfgs = [base_config(mach=m) for m in (0.3, 0.7)]
    for c in cfgs:
        del c["runner"]
    spec = SweepSpec.from_configs(cfgs, name="verify", runner="test_data_runners:oscillator")
    assert [c["flight"]["mach"] for c in spec.expand()] == [0.3, 0.7]
    with pytest.raises(ConfigError, match=r"configs\[0\]: missing 'runner'"):
        SweepSpec.from_configs(cfgs)


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            ("mach = [0.4, 0.5, 0.6]", "mach = [0.4, -0.5]"),
            r"grid\.mach = \(0\.4, -0\.5\): \[1\] = -0\.5 must be > 0",
        ),
        (("mach = [0.4, 0.5, 0.6]", "mahc = [0.4]"), r"grid: unknown key 'mahc'"),
        (
            ("mach = [0.4, 0.5, 0.6]", "mach = []"),
            r"grid\.mach = \(\): must hold at least one value",
        ),
        (
            ("mach = [0.4, 0.5, 0.6]", "mach = [0.4, 'fast']"),
            r"grid\.mach\[1\]: expected a number, got 'fast'",
        ),
        (
            ("mach = [0.4, 0.5, 0.6]", "mach = [0.4]\ntau = [2.0]"),
            r"'tau' is swept in both grid\.tau and zip",
        ),
        (
            ("tau = [1.0, 1.5]", "tau = [1.0, 1.5, 1.8]"),
            r"zip\.structure\.damping_ratio has 2 values but zip\.tau has 3",
        ),
        (
            ('kind = "forced_motion"', 'kind = "forced"'),
            r"points\[1\]\.kind = \('forced',\): \[0\] = 'forced' must be one of",
        ),
        (
            (
                "alpha_deg = { start = 0.0, stop = 90.0, step = 45.0 }",
                "alpha_deg = { start = 0.0, stop = 90.0 }",
            ),
            r"grid\.alpha_deg.*give exactly one of 'num' and 'step'",
        ),
        (
            ("alpha_deg = { start = 0.0, stop = 90.0, step = 45.0 }", "alpha_deg = [0.0, 200.0]"),
            r"grid\.alpha_deg = \(0\.0, 200\.0\): \[1\] = 200\.0 must lie in \[-180\.0, 180\.0\]",
        ),
        (
            ('runner = "test_data_runners:oscillator"', 'runner = "test_data_runners:nope"'),
            r"sweep\.runner = 'test_data_runners:nope': "
            r"module 'test_data_runners' has no attribute 'nope'",
        ),
        (
            ('runner = "test_data_runners:oscillator"', 'runner = "no_such_pkg.mod:run"'),
            r"sweep\.runner = 'no_such_pkg\.mod:run': cannot import module 'no_such_pkg\.mod'",
        ),
        (
            ('runner = "test_data_runners:oscillator"', 'runner = "fairing_typo"'),
            r"sweep\.runner = 'fairing_typo': not a registered run function",
        ),
        (
            (
                'runner = "test_data_runners:oscillator"',
                'runner = "test_data_runners:CRITICAL_BAND"',
            ),
            r"resolves to 0\.01, which is not callable",
        ),
        (
            ("q_dyn = 600.0 }", "q_dyn = -600.0 }"),
            r"base\.flight\.q_dyn = \(-600\.0,\): \[0\] = -600\.0 must be > 0",
        ),
        (('name = "demo"', 'name = "a b"'), r"sweep\.name = 'a b'"),
        (('name = "demo"', 'nmae = "demo"'), r"sweep: unknown key 'nmae'"),
        (("[grid]", "[gird]"), r"unknown table 'gird'"),
    ],
)
def test_validation_errors_name_the_key_and_value(tmp_path, edit, message):
    old, new = edit
    assert old in SPEC
    with pytest.raises(ConfigError, match=message):
        _spec(tmp_path, SPEC.replace(old, new, 1))


def test_missing_pieces(tmp_path):
    with pytest.raises(ConfigError, match=r"missing table \[sweep\]"):
        SweepSpec.from_dict({"grid": {"mach": [0.5]}})
    with pytest.raises(ConfigError, match="sweep.runner: missing"):
        SweepSpec.from_dict({"sweep": {"name": "x"}})
    with pytest.raises(ConfigError, match="run kind not set"):
        SweepSpec.from_dict(
            {"sweep": {"name": "x", "runner": "modal_in_vacuo"}, "grid": {"mach": [0.5]}}
        )
    with pytest.raises(ConfigError, match="base.runner: the runner is set in"):
        SweepSpec.from_dict(
            {"sweep": {"name": "x", "runner": "modal_in_vacuo"}, "base": {"runner": "y"}}
        )
    with pytest.raises(ConfigError, match="invalid TOML"):
        _spec(tmp_path, "[sweep\nname=")
    with pytest.raises(ConfigError, match="does not exist"):
        SweepSpec.from_toml(tmp_path / "absent.toml")


@pytest.mark.parametrize("name", runners.names())
def test_every_registered_runner_resolves(name):
    fn = resolve_runner(name)
    assert callable(fn)
    assert resolve_runner(runner_reference(name)) is fn


def test_runner_reference_refuses_unimportable_callables():
    def local_runner(config):
        return None

    with pytest.raises(ConfigError, match="cannot be imported by workers"):
        runner_reference(local_runner)
    from test_data_runners import oscillator

    assert runner_reference(oscillator) == "test_data_runners:oscillator"


def test_example_spec_runs(tmp_path):
    from data import run_sweep

    path = Path(__file__).resolve().parents[1] / "examples" / "sweep_spec_example.toml"
    spec = SweepSpec.from_toml(path)
    assert len(spec) == 3 * 3 * 2
    result = run_sweep(spec, tmp_path / "ds", backend="serial")
    assert result.counts == {"completed": 18}
    df = result.runs
    # in vacuo, thickness scales every frequency by tau and leaves the decay rate alone
    rec = result.dataset.record(df[df["tau"] == 1.5]["run_id"].iloc[0], histories=False)
    assert rec.summary["mode_frequencies_hz"] == pytest.approx([3.3, 8.7, 13.65, 17.25])
    assert np.allclose(df["delta_1"], -2 * np.pi * 0.01 / np.sqrt(1 - 0.01**2), rtol=1e-12)
