"""External reference solvers for cross-checking our interior point method.

Each module here solves the *same* problem as :mod:`windcli.optimize.ipm` with an independent,
third-party implementation and maps its outcome onto :class:`windcli.status.SolverStatus`. They
are optional: their dependencies come with ``pip install .[reference]``.
"""
