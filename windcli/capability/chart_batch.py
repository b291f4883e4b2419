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

A chart that holds branch ratings carries the dispatch's rating rows
(:class:`~windcli.dispatch.variants.ratings.RatingConstraints`: a variable j <= 1 and its
equality per rated end) after the network's rows and variables, as the serial
``with_ratings`` problem has them: :class:`_BlockRatings` evaluates the serial extension's own
methods for every block at once (its branch arrays tiled over the blocks), so the rows are the
serial ones, batched, not written again.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from windcli.core.status import SolverStatus
from windcli.core.types import BoolArray, ComplexArray, FloatArray, IntArray
from windcli.dispatch.batch import BatchDispatchProblem
from windcli.dispatch.evaluate import ParkEquations
from windcli.dispatch.problem import DispatchProblem, PreparedPark, Weights
from windcli.dispatch.variants.ratings import RatingConstraints, rating_extension, unrated
from windcli.dispatch.variants.variant import DispatchLike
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


class _Voltages:
    """A stand-in for :class:`PreparedPark` whose ``polar`` gives fixed, flattened voltages:
    those of k points, (k * n_bus,), for a tiled :class:`RatingConstraints`."""

    def __init__(self, vm: FloatArray, va: FloatArray) -> None:
        self._vm, self._va = vm.ravel(), va.ravel()

    def polar(self, x: Any) -> tuple[FloatArray, FloatArray]:
        return self._vm, self._va


class _BlockRatings:
    """The rating rows of ``ext`` for k blocks at once: ``ext``'s own methods on a copy whose
    per-row arrays are tiled over the blocks (block b's rows at b m .. (b + 1) m - 1, its
    buses at b n_bus ..) and whose voltages are the k points' (``polar``: the batch's, each
    block at its grid voltage). Each block's values are those of the serial rows at its point,
    row by row (the same arithmetic on the same numbers)."""

    _ROW_ARRAYS = ("_a", "_b", "_c", "_s", "_imax2")

    def __init__(self, ext: RatingConstraints, polar: Callable[[FloatArray], Any]) -> None:
        self.ext = ext
        self.m = ext.n_var
        self._polar = polar
        self._tiled: dict[tuple[int, int], RatingConstraints] = {}

    def _at(self, x: FloatArray) -> RatingConstraints:
        """The tiled copy for the k points ``x`` (k, n), with their voltages."""
        vm, va = self._polar(x)
        k, n_bus = vm.shape
        t = self._tiled.get((k, n_bus))
        if t is None:
            ext = self.ext
            t = copy.copy(ext)
            for name in self._ROW_ARRAYS:
                setattr(t, name, np.tile(getattr(ext, name), k))
            shift = np.repeat(np.arange(k) * n_bus, self.m)
            t._f, t._t = np.tile(ext._f, k) + shift, np.tile(ext._t, k) + shift
            t._jkeep, t._hkeep = np.tile(ext._jkeep, k), np.tile(ext._hkeep, k)
            t.n_var = k * self.m
            t.n_base = 0  # eq_values' x: the blocks' loadings j, flattened
            self._tiled[(k, n_bus)] = t
        t.prepared = _Voltages(vm, va)  # type: ignore[assignment]
        return t

    def values(self, x: FloatArray, n_base: int) -> FloatArray:
        """(k, m): j - |I|^2 / I_max^2 of each block (``x``'s j at ``n_base``)."""
        j = x[:, n_base : n_base + self.m]
        return self._at(x).eq_values(np.ascontiguousarray(j).ravel()).reshape(j.shape)

    def jacobian(self, x: FloatArray) -> FloatArray:
        """(k, nnz): each block's data on ``ext.eq_pattern()``."""
        k = x.shape[0]
        d = self._at(x).eq_jacobian_values(x)
        grads, ones = d[: d.size - k * self.m], d[d.size - k * self.m :]
        return np.hstack([grads.reshape(k, -1), ones.reshape(k, self.m)])

    def hessian(self, x: FloatArray, lam: FloatArray) -> FloatArray:
        """(k, nnz): each block's sum_r lam_r Hess c_r on ``ext.hessian_pattern()``."""
        k = x.shape[0]
        lam_flat = np.ascontiguousarray(lam).ravel()
        return self._at(x).hessian_values(x, 0.0, lam_flat, np.zeros(0)).reshape(k, -1)


class BatchChartProblem(BatchDispatchProblem):
    """min sense_b * y  s.t. (2)-(9) of ``base``'s park [, P_d = p_b], for B blocks.

    Parameters
    ----------
    base : DispatchProblem or the rated problem on it
        The chart's network problem at one grid voltage (its bounds (6)-(9) for every block),
        or that with rating rows (``with_ratings``): its rows and variables for every block.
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
        base: DispatchLike,
        target: str,
        sense: FloatArray,
        p_pu: FloatArray,
        starts: FloatArray,
        v_grid_pu: FloatArray | None = None,
    ) -> None:
        nb = int(np.size(sense))
        net = unrated(base)
        assert isinstance(net, DispatchProblem)
        s = net.park.s_mva
        tile = lambda a: np.tile(np.asarray(a, dtype=float) * s, (nb, 1))  # noqa: E731
        super().__init__(
            net.prepared,
            Weights(0.0, 0.0, 0.0),  # eq. (1) is replaced; its Hessian term is zero
            np.zeros(nb),
            np.zeros(nb),
            tile(net.p_max_pu),
            tile(net.p_min_pu),
            tile(net.q_min_pu),
            tile(net.q_max_pu),
        )
        lay = self.layout
        self.equations = _GridEquations(net.prepared)
        v = np.full(nb, net.park.grid_v_pu) if v_grid_pu is None else np.asarray(v_grid_pu)
        self.v_grid_pu = v.astype(float).reshape(nb)
        self.sense = np.asarray(sense, dtype=float).reshape(nb)
        self.p_pu = np.asarray(p_pu, dtype=float).reshape(nb)
        self.col = lay.qd if target == "q" else lay.pd
        self.m_extra = 1 if target == "q" else 0
        self.m_net = self.equations.m
        # the rating rows after the network's, their variables after its (as with_ratings)
        ext = rating_extension(base)
        if ext is not None and ext.n_var != ext.n_rows:  # the batched method has no h(x)
            raise ValueError("the batched chart takes the rating rows in their variable form")
        self._ratings = None if ext is None else _BlockRatings(ext, self.equations.polar)
        self.m_rate = 0 if ext is None else ext.n_var
        self._n = lay.n + self.m_rate
        self._starts = np.asarray(starts, dtype=float).reshape(nb, self._n)
        jr, jc = super().jacobian_pattern
        hr, hc = super().hessian_pattern
        if ext is not None:
            er, ec = ext.eq_pattern()
            jr, jc = np.concatenate([jr, er + self.m_net]), np.concatenate([jc, ec])
            ehr, ehc = ext.hessian_pattern()
            hr, hc = np.concatenate([hr, ehr]), np.concatenate([hc, ehc])
            lo, hi = ext.var_bounds()
            self._lo = np.hstack([self._lo, np.tile(lo, (nb, 1))])
            self._hi = np.hstack([self._hi, np.tile(hi, (nb, 1))])
        if self.m_extra:
            jr = np.concatenate([jr, [self.m_net + self.m_rate]])
            jc = np.concatenate([jc, [lay.pd]])
        self._jac_chart = (jr.astype(np.int64), jc.astype(np.int64))
        self._hess_chart = (hr.astype(np.int64), hc.astype(np.int64))
        # the null-space path's basis (the network state) does not cover the P_d row: with
        # one turbine's P added it was singular at some chart points (measured: numpy's
        # "Singular matrix" at 2.765 MW, 0.95 pu on the paper park), so a Q end takes the
        # sparse path (BatchLDL), a range solve the dispatch's basis (with the loadings j,
        # whose rows have d/dj = 1: the matrix stays block triangular and nonsingular)
        self._basis: IntArray | None = None
        if not self.m_extra:
            j_cols = np.arange(lay.n, self._n, dtype=np.int64)
            self._basis = np.concatenate([super().basis_columns, j_cols])

    @property
    def n(self) -> int:
        return self._n

    @property
    def m(self) -> int:
        return self.m_net + self.m_rate + self.m_extra

    @property
    def hessian_pattern(self) -> tuple[IntArray, IntArray]:
        return self._hess_chart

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

    def _network(self, x: FloatArray) -> FloatArray:
        """The network's variables of the points ``x`` (all of them without rating rows)."""
        return x if not self.m_rate else x[:, : self.layout.n]

    def eq_constraints(self, x: FloatArray, blocks: IntArray) -> FloatArray:
        self._at_blocks(blocks)
        parts = [super().eq_constraints(self._network(x), blocks)]
        if self._ratings is not None:
            parts.append(self._ratings.values(x, self.layout.n))
        if self.m_extra:
            parts.append((x[:, self.layout.pd] - self.p_pu[blocks])[:, None])
        return parts[0] if len(parts) == 1 else np.hstack(parts)

    def eq_jacobian(self, x: FloatArray, blocks: IntArray) -> FloatArray:
        self._at_blocks(blocks)
        parts = [super().eq_jacobian(self._network(x), blocks)]
        if self._ratings is not None:
            parts.append(self._ratings.jacobian(x))
        if self.m_extra:
            parts.append(np.ones((x.shape[0], 1)))
        return parts[0] if len(parts) == 1 else np.hstack(parts)

    def lagrangian_hessian(
        self, x: FloatArray, blocks: IntArray, obj_factor: FloatArray, lam_eq: FloatArray
    ) -> FloatArray:
        # the objective and the P_d row are linear: the network rows' and the rating rows'
        # curvature alone
        self._at_blocks(blocks)
        m_net = self.m_net
        h = super().lagrangian_hessian(self._network(x), blocks, obj_factor, lam_eq[:, :m_net])
        if self._ratings is None:
            return h
        lam_r = lam_eq[:, m_net : m_net + self.m_rate]
        return np.hstack([h, self._ratings.hessian(x, lam_r)])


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
    bases: Sequence[DispatchLike],
    target: str,
    jobs: Sequence[tuple[int, float, float, FloatArray | None]],
    options: IPMOptions,
) -> list[ChartSolve]:
    """Solve the blocks (base index, sense, p_pu, start) in one batched call: ``bases`` are
    the chart's problems at its grid voltages (one park, the same bounds); a start ``None``
    is that problem's own initial point (the serial cold start). Blocks the batched method
    hands back (``restoration_needed``: the restoration phase is not batched) are marked, for
    the caller to solve with the serial method. The blocks are dealt between this process and a
    forked one where a second core may be used (windcli/capability/chart_workers.py: the same
    results, round-off aside)."""
    if not len(jobs):
        return []
    from windcli.capability.chart_workers import split_solve

    n = bases[0].n
    return split_solve(lambda part: _solve_part(bases, target, part, options), jobs, size=n)


def _solve_part(
    bases: Sequence[DispatchLike],
    target: str,
    jobs: Sequence[tuple[int, float, float, FloatArray | None]],
    options: IPMOptions,
) -> list[ChartSolve]:
    """:func:`solve_chart_batch`'s blocks ``jobs`` in one batched call in this process."""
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
