"""Ideal-gas model, free-stream state and conversions between variable sets.

State layout (shared by every CFD kernel):

* conservative ``U = (rho, rho u, rho v, rho w, rho E)``, array ``(n_cells, 5)``;
* primitive ``W = (rho, u, v, w, p)``, array ``(n_cells, 5)``;

with ``E = p / ((gamma - 1) rho) + |u|^2 / 2`` and ``p = rho R T`` (calorically
perfect ideal gas).

Free stream from a flight condition (Mach, dynamic pressure, static temperature,
angles)::

    p   = 2 q / (gamma M^2)          (q = rho V^2 / 2 and V = M c)
    rho = p / (R T)
    V   = M sqrt(gamma R T)
    d   = (cos a cos b, sin a cos b, sin b)   (the flow-direction convention)

One home per concept: this module holds the project's one flight-condition
type (:class:`FlightCondition`, the ``[flight]`` table of every case), the one
flow direction (:func:`flow_direction`) and the one definition of air
(:data:`GAMMA_AIR`, :data:`R_AIR`, :data:`AIR`): the CFD's gas, which the case
configs, the ROM's reference quantities and the planner's conditions use. (A
standard-atmosphere model may keep its own standard's constant for the
atmosphere itself, e.g. USSA76's ``R*/M0 = 287.053``.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..config import Config, ConfigError, in_range, positive

__all__ = [
    "GAMMA_AIR",
    "R_AIR",
    "AIR",
    "SUTHERLAND_AIR",
    "sutherland_viscosity",
    "GasModel",
    "FreeStream",
    "FlightCondition",
    "flow_direction",
    "lift_direction",
    "side_direction",
    "prim_to_cons",
    "cons_to_prim",
]

#: Ratio of specific heats of air (calorically perfect diatomic gas).
GAMMA_AIR = 1.4
#: Specific gas constant of dry air [J/(kg K)]: ``R = R_u / M`` with ``R_u = 8.31447
#: J/(mol K)`` and ``M = 28.9644 g/mol``; the CFD's default (USSA76's atmosphere tables use
#: ``R* = 8.31432``, i.e. 287.053, for the atmosphere itself).
R_AIR = 287.058
#: Sutherland's law for air, ``mu = mu_ref (T / T_ref)^1.5 (T_ref + S) / (T + S)``:
#: ``(mu_ref [Pa s], T_ref [K], S [K])`` (White, Viscous Fluid Flow, Table 1-2).
SUTHERLAND_AIR = (1.716e-5, 273.15, 110.4)


def sutherland_viscosity(temperature, mu_ref=None, t_ref=None, s=None):
    """Sutherland's law ``mu_ref (T / T_ref)^1.5 (T_ref + S) / (T + S)`` [Pa s] (default: air)."""
    m0, t0, s0 = SUTHERLAND_AIR
    m0 = m0 if mu_ref is None else mu_ref
    t0 = t0 if t_ref is None else t_ref
    s0 = s0 if s is None else s
    t = np.asarray(temperature, dtype=float)
    out = m0 * (t / t0) ** 1.5 * (t0 + s0) / (t + s0)
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class GasModel:
    """Calorically perfect ideal gas.

    Parameters
    ----------
    gamma : float
        Ratio of specific heats (> 1).
    gas_constant : float
        Specific gas constant R [J/(kg K)] (> 0); any consistent unit system works.
    """

    gamma: float = GAMMA_AIR
    gas_constant: float = R_AIR

    def __post_init__(self):
        if not (math.isfinite(self.gamma) and self.gamma > 1.0):
            raise ConfigError(f"GasModel.gamma = {self.gamma!r}: must be a finite number > 1")
        if not (math.isfinite(self.gas_constant) and self.gas_constant > 0.0):
            raise ConfigError(f"GasModel.gas_constant = {self.gas_constant!r}: must be > 0")

    @property
    def cp(self) -> float:
        """Specific heat at constant pressure, ``gamma R / (gamma - 1)``."""
        return self.gamma * self.gas_constant / (self.gamma - 1.0)

    @property
    def cv(self) -> float:
        """Specific heat at constant volume, ``R / (gamma - 1)``."""
        return self.gas_constant / (self.gamma - 1.0)

    def sound_speed(self, temperature):
        """``c = sqrt(gamma R T)``."""
        return np.sqrt(self.gamma * self.gas_constant * np.asarray(temperature, dtype=float))

    def temperature(self, rho, p):
        """``T = p / (rho R)``."""
        return np.asarray(p, dtype=float) / (np.asarray(rho, dtype=float) * self.gas_constant)


#: Air (:data:`GAMMA_AIR`, :data:`R_AIR`).
AIR = GasModel()


def flow_direction(alpha_deg: float, beta_deg: float = 0.0) -> np.ndarray:
    """Unit free-stream direction ``(cos a cos b, sin a cos b, sin b)`` (alpha, beta in degrees)."""
    a, b = math.radians(alpha_deg), math.radians(beta_deg)
    return np.array([math.cos(a) * math.cos(b), math.sin(a) * math.cos(b), math.sin(b)])


def lift_direction(alpha_deg: float, beta_deg: float = 0.0) -> np.ndarray:
    """Unit lift direction ``(-sin a, cos a, 0)``, normal to the flow direction."""
    a = math.radians(alpha_deg)
    return np.array([-math.sin(a), math.cos(a), 0.0])


def side_direction(alpha_deg: float, beta_deg: float = 0.0) -> np.ndarray:
    """Unit side-force direction ``d x l`` completing the right-handed wind frame."""
    return np.cross(flow_direction(alpha_deg, beta_deg), lift_direction(alpha_deg, beta_deg))


@dataclass(frozen=True)
class FreeStream:
    """Uniform free-stream state (dimensional or non-dimensional).

    Use :meth:`from_flight` for a flight condition (Mach, dynamic pressure,
    temperature, angles) or :meth:`nondimensional` for e.g. ``rho = U = 1``.
    """

    gas: GasModel
    density: float
    velocity: np.ndarray  # (3,)
    pressure: float
    alpha_deg: float = 0.0
    beta_deg: float = 0.0

    def __post_init__(self):
        for name in ("density", "pressure"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ConfigError(f"FreeStream.{name} = {v!r}: must be a finite number > 0")
        vel = np.asarray(self.velocity, dtype=float).reshape(-1)
        if vel.shape != (3,) or not np.all(np.isfinite(vel)):
            raise ConfigError(f"FreeStream.velocity = {self.velocity!r}: must be 3 finite numbers")
        object.__setattr__(self, "velocity", vel)

    # -- constructors --------------------------------------------------------------
    @classmethod
    def from_flight(
        cls,
        gas: GasModel,
        mach: float,
        q_dyn: float,
        temperature: float,
        alpha_deg: float = 0.0,
        beta_deg: float = 0.0,
    ) -> "FreeStream":
        """Free stream from Mach, dynamic pressure [Pa], static temperature [K] and angles.

        ``p = 2 q / (gamma M^2)``, ``rho = p / (R T)``, ``V = M sqrt(gamma R T)``.
        """
        _check_pos("mach", mach)
        _check_pos("q_dyn", q_dyn)
        _check_pos("temperature", temperature)
        _check_angle("alpha_deg", alpha_deg, 180.0)
        _check_angle("beta_deg", beta_deg, 90.0)
        p = 2.0 * q_dyn / (gas.gamma * mach * mach)
        rho = p / (gas.gas_constant * temperature)
        speed = mach * math.sqrt(gas.gamma * gas.gas_constant * temperature)
        return cls(gas, rho, speed * flow_direction(alpha_deg, beta_deg), p, alpha_deg, beta_deg)

    @classmethod
    def nondimensional(
        cls,
        gas: GasModel,
        mach: float,
        alpha_deg: float = 0.0,
        beta_deg: float = 0.0,
        density: float = 1.0,
        speed: float = 1.0,
    ) -> "FreeStream":
        """Non-dimensional free stream with given density and speed (default 1 and 1).

        The pressure follows from the Mach number: ``p = rho V^2 / (gamma M^2)``.
        """
        _check_pos("mach", mach)
        _check_pos("density", density)
        _check_pos("speed", speed)
        _check_angle("alpha_deg", alpha_deg, 180.0)
        _check_angle("beta_deg", beta_deg, 90.0)
        p = density * speed * speed / (gas.gamma * mach * mach)
        return cls(
            gas, density, speed * flow_direction(alpha_deg, beta_deg), p, alpha_deg, beta_deg
        )

    # -- derived quantities -----------------------------------------------------------
    @property
    def speed(self) -> float:
        return float(np.linalg.norm(self.velocity))

    @property
    def temperature(self) -> float:
        return self.pressure / (self.density * self.gas.gas_constant)

    @property
    def sound_speed(self) -> float:
        return math.sqrt(self.gas.gamma * self.pressure / self.density)

    @property
    def mach(self) -> float:
        return self.speed / self.sound_speed

    @property
    def q_dyn(self) -> float:
        return 0.5 * self.density * self.speed**2

    @property
    def direction(self) -> np.ndarray:
        return flow_direction(self.alpha_deg, self.beta_deg)

    def primitive(self) -> np.ndarray:
        """``(rho, u, v, w, p)`` as a (5,) array."""
        return np.array([self.density, *self.velocity, self.pressure])

    def conservative(self) -> np.ndarray:
        """``(rho, rho u, rho v, rho w, rho E)`` as a (5,) array."""
        return prim_to_cons(self.primitive()[None, :], self.gas.gamma)[0]

    def reference(self, length: float = 1.0, area: float = 1.0) -> dict:
        """Reference quantities in the run-record layout (``summary["reference"]``)."""
        return {
            "q_dyn": self.q_dyn,
            "velocity": self.speed,
            "density": self.density,
            "pressure": self.pressure,
            "temperature": self.temperature,
            "mach": self.mach,
            "length": float(length),
            "area": float(area),
        }


@dataclass(frozen=True)
class FlightCondition(Config):
    """The flight condition of a case (TOML table ``[flight]``): the project's one such type.

    Dimensional (default): Mach number, dynamic pressure ``q_dyn`` [Pa], static
    temperature [K] and the angles; the ideal-gas state follows with the gas of
    the CFD (:meth:`freestream`, default :data:`AIR`)::

        p = 2 q / (gamma M^2),   rho = p / (R T) = 2 q / V^2,   V = M sqrt(gamma R T).

    ``nondimensional = true`` gives a non-dimensional free stream of ``density``
    and ``speed`` (default 1 and 1) with the pressure from the Mach number, as for
    the VIV verification; ``q_dyn`` and ``temperature`` must then be left out.
    Angles follow the flow-direction convention ``d = (cos a cos b, sin a cos b, sin b)``
    (:func:`flow_direction`). A case may narrow the ranges (e.g. the fairing's
    :data:`fsi_core.cases.fairing.case.RANGES`).
    """

    mach: float | None = field(default=None, metadata={"check": in_range(0.0, 30.0, lo_open=True)})
    q_dyn: float | None = field(default=None, metadata={"check": positive})
    temperature: float | None = field(default=None, metadata={"check": positive})
    alpha_deg: float = field(default=0.0, metadata={"check": in_range(-180.0, 180.0)})
    beta_deg: float = field(default=0.0, metadata={"check": in_range(-90.0, 90.0)})
    nondimensional: bool = False
    density: float = field(default=1.0, metadata={"check": positive})
    speed: float = field(default=1.0, metadata={"check": positive})

    def check(self):
        name = type(self).__name__
        if self.mach is None:
            raise ConfigError(f"{name}.mach = None: the flight condition needs a Mach number")
        for k in ("q_dyn", "temperature"):
            v = getattr(self, k)
            if self.nondimensional and v is not None:
                raise ConfigError(
                    f"{name}.{k} = {v!r}: a non-dimensional free stream is set by density "
                    "and speed; leave it out"
                )
            if not self.nondimensional and v is None:
                raise ConfigError(
                    f"{name}.{k} = None: required for a dimensional flight condition "
                    "(or set nondimensional = true)"
                )

    @property
    def direction(self) -> np.ndarray:
        """Unit free-stream direction (:func:`flow_direction`)."""
        return flow_direction(self.alpha_deg, self.beta_deg)

    def freestream(self, gas: GasModel = AIR) -> "FreeStream":
        """The free-stream state in ``gas`` (default air)."""
        if self.nondimensional:
            return FreeStream.nondimensional(
                gas, self.mach, self.alpha_deg, self.beta_deg, self.density, self.speed
            )
        return FreeStream.from_flight(
            gas, self.mach, self.q_dyn, self.temperature, self.alpha_deg, self.beta_deg
        )

    def freestream_table(self) -> dict:
        """The ``[cfd.freestream]`` table of :class:`fsi_core.cfd.SolverSettings`."""
        d = {
            "mach": self.mach,
            "alpha_deg": self.alpha_deg,
            "beta_deg": self.beta_deg,
            "nondimensional": self.nondimensional,
        }
        if self.nondimensional:
            d.update(density=self.density, speed=self.speed)
        else:
            d.update(q_dyn=self.q_dyn, temperature=self.temperature)
        return d

    def record_dict(self) -> dict:
        """The run record's ``flight`` section (Interfaces documentation, *Flight condition*):
        ``mach``, ``q_dyn``, ``temperature`` and the angles, or for a non-dimensional
        condition ``mach``, ``nondimensional``, ``density``, ``speed`` and the angles."""
        d = {"mach": self.mach}
        if self.nondimensional:
            d.update(nondimensional=True, density=self.density, speed=self.speed)
        else:
            d.update(q_dyn=self.q_dyn, temperature=self.temperature)
        d.update(alpha_deg=self.alpha_deg, beta_deg=self.beta_deg)
        return d

    def reynolds(self, length: float, gas: GasModel = AIR) -> float:
        """``rho V L / mu`` for the reference length ``length`` [m] (Sutherland's air)."""
        fs = self.freestream(gas)
        return fs.density * fs.speed * float(length) / sutherland_viscosity(fs.temperature)

    def derived(self, gas: GasModel = AIR) -> dict:
        """Derived free-stream state in ``gas`` (for summaries and reports): pressure,
        density, velocity, sound speed and Sutherland's viscosity of air."""
        fs = self.freestream(gas)
        return {
            "pressure": fs.pressure,
            "density": fs.density,
            "velocity": fs.speed,
            "sound_speed": fs.sound_speed,
            "viscosity": sutherland_viscosity(fs.temperature),
        }

def _check_pos(name, v):
    if (
        isinstance(v, bool)
        or not isinstance(v, (int, float, np.floating, np.integer))
        or not math.isfinite(v)
        or v <= 0
    ):
        raise ConfigError(f"FreeStream.{name} = {v!r}: must be a finite number > 0")


def _check_angle(name, v, bound):
    if (
        isinstance(v, bool)
        or not isinstance(v, (int, float, np.floating, np.integer))
        or not math.isfinite(v)
        or abs(v) > bound
    ):
        raise ConfigError(
            f"FreeStream.{name} = {v!r}: must be a finite angle in [-{bound}, {bound}] deg"
        )


def prim_to_cons(w: np.ndarray, gamma: float) -> np.ndarray:
    """Primitive ``(rho, u, v, w, p)`` -> conservative, vectorised over rows."""
    w = np.asarray(w, dtype=float)
    u = np.empty_like(w)
    rho = w[:, 0]
    u[:, 0] = rho
    u[:, 1:4] = rho[:, None] * w[:, 1:4]
    u[:, 4] = w[:, 4] / (gamma - 1.0) + 0.5 * rho * np.sum(w[:, 1:4] ** 2, axis=1)
    return u


def cons_to_prim(u: np.ndarray, gamma: float) -> np.ndarray:
    """Conservative -> primitive ``(rho, u, v, w, p)``, vectorised over rows."""
    u = np.asarray(u, dtype=float)
    w = np.empty_like(u)
    rho = u[:, 0]
    w[:, 0] = rho
    w[:, 1:4] = u[:, 1:4] / rho[:, None]
    w[:, 4] = (gamma - 1.0) * (u[:, 4] - 0.5 * np.sum(u[:, 1:4] ** 2, axis=1) / rho)
    return w
