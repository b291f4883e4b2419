"""Variants of the paper's dispatch (1)-(9): control modes at the PCC (modes, power_factor), a
frequency reserve (reserve), starting and stopping turbines (startstop) and the deload search
with the turbines' set-points (deload).

A variant that changes the NLP says only what it adds: an
:class:`~windcli.optimize.compose.Extension` (extra variables with bounds, rows with their
Jacobian and Hessian triplets, objective terms) on a :class:`~windcli.dispatch.variants.variant.
DispatchVariant`, which implements the NLP protocol and the park's side of the dispatch once
(reserve.ReserveRow, modes.ModeTarget; the machine capability of windcli/capability/machine.py
is one too). The others (startstop, deload) run :func:`windcli.dispatch.solve.solve_dispatch`
on changed inputs."""
