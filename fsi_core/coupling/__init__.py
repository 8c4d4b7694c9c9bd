"""CFD-CSD coupling loop (paper Sec. 2.5, Fig. 2) and the run record.

* :func:`run_case` (``"fsi_core.coupling.run:run_case"``): config -> :class:`RunRecord`;
  :func:`run_coupled` for a mesh and a modal model built by the caller.
* :class:`CoupledSimulation`, :class:`CouplingDriver` (the time loop, weak/strong
  schemes, energy balance, cost accounting), :class:`CFDPartner` (FlowSolver +
  TPS interface + spring deformation), :class:`FluidStructureInterface`.
* :func:`rigid_section_model`: spring-mounted rigid section as a ModalModel.
* registries :data:`predictors`, :data:`accelerators`, :data:`excitations`,
  :data:`mesh_builders`, :data:`model_builders`.
"""

from .driver import AmplitudeLimitReached, CouplingDriver, SubiterationError
from .interface import FluidStructureInterface, mode_scale
from .partners import CFDPartner, FluidPartner, Loads
from .record import KINDS, STATUSES, RunRecord
from .rigid import mass_from_mass_ratio, rigid_mode_field, rigid_section_model
from .run import (
    CoupledSimulation,
    build_mesh,
    build_model,
    load_case,
    mesh_builders,
    model_builders,
    resolve_config,
    run_case,
    run_coupled,
)
from .schemes import accelerators, predictors
from .settings import (
    AnalysisSettings,
    CaseConfig,
    CouplingSettings,
    ExcitationSettings,
    FlightSettings,
    InterfaceSettings,
    MeshSettings,
    RunSettings,
    StructureSettings,
)
from .signals import excitation, excitations

__all__ = [
    "RunRecord",
    "STATUSES",
    "KINDS",
    "run_case",
    "run_coupled",
    "resolve_config",
    "load_case",
    "CoupledSimulation",
    "build_mesh",
    "build_model",
    "mesh_builders",
    "model_builders",
    "CouplingDriver",
    "AmplitudeLimitReached",
    "SubiterationError",
    "CFDPartner",
    "FluidPartner",
    "Loads",
    "FluidStructureInterface",
    "mode_scale",
    "rigid_section_model",
    "rigid_mode_field",
    "mass_from_mass_ratio",
    "predictors",
    "accelerators",
    "excitations",
    "excitation",
    "CaseConfig",
    "FlightSettings",
    "MeshSettings",
    "StructureSettings",
    "InterfaceSettings",
    "CouplingSettings",
    "RunSettings",
    "ExcitationSettings",
    "AnalysisSettings",
]
