"""U.S. Standard Atmosphere 1976 (planner.atmosphere) against the published tables.

Reference values: *U.S. Standard Atmosphere, 1976*, NOAA-S/T 76-1562, Part 4,
Table I (geometric altitude, SI units): temperature, pressure, density. The
values are quoted as printed (4-5 significant digits).
"""

import math

import numpy as np
import pytest

from fsi_core.config import ConfigError
from planner import atmosphere as atm
from planner.atmosphere import ConstantAtmosphere, StandardAtmosphere1976, atmospheres, us1976

# (Z m, T K, p Pa, rho kg/m^3) as printed in USSA76 Table I.
TABLE_I = [
    (0.0, "288.150", "1.01325E+05", "1.2250E+00"),
    (11000.0, "216.774", "2.2700E+04", "3.6480E-01"),
    (20000.0, "216.650", "5.5293E+03", "8.8910E-02"),
    (32000.0, "228.490", "8.8906E+02", "1.3555E-02"),
    (50000.0, "270.650", "7.9779E+01", "1.0269E-03"),
    (80000.0, "198.639", "1.0525E+00", "1.8458E-05"),
    (85000.0, None, "4.4568E-01", "8.2195E-06"),  # 81-86 km: own Sect. 1.2 code; T: see below
    (86000.0, "186.87", "3.7338E-01", "6.958E-06"),
    (90000.0, "186.87", "1.8359E-01", "3.416E-06"),
    (95000.0, "188.42", "7.5966E-02", "1.393E-06"),
    (100000.0, "195.08", "3.2011E-02", "5.604E-07"),
    (110000.0, "240.00", "7.1042E-03", "9.708E-08"),
    (120000.0, "360.00", "2.5382E-03", "2.222E-08"),
    (130000.0, "469.27", "1.2505E-03", "8.152E-09"),
    (150000.0, "634.39", "4.5422E-04", "2.076E-09"),
    (200000.0, "854.56", "8.4736E-05", "2.541E-10"),
    (300000.0, "976.01", "8.7704E-06", "1.916E-11"),
    (500000.0, "999.24", "3.0236E-07", "5.215E-13"),
    (1000000.0, "1000.00", "7.5138E-09", "3.561E-15"),
]

# Tolerance: half a unit of the last printed digit, plus 5e-5 relative. The
# published tables come from the Standard's own numerical integration of eq. 36;
# independent re-implementations reproduce them to a few 1e-5 (ours: worst 4e-5,
# at 110 km), while our own discretisation error is below 1e-6 (tested below).
REPRO_REL = 5e-5


def _half_ulp(text: str) -> float:
    mant = text.upper().split("E")[0]
    decimals = len(mant.split(".")[1]) if "." in mant else 0
    exp = int(text.upper().split("E")[1]) if "E" in text.upper() else 0
    return 0.5 * 10.0 ** (exp - decimals)


@pytest.mark.parametrize("use_ambiance", [False, True])
@pytest.mark.parametrize("z, t_txt, p_txt, rho_txt", TABLE_I)
def test_table_values(z, t_txt, p_txt, rho_txt, use_ambiance):
    if use_ambiance:
        pytest.importorskip("ambiance")
    st = us1976(z, use_ambiance=use_ambiance)
    for got, txt in ((st.temperature, t_txt), (st.pressure, p_txt), (st.density, rho_txt)):
        if txt is None:
            continue
        ref = float(txt)
        tol = _half_ulp(txt) + REPRO_REL * abs(ref)
        assert abs(float(got) - ref) <= tol, (z, txt, float(got))


def test_molecular_scale_temperature_and_table8_ratio_80_86km():
    """Between 80 and 86 km kinetic T = (M/M0) T_M (eq. 22, Table 8).

    T_M at 85 km is 188.893 K (tabulated; = 214.65 K - 2.0 K/km' x (83.878 - 71) km'),
    M/M0 = 0.999694
    (Table 8), so T = 188.835 K; at 86 km T = 186.8673 K, the base of the upper formulation.
    """
    st = us1976(np.array([85000.0, 86000.0]), use_ambiance=False)
    t_m = st.temperature * atm.M0 / st.molecular_weight
    assert abs(float(t_m[0]) - 188.893) <= 0.0005 + 1e-3
    assert abs(float(st.molecular_weight[0]) / atm.M0 - 0.999694) < 1e-9
    assert abs(float(st.temperature[1]) - 186.8673) < 1e-3


def test_sea_level_speed_of_sound_and_viscosity():
    # Table I sea level: a = 340.294 m/s, mu = 1.7894E-05 Pa s; at 20 km: 295.069 m/s, 1.4216E-05.
    st = us1976(np.array([0.0, 20000.0]), use_ambiance=False)
    assert np.allclose(st.speed_of_sound, [340.294, 295.069], atol=5e-4 + 1e-6 * 340)
    assert np.allclose(
        st.dynamic_viscosity, [1.7894e-5, 1.4216e-5], rtol=0, atol=0.5e-9 + 1e-6 * 1.8e-5
    )


def test_ambiance_agrees_with_own_lower_atmosphere():
    """Two implementations of Sect. 1.2 below 81 km: ambiance (ICAO 1993) and ours.

    ICAO uses R = 287.05287 J/(kg K) against USSA76's R*/M0 = 287.0531 (8e-7 apart)
    and g0 identical; their pressures agree to ~1e-5 (integration constants), so 2e-5.
    """
    pytest.importorskip("ambiance")
    z = np.linspace(-5000.0, atm.AMBIANCE_TOP, 400)
    a = us1976(z, use_ambiance=True)
    b = us1976(z, use_ambiance=False)
    for name in ("temperature", "pressure", "density", "speed_of_sound", "dynamic_viscosity"):
        assert np.max(np.abs(getattr(a, name) / getattr(b, name) - 1.0)) < 2e-5, name


def test_continuity_at_layer_boundaries():
    """Every layer boundary: the one-sided limits agree (the profiles are continuous by
    construction).

    Lower layers (Table 4 bases, converted to geometric Z) and the upper layers (91, 110, 120 km)
    are continuous to round-off of a 1 mm step (relative change of a smooth profile over 1 mm is
    < 1e-6: the smallest scale height is ~5 km). The 86 km junction of the two formulations
    carries the Standard's own step (Table I itself: p 3.7338E-01 both sides; ~1e-5 relative), and
    the published (rounded) ellipse constants of eq. 27 end at 239.9997 K instead of 240 K at 110 km
    (1.2e-6 relative), hence 2e-6 above 86 km; and atomic hydrogen enters at 150 km as a step
    (n_H / n = 7e-6 there, Sect. 1.3: H is not computed below 150 km).
    """
    h_bases = atm._H_BASE[1:-1]
    z_lower = atm.R0 * h_bases / (atm.R0 - h_bases)
    z_upper = np.array([91000.0, 110000.0, 115000.0, 120000.0, 500000.0])
    dz = 1e-3
    for zb, tol in (
        [(z, 1e-6) for z in z_lower]
        + [(z, 2e-6) for z in z_upper]
        + [(atm.Z_86, 2e-5), (150000.0, 1e-5)]
    ):
        lo = us1976(zb - dz, use_ambiance=False)
        hi = us1976(zb + dz, use_ambiance=False)
        for name in ("temperature", "pressure", "density"):
            a, b = float(getattr(lo, name)), float(getattr(hi, name))
            assert abs(a / b - 1.0) < tol, (zb, name, a, b)
    # ambiance -> own hand-over at 81 km (same equations, 1e-5 constants difference)
    if atm._ambiance_available():
        lo = us1976(atm.AMBIANCE_TOP - dz)
        hi = us1976(atm.AMBIANCE_TOP + dz)
        assert abs(float(lo.pressure) / float(hi.pressure) - 1.0) < 2e-5


def test_upper_integration_converges_second_order():
    """Trapezoidal integration of eq. 36: halving dz cuts the error by 4; at 10 m it is < 1e-6."""
    z10, l10 = atm._upper_tables(10.0)
    z20, l20 = atm._upper_tables(20.0)
    z40, l40 = atm._upper_tables(40.0)
    n = {dz: np.exp(lv).sum(axis=1) for dz, lv in ((10.0, l10), (20.0, l20), (40.0, l40))}
    common = z40
    i10, i20 = np.searchsorted(z10, common), np.searchsorted(z20, common)
    e20 = np.max(np.abs(n[20.0][i20] / n[10.0][i10] - 1))
    e40 = np.max(np.abs(n[40.0] / n[10.0][i10] - 1))
    # e(h) = C h^p against the 10 m solution: e40/e20 = (4^p - 1)/(2^p - 1) = 5 for p = 2
    ratio = e40 / e20
    assert 4.0 < ratio < 6.0
    assert e20 / 3.0 < 1e-6  # for p = 2 the 10 m error is C 10^2 = e20 / 3


def test_scalar_table_matches_exact_model():
    """The tabulated fast path of the descent model: linear interpolation on a 10 m grid.

    Kinks of T at layer bases and the 86 km step bound its error at ~1e-5 relative.
    """
    a = StandardAtmosphere1976()
    z = np.random.default_rng(1).uniform(atm.Z_MIN, atm.Z_MAX, 500)
    exact = us1976(z, use_ambiance=False)
    vals = np.array([a.scalar(float(h)) for h in z])
    assert np.max(np.abs(vals[:, 0] / exact.density - 1)) < 2e-5
    assert np.max(np.abs(vals[:, 1] / exact.speed_of_sound - 1)) < 2e-5
    assert np.max(np.abs(vals[:, 2] / exact.temperature - 1)) < 2e-5


def test_out_of_range_and_nonfinite_altitudes_are_refused():
    with pytest.raises(ConfigError, match="1000000"):
        us1976(1.2e6)
    with pytest.raises(ConfigError, match="-6000"):
        us1976([0.0, -6000.0])
    with pytest.raises(ConfigError, match="non-finite"):
        us1976(np.nan)
    with pytest.raises(ConfigError, match="outside"):
        StandardAtmosphere1976().scalar(2.0e6)


def test_above_86km_flags_and_composition():
    st = us1976(np.array([50e3, 90e3, 1000e3]))
    assert list(st.above_air_model) == [False, True, True]
    # mean molecular weight: M0 below 80 km; Table I gives 28.91 at 90 km, 3.94 at 1000 km (He, H,
    # O)
    assert abs(float(st.molecular_weight[0]) - atm.M0) < 1e-9
    assert abs(float(st.molecular_weight[1]) - 28.91) < 0.005 + 1e-3
    assert abs(float(st.molecular_weight[2]) - 3.94) < 0.005 + 0.01


def test_constant_atmosphere_and_registry():
    c = ConstantAtmosphere(density=0.5, temperature=250.0)
    rho, a, t = c.scalar(12345.0)
    assert rho == 0.5 and t == 250.0
    assert a == pytest.approx(math.sqrt(1.4 * atm.RSTAR / atm.M0 * 250.0), rel=1e-12)
    st = c(np.array([0.0, 1e5]))
    assert np.allclose(st.pressure, 0.5 * atm.RSTAR / atm.M0 * 250.0)
    assert atmospheres.names() == ["constant", "us1976"]
    for name in atmospheres.names():
        obj = atm.make_atmosphere(name)
        r, s, temp = obj.scalar(1000.0)
        assert r > 0 and s > 0 and temp > 0
    with pytest.raises(ConfigError, match="density"):
        ConstantAtmosphere(density=-1.0)


def test_temperature_from_mach_and_dynamic_pressure_round_trip():
    """q = gamma/2 p M^2 at altitude h: inverting p(h) recovers h and T(h) (table inversion, 10 m
    grid).
    """
    a = StandardAtmosphere1976()
    z = np.array([0.0, 8000.0, 15000.0, 22000.0, 30000.0, 60000.0])
    st = us1976(z, use_ambiance=False)
    mach = np.array([0.2, 0.4, 0.5, 0.6, 0.85, 2.0])
    q = 0.5 * 1.4 * st.pressure * mach**2
    assert np.allclose(
        a.altitude_from_pressure(st.pressure), z, atol=0.05
    )  # interp of ln p: < 5 cm
    assert np.allclose(a.temperature_from_mach_q(mach, q), st.temperature, atol=1e-3)
    with pytest.raises(ConfigError, match="pressure"):
        a.altitude_from_pressure(2.0e5)
