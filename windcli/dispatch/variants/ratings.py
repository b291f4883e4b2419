"""Thermal ratings in the dispatch: every rated branch's current within its rating at both ends.

A departure from the paper (which rates no branch; docs/paper-deviations.md): for every branch k
with ``[[branch]] rating_mva`` two inequality rows on the dispatch's variables (polar voltages,
windcli/dispatch/problem.py), one per end::

    h_from,k = |I_from,k|^2 - I_max,k^2 <= 0,   h_to,k = |I_to,k|^2 - I_max,k^2 <= 0
    I_max,k = rating_mva,k / s_base                                     [pu]

a *current* limit (pandapower's ``max_i_ka``, IEC 60287's ampacity), not an MVA limit: the
rating is sqrt(3) V_n I_max (docs/park-format.md), so at 1 pu voltage the two agree and at 0.95
pu the current limit allows 5 % less MVA. Each end's current is in pu of its own side's base
current (the Y-bus is per unit on each bus's base voltage, windcli/network/ybus.py), so a
transformer's rating is treated as a line's. With the pi model of ybus.py the two ends of a
branch differ by its charging and its tap; both rows are kept (an end of a long cable can be
the larger).

With V_f, V_t the end voltages, delta = theta_f - theta_t and an end's current
I = y_1 V_f e^{j theta_f} + y_2 V_t e^{j theta_t} (y_1, y_2 = y_ff, y_ft at the from end,
y_tf, y_tt at the to end)::

    |I|^2 = A V_f^2 + B V_t^2 + 2 V_f V_t u(delta),  u = c cos delta - s sin delta
    A = |y_1|^2, B = |y_2|^2, c + j s = y_1 conj(y_2)

whose first and second derivatives in (theta_f, theta_t, V_f, V_t) are written out in
:meth:`RatingConstraints._derivatives` (exact; tests/dispatch/test_rating_rows.py checks them
against finite differences). The rows are vectorised over the rated branches; a slack bus's
voltage is fixed and its columns are left out of the pattern. A park without ratings gets no
rows (:func:`with_ratings` returns the problem itself, so it is the problem built before
ratings existed, bit for bit).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from windcli.core.errors import InputError
from windcli.core.types import FloatArray, IntArray
from windcli.dispatch.problem import DispatchProblem
from windcli.dispatch.variants.variant import DispatchLike, DispatchVariant
from windcli.optimize.compose import Extension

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


class RatingConstraints(Extension):
    """Two rows per rated branch, ``[from ends | to ends]`` (module docstring); h in pu^2."""

    def __init__(self, base: DispatchProblem) -> None:
        park, net, adm = base.park, base.net, base.adm
        k = rated_branches(park)
        self.branches = k
        self.prepared = base.prepared
        self.i_max_pu = np.asarray(park.branch_rating_mva, dtype=float)[k] / park.s_mva
        nr = k.size
        self.m_ineq = 2 * nr
        y1 = np.concatenate([adm.y_ff[k], adm.y_tf[k]])
        y2 = np.concatenate([adm.y_ft[k], adm.y_tt[k]])
        w = y1 * np.conj(y2)
        self._a, self._b = np.abs(y1) ** 2, np.abs(y2) ** 2
        self._c, self._s = w.real, w.imag
        self._imax2 = np.concatenate([self.i_max_pu, self.i_max_pu]) ** 2
        # the network the equations see (a Thevenin source bus is appended after the park's)
        self._f = np.concatenate([net.branch_from[k], net.branch_from[k]])
        self._t = np.concatenate([net.branch_to[k], net.branch_to[k]])
        lay = base.layout
        col_th = np.full(net.n_bus, -1)
        col_vm = np.full(net.n_bus, -1)
        col_th[base.free] = np.arange(lay.va.start, lay.va.stop)
        col_vm[base.free] = np.arange(lay.vm.start, lay.vm.stop)
        # columns (theta_f, theta_t, V_f, V_t) of each row; -1 at the slack (fixed, left out)
        cols = np.stack([col_th[self._f], col_th[self._t], col_vm[self._f], col_vm[self._t]], 1)
        m = self.m_ineq
        self._jkeep = (cols >= 0).ravel()
        self._jr = np.repeat(np.arange(m), 4)[self._jkeep]
        self._jc = cols.ravel()[self._jkeep]
        hkeep = (cols[:, :, None] >= 0) & (cols[:, None, :] >= 0)
        self._hkeep = hkeep.ravel()
        self._hr = np.broadcast_to(cols[:, :, None], (m, 4, 4)).ravel()[self._hkeep]
        self._hc = np.broadcast_to(cols[:, None, :], (m, 4, 4)).ravel()[self._hkeep]

    def _state(self, x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """V_f, V_t, u, u' = du/d delta of each row at x."""
        vm, va = self.prepared.polar(x)
        d = va[self._f] - va[self._t]
        cos, sin = np.cos(d), np.sin(d)
        u = self._c * cos - self._s * sin
        du = -self._c * sin - self._s * cos
        return vm[self._f], vm[self._t], u, du

    def current_sq_pu(self, x: FloatArray) -> FloatArray:
        """|I|^2 at each row's end [pu^2]."""
        vf, vt, u, _ = self._state(x)
        return self._a * vf**2 + self._b * vt**2 + 2.0 * vf * vt * u

    def ineq_values(self, x: FloatArray) -> FloatArray:
        return self.current_sq_pu(x) - self._imax2

    def ineq_pattern(self) -> tuple[IntArray, IntArray]:
        return self._jr, self._jc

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

    def ineq_jacobian_values(self, x: FloatArray) -> FloatArray:
        return self._derivatives(x)[0].ravel()[self._jkeep]

    def hessian_pattern(self) -> tuple[IntArray, IntArray]:
        return self._hr, self._hc

    def hessian_values(
        self, x: FloatArray, obj_factor: float, lam_eq: FloatArray, lam_ineq: FloatArray
    ) -> FloatArray:
        """sum_r nu_r Hess h_r (nu = ``lam_ineq``) on :meth:`hessian_pattern`."""
        hess = self._derivatives(x)[1]
        nu = np.asarray(lam_ineq, dtype=float)
        return (nu[:, None, None] * hess).ravel()[self._hkeep]


class RatedDispatchProblem(DispatchVariant[RatingConstraints]):
    """Eqs. (1)-(9) with every rated branch's current within its rating at both ends
    (:class:`RatingConstraints`: a departure from the paper, module docstring)."""

    def __init__(self, base: DispatchProblem) -> None:
        super().__init__(base, RatingConstraints(base))

    @property
    def ratings(self) -> RatingConstraints:
        return self.extension


def check_ratings(ratings: str) -> str:
    if ratings not in RATINGS:
        raise InputError("ratings", "value", ratings, f"one of {', '.join(RATINGS)}")
    return ratings


def enforced(park: Any, ratings: str = "enforce") -> bool:
    """Whether a dispatch of ``park`` carries rating rows (a rated branch, not ignored)."""
    return check_ratings(ratings) == "enforce" and rated_branches(park).size > 0


def with_ratings(problem: DispatchLike, ratings: str = "enforce") -> DispatchLike:
    """``problem`` with the rating rows of its park's rated branches; the problem itself where
    the park rates none or ``ratings`` is "ignore". Only the paper's problem itself takes them
    (a variant's own extension is not stacked with them: refused, naming both)."""
    if not enforced(problem.park, ratings):
        return problem
    if not isinstance(problem, DispatchProblem):
        raise InputError(
            "ratings",
            "with",
            type(problem).__name__,
            "the dispatch (1)-(9) or its deload search and start/stop: a control mode, a "
            "reserve and the machine capability do not take branch ratings yet (ratings "
            "'ignore' solves without them)",
        )
    return RatedDispatchProblem(problem)


def check_solver(park: Any, solver: str, ratings: str = "enforce") -> None:
    """A solver that cannot take the rating rows is refused in one line for a rated park."""
    if enforced(park, ratings) and solver not in RATED_SOLVERS:
        raise InputError(
            "ratings",
            f"solver {solver}",
            f"{rated_branches(park).size} rated branches of {park.source}",
            f"solver {' or '.join(RATED_SOLVERS)} (the only one that takes the rating rows; "
            "scp takes bounds only, socp and ipopt write the paper's problem themselves), or "
            "ratings 'ignore' for the paper's problem",
        )


def rating_rows(problem: Any) -> tuple[RatingConstraints, int] | None:
    """The rating extension of ``problem`` and the position of its first row among the
    problem's inequality rows (None: no rating rows)."""
    ext = getattr(problem, "extension", None)
    if isinstance(ext, RatingConstraints) and ext.m_ineq:
        return ext, problem.m_ineq - ext.m_ineq
    return None


def rating_limits(problem: Any, x: FloatArray, nu_ineq: FloatArray, floor: float) -> list[Any]:
    """The binding ratings at ``x`` as the verdict's limits: ``rating`` at the branch (its
    name), the bound its rating [MVA], the marginal the decrease of eq. (1) [pu^2] per pu of
    relaxing I_max, 2 I_max (nu_from + nu_to) (the row is in pu^2 of current, so d h / d I_max =
    -2 I_max). A row counts where its multiplier is above ``floor`` (the verdict's degenerate
    floor) and its current within ACTIVE_TOL [MVA at 1 pu] of the rating."""
    from windcli.dispatch.verdict import ACTIVE_TOL, Limit

    found = rating_rows(problem)
    if found is None or x is None or not np.size(nu_ineq):
        return []
    ext, start = found
    nr = ext.branches.size
    nu = np.asarray(nu_ineq, dtype=float)[start : start + 2 * nr].reshape(2, nr)
    i_pu = np.sqrt(np.maximum(ext.current_sq_pu(x), 0.0)).reshape(2, nr)
    s = problem.park.s_mva
    near = (ext.i_max_pu - i_pu) * s <= ACTIVE_TOL
    act = (nu > floor) & near
    hit = np.flatnonzero(act.any(axis=0))
    marginal = 2.0 * ext.i_max_pu * np.where(act, nu, 0.0).sum(axis=0)
    names = problem.park.branch_names
    return [
        Limit("rating", names[ext.branches[j]], float(ext.i_max_pu[j] * s), float(marginal[j]))
        for j in hit.tolist()
    ]


def casadi_rows(problem: RatedDispatchProblem, x: Any) -> Any:
    """The rating rows h(x) <= 0 as CasADi expressions of the symbol ``x`` (the same rows, in
    the same order, from CasADi's own arithmetic: the reference solve of
    tests/dispatch/test_ratings_bind.py, and what the ipopt back-end needs to take them)."""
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
    for r in range(ext.m_ineq):  # symbolic set-up, once per solve (not an evaluation)
        (vf, tf), (vt, tt) = end(int(ext._f[r])), end(int(ext._t[r]))
        u = ext._c[r] * cs.cos(tf - tt) - ext._s[r] * cs.sin(tf - tt)
        rows.append(ext._a[r] * vf**2 + ext._b[r] * vt**2 + 2 * vf * vt * u - ext._imax2[r])
    return cs.vertcat(*rows)


__all__ = [
    "RATED_SOLVERS",
    "RATINGS",
    "RatedDispatchProblem",
    "RatingConstraints",
    "casadi_rows",
    "check_ratings",
    "check_solver",
    "enforced",
    "rated_branches",
    "rating_limits",
    "rating_rows",
    "with_ratings",
]
