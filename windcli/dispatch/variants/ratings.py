"""Thermal ratings in the dispatch: every rated branch's current within its rating at both ends.

A departure from the paper (which rates no branch; docs/paper-deviations.md): for every branch k
with ``[[branch]] rating_mva`` and each of its two ends, the squared loading j as a variable of
the NLP with its defining equality and the bound j <= 1::

    j_k - |I_k|^2 / I_max,k^2 = 0,   j_k <= 1,   I_max,k = rating_mva,k / s_base     [pu]

i.e. |I_from,k| <= I_max,k and |I_to,k| <= I_max,k: a *current* limit (pandapower's
``max_i_ka``, IEC 60287's ampacity), not an MVA limit: the rating is sqrt(3) V_n I_max
(docs/park-format.md), so at 1 pu voltage the two agree and at 0.95 pu the current limit allows
5 % less MVA. Each end's current is in pu of its own side's base current (the Y-bus is per unit
on each bus's base voltage, windcli/network/ybus.py), so a transformer's rating is treated as a
line's. With the pi model of ybus.py the two ends differ by the charging and the tap; both are
kept, and where a rating binds the optimum often has both at it (shifting Q along the cable
evens them out).

**One row where the two ends are one.** A branch without shunt and tap (y_tf = -y_ff and
y_tt = -y_ft exactly: the transformers of windcli/network/generate.py, whose two ends carry the
same current in pu) gets its from end's row only (:attr:`RatingConstraints.row_branch`): the
to end's would be the same function again, two rows whose multipliers only their sum
determines. Measured against both rows (the generated 2 x 4 parks, every transformer rated):
``python benchmarks/bench_ratings.py``, every row at once: 15 of 48 not optimal against 18
(2993 iterations against 3166), with ``--undersized-mva 2.3`` 6 against 8 (1757 against 2089;
the generated rows' 1586 and 1872 unchanged: no transformer binds there); ``windcli capability
--q-capability machine`` on tests/dispatch/test_ratings_bind.py's park (F1Z1 at 2.3 MVA, its
transformers binding with the capability): a P range at all three grid voltages against one
(27 of 63 points failed against 8 of 21), and the single machine dispatch on 30 requests
(case b): 26 optimal against 25; but the
chart's 12 range solves with every rated branch's rows (docs/ipm.md, "Rating rows with the
machine capability"): 4 optimal against 6.

Which rows a solve carries (:func:`hold_ratings`, constraint generation): none at first, then
those of every branch an answer overloads, until none is. A park whose ratings do not bind
therefore solves the problem it solved before ratings (the same iterations, the same point),
and a binding one carries the rows of its binding branches only. Measured by
``python benchmarks/bench_ratings.py`` (48 requests to a 2 x 4 66 kV library park, every line
and transformer rated, none binding): all rows at once left 15 not optimal (2993 IPM iterations
in all, 1586 without rows), the generated rows none (1586); with ``--undersized-mva 2.3`` (one
string's first section rated below its turbines' power: 11 requests binding) all rows at once
left 6 not optimal, the generated rows one, in 58 solves (1872 iterations). (Measured
2026-12-25, with one row for a transformer's two ends, below.)

**Two forms.** The same rows can be written as the inequalities of the NLP instead,

    |I_k|^2 / I_max,k^2 - 1 <= 0                     (the IPM's own slack; no j)

(IPOPT's reference form, :func:`casadi_rows`). :class:`RatingConstraints` has both
(:data:`RATING_FORMS`); which one a problem gets is decided in one place, :func:`rating_form`,
from whether the problem has general inequalities of its own (the machine capability's rows),
and every reader of the rows' multipliers asks the rows, not the form
(:func:`rating_multipliers`: the multiplier of j <= 1 and that of the inequality are the same
quantity, d f* / d of the bound 1 on |I|^2 / I_max^2): the verdict's ``rating`` limits
(:func:`rating_limits`), the chart's (windcli/capability/chart.py, which reads the capability's
rows after the ratings' in h), the machine dispatch's capability limits (which read the
capability's rows only), the KKT checker (bounds or inequalities, optimize/kkt.py, alike). The
batched chart and sweeps take the variable form only (the batched method has no h).

Which form where, measured on the park of tests/dispatch/test_ratings_bind.py (F1Z1 rated
2.3 MVA; case b; tests/dispatch/test_rating_forms.py holds the two forms to one answer):

- *without general inequalities* the variable form. The inequality form's slack starts at the
  bound push 1e-2 in scaled units, where the row's whole range is ~1e-4 (the voltage drop of
  the rated current across the branch, I_max / |y|); j lives on the scale of its bound 1. Six
  box dispatches with F1Z1's rows (5.0-5.28 MW, -1..1 MVAr): variable 6 of 6 optimal (11-42
  iterations), inequality 3 of 6 (the others at the iteration limit); a one-off scan while
  this was built (24 requests, every row, on the expanded |I|^2 below): inequality 6 at the
  limit and one at a worse point, variable 24 of 24.
- *with the machine capability* still the variable form (docs/ipm.md, "Rating rows with the
  machine capability: mostly mended (session 8)": with the IPM's lowered delta_c the variable
  form solves 11 of these 12; the figures below are from before it). The chart's 12
  range solves holding all 17 rated branches: inequality 10 of 12 optimal (565 iterations in
  all; 12 of 12 with both rows of a transformer) at IPOPT's objectives, variable 4 of 12 (1187;
  6 of 12). But the rest of that family went the other way: the single machine dispatch (30
  requests of 3.0-5.28 MW and -2..2 MVAr, objective "paper"; 26 needed rows) ended 25 of its
  26 rated solves optimal with the variable form, 22 with the inequality (22 and 16 with both
  rows of a transformer), and ``windcli capability --q-capability machine`` on that park found
  P ranges at all three grid voltages with either, 27 of their 63 points failed with the
  variable form, 50 with the inequality form (with both rows of a transformer: a range at 1.0
  pu only, 8 of 21 failed, against ranges at 0.95 and 1.0 pu, 38 of 42 failed).

**Declared scales (off).** In the variable form the rows can declare their loadings' scales
to the IPM (``scaled=True``, :meth:`RatingConstraints.var_scale`: d = 1 / G, G = 2 max(|y_1|,
|y_2|) / I_max, a power of two; docs/ipm.md, "Variable scaling"): j's coefficient in its
scaled row is ~1e-4 otherwise. Measured with them: the chart's 12 range solves 12 of 12
optimal (4 without), the box dispatch's every-row solves 0 of 48 not optimal (6), but the
single machine dispatch's rated solves 18 of 26 optimal (23) and the batched chart no longer
the serial one (the batched method takes no scales); so no builder asks for them.

With V_f, V_t the end voltages, delta = theta_f - theta_t and an end's current
I = y_1 V_f e^{j theta_f} + y_2 V_t e^{j theta_t} (y_1, y_2 = y_ff, y_ft at the from end,
y_tf, y_tt at the to end)::

    |I|^2 = A V_f^2 + B V_t^2 + 2 V_f V_t u(delta),  u = c cos delta - s sin delta
    A = |y_1|^2, B = |y_2|^2, c + j s = y_1 conj(y_2)

**Round-off.** The value is not evaluated in that expanded form: its terms are of |y|^2, ~1e5
pu^2 for a short 66 kV cable section on 100 MVA, and their sum is |I|^2 <= I_max^2 (5.3e-4 pu^2
for F1Z1 of tests/dispatch/test_ratings_bind.py's park), so it carried ~1e-10 pu^2 of rounding,
~2e-7 of F1Z1's loading: as much as :data:`RATING_TOL` (1e-7 of the rating in |I|), the
threshold above which a branch counts as over (the largest error over that park's rows at three
points near its flat start: 1.4e-10 to 1.9e-10 pu^2 against an 80-bit evaluation of
|y_1 V_f e^{j delta} + y_2 V_t|^2). With w = c + j s = |w| e^{j phi},
|w| = sqrt(A B), the same value is

    |I|^2 = (sqrt(A) V_f - sqrt(B) V_t)^2 + 4 V_f V_t |w| cos^2((delta + phi) / 2)

whose terms are of the size of the result (2.6e-14 to 4.2e-14 pu^2 from the 80-bit value at the
same points); :meth:`RatingConstraints.current_sq_pu` evaluates this. The derivatives keep the
expanded form (their values are of 2 |I| |y| / I_max^2, not cancelled to round-off).

The first and second derivatives in (theta_f, theta_t, V_f, V_t) are written out in
:meth:`RatingConstraints._derivatives` (exact; tests/dispatch/test_rating_rows.py checks them
against finite differences). The rows are vectorised over the rated branches; a slack bus's
voltage is fixed and its columns are left out of the pattern. A park without ratings gets no
rows (:func:`with_ratings` returns the problem itself, so it is the problem built before
ratings existed, bit for bit).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from windcli.core.errors import InputError
from windcli.core.types import FloatArray, IntArray
from windcli.dispatch.variants.variant import DispatchLike, DispatchVariant, extension_offsets
from windcli.optimize.compose import ExtendedProblem, Extension

#: what the dispatch does with the park's branch ratings: keep every rated branch within its
#: rating (the default), or solve the paper's problem without them (the loading still reported)
RATINGS = ("enforce", "ignore")
#: the registered solvers that take the rating rows (the others write the paper's problem
#: themselves, or take bounds only: refused with a line naming ``ratings``)
RATED_SOLVERS = ("ipm",)


def rated_branches(park: Any) -> IntArray:
    """Indices of the park's branches with a rating (empty where none is given)."""
    rating = park.branch_rating_mva
    if rating is None:
        return np.zeros(0, dtype=np.int64)
    return np.flatnonzero(np.isfinite(rating))


#: the two forms of the rating rows (module docstring, "Two forms")
RATING_FORMS = ("variable", "inequality")


def rating_form(inequalities: bool) -> str:
    """The form of the rating rows of a problem that has general inequalities of its own
    (``inequalities``: the machine capability's rows, in the dispatch or under the chart's
    ends) or none: "variable" (j, its equality and j <= 1) or "inequality"
    (|I|^2 / I_max^2 - 1 <= 0). The one place that decides it: every builder of the rows asks
    here (:func:`with_ratings`, the chart's :meth:`ChartModel.holding`), and every reader of
    their multipliers asks the rows (:func:`rating_multipliers`).

    "variable" for both today. With the machine capability the inequality form solved more of
    the chart's range solves that stall (10 of 12 against 4; docs/ipm.md, "Rating rows with the
    machine capability") but did worse on the rest of that family: the single machine dispatch
    (22 of 26 rated solves optimal against 25) and the chart's Q ends (``windcli capability
    --q-capability machine`` on tests/dispatch/test_ratings_bind.py's park: 50 of 63 points
    failed against 27); module docstring, "Two forms". Without general inequalities the
    variable form is the measured better one, and the only one the batched chart and sweeps
    take."""
    del inequalities  # the decision's input, for the day the answer depends on it
    return "variable"


def check_form(form: str) -> str:
    if form not in RATING_FORMS:
        raise InputError("ratings", "form", form, f"one of {', '.join(RATING_FORMS)}")
    return form


class RatingConstraints(Extension):
    """Per rated branch and end, ``[from ends | to ends]`` (a to end that is its from end
    again left out: :attr:`row_branch`), the loading row of ``form``
    (:func:`rating_form`, module docstring): "variable", the squared loading j (a variable,
    j <= 1) and its defining equality j - |I|^2 / I_max^2 = 0; "inequality",
    |I|^2 / I_max^2 - 1 <= 0. ``form`` None: the one :func:`rating_form` gives ``base``."""

    def __init__(
        self,
        base: DispatchLike,
        branches: IntArray | None = None,
        form: str | None = None,
        scaled: bool = False,
    ) -> None:
        park, net, adm = base.park, base.net, base.adm
        #: declare the loadings' scales to the IPM (:meth:`var_scale`); off by default
        #: (docs/ipm.md, "Rating rows with the machine capability": measured, not taken)
        self.scaled = scaled
        k = rated_branches(park) if branches is None else np.asarray(branches, dtype=np.int64)
        self.form = rating_form(base.m_ineq > 0) if form is None else check_form(form)
        self.branches = k
        self.prepared = base.prepared
        self.n_base = base.n
        self.i_max_pu = np.asarray(park.branch_rating_mva, dtype=float)[k] / park.s_mva
        # the to end's row only where it is not the from end's again (module docstring, "One
        # row where the two ends are one"): y_tf = -y_ff and y_tt = -y_ft give |I_to| = |I_from|
        one = (adm.y_tf[k] == -adm.y_ff[k]) & (adm.y_tt[k] == -adm.y_ft[k])
        to = np.flatnonzero(~one)
        #: the rated branch (position in :attr:`branches`) of each row: from ends, then to ends
        self.row_branch = np.concatenate([np.arange(k.size), to])
        m = self.row_branch.size
        #: the rows, one per rated end (a variable j and an equality each, or an inequality)
        self.n_rows = m
        if self.form == "variable":
            self.n_var = self.m_eq = m
        else:
            self.m_ineq = m
        y1 = np.concatenate([adm.y_ff[k], adm.y_tf[k][to]])
        y2 = np.concatenate([adm.y_ft[k], adm.y_tt[k][to]])
        w = y1 * np.conj(y2)
        self._a, self._b = np.abs(y1) ** 2, np.abs(y2) ** 2
        self._c, self._s = w.real, w.imag
        self._imax2 = self.i_max_pu[self.row_branch] ** 2
        # the network the equations see (a Thevenin source bus is appended after the park's)
        self._f = np.asarray(net.branch_from)[k][self.row_branch]
        self._t = np.asarray(net.branch_to)[k][self.row_branch]
        lay = base.layout
        col_th = np.full(net.n_bus, -1)
        col_vm = np.full(net.n_bus, -1)
        col_th[base.free] = np.arange(lay.va.start, lay.va.stop)
        col_vm[base.free] = np.arange(lay.vm.start, lay.vm.stop)
        # columns (theta_f, theta_t, V_f, V_t) of each row; -1 at the slack (fixed, left out)
        cols = np.stack([col_th[self._f], col_th[self._t], col_vm[self._f], col_vm[self._t]], 1)
        self._jkeep = (cols >= 0).ravel()
        rows = np.arange(m)
        # d/dx of |I|^2 / I_max^2 (times -1 in the equality), then, with j, d/dj = 1
        self._jr = np.repeat(rows, 4)[self._jkeep]
        self._jc = cols.ravel()[self._jkeep]
        if self.n_var:
            self._jr = np.concatenate([self._jr, rows])
            self._jc = np.concatenate([self._jc, base.n + rows])
        #: the sign of |I|^2 / I_max^2 in the row: c = j - |I|^2 / I_max^2, h = |I|^2 / I_max^2 - 1
        self._sign = -1.0 if self.n_var else 1.0
        hkeep = (cols[:, :, None] >= 0) & (cols[:, None, :] >= 0)
        self._hkeep = hkeep.ravel()
        self._hr = np.broadcast_to(cols[:, :, None], (m, 4, 4)).ravel()[self._hkeep]
        self._hc = np.broadcast_to(cols[:, None, :], (m, 4, 4)).ravel()[self._hkeep]

    def var_bounds(self) -> tuple[FloatArray, FloatArray]:
        """j <= 1 (|I| <= I_max); no lower bound (j >= 0 holds by itself)."""
        return np.full(self.n_var, -np.inf), np.ones(self.n_var)

    def var_scale(self) -> FloatArray | None:
        """With :attr:`scaled`, the loadings' scales d = 1 / G, G = 2 max(|y_1|, |y_2|) / I_max,
        rounded to a power of two (so that d j is exact): G is the size of
        d(|I|^2 / I_max^2)/dV at |I| = I_max, the row's largest derivative, by which the row
        scaling divides it, so that d j has a coefficient ~1 in the scaled row (docs/ipm.md,
        "Variable scaling"). None without :attr:`scaled` and in the inequality form (no j)."""
        if not (self.n_var and self.scaled):
            return None
        g = 2.0 * np.sqrt(np.maximum(self._a, self._b)) / self.i_max_pu[self.row_branch]
        return np.exp2(-np.round(np.log2(g)))

    def var_start(self, x_base: FloatArray) -> FloatArray:
        """j at the base's point (its equalities met; none in the inequality form)."""
        if not self.n_var:
            return np.zeros(0)
        return self.current_sq_pu(x_base) / self._imax2

    def loading_sq(self, x: FloatArray) -> FloatArray:
        """|I|^2 / I_max^2 of each row's end at the voltages of ``x`` [-]."""
        return self.current_sq_pu(x) / self._imax2

    def _state(self, x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """V_f, V_t, u, u' = du/d delta of each row at x."""
        vm, va = self.prepared.polar(x)
        d = va[self._f] - va[self._t]
        cos, sin = np.cos(d), np.sin(d)
        u = self._c * cos - self._s * sin
        du = -self._c * sin - self._s * cos
        return vm[self._f], vm[self._t], u, du

    def current_sq_pu(self, x: FloatArray) -> FloatArray:
        """|I|^2 at each row's end [pu^2], without the expanded form's cancellation (module
        docstring, "Round-off"): with w = c + j s = |w| e^{j phi}, |w| = sqrt(A B),
        (sqrt(A) V_f - sqrt(B) V_t)^2 + 4 V_f V_t |w| cos^2((delta + phi) / 2)."""
        vm, va = self.prepared.polar(x)
        vf, vt = vm[self._f], vm[self._t]
        ra, rb = np.sqrt(self._a), np.sqrt(self._b)
        half = 0.5 * (va[self._f] - va[self._t] + np.arctan2(self._s, self._c))
        drop = ra * vf - rb * vt
        return drop * drop + 4.0 * vf * vt * (ra * rb) * np.cos(half) ** 2

    def eq_values(self, x: FloatArray) -> FloatArray:
        if not self.n_var:
            return np.zeros(0)
        return x[self.n_base :] - self.current_sq_pu(x) / self._imax2

    def eq_pattern(self) -> tuple[IntArray, IntArray]:
        return (self._jr, self._jc) if self.n_var else super().eq_pattern()

    def ineq_values(self, x: FloatArray) -> FloatArray:
        if self.n_var:
            return np.zeros(0)
        return self.current_sq_pu(x) / self._imax2 - 1.0

    def ineq_pattern(self) -> tuple[IntArray, IntArray]:
        return super().ineq_pattern() if self.n_var else (self._jr, self._jc)

    def _derivatives(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(m, 4) gradients and (m, 4, 4) Hessians of |I|^2 in (theta_f, theta_t, V_f, V_t)."""
        vf, vt, u, du = self._state(x)
        vv = 2.0 * vf * vt
        grad = np.stack(
            [
                vv * du,
                -vv * du,
                2.0 * self._a * vf + 2.0 * vt * u,
                2.0 * self._b * vt + 2.0 * vf * u,
            ],
            axis=1,
        )
        m = vf.size
        hess = np.empty((m, 4, 4))
        # d2/d delta2 of u is -u; theta_f and theta_t enter through delta = theta_f - theta_t
        hess[:, 0, 0] = hess[:, 1, 1] = -vv * u
        hess[:, 0, 1] = hess[:, 1, 0] = vv * u
        hess[:, 0, 2] = hess[:, 2, 0] = 2.0 * vt * du
        hess[:, 0, 3] = hess[:, 3, 0] = 2.0 * vf * du
        hess[:, 1, 2] = hess[:, 2, 1] = -2.0 * vt * du
        hess[:, 1, 3] = hess[:, 3, 1] = -2.0 * vf * du
        hess[:, 2, 2] = 2.0 * self._a
        hess[:, 3, 3] = 2.0 * self._b
        hess[:, 2, 3] = hess[:, 3, 2] = 2.0 * u
        return grad, hess

    def _row_jacobian(self, x: FloatArray) -> FloatArray:
        """The rows' values on their pattern: sign * d(|I|^2 / I_max^2)/dx [, d/dj = 1]."""
        grad = self._sign * (self._derivatives(x)[0] / self._imax2[:, None])  # +-1: exact
        return np.concatenate([grad.ravel()[self._jkeep], np.ones(self.n_var)])

    def eq_jacobian_values(self, x: FloatArray) -> FloatArray:
        return self._row_jacobian(x) if self.n_var else np.zeros(0)

    def ineq_jacobian_values(self, x: FloatArray) -> FloatArray:
        return np.zeros(0) if self.n_var else self._row_jacobian(x)

    def hessian_pattern(self) -> tuple[IntArray, IntArray]:
        return self._hr, self._hc

    def hessian_values(
        self, x: FloatArray, obj_factor: float, lam_eq: FloatArray, lam_ineq: FloatArray
    ) -> FloatArray:
        """sum_r lam_r Hess c_r (the rows' multipliers: ``lam_eq`` in the variable form, where j
        enters linearly, ``lam_ineq`` in the inequality form) on :meth:`hessian_pattern`."""
        hess = self._derivatives(x)[1]
        lam = lam_eq if self.n_var else lam_ineq
        w = self._sign * np.asarray(lam, dtype=float) / self._imax2
        return (w[:, None, None] * hess).ravel()[self._hkeep]


class RatedDispatchProblem(DispatchVariant[RatingConstraints]):
    """Eqs. (1)-(9) with every rated branch's current within its rating at both ends
    (:class:`RatingConstraints`: a departure from the paper, module docstring), in the rows'
    ``form`` (None: :func:`rating_form` of ``base``), the loadings' scales declared to the IPM
    where ``scaled`` (:meth:`RatingConstraints.var_scale`)."""

    def __init__(
        self,
        base: DispatchLike,
        branches: IntArray | None = None,
        form: str | None = None,
        scaled: bool = False,
    ) -> None:
        super().__init__(base, RatingConstraints(base, branches, form, scaled))

    @property
    def ratings(self) -> RatingConstraints:
        return self.extension


@dataclass(frozen=True)
class HeldRatings:
    """The rated branches whose rows one solve of :func:`hold_ratings` carries (indices into
    the park's branches); a ``ratings`` value of the solve functions besides :data:`RATINGS`."""

    branches: tuple[int, ...]


RatingsArg = str | HeldRatings


def check_ratings(ratings: RatingsArg) -> RatingsArg:
    if not isinstance(ratings, HeldRatings) and ratings not in RATINGS:
        raise InputError("ratings", "value", ratings, f"one of {', '.join(RATINGS)}")
    return ratings


def enforced(park: Any, ratings: RatingsArg = "enforce") -> bool:
    """Whether a dispatch of ``park`` holds ratings (a rated branch, not ignored)."""
    return check_ratings(ratings) != "ignore" and rated_branches(park).size > 0


def with_ratings(
    problem: DispatchLike, ratings: RatingsArg = "enforce", inequalities: bool | None = None
) -> DispatchLike:
    """``problem`` with the rows of the rated branches ``ratings`` names (every rated branch
    for "enforce", those of a :class:`HeldRatings`); the problem itself where there are none
    (a park that rates none, "ignore", an empty set). The rows go on the outside: on the
    problem (1)-(9) itself or on a variant of it (a control mode, a reserve, the machine
    capability), whose own variables and rows come first (:func:`unrated` gives it back).
    Their form is :func:`rating_form`'s for a problem with general inequalities
    (``inequalities``; None: whether ``problem`` has any; the chart says True where the machine
    capability's rows go on top of the rated problem)."""
    if not enforced(problem.park, ratings):
        return problem
    branches = None
    if isinstance(ratings, HeldRatings):
        if not ratings.branches:
            return problem
        branches = np.array(ratings.branches, dtype=np.int64)
    if isinstance(problem, RatedDispatchProblem):  # one set of rows: those asked now
        problem = problem.base
    has_ineq = problem.m_ineq > 0 if inequalities is None else inequalities
    return RatedDispatchProblem(problem, branches, rating_form(has_ineq))


def unrated(problem: Any) -> Any:
    """The problem under the rating rows of ``problem`` (``problem`` itself where it has none):
    the one whose kind (a control mode, a reserve, the machine capability) the checks ask."""
    return problem.base if isinstance(problem, RatedDispatchProblem) else problem


#: a branch counts as over its rating above (1 + RATING_TOL) of it: the rows hold it to the
#: IPM's tolerance (measured at most 1.2e-8 over, 2.7e-10 pu of current, on 48 requests to
#: tests/dispatch/test_ratings_bind.py's park, 14 of them binding); a branch without rows is
#: given them above this
RATING_TOL = 1e-7


def overloaded(park: Any, result: Any) -> IntArray:
    """The rated branches over their rating in ``result`` (by its reported loading)."""
    pct = result.branch_loading_pct
    if pct is None or not result.success:
        return np.zeros(0, dtype=np.int64)
    with np.errstate(invalid="ignore"):
        return np.flatnonzero(np.asarray(pct) > 100.0 * (1.0 + RATING_TOL))


def hold_ratings(park: Any, solve: Callable[[HeldRatings], Any]) -> Any:
    """The dispatch with every rated branch within its rating, by constraint generation: solved
    first without rows, then with the rows of every branch an answer overloads, added until none
    is (at most one round per rated branch; typically one or two solves). An answer of the
    problem without some rows that holds every rating is an answer of the problem with them (a
    local optimum of a larger feasible set that lies in the smaller one is one there too), so a
    park whose ratings do not bind solves exactly the problem it solved before ratings, and a
    binding one carries the rows of its binding branches only (measured on a 2 x 4 66 kV park
    with every line and transformer rated: all rows at once ended 15 of 48 requests at the
    iteration limit where the problem without them solved all 48; module docstring).

    ``solve(held)`` is the whole dispatch (solve, checks, verdict, least losses) with the rows
    of ``held``; the result reports every solve's iterations and times, and in
    ``extra["ratings"]`` the branches held and the number of solves."""
    import dataclasses

    held: tuple[int, ...] = ()
    spent = {"iterations": 0, "solve_time_s": 0.0, "build_time_s": 0.0}
    solves = 0
    while True:
        result = solve(HeldRatings(held))
        solves += 1
        over = [int(k) for k in overloaded(park, result) if int(k) not in held]
        if not over or solves > rated_branches(park).size:
            break
        for key in spent:
            spent[key] += getattr(result, key)
        held = tuple(sorted({*held, *over}))
    names = [park.branch_names[k] for k in held]
    info = {"ratings": "enforce", "rows_for": names, "solves": solves}
    return dataclasses.replace(
        result,
        iterations=result.iterations + int(spent["iterations"]),
        solve_time_s=result.solve_time_s + spent["solve_time_s"],
        build_time_s=result.build_time_s + spent["build_time_s"],
        extra={**result.extra, "ratings": info},
    )


def check_solver(park: Any, solver: str, ratings: RatingsArg = "enforce") -> None:
    """A solver that cannot take the rating rows, asked to (:func:`hold_ratings` found an answer
    over a rating), is refused in one line naming the branches; without rows any solver runs
    (an answer that holds every rating needs none). A bad ``ratings`` value is refused too."""
    check_ratings(ratings)
    if not isinstance(ratings, HeldRatings) or not ratings.branches:
        return
    if solver in RATED_SOLVERS:
        return
    names = ", ".join(park.branch_names[k] for k in ratings.branches)
    raise InputError(
        "ratings",
        f"solver {solver}",
        f"an answer over the rating of {names} ({park.source})",
        f"solver {' or '.join(RATED_SOLVERS)} (the only one that takes the rating rows; "
        "scp takes bounds only, socp and ipopt write the paper's problem themselves), or "
        "ratings 'ignore' for the paper's problem",
    )


def rating_extension(problem: Any) -> RatingConstraints | None:
    """The rating rows of ``problem``, at any depth of its composition (None: none)."""
    p = problem
    while isinstance(p, ExtendedProblem):
        ext = p.extension
        if isinstance(ext, RatingConstraints):
            return ext if ext.n_rows else None
        p = p.base
    return None


def rating_multipliers(
    problem: Any, z_upper: FloatArray | None, nu_ineq: FloatArray | None = None
) -> FloatArray | None:
    """The multipliers of the rating rows of ``problem``, one per row (in the rows' order,
    :attr:`RatingConstraints.row_branch`), from whichever form the rows have: those of j <= 1
    (variable form; in ``z_upper``, the bound multipliers) or of |I|^2 / I_max^2 - 1 <= 0
    (inequality form; in ``nu_ineq``, the general inequalities' of ``problem``). Both are the
    multiplier of the bound 1 on the same function |I|^2 / I_max^2 (j equals it), d f* / d(that
    bound): one quantity, in pu of the objective per unit of squared loading. None where
    ``problem`` has no rows or the multipliers given do not cover them."""
    ext = rating_extension(problem)
    if ext is None:
        return None
    at = extension_offsets(problem, ext)
    assert at is not None
    if ext.n_var:
        z, start = z_upper, at[0]
    else:
        z, start = nu_ineq, at[2]
    if z is None or np.size(z) < start + ext.n_rows:
        return None
    return np.asarray(z, dtype=float)[start : start + ext.n_rows]


def rating_limits(
    problem: Any,
    x: FloatArray,
    z_upper: FloatArray,
    floor: float,
    nu_ineq: FloatArray | None = None,
) -> list[Any]:
    """The binding ratings at ``x`` as the verdict's limits: ``rating`` at the branch (its
    name), the bound its rating [MVA], the marginal the decrease of eq. (1) [pu^2] per pu of
    relaxing I_max: (2 / I_max) (z_from + z_to), z the multipliers of |I|^2 / I_max^2 <= 1
    (:func:`rating_multipliers`: ``z_upper``'s of j <= 1 or ``nu_ineq``'s of the inequality, as
    the rows' form has them), so relaxing I_max by d relaxes the bound by 2 d / I_max. An end
    counts where its multiplier is above ``floor`` (the verdict's degenerate floor) and its
    current within ACTIVE_TOL [MVA at 1 pu] of the rating."""
    from windcli.dispatch.verdict import ACTIVE_TOL, Limit

    ext = rating_extension(problem)
    z = None if x is None else rating_multipliers(problem, z_upper, nu_ineq)
    if ext is None or z is None:
        return []
    i_pu = np.sqrt(np.maximum(ext.current_sq_pu(x), 0.0))
    s = problem.park.s_mva
    rb = ext.row_branch
    act = (z > floor) & ((ext.i_max_pu[rb] - i_pu) * s <= ACTIVE_TOL)
    hit = np.unique(rb[act])
    marginal = np.zeros(ext.branches.size)
    np.add.at(marginal, rb, np.where(act, z, 0.0))  # a branch's rows: z_from [+ z_to]
    marginal *= 2.0 / ext.i_max_pu
    names = problem.park.branch_names
    return [
        Limit("rating", names[ext.branches[j]], float(ext.i_max_pu[j] * s), float(marginal[j]))
        for j in hit.tolist()
    ]


def casadi_rows(problem: RatedDispatchProblem, x: Any) -> Any:
    """The ratings as CasADi inequalities h(x) = |I|^2 - I_max^2 <= 0 of the base's variables
    ``x`` (a symbol), from CasADi's own arithmetic and differentiation, in the order of
    :class:`RatingConstraints`' rows: the reference solve of tests/dispatch/test_ratings_bind.py,
    and what the ipopt back-end needs to take them."""
    import casadi as cs

    ext = problem.ratings
    lay = problem.layout
    free = {int(b): i for i, b in enumerate(problem.free)}
    vm_fix, va_fix = problem.base.prepared.polar(np.zeros(lay.n))  # the slack's fixed V, angle

    def end(b: int) -> tuple[Any, Any]:
        if b in free:
            return x[lay.vm.start + free[b]], x[lay.va.start + free[b]]
        return float(vm_fix[b]), float(va_fix[b])

    rows = []
    for r in range(ext.n_rows):  # symbolic set-up, once per solve (not an evaluation)
        (vf, tf), (vt, tt) = end(int(ext._f[r])), end(int(ext._t[r]))
        u = ext._c[r] * cs.cos(tf - tt) - ext._s[r] * cs.sin(tf - tt)
        rows.append(ext._a[r] * vf**2 + ext._b[r] * vt**2 + 2 * vf * vt * u - ext._imax2[r])
    return cs.vertcat(*rows)


__all__ = [
    "RATED_SOLVERS",
    "RATINGS",
    "RATING_FORMS",
    "RATING_TOL",
    "HeldRatings",
    "RatedDispatchProblem",
    "RatingConstraints",
    "casadi_rows",
    "check_form",
    "check_ratings",
    "check_solver",
    "enforced",
    "hold_ratings",
    "overloaded",
    "rated_branches",
    "rating_extension",
    "rating_form",
    "rating_limits",
    "rating_multipliers",
    "with_ratings",
]
