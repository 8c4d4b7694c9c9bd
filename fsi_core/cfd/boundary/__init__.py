"""Boundary-condition kinds (registry) and their per-patch kernels.

A kind is chosen per patch in :class:`fsi_core.cfd.settings.SolverSettings`
``boundaries`` (patch name -> kind); 2-D front/back patches are "empty".

=============  =======================================================  =====
kind           meaning                                                  wall
=============  =======================================================  =====
farfield       characteristic (Riemann-invariant) free stream            no
slip_wall      inviscid wall, moves with the grid                        yes
wall           no-slip adiabatic wall, moving with the grid (ALE);       yes
               a slip wall in an inviscid run
symmetry       symmetry plane (slip, no shear, no heat flux)             no
empty          2-D front/back faces, no flux                             no
=============  =======================================================  =====

Baffle patches (both sides wall faces) take ``slip_wall`` or ``wall``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ...registry import Registry
from . import kernels as _k

__all__ = ["BoundaryKind", "boundary_kinds"]


@dataclass(frozen=True)
class BoundaryKind:
    """A boundary-condition kind: state and flux kernels and its role for loads/viscosity."""

    name: str
    code: int
    state_kernel: Callable
    flux_kernel: Callable
    is_wall: bool
    noslip: bool
    description: str


boundary_kinds = Registry("boundary kind")
boundary_kinds.add(
    "farfield",
    BoundaryKind(
        "farfield",
        _k.FARFIELD,
        _k.state_farfield,
        _k.flux_farfield,
        False,
        False,
        "characteristic far field (Riemann invariants)",
    ),
)
boundary_kinds.add(
    "slip_wall",
    BoundaryKind(
        "slip_wall", _k.SLIP_WALL, _k.state_slip, _k.flux_wall, True, False, "inviscid (slip) wall"
    ),
)
boundary_kinds.add(
    "wall",
    BoundaryKind(
        "wall",
        _k.NOSLIP_WALL,
        _k.state_noslip,
        _k.flux_wall,
        True,
        True,
        "no-slip adiabatic wall moving with the grid",
    ),
)
boundary_kinds.add(
    "symmetry",
    BoundaryKind(
        "symmetry", _k.SYMMETRY, _k.state_slip, _k.flux_wall, False, False, "symmetry plane"
    ),
)
boundary_kinds.add(
    "empty",
    BoundaryKind(
        "empty",
        _k.EMPTY,
        _k.state_copy,
        _k.flux_zero,
        False,
        False,
        "2-D front/back faces (no flux)",
    ),
)
