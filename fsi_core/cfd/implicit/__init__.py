"""Implicit inner solver kernels (matrix-free LU-SGS / SGS with low-Mach preconditioning).

See :mod:`fsi_core.cfd.implicit.kernels` for the formulation; the solver
(:class:`fsi_core.cfd.solver.FlowSolver`) drives them for steady local time
stepping and for the inner (pseudo-time) iterations of dual time stepping.
"""
