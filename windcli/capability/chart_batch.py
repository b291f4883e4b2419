"""The PCC chart's problems, many at once: one batched interior point call (docs/capability.md).

Every end of the chart (least or largest PCC Q at a PCC P, and the P range's two solves) is the
dispatch problem's network (2)-(9) with its objective (1) replaced by ``sense * y`` (y = Q_d or
P_d) and, for a Q end, the row P_d - P = 0 (:class:`windcli.capability.chart.ChartTarget`).
They differ only in the sense, the PCC P, the start and the grid (slack) voltage, so the chart's
ends at all its grid voltages are one :class:`BatchChartProblem` (and its range solves another):
the park's batched equations of
:class:`~windcli.dispatch.batch.BatchDispatchProblem` (the same equations, patterns and initial
point as the serial problem) with that objective and that row, solved by
:func:`~windcli.optimize.ipm.batched.solve_batch_ipm`. Each block starts from its own point, as
``solve_ipm(problem, x0=...)`` starts from ``x0`` (pushed into the bounds the same way, scaled
there, duals at ``z_init``): a block is the serial solve of that end from that start, batched.

Only the box capability (7) without reserve is batched: the batched method has no inequalities
(the machine capability's rows) and the reserve's extra variable is not in the batched dispatch
problem; those charts stay serial (windcli/capability/chart.py).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from windcli.core.status import SolverStatus
from windcli.core.types import BoolArray, ComplexArray, FloatArray, IntArray
from windcli.dispatch.batch import BatchDispatchProblem
from windcli.dispatch.evaluate import ParkEquations
from windcli.dispatch.problem import DispatchProblem, PreparedPark, Weights
from windcli.optimize.ipm.interface import IPMOptions

__all__ = ["BatchChartProblem", "ChartSolve", "solve_chart_batch"]


class _GridEquations(ParkEquations):
    """The park's batched equations with the grid (slack) voltage of each point given
    (:attr:`v_now`, (k,), set before each evaluation): the grid voltage is the only difference
    between the chart's problems at two grid voltages, so their ends share one batch. The
    kept terms of the last points (:meth:`ParkEquations.terms`) are reused only for the same
    points at the same grid voltages."""

    def __init__(self, prepared: PreparedPark) -> None:
        super().__init__(prepared)
        self.v_now: FloatArray | None = None
        self._v_at: FloatArray | None = None

    def polar(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        vm, va = super().polar(x)
        if self.v_now is not None:
            vm[:, self.prepared.slack] = self.v_now
        return vm, va

    def terms(self, x: FloatArray) -> tuple[FloatArray, FloatArray, ComplexArray, ComplexArray]:
        v = self.v_now
        if v is None or self._v_at is None or not np.array_equal(v, self._v_at):
            self._at = None
        self._v_at = None if v is None else v.copy()
        return super().terms(x)


class BatchChartProblem(BatchDispatchProblem):
    """min sense_b * y  s.t. (2)-(9) of ``base``'s park [, P_d = p_b], for B blocks.

    Parameters
    ----------
    base : DispatchProblem
        The chart's network problem at one grid voltage (its bounds (6)-(9) for every block).
    target : str
        "q": y = Q_d with the row P_d - p_b = 0; "p": y = P_d (the range solves), no row.
    sense : array (B,)
        +1 minimise y, -1 maximise.
    p_pu : array (B,)
        The PCC P of each block [pu] (with ``target = "q"``).
    starts : array (B, n)
        Each block's initial point (the serial ``x0``).
    v_grid_pu : array (B,), optional
        Each block's grid voltage [pu] (default ``base``'s): the problems of the chart at
        several grid voltages in one batch (their bounds are the same: build_chart_model
        changes only the grid voltage of the box-capability problem).
    """

    def __init__(
        self,
        base: DispatchProblem,
        target: str,
        sense: FloatArray,
        p_pu: FloatArray,
        starts: FloatArray,
        v_grid_pu: FloatArray | None = None,
    ) -> None:
        nb = int(np.size(sense))
        s = base.park.s_mva
        tile = lambda a: np.tile(np.asarray(a, dtype=float) * s, (nb, 1))  # noqa: E731
        super().__init__(
            base.prepared,
            Weights(0.0, 0.0, 0.0),  # eq. (1) is replaced; its Hessian term is zero
            np.zeros(nb),
            np.zeros(nb),
            tile(base.p_max_pu),
            tile(base.p_min_pu),
            tile(base.q_min_pu),
            tile(base.q_max_pu),
        )
        lay = self.layout
        self.equations = _GridEquations(base.prepared)
        v = np.full(nb, base.park.grid_v_pu) if v_grid_pu is None else np.asarray(v_grid_pu)
        self.v_grid_pu = v.astype(float).reshape(nb)
        self.sense = np.asarray(sense, dtype=float).reshape(nb)
        self.p_pu = np.asarray(p_pu, dtype=float).reshape(nb)
        self.col = lay.qd if target == "q" else lay.pd
        self.m_extra = 1 if target == "q" else 0
        self._starts = np.asarray(starts, dtype=float).reshape(nb, lay.n)
        self.m_net = self.equations.m
        jr, jc = super().jacobian_pattern
        if self.m_extra:
            jr = np.concatenate([jr, [self.m_net]]).astype(np.int64)
            jc = np.concatenate([jc, [lay.pd]]).astype(np.int64)
        self._jac_chart = (jr, jc)
        # the null-space path's basis (the network state) does not cover the P_d row: with
        # one turbine's P added it was singular at some chart points (measured: numpy's
        # "Singular matrix" at 2.765 MW, 0.95 pu on the paper park), so a Q end takes the
        # sparse path (BatchLDL), a range solve the dispatch's basis
        self._basis: IntArray | None = None if self.m_extra else super().basis_columns

    @property
    def m(self) -> int:
        return self.m_net + self.m_extra

    @property
    def jacobian_pattern(self) -> tuple[IntArray, IntArray]:
        return self._jac_chart

    @property
    def basis_columns(self) -> IntArray:
        if self._basis is None:  # a Q end: no basis (getattr(..., None) sees none)
            raise AttributeError("basis_columns")
        return self._basis

    def initial_point(self) -> FloatArray:
        return self._starts.copy()

    def objective(self, x: FloatArray, blocks: IntArray) -> FloatArray:
        return np.asarray(self.sense[blocks] * x[:, self.col])

    def gradient(self, x: FloatArray, blocks: IntArray) -> FloatArray:
        g = np.zeros_like(x)
        g[:, self.col] = self.sense[blocks]
        return g

    def _at_blocks(self, blocks: IntArray) -> None:
        assert isinstance(self.equations, _GridEquations)
        self.equations.v_now = self.v_grid_pu[blocks]

    def eq_constraints(self, x: FloatArray, blocks: IntArray) -> FloatArray:
        self._at_blocks(blocks)
        c = super().eq_constraints(x, blocks)
        if not self.m_extra:
            return c
        return np.hstack([c, (x[:, self.layout.pd] - self.p_pu[blocks])[:, None]])

    def eq_jacobian(self, x: FloatArray, blocks: IntArray) -> FloatArray:
        self._at_blocks(blocks)
        jd = super().eq_jacobian(x, blocks)
        if not self.m_extra:
            return jd
        return np.hstack([jd, np.ones((x.shape[0], 1))])

    def lagrangian_hessian(
        self, x: FloatArray, blocks: IntArray, obj_factor: FloatArray, lam_eq: FloatArray
    ) -> FloatArray:
        # the objective and the P_d row are linear: the network rows' curvature alone
        self._at_blocks(blocks)
        return super().lagrangian_hessian(x, blocks, obj_factor, lam_eq[:, : self.m_net])


@dataclass(frozen=True)
class ChartSolve:
    """One block's outcome, with the fields of an IPMResult that the chart reads."""

    status: SolverStatus
    message: str
    x: FloatArray
    objective: float
    iterations: int
    solve_time_s: float  #: the batch's wall time shared evenly among its blocks [s]
    z_lower: FloatArray
    z_upper: FloatArray
    restoration_needed: bool = False
    lam_ineq: FloatArray = field(default_factory=lambda: np.zeros(0))


def solve_chart_batch(
    bases: Sequence[DispatchProblem],
    target: str,
    jobs: Sequence[tuple[int, float, float, FloatArray | None]],
    options: IPMOptions,
) -> list[ChartSolve]:
    """Solve the blocks (base index, sense, p_pu, start) in one batched call: ``bases`` are
    the chart's problems at its grid voltages (one park, the same bounds); a start ``None``
    is that problem's own initial point (the serial cold start). Blocks the batched method
    hands back (``restoration_needed``: the restoration phase is not batched) are marked, for
    the caller to solve with the serial method."""
    if not len(jobs):
        return []
    from windcli.optimize.ipm.batched import solve_batch_ipm

    t0 = time.perf_counter()
    cold: dict[int, FloatArray] = {}
    x0 = []
    for c, _, _, st in jobs:
        if st is None:
            if c not in cold:
                cold[c] = bases[c].initial_point()
            x0.append(cold[c])
        else:
            x0.append(np.asarray(st, dtype=float))
    v = np.array([bases[j[0]].park.grid_v_pu for j in jobs], dtype=float)
    prob = BatchChartProblem(
        bases[0],
        target,
        np.array([j[1] for j in jobs]),
        np.array([j[2] for j in jobs]),
        np.stack(x0),
        v,
    )
    res = solve_batch_ipm(prob, options)
    each = (time.perf_counter() - t0) / len(jobs)
    need: BoolArray = np.asarray(res.restoration_needed, dtype=bool)
    return [
        ChartSolve(
            status=res.status[b],
            message=res.message[b],
            x=res.x[b].copy(),
            objective=float(res.objective[b]),
            iterations=int(res.iterations[b]),
            solve_time_s=each,
            z_lower=res.z_lower[b].copy(),
            z_upper=res.z_upper[b].copy(),
            restoration_needed=bool(need[b]),
        )
        for b in range(len(jobs))
    ]
