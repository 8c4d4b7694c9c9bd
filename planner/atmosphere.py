"""The U.S. Standard Atmosphere, 1976, from -5 km to 1000 km geometric altitude.

Sources
-------
*U.S. Standard Atmosphere, 1976*, NOAA-S/T 76-1562 (NOAA, NASA, USAF,
Washington DC, 1976), cited below as "USSA76":

* Part 1, Section 1.2 (below 86 km): seven layers that are linear in
  molecular-scale temperature ``T_M`` against geopotential altitude ``H``
  (Table 4), the hydrostatic pressure law (eqs. 33a/33b), the ratio ``M/M0`` of
  Table 8 between 80 and 86 km that turns ``T_M`` into kinetic temperature ``T``
  (eq. 22), density eq. 42, speed of sound eq. 50, Sutherland viscosity eq. 51.
* Part 1, Section 1.3 (86 to 1000 km): four kinetic-temperature layers in
  geometric altitude ``Z`` (eqs. 24-31), and the number density of each species
  N2, O, O2, Ar, He from the diffusion-equation integral eq. 36 with the
  coefficients of Tables 6 and 7 and the eddy-diffusion coefficient eqs. 7a-7c;
  atomic hydrogen above 150 km from the flux integral eq. 39.

Where a maintained package fits, it is used: ``ambiance`` (ICAO 1993, which is
identical to USSA76 below 80 km geopotential = 81.02 km geometric) evaluates
:func:`us1976` below :data:`AMBIANCE_TOP`; above, this module's implementation of
the published equations is used. Without ``ambiance`` installed, this module's
own lower-atmosphere implementation covers that range too (tests check that
the two agree).

Above 86 km the Standard defines temperature, pressure, density and
composition but neither the speed of sound nor the viscosity (Sect. 1.3 ends
the "air" properties at 86 km). For the planner's Mach-number bookkeeping this
module still returns ``a = sqrt(gamma R* T / M)`` with ``gamma = 1.4`` and the
local mean molecular weight ``M``, and Sutherland's law with kinetic ``T``;
both are flagged in :class:`AtmosphereState` by ``above_air_model``.

Interfaces
----------
:func:`us1976` (vectorised, the exact model) returns an :class:`AtmosphereState`.
:class:`StandardAtmosphere1976` and :class:`ConstantAtmosphere` are the
atmosphere objects the descent model takes (registry :data:`atmospheres`): both
are callable like :func:`us1976` and have ``scalar(h) -> (density,
speed_of_sound, temperature)``, a fast path for ODE right-hand sides.
"""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass

import numpy as np

from fsi_core.config import ConfigError
from fsi_core.registry import Registry

__all__ = [
    "AtmosphereState",
    "us1976",
    "StandardAtmosphere1976",
    "ConstantAtmosphere",
    "atmospheres",
    "make_atmosphere",
    "Z_MIN",
    "Z_MAX",
    "AMBIANCE_TOP",
]

log = logging.getLogger(__name__)

# ---------------------------------------------------------------------------
# USSA76 constants (Part 1, Table 2 and Sect. 1.2)
# ---------------------------------------------------------------------------
G0 = 9.80665  # m/s^2, sea-level gravity (and g0' in m^2/(s^2 m'))
R0 = 6356766.0  # m, effective Earth radius for H(Z), eq. 18
RSTAR = 8.31432e3  # J/(kmol K), gas constant (USSA76 value, not CODATA)
M0 = 28.9644  # kg/kmol, sea-level mean molecular weight
K_BOLTZMANN = 1.380622e-23  # J/K
N_AVOGADRO = 6.022169e26  # 1/kmol
GAMMA = 1.4  # ratio of specific heats, eq. 50
SUTHERLAND_BETA = 1.458e-6  # kg/(s m K^1/2), eq. 51
SUTHERLAND_S = 110.4  # K, eq. 51
P_SEA_LEVEL = 101325.0  # Pa

Z_MIN = -5000.0  # m, bottom of the tables
Z_MAX = 1000000.0  # m, top of the tables
Z_86 = 86000.0  # m, junction of the two formulations
AMBIANCE_TOP = 81000.0  # m; ambiance's ICAO-1993 range ends at 81.02 km geometric

# Table 4: geopotential base heights (m') and molecular-scale lapse rates (K/m')
_H_BASE = np.array([0.0, 11000.0, 20000.0, 32000.0, 47000.0, 51000.0, 71000.0, 84852.0])
_LAPSE = np.array([-0.0065, 0.0, 0.0010, 0.0028, 0.0, -0.0028, -0.0020])

# Table 8: M/M0 against geometric altitude 80..86 km every 0.5 km (linear in between)
_MRATIO_Z = np.arange(80000.0, 86000.0 + 1.0, 500.0)
_MRATIO = np.array(
    [
        1.000000,
        0.999996,
        0.999989,
        0.999971,
        0.999941,
        0.999909,
        0.999870,
        0.999829,
        0.999786,
        0.999741,
        0.999694,
        0.999641,
        0.999579,
    ]
)


def _layer_bases():
    """Base molecular-scale temperatures and pressures of Table 4 (eqs. 23, 33)."""
    tb = [288.15]
    pb = [P_SEA_LEVEL]
    for i, lapse in enumerate(_LAPSE):
        dh = _H_BASE[i + 1] - _H_BASE[i]
        t_top = tb[i] + lapse * dh
        if lapse != 0.0:
            # Eq. 33a: P = Pb [Tb / (Tb + L (H - Hb))]^(g0' M0 / (R* L))
            p_top = pb[i] * (tb[i] / t_top) ** (G0 * M0 / (RSTAR * lapse))
        else:
            # Eq. 33b: P = Pb exp(-g0' M0 (H - Hb) / (R* Tb))
            p_top = pb[i] * math.exp(-G0 * M0 * dh / (RSTAR * tb[i]))
        tb.append(t_top)
        pb.append(p_top)
    return np.array(tb), np.array(pb)


_TM_BASE, _P_BASE = _layer_bases()


@dataclass(frozen=True)
class AtmosphereState:
    """Atmospheric properties at a set of geometric altitudes (all arrays of one shape).

    Attributes
    ----------
    altitude : ndarray
        Geometric altitude Z, m.
    temperature : ndarray
        Kinetic temperature T, K.
    pressure : ndarray
        Pa.
    density : ndarray
        kg/m^3.
    speed_of_sound : ndarray
        m/s (outside the Standard's definition above 86 km: see module notes).
    dynamic_viscosity : ndarray
        Pa s, Sutherland's law (outside the Standard's definition above 86 km).
    molecular_weight : ndarray
        Mean molecular weight M, kg/kmol.
    above_air_model : ndarray of bool
        True above 86 km, where speed of sound and viscosity are extrapolations.
    """

    altitude: np.ndarray
    temperature: np.ndarray
    pressure: np.ndarray
    density: np.ndarray
    speed_of_sound: np.ndarray
    dynamic_viscosity: np.ndarray
    molecular_weight: np.ndarray
    above_air_model: np.ndarray


def geopotential(z):
    """Geopotential altitude H (m') from geometric altitude Z (m), USSA76 eq. 18."""
    z = np.asarray(z, dtype=float)
    return R0 * z / (R0 + z)


def gravity(z):
    """Acceleration of gravity at geometric altitude Z, USSA76 eq. 17: g0 (r0/(r0+Z))^2."""
    z = np.asarray(z, dtype=float)
    return G0 * (R0 / (R0 + z)) ** 2


def _sutherland(t):
    """Dynamic viscosity, USSA76 eq. 51: mu = beta T^1.5 / (T + S)."""
    return SUTHERLAND_BETA * t**1.5 / (t + SUTHERLAND_S)


def _check_altitude(z, lo=Z_MIN, hi=Z_MAX) -> np.ndarray:
    z = np.asarray(z, dtype=float)
    if not np.all(np.isfinite(z)):
        raise ConfigError(f"altitude: non-finite value in {z!r}")
    bad = (z < lo - 1e-6) | (z > hi + 1e-6)
    if np.any(bad):
        v = float(z[bad].flat[0])
        raise ConfigError(
            f"altitude = {v!r} m: outside the U.S. Standard Atmosphere 1976 "
            f"range [{lo:.0f}, {hi:.0f}] m"
        )
    return np.clip(z, lo, hi)


# ---------------------------------------------------------------------------
# Below 86 km: Sect. 1.2 equations (own implementation; ambiance where it fits)
# ---------------------------------------------------------------------------


def _lower_own(z: np.ndarray) -> dict:
    """USSA76 Sect. 1.2 for -5 km <= Z <= 86 km (own implementation of the equations)."""
    h = geopotential(z)
    i = np.clip(np.searchsorted(_H_BASE, h, side="right") - 1, 0, len(_LAPSE) - 1)
    lapse = _LAPSE[i]
    dh = h - _H_BASE[i]
    tm = _TM_BASE[i] + lapse * dh  # eq. 23
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(lapse != 0.0, _TM_BASE[i] / tm, 1.0)
        expo = np.where(lapse != 0.0, G0 * M0 / (RSTAR * np.where(lapse != 0, lapse, 1.0)), 0.0)
        p_grad = _P_BASE[i] * ratio**expo  # eq. 33a
    p_iso = _P_BASE[i] * np.exp(-G0 * M0 * dh / (RSTAR * _TM_BASE[i]))  # eq. 33b
    p = np.where(lapse != 0.0, p_grad, p_iso)
    m_ratio = np.interp(z, _MRATIO_Z, _MRATIO, left=1.0, right=_MRATIO[-1])  # Table 8
    t = tm * m_ratio  # eq. 22
    rho = p * M0 / (RSTAR * tm)  # eq. 42
    a = np.sqrt(GAMMA * RSTAR * tm / M0)  # eq. 50
    return dict(
        temperature=t,
        pressure=p,
        density=rho,
        speed_of_sound=a,
        dynamic_viscosity=_sutherland(t),
        molecular_weight=M0 * m_ratio,
    )


def _ambiance_available() -> bool:
    try:
        import ambiance  # noqa: F401
    except ImportError:
        return False
    return True


def _lower_ambiance(z: np.ndarray) -> dict:
    """Properties from the ``ambiance`` package (ICAO 1993 = USSA76 below 81.02 km)."""
    from ambiance import Atmosphere

    atm = Atmosphere(z.ravel())
    shape = z.shape
    out = dict(
        temperature=atm.temperature,
        pressure=atm.pressure,
        density=atm.density,
        speed_of_sound=atm.speed_of_sound,
        dynamic_viscosity=atm.dynamic_viscosity,
    )
    out = {k: np.asarray(v, dtype=float).reshape(shape) for k, v in out.items()}
    # Table 8 ratio (1 - 1.1e-5 at most below 81 km): kinetic T from ambiance's T_M.
    m_ratio = np.interp(z, _MRATIO_Z, _MRATIO, left=1.0, right=_MRATIO[-1])
    out["temperature"] = out["temperature"] * m_ratio
    out["molecular_weight"] = M0 * m_ratio
    return out


# ---------------------------------------------------------------------------
# 86 to 1000 km: Sect. 1.3 (own implementation of the published equations)
# ---------------------------------------------------------------------------
# Species order: N2, O, O2, Ar, He, H
_SPECIES = ("N2", "O", "O2", "Ar", "He", "H")
_M_SPECIES = np.array([28.0134, 15.9994, 31.9988, 39.948, 4.0026, 1.00797])  # kg/kmol, Table 3
_N_86 = np.array([1.129794e20, 8.6e16, 3.030898e19, 1.351400e18, 7.5817e14])  # 1/m^3 at 86 km
_ALPHA_TD = np.array([0.0, 0.0, 0.0, 0.0, -0.40, -0.25])  # thermal diffusion, Table 6
_A_DIFF = np.array([np.nan, 6.986e20, 4.863e20, 4.487e20, 1.700e21, 3.305e21])  # 1/(m s), Table 6
_B_DIFF = np.array([np.nan, 0.750, 0.750, 0.870, 0.691, 0.500])  # Table 6
# Table 7 (vertical transport), converted from km to m: Q, W in 1/m^3, U in m
_Q_FLUX = np.array([0.0, -5.809644e-4, 1.366212e-4, 9.434079e-5, -2.457369e-4]) * 1e-9
_U_FLUX = np.array([0.0, 56.90311, 86.0, 86.0, 86.0]) * 1e3
_W_FLUX = np.array([0.0, 2.706240e-5, 8.333333e-5, 8.333333e-5, 6.666667e-4]) * 1e-9
_Q_O2ND, _U_O2ND, _W_O2ND = -3.416248e-3 * 1e-9, 97.0e3, 5.008765e-4 * 1e-9  # O, below 97 km
_PHI_H = 7.2e11  # 1/(m^2 s), vertical flux of H, eq. 39
_N_H_500 = 8.0e10  # 1/m^3, H number density at 500 km
_Z_H_BOTTOM = 150000.0  # m, H is included from 150 km
_Z_H_REF = 500000.0  # m, reference height of the H integral

# Temperature layers above 86 km (eqs. 24-31)
_T7 = 186.8673
_Z8, _Z9, _Z10 = 91000.0, 110000.0, 120000.0
_TC, _A_ELL, _a_ELL = 263.1905, -76.3232, -19942.9  # K, K, m
_T9, _LK9, _T10, _TINF = 240.0, 0.012, 360.0, 1000.0
_LAMBDA = _LK9 / (_TINF - _T10)  # 1/m, eq. 31 (= 1.875e-5)
# Eddy diffusion, eqs. 7a-7c
_K7, _Z_K1, _Z_K2 = 1.2e2, 95000.0, 115000.0
_Z_MEAN_M = 100000.0  # M = M0 in the eddy/N2 terms below 100 km


def _upper_temperature(z, zb=None):
    """Kinetic temperature and dT/dZ above 86 km, USSA76 eqs. 24-31.

    ``zb`` selects the layer (defaults to ``z``); the trapezoidal integration of
    eq. 36 evaluates both ends of an interval with the branch of its midpoint.
    """
    z = np.asarray(z, dtype=float)
    zb = z if zb is None else np.asarray(zb, dtype=float)
    t = np.empty_like(z)
    dt = np.empty_like(z)
    a = zb < _Z8  # isothermal, eq. 25
    t[a], dt[a] = _T7, 0.0
    b = (zb >= _Z8) & (zb < _Z9)  # elliptical, eqs. 27-28
    x = (z[b] - _Z8) / _a_ELL
    root = np.sqrt(np.clip(1.0 - x * x, 0.0, None))
    t[b] = _TC + _A_ELL * root
    with np.errstate(divide="ignore", invalid="ignore"):
        dt[b] = np.where(root > 0, -(_A_ELL / _a_ELL) * x / root, 0.0)
    c = (zb >= _Z9) & (zb < _Z10)  # linear, eqs. 29-30
    t[c] = _T9 + _LK9 * (z[c] - _Z9)
    dt[c] = _LK9
    d = zb >= _Z10  # exponential, eq. 31
    xi = (z[d] - _Z10) * (R0 + _Z10) / (R0 + z[d])
    t[d] = _TINF - (_TINF - _T10) * np.exp(-_LAMBDA * xi)
    dt[d] = _LAMBDA * (_TINF - t[d]) * ((R0 + _Z10) / (R0 + z[d])) ** 2
    return t, dt


def _eddy(z, zb):
    """Eddy-diffusion coefficient K (m^2/s), USSA76 eqs. 7a-7c."""
    k = np.zeros_like(z)
    k[zb < _Z_K1] = _K7
    m = (zb >= _Z_K1) & (zb < _Z_K2)
    s = (z[m] - _Z_K1) / 1000.0  # km
    with np.errstate(over="ignore", divide="ignore"):
        k[m] = _K7 * np.exp(1.0 - 400.0 / np.maximum(400.0 - s * s, 1e-300))
    return k


def _flux_term(i, z, zb):
    """Vertical-transport term v_i/(D_i+K) (1/m), USSA76 eq. 37 with Table 7."""
    d = z - _U_FLUX[i]
    f = _Q_FLUX[i] * d * d * np.exp(-_W_FLUX[i] * d**3)
    if _SPECIES[i] == "O":
        e = np.where(zb < _U_O2ND, _U_O2ND - z, 0.0)  # term applies below 97 km only
        f = f + _Q_O2ND * e * e * np.exp(-_W_O2ND * e**3)
    return f


@functools.lru_cache(maxsize=1)
def _upper_tables(dz: float = 10.0):
    """Number densities of N2..H on a uniform grid 86..1000 km (eqs. 36 and 39).

    Trapezoidal rule on a ``dz`` grid whose nodes include every height where an
    integrand changes branch (91, 95, 97, 100, 110, 115, 120, 150, 500 km), each
    interval evaluated with the branch of its midpoint, so the integrands'
    jumps (M = M0 -> mean M at 100 km) are integrated exactly.
    Returns ``(z, ln_n)`` with ``ln_n`` of shape (n_z, 6) (``-inf`` where H = 0).
    """
    nz = int(round((Z_MAX - Z_86) / dz)) + 1
    z = np.linspace(Z_86, Z_MAX, nz)
    zl, zr = z[:-1], z[1:]
    zm = 0.5 * (zl + zr)
    gl, gr = gravity(zl), gravity(zr)
    tl, dtl = _upper_temperature(zl, zm)
    tr, dtr = _upper_temperature(zr, zm)
    t_node, _ = _upper_temperature(z)
    kl, kr = _eddy(zl, zm), _eddy(zr, zm)
    below100 = zm < _Z_MEAN_M
    n = np.zeros((nz, 6))

    def integrate(fl, fr):
        return np.concatenate([[0.0], np.cumsum(0.5 * dz * (fl + fr))])

    # N2: eq. 36 reduces to diffusive equilibrium with M = M0 below 100 km, M_N2 above.
    m_n2 = np.where(below100, M0, _M_SPECIES[0])
    fint = integrate(m_n2 * gl / (RSTAR * tl), m_n2 * gr / (RSTAR * tr))
    n[:, 0] = _N_86[0] * (_T7 / t_node) * np.exp(-fint)

    def species(i, mix_idx):
        """Eq. 36 for species i; D_i uses the sum of the species in ``mix_idx``."""
        nsum = n[:, mix_idx].sum(axis=1)
        msum = (n[:, mix_idx] * _M_SPECIES[mix_idx]).sum(axis=1) / nsum
        out = []
        for zz, g, t, dt, k, sl in (
            (zl, gl, tl, dtl, kl, slice(0, -1)),
            (zr, gr, tr, dtr, kr, slice(1, None)),
        ):
            d = _A_DIFF[i] * (t / 273.15) ** _B_DIFF[i] / nsum[sl]  # eq. 8
            m_mix = np.where(below100, M0, msum[sl])
            # eq. 36 integrand: g/(R* T) * D/(D+K) * (M_i + M K/D + alpha R* dT/dZ / g) + flux
            f = (
                (g / (RSTAR * t))
                * (d / (d + k))
                * (_M_SPECIES[i] + m_mix * k / d + _ALPHA_TD[i] * RSTAR * dt / g)
            )
            out.append(f + _flux_term(i, zz, zm))
        fint = integrate(*out)
        return _N_86[i] * (_T7 / t_node) * np.exp(-fint)

    n[:, 1] = species(1, [0])  # O  diffuses through N2
    n[:, 2] = species(2, [0])  # O2 diffuses through N2
    n[:, 3] = species(3, [0, 1, 2])  # Ar through N2 + O + O2
    n[:, 4] = species(4, [0, 1, 2])  # He through N2 + O + O2

    # H, eq. 39: n_H(Z) = (T11/T)^(1+a) exp(-tau(Z)) [n_H(500) + int_Z^500 phi/D (T/T11)^(1+a)
    # exp(tau) dZ]
    # with tau(Z) = int_500^Z g M_H/(R* T) dZ'; zero below 150 km.
    aH = _ALPHA_TD[5]
    i500 = int(round((_Z_H_REF - Z_86) / dz))
    i150 = int(round((_Z_H_BOTTOM - Z_86) / dz))
    gz = gravity(z)
    tau = integrate(
        gz[:-1] * _M_SPECIES[5] / (RSTAR * t_node[:-1]),
        gz[1:] * _M_SPECIES[5] / (RSTAR * t_node[1:]),
    )
    tau = tau - tau[i500]
    t11 = t_node[i500]
    nsum = n[:, :5].sum(axis=1)
    d_h = _A_DIFF[5] * (t_node / 273.15) ** _B_DIFF[5] / nsum
    integrand = _PHI_H / d_h * (t_node / t11) ** (1 + aH) * np.exp(tau)
    cum = integrate(integrand[:-1], integrand[1:])  # int_86^Z
    flux_int = cum[i500] - cum  # int_Z^500 (negative above 500: unused)
    n_h = (
        (t11 / t_node) ** (1 + aH)
        * np.exp(-tau)
        * (_N_H_500 + np.where(z < _Z_H_REF, flux_int, 0.0))
    )
    n_h[:i150] = 0.0
    n[:, 5] = n_h
    with np.errstate(divide="ignore"):
        return z, np.log(n)


def _upper(z: np.ndarray) -> dict:
    """USSA76 Sect. 1.3 for 86 km <= Z <= 1000 km."""
    zg, ln_n = _upper_tables()
    t, _ = _upper_temperature(z)
    flat = z.ravel()
    n_i = np.empty((flat.size, 6))
    for i in range(6):
        col = ln_n[:, i]
        ok = np.isfinite(col)
        vals = np.interp(flat, zg[ok], col[ok], left=-np.inf)
        n_i[:, i] = np.exp(vals)
    n_i[flat < _Z_H_BOTTOM, 5] = 0.0
    n_tot = n_i.sum(axis=1).reshape(z.shape)
    rho = (n_i @ _M_SPECIES).reshape(z.shape) / N_AVOGADRO  # eq. 42-like: sum n_i M_i / N_A
    p = n_tot * K_BOLTZMANN * t  # eq. 33c: P = N k T
    m_mean = rho * N_AVOGADRO / n_tot
    a = np.sqrt(GAMMA * RSTAR * t / m_mean)
    return dict(
        temperature=t,
        pressure=p,
        density=rho,
        speed_of_sound=a,
        dynamic_viscosity=_sutherland(t),
        molecular_weight=m_mean,
    )


def us1976(altitude, *, use_ambiance: bool | None = None) -> AtmosphereState:
    """U.S. Standard Atmosphere 1976 at geometric altitude(s) ``altitude`` (m).

    Parameters
    ----------
    altitude : float or array_like
        Geometric altitude Z in m, within [-5000, 1 000 000].
    use_ambiance : bool, optional
        Below 81 km use the ``ambiance`` package (default: when installed).
        ``False`` forces this module's own implementation of Sect. 1.2.

    Returns
    -------
    AtmosphereState
        Arrays of the shape of ``altitude``.

    Raises
    ------
    ConfigError
        For an altitude outside the tables or a non-finite altitude.
    """
    z = _check_altitude(altitude)
    if use_ambiance is None:
        use_ambiance = _ambiance_available()
    keys = (
        "temperature",
        "pressure",
        "density",
        "speed_of_sound",
        "dynamic_viscosity",
        "molecular_weight",
    )
    out = {k: np.empty(z.shape) for k in keys}
    parts = []
    if use_ambiance:
        parts.append((z <= AMBIANCE_TOP, _lower_ambiance))
        parts.append(((z > AMBIANCE_TOP) & (z <= Z_86), _lower_own))
    else:
        parts.append((z <= Z_86, _lower_own))
    parts.append((z > Z_86, _upper))
    for mask, fn in parts:
        if np.any(mask):
            res = fn(z[mask])
            for k in keys:
                out[k][mask] = res[k]
    return AtmosphereState(altitude=z, above_air_model=z > Z_86, **out)


# ---------------------------------------------------------------------------
# Atmosphere objects for the descent model
# ---------------------------------------------------------------------------

atmospheres = Registry("atmosphere model")


@atmospheres.register("us1976")
class StandardAtmosphere1976:
    """USSA76 as an object: exact vectorised calls and a tabulated scalar fast path.

    Parameters
    ----------
    table_step : float
        Spacing (m) of the table behind :meth:`scalar`. Linear interpolation of
        ``ln rho``, ``a`` and ``T`` on a 10 m grid is exact to ~1e-7 relative
        (``ln rho`` is piecewise linear to within ``dz^2/(8 H_rho^2)``, H ~ 6 km).
    """

    name = "us1976"

    def __init__(self, table_step: float = 10.0):
        if not (table_step > 0 and math.isfinite(table_step)):
            raise ConfigError(f"StandardAtmosphere1976.table_step = {table_step!r}: must be > 0")
        self.table_step = float(table_step)
        self.z_min, self.z_max = Z_MIN, Z_MAX
        self._table = None

    def __call__(self, altitude) -> AtmosphereState:
        return us1976(altitude)

    def _build(self):
        n = int(round((Z_MAX - Z_MIN) / self.table_step)) + 1
        z = np.linspace(Z_MIN, Z_MAX, n)
        st = us1976(z, use_ambiance=False)  # own equations; ambiance agrees to < 1e-6 (tested)
        self._dz = (Z_MAX - Z_MIN) / (n - 1)
        self._lnrho = np.log(st.density).tolist()
        self._lnp = np.log(st.pressure)  # decreasing with altitude: for the inversion
        self._a = st.speed_of_sound.tolist()
        self._t = st.temperature.tolist()
        self._n = n
        self._table = True

    def scalar(self, h: float) -> tuple[float, float, float]:
        """``(density, speed_of_sound, temperature)`` at one altitude, by table lookup."""
        if self._table is None:
            self._build()
        if not (Z_MIN <= h <= Z_MAX):
            raise ConfigError(
                f"altitude = {float(h)!r} m: outside the U.S. Standard Atmosphere 1976 "
                f"range [{Z_MIN:.0f}, {Z_MAX:.0f}] m"
            )
        x = (h - Z_MIN) / self._dz
        i = min(int(x), self._n - 2)
        w = x - i
        lr, a, t = self._lnrho, self._a, self._t
        return (
            math.exp(lr[i] + w * (lr[i + 1] - lr[i])),
            a[i] + w * (a[i + 1] - a[i]),
            t[i] + w * (t[i + 1] - t[i]),
        )

    def altitude_from_pressure(self, pressure):
        """Geometric altitude (m) where the standard pressure equals ``pressure`` (Pa), by table
        inversion.

        Pressures above the -5 km value or below the 1000 km value are refused.
        """
        if self._table is None:
            self._build()
        p = np.asarray(pressure, dtype=float)
        lnp = np.log(np.where(p > 0, p, np.nan))
        if (
            np.any(~np.isfinite(lnp))
            or np.any(lnp > self._lnp[0] + 1e-12)
            or np.any(lnp < self._lnp[-1] - 1e-12)
        ):
            raise ConfigError(
                f"pressure = {pressure!r} Pa: outside the standard atmosphere's range "
                f"[{math.exp(self._lnp[-1]):.4g}, {math.exp(self._lnp[0]):.6g}] Pa"
            )
        z = np.linspace(Z_MIN, Z_MAX, self._n)
        return np.interp(-lnp, -self._lnp, z)

    def temperature_from_mach_q(self, mach, q_dyn, gamma: float = GAMMA):
        """Static temperature (K) of the standard atmosphere at the altitude where a flight at
        ``mach`` has dynamic pressure ``q_dyn``: ``p = q / (gamma/2 M^2)`` (ideal gas), then
        ``T(h(p))``.

        Useful as the temperature of a stability predictor that is asked about (Mach, q) only
        (e.g. ``rom.ROMStabilityPredictor(temperature=...)``) for a fall through this atmosphere.
        """
        m = np.asarray(mach, dtype=float)
        q = np.asarray(q_dyn, dtype=float)
        if np.any(~(m > 0)) or np.any(~(q > 0)):
            raise ConfigError(f"mach = {mach!r}, q_dyn = {q_dyn!r}: must be > 0")
        h = self.altitude_from_pressure(q / (0.5 * gamma * m * m))
        return us1976(h, use_ambiance=False).temperature


@atmospheres.register("constant")
class ConstantAtmosphere:
    """Uniform atmosphere (analytic test cases): constant density and temperature.

    Parameters
    ----------
    density : float
        kg/m^3.
    temperature : float
        K; speed of sound ``sqrt(gamma R T)`` and Sutherland viscosity follow.
    gas_constant : float
        Specific gas constant J/(kg K) (default R*/M0 of USSA76 = 287.053).
    gamma : float
        Ratio of specific heats.
    """

    name = "constant"

    def __init__(
        self,
        density: float = 1.225,
        temperature: float = 288.15,
        gas_constant: float = RSTAR / M0,
        gamma: float = GAMMA,
    ):
        for nm, v in (
            ("density", density),
            ("temperature", temperature),
            ("gas_constant", gas_constant),
            ("gamma", gamma),
        ):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"ConstantAtmosphere.{nm} = {v!r}: must be > 0")
        self.density = float(density)
        self.temperature = float(temperature)
        self.gas_constant = float(gas_constant)
        self.gamma = float(gamma)
        self.speed_of_sound = math.sqrt(gamma * gas_constant * temperature)
        self.z_min, self.z_max = -math.inf, math.inf

    def __call__(self, altitude) -> AtmosphereState:
        z = np.asarray(altitude, dtype=float)
        one = np.ones_like(z)
        return AtmosphereState(
            altitude=z,
            temperature=self.temperature * one,
            pressure=self.density * self.gas_constant * self.temperature * one,
            density=self.density * one,
            speed_of_sound=self.speed_of_sound * one,
            dynamic_viscosity=_sutherland(self.temperature) * one,
            molecular_weight=(RSTAR / self.gas_constant) * one,
            above_air_model=np.zeros(z.shape, dtype=bool),
        )

    def scalar(self, h: float) -> tuple[float, float, float]:
        return self.density, self.speed_of_sound, self.temperature


def make_atmosphere(name: str = "us1976", **kwargs):
    """Atmosphere object by registry name (``us1976``, ``constant``)."""
    return atmospheres.get(name)(**kwargs)
