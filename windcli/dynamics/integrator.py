"""One step of the implicit trapezoidal rule on the park's DAE, solved by Newton's method.

The LU factors of the sparse Jacobian are reused while Newton contracts by 4x per iteration
("dishonest" Newton) and refreshed otherwise, and across steps of the same length. Newton starts
from the predictor: the polynomial through the last solutions at the same step (no event between
them), up to cubic (:data:`PREDICTOR_ORDER`; fewer points after an event: constant, linear,
quadratic). Its error is O(h^(q+1)) on a smooth trajectory, so the stale-Jacobian Newton starts
within a contraction or two of its tolerance: measured on the paper park (case b, 2.5 MW /
1.0 MVAr at 5 s, 30 s at 10 ms), 2659 Newton iterations with the cubic predictor against 6766
with the linear one, the same trajectory to the tolerance (docs/dynamics.md, "Speed").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse.linalg as spla

from windcli.core.types import FloatArray
from windcli.dynamics.dae import ParkDAE
from windcli.dynamics.machines.reduced import Setpoints

#: a stale Jacobian is refreshed when Newton contracts by less than this per iteration
CONTRACTION = 0.25

#: the predictor's polynomial degree at most (its points: this many past solutions and the last)
PREDICTOR_ORDER = 3

#: the weights of the extrapolation z_{n+1} = sum_k c_k z_{n-k} through q+1 equally spaced points
#: (Newton's backward differences: c_k = (-1)^k binomial(q+1, k+1))
_EXTRAPOLATION = {0: (1.0,), 1: (2.0, -1.0), 2: (3.0, -3.0, 1.0), 3: (4.0, -6.0, 4.0, -1.0)}
#: the same as a lower-triangular matrix: row q holds the weights of degree q
_WEIGHTS = np.array([[*_EXTRAPOLATION[q], *([0.0] * (PREDICTOR_ORDER - q))] for q in range(4)])


@dataclass
class NewtonState:
    """What Newton carries from step to step: the LU factors (None: factorise at the next
    iteration), the step they were made for, the past solutions of the predictor (most recent
    first, all at the step ``past_h``), and the counts of the run."""

    lu: Any = None
    lu_h: float = -1.0
    iterations: int = 0
    factorizations: int = 0
    past: list[FloatArray] = field(default_factory=list)
    past_h: float = -1.0
    #: the predictor's degree for the next step (chosen in :meth:`accept`)
    order: int = PREDICTOR_ORDER
    _preds: FloatArray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)

    def forget(self) -> None:
        """Drop the factors and the predictor's history (an event changed the inputs: the
        trajectory has a kink there)."""
        self.lu = None
        self.past = []

    def restart(self) -> None:
        """Drop the predictor's history (an event changed the inputs: the trajectory has a kink
        there) and keep the LU factors: an event changes the Jacobian little (the set-points
        enter it through the control law only), and factors that no longer contract Newton by
        4x are refreshed at once (:func:`trapezoid_step`). Measured on a run with an event
        every second: one factorisation per event was most of the integration's time there."""
        self.past = []

    def predict(self, z: FloatArray, h: float) -> FloatArray:
        """The start of Newton for the step of length ``h`` from ``z``: the extrapolation
        through ``z`` and the past solutions at the same step (``z`` itself when none), of the
        degree whose prediction of the last step came closest (:meth:`accept`)."""
        if self.past and abs(h - self.past_h) > 1e-12 * max(h, 1.0):
            self.past = []
        m = 1 + len(self.past)
        # every degree the history allows at once: row q of the weights times the points (one
        # matrix product instead of a vector sum per weight: the step's fixed cost is numpy's
        # per-call cost, not the arithmetic)
        pts = np.stack([z, *self.past]) if self.past else z[None, :]
        self._preds = _WEIGHTS[:m, :m] @ pts
        return self._preds[min(self.order, m - 1)]

    def accept(self, z_old: FloatArray, h: float, z_new: FloatArray) -> None:
        """The step of length ``h`` from ``z_old`` converged to ``z_new``: ``z_old`` joins the
        history, and the next step extrapolates with the degree that predicted ``z_new`` best.
        On a smooth transient that is the cubic; once the run is quasi-steady the solutions
        differ by Newton's tolerance, which the cubic's weights (4, -6, 4, -1) amplify eightfold,
        and a lower degree wins (measured on the paper park: the steps after settling took one
        iteration in two with the cubic alone)."""
        if self.past and abs(h - self.past_h) > 1e-12 * max(h, 1.0):
            self.past = []
        preds = self._preds
        if len(preds) > 1:
            self.order = int(np.argmin(np.abs(preds - z_new).max(axis=1)))
        else:
            self.order = PREDICTOR_ORDER
        self.past = [z_old, *self.past][:PREDICTOR_ORDER]
        self.past_h = h


@dataclass(frozen=True)
class StepOutcome:
    z: FloatArray  #: the solution at the step's end (the last iterate when not converged)
    f: FloatArray  #: dx/dt at it
    residual: float  #: the largest residual reached
    iterations: int
    converged: bool


def trapezoid_step(
    dae: ParkDAE,
    z: FloatArray,
    h: float,
    x_n: FloatArray,
    f_n: FloatArray,
    setp: Setpoints,
    state: NewtonState,
    tol: float,
    max_iter: int,
) -> StepOutcome:
    """Solve z_{n+1} of x - x_n - h/2 (f + f_n) = 0, g = 0 from ``z`` (the predictor from
    ``z`` and ``state.past``); a converged step joins ``state``'s history."""
    if state.lu is not None and abs(h - state.lu_h) > 1e-12 * max(h, 1.0):
        state.lu = None
    z_new = state.predict(z, h)
    r, f = dae.residual(z_new, x_n, f_n, h, setp)
    norm = float(np.abs(r).max())  # the method: no wrapper per call
    it = 0
    fresh = False  # the LU in use was factorised during this step
    while norm > tol:
        if it >= max_iter or not math.isfinite(norm):
            break
        if state.lu is None:
            try:
                state.lu = spla.splu(dae.jacobian(z_new, h, setp))
            except RuntimeError:  # singular Jacobian
                norm = math.inf
                break
            state.lu_h, fresh = h, True
            state.factorizations += 1
        z_new = z_new + state.lu.solve(-r)
        prev = norm
        r, f = dae.residual(z_new, x_n, f_n, h, setp)
        norm = float(np.abs(r).max())
        it += 1
        if norm > CONTRACTION * prev and not fresh:
            state.lu = None  # a stale Jacobian that converges slowly: refresh it
    state.iterations += it
    converged = bool(norm <= tol)
    if converged:
        state.accept(z, h, z_new)
    return StepOutcome(z_new, f, norm, it, converged)
