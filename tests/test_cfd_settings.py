"""Gas model, free stream from a flight condition, and validated solver settings."""

import math

import numpy as np
import pytest

from fsi_core.cfd import (
    FlowSolver,
    FreeStream,
    FreeStreamSettings,
    GasModel,
    GasSettings,
    NumericsSettings,
    SolverSettings,
    TimeSettings,
    flow_direction,
    lift_direction,
    side_direction,
)
from fsi_core.config import ConfigError
from fsi_core.mesh import rectangle


def test_free_stream_from_flight_condition():
    """Table 2 of the paper, Ma 0.5 / 700 Pa / 218.6 K: p = 2q/(gamma M^2), rho = p/(RT)."""
    gas = GasModel(1.4, 287.058)
    fs = FreeStream.from_flight(gas, 0.5, 700.0, 218.6, alpha_deg=20.0)
    p = 2 * 700.0 / (1.4 * 0.25)
    assert fs.pressure == pytest.approx(p, rel=1e-14)
    assert fs.density == pytest.approx(p / (287.058 * 218.6), rel=1e-14)
    assert fs.speed == pytest.approx(0.5 * math.sqrt(1.4 * 287.058 * 218.6), rel=1e-14)
    assert fs.q_dyn == pytest.approx(700.0, rel=1e-12)
    assert fs.mach == pytest.approx(0.5, rel=1e-12)
    assert fs.temperature == pytest.approx(218.6, rel=1e-12)
    assert np.allclose(
        fs.velocity / fs.speed, [math.cos(math.radians(20)), math.sin(math.radians(20)), 0]
    )


def test_wind_axes_are_orthonormal_and_follow_the_convention():
    for a, b in [(0, 0), (20, 0), (90, 0), (35, 12), (-10, -30)]:
        d, l, s = flow_direction(a, b), lift_direction(a, b), side_direction(a, b)
        m = np.stack([d, l, s])
        assert np.allclose(m @ m.T, np.eye(3), atol=1e-15)
        assert np.linalg.det(m) == pytest.approx(1.0)
    assert np.allclose(flow_direction(90.0), [0, 1, 0], atol=1e-15)  # alpha rotates +x to +y
    assert np.allclose(flow_direction(0.0, 90.0), [0, 0, 1], atol=1e-15)


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(mach=-0.5, q_dyn=700, temperature=220), "mach"),
        (dict(mach=0.5, q_dyn=float("nan"), temperature=220), "q_dyn"),
        (dict(mach=0.5, q_dyn=700, temperature=0.0), "temperature"),
        (dict(mach=0.5, q_dyn=700, temperature=220, alpha_deg=200.0), "alpha_deg"),
        (dict(mach=0.5, temperature=220), "q_dyn"),
    ],
)
def test_free_stream_settings_refuse_bad_values(kw, match):
    with pytest.raises(ConfigError, match=match):
        FreeStreamSettings(**kw)


def test_settings_refuse_unknown_schemes_and_kinds():
    with pytest.raises(ConfigError, match="riemann"):
        NumericsSettings(riemann="godunov")
    with pytest.raises(ConfigError, match="limiter"):
        NumericsSettings(limiter="minmod2")
    with pytest.raises(ConfigError, match="boundaries.wing"):
        SolverSettings(boundaries={"wing": "no_slip"})
    with pytest.raises(ConfigError, match="dt"):
        TimeSettings(mode="unsteady")
    with pytest.raises(ConfigError, match="gamma"):
        GasSettings(gamma=0.9)


def test_settings_from_toml_round_trip(tmp_path):
    text = """
[cfd]
threads = 1
[cfd.gas]
viscosity = "sutherland"
[cfd.freestream]
mach = 0.6
q_dyn = 1000.0
temperature = 220.0
alpha_deg = 45.0
[cfd.numerics]
riemann = "hllc"
[cfd.time]
mode = "unsteady"
dt = 0.005
[cfd.boundaries]
farfield = "farfield"
fairing = "wall"
"""
    p = tmp_path / "case.toml"
    p.write_text(text)
    s = SolverSettings.from_toml(p, section="cfd")
    assert s.numerics.riemann == "hllc" and s.time.dt == 0.005 and s.boundaries["fairing"] == "wall"
    assert SolverSettings.from_dict(s.to_dict()) == s
    p.write_text(text.replace('riemann = "hllc"', 'riemann = "hllc"\nreimann = "roe"'))
    with pytest.raises(ConfigError, match="unknown key 'reimann'"):
        SolverSettings.from_toml(p, section="cfd")


def test_solver_refuses_unmapped_or_unknown_patches():
    mesh = rectangle(3, 3)
    with pytest.raises(ConfigError, match="no boundary kind for patch 'xmax'"):
        FlowSolver(
            mesh,
            SolverSettings(boundaries={"xmin": "farfield", "ymin": "farfield", "ymax": "farfield"}),
        )
    with pytest.raises(ConfigError, match="'inlet' is not in the mesh"):
        FlowSolver(mesh, SolverSettings(boundaries={"inlet": "farfield"}))


def test_reynolds_number_sets_the_viscosity():
    s = SolverSettings(
        gas=GasSettings(viscosity="sutherland", reynolds=1e5),
        freestream=FreeStreamSettings(mach=0.5, q_dyn=700.0, temperature=218.6),
        boundaries={k: "farfield" for k in ("xmin", "xmax", "ymin", "ymax")},
    )
    sol = FlowSolver(rectangle(2, 2), s)
    fs = sol.freestream
    mu = float(sol.disc.viscosity(fs.temperature))
    assert fs.density * fs.speed * 1.0 / mu == pytest.approx(1e5, rel=1e-12)
    # Sutherland's law: mu(2 T) / mu(T) = 2^1.5 (T + S) / (2 T + S)
    t = 300.0
    assert float(sol.disc.viscosity(2 * t) / sol.disc.viscosity(t)) == pytest.approx(
        2**1.5 * (t + 110.4) / (2 * t + 110.4), rel=1e-12
    )
