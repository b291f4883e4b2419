"""Iteration state of our interior point method and what is computed from it alone: the KKT
measures of the stopping test, the Newton direction for given complementarity right-hand sides,
and the fraction-to-the-boundary step bounds (split out of :mod:`windcli.optimize.ipm.serial` to be
tested alone: tests/optimize/test_ipm_parts.py). All quantities are scaled.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, cast

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from windcli.core.types import FloatArray
from windcli.optimize.ipm.rules import kkt_measures, mean_complementarity
from windcli.optimize.ipm.rules import max_1d as _max
from windcli.optimize.ipm.rules import min_1d as _min
from windcli.optimize.records import fast_init

IndexArray = npt.NDArray[np.int64]


def relaxed_bounds(
    lower: FloatArray, upper: FloatArray, bound_relax: float
) -> tuple[FloatArray, FloatArray]:
    """The bounds the method's slacks are measured to: relaxed by bound_relax * max(1, |bound|),
    so that a slack cannot round to zero in floating point at the end of a run [WB06, sec.
    3.5]. Any shape (one problem or (blocks, n)); infinite bounds stay infinite. The serial and
    batched methods, the warm start's active-set phase and the polish all take them from here."""
    lo = lower - bound_relax * np.maximum(1.0, np.abs(lower))
    hi = upper + bound_relax * np.maximum(1.0, np.abs(upper))
    return lo, hi


def _joined(obj: object, key: str, *parts: npt.NDArray[Any]) -> npt.NDArray[Any]:
    """np.concatenate(parts), made on first use and kept in ``obj.__dict__[key]`` by hand (a
    frozen dataclass's lazily computed property: functools' cached_property takes a lock on its
    first access, Python 3.11, a few us per iteration)."""
    v: npt.NDArray[Any] | None = obj.__dict__.get(key)
    if v is None:
        v = obj.__dict__[key] = np.concatenate(parts)
    return v


class LinearSolver(Protocol):
    def solve(self, rhs: FloatArray) -> FloatArray: ...


@dataclass(frozen=True)
class Frame:
    """What does not change during a run: sizes and the bounded variables."""

    n: int  #: variables
    m: int  #: equalities
    p: int  #: inequalities (with slacks s: h(x) + s = 0)
    il: IndexArray  #: variables with a finite lower bound
    iu: IndexArray  #: variables with a finite upper bound
    #: the problem's declared variable scales d (x~ = d x; windcli/optimize/scaling.py
    #: ``VariableScaled``), or None: the stopping test's measures are then taken in the
    #: problem's own variables (x = x~ / d, grad L = d grad~ L, z = d z~), as without them
    var_scale: FloatArray | None = None

    @property
    def n_comp(self) -> int:
        """Number of complementarity pairs."""
        return self.il.size + self.iu.size + self.p

    # computed on first use and kept in the instance's __dict__ by hand (as Iterate does):
    # functools' cached_property takes a lock on its first access (Python 3.11), and a Frame
    # lives one run
    @property
    def bounded(self) -> IndexArray:
        """[il, iu]: x[bounded] * bound_sign is [x[il], -x[iu]] (one gather and one product
        instead of two gathers, a negation and a concatenation; -v is v * -1.0 exactly)."""
        return _joined(self, "_bounded", self.il, self.iu)

    @property
    def norm_offsets(self) -> IndexArray:
        """Where x, lam, [zl, zu, nu], c and rd start in :func:`measures`' concatenation."""
        v: IndexArray | None = self.__dict__.get("_norm_offsets")
        if v is None:
            v = self.__dict__["_norm_offsets"] = np.cumsum([0, self.n, self.m, self.n_comp, self.m])
        return v

    @property
    def bound_sign(self) -> FloatArray:
        v: FloatArray | None = self.__dict__.get("_bound_sign")
        if v is None:
            v = self.__dict__["_bound_sign"] = np.concatenate(
                (np.ones(self.il.size), -np.ones(self.iu.size))
            )
        return v


@fast_init
@dataclass(frozen=True)
class Iterate:
    """The primal-dual point (scaled) and the functions and derivatives there.

    sl = x[il] - lo[il] and su = hi[iu] - x[iu] are carried as state (updated with the steps),
    so that they stay positive in floating point far below the resolution of x.
    """

    x: FloatArray
    s: FloatArray  #: slacks of h
    sl: FloatArray
    su: FloatArray
    lam: FloatArray  #: equality multipliers
    nu: FloatArray  #: inequality multipliers
    zl: FloatArray
    zu: FloatArray
    f: float
    c: FloatArray
    h: FloatArray
    g: FloatArray  #: gradient of f
    jc: sp.csr_matrix
    jh: sp.csr_matrix

    # computed on first use and kept in the instance's __dict__ (_joined)
    @property
    def primal_slacks(self) -> FloatArray:
        """[sl, su, s]: every primal quantity the fraction-to-the-boundary rule keeps > 0."""
        return _joined(self, "_primal_slacks", self.sl, self.su, self.s)

    @property
    def duals(self) -> FloatArray:
        """[zl, zu, nu]: the duals it keeps > 0."""
        return _joined(self, "_duals", self.zl, self.zu, self.nu)


@fast_init
@dataclass(frozen=True)
class Measures:
    """The stopping test's measures [ZM] and the average complementarity mu."""

    feas: float  #: ||c||_inf / (1 + ||x||_inf) (and h + s)
    stat: float  #: ||grad L||_inf / (1 + ||(lam, nu, z)||_inf)
    comp: float  #: sum(slack * dual) / (1 + ||x||_inf)
    rd: FloatArray  #: grad L
    mu: float  #: sum(slack * dual) / n_comp
    xnorm: float = 0.0  #: ||x||_inf
    rd_max: float = 0.0  #: ||rd||_inf (0 when n = 0)


#: id(indptr) -> (indptr, row of each stored entry); see :func:`nnz_rows`
_ROWS: dict[int, tuple[npt.NDArray[np.int32 | np.int64], IndexArray]] = {}


def nnz_rows(a: sp.csr_matrix) -> IndexArray:
    """Row index of each stored entry of the CSR matrix ``a``, kept per ``indptr`` array: the
    matrices of one fixed pattern share it (windcli.core.pattern.with_data), so an IPM run
    computes it once instead of twice per iteration. The cache holds the indptr array itself,
    so its id cannot be reused by another array while the entry lives; nothing modifies an
    indptr in place."""
    ip = a.indptr
    hit = _ROWS.get(id(ip))
    if hit is not None and hit[0] is ip:
        return hit[1]
    rows = np.repeat(np.arange(a.shape[0]), np.diff(ip))
    if len(_ROWS) >= 64:  # bounded: patterns come and go with the problems
        _ROWS.clear()
    _ROWS[id(ip)] = (ip, rows)
    return rows


def rmatvec(a: sp.csr_matrix, v: FloatArray) -> FloatArray:
    """a.T @ v without building the transposed matrix (one bincount over the non-zeros)."""
    return cast(
        FloatArray, np.bincount(a.indices, weights=a.data * v[nnz_rows(a)], minlength=a.shape[1])
    )


def _absmax(a: FloatArray) -> float:
    """max |a_i| (0 for an empty array); the array method, not np.max (no dispatch layer)."""
    return float(_max(np.abs(a))) if a.size else 0.0


def _posmax(a: FloatArray) -> float:
    """max a_i of an array of positive numbers (0 for an empty array)."""
    return float(_max(a)) if a.size else 0.0


def measures(fr: Frame, st: Iterate) -> Measures:
    n, m, p, il, iu, n_comp = fr.n, fr.m, fr.p, fr.il, fr.iu, fr.n_comp
    rd = st.g + rmatvec(st.jc, st.lam) + (rmatvec(st.jh, st.nu) if p else 0.0)
    rd[il] -= st.zl
    rd[iu] += st.zu
    # s @ nu is an empty dot without inequalities: 0.0
    gap = float(st.sl @ st.zl + st.su @ st.zu + (st.s @ st.nu if p else 0.0))
    mu = mean_complementarity(gap, n_comp)
    if fr.var_scale is not None:
        return _unscaled_measures(fr, st, rd, gap, mu, fr.var_scale)
    if not p and n and m and n_comp:
        # the five largest |values| (x, lam, the duals, c, rd) by one reduceat over one array
        # instead of ten reductions and absolute values: max is exact, so the same numbers.
        # The bound duals are > 0 (the fraction-to-the-boundary rule keeps them so): their
        # largest |value| is their largest value.
        a = np.abs(np.concatenate((st.x, st.lam, st.duals, st.c, rd)))
        xnorm, lam_max, dual_max, viol, rd_max = np.maximum.reduceat(a, fr.norm_offsets).tolist()
        dnorm = max(lam_max, dual_max)
        feas, stat, comp = kkt_measures(max(viol, 0.0), xnorm, rd_max, dnorm, gap)
        return Measures(feas, stat, comp, rd, mu, xnorm, rd_max)
    xnorm = _absmax(st.x) if n else 0.0
    # the bound and slack duals are > 0 (the fraction-to-the-boundary rule keeps them so):
    # their largest |value| is their largest value
    dnorm = max(_absmax(st.lam), _posmax(st.nu), _posmax(st.zl), _posmax(st.zu))
    viol = max(
        _absmax(st.c) if m else 0.0,
        _absmax(st.h + st.s) if p else 0.0,
    )
    rd_max = _absmax(rd) if n else 0.0
    feas, stat, comp = kkt_measures(viol, xnorm, rd_max, dnorm, gap)
    return Measures(feas, stat if n else 0.0, comp, rd, mu, xnorm, rd_max)


def _unscaled_measures(
    fr: Frame, st: Iterate, rd: FloatArray, gap: float, mu: float, d: FloatArray
) -> Measures:
    """:func:`measures` of a run in scaled variables x~ = d x, its stopping test in the
    problem's variables: ||x||, ||grad L|| and the bound duals' norm of x = x~ / d,
    grad L = d grad~ L and z = d z~ (the rows, their multipliers and the products slack * dual
    are the same in both). ``rd`` stays the scaled grad~ L (the Newton step's right-hand side);
    ``xnorm`` and ``rd_max`` are the unscaled ones (the barrier floor, the history)."""
    n, m, p = fr.n, fr.m, fr.p
    xnorm = _absmax(st.x / d) if n else 0.0
    dnorm = max(
        _absmax(st.lam), _posmax(st.nu), _posmax(d[fr.il] * st.zl), _posmax(d[fr.iu] * st.zu)
    )
    viol = max(_absmax(st.c) if m else 0.0, _absmax(st.h + st.s) if p else 0.0)
    rd_max = _absmax(d * rd) if n else 0.0
    feas, stat, comp = kkt_measures(viol, xnorm, rd_max, dnorm, gap)
    return Measures(feas, stat if n else 0.0, comp, rd, mu, xnorm, rd_max)


@fast_init
@dataclass(frozen=True)
class Direction:
    """A primal-dual Newton direction."""

    dx: FloatArray
    dlam: FloatArray
    dzl: FloatArray
    dzu: FloatArray
    ds: FloatArray
    dnu: FloatArray

    @property
    def duals(self) -> FloatArray:
        """[dzl, dzu, dnu] (kept in the instance's __dict__, as :class:`Iterate` keeps its
        concatenations; :func:`newton_direction` writes dzl and dzu into one array and sets
        it there when there is no dnu)."""
        v: FloatArray | None = self.__dict__.get("_duals")
        if v is None:
            v = self.__dict__["_duals"] = np.concatenate((self.dzl, self.dzu, self.dnu))
        return v


def _dx_bounded(fr: Frame, d: Direction) -> FloatArray:
    """dx[bounded] = [dx[il], dx[iu]], gathered once per direction."""
    v: FloatArray | None = d.__dict__.get("_dx_bounded")
    if v is None:
        v = d.__dict__["_dx_bounded"] = d.dx[fr.bounded]
    return v


def newton_direction(
    fr: Frame,
    st: Iterate,
    kkt: LinearSolver,
    rd: FloatArray,
    r_l: FloatArray,
    r_u: FloatArray,
    r_s: FloatArray,
    r_bounded: FloatArray | None = None,
) -> Direction:
    """Newton direction for complementarity right-hand sides r_* = X Z e - target, from the
    factorised reduced system (bound and slack duals eliminated). ``r_bounded``: [r_l, r_u]
    as one array, when the caller has it (the bound terms are then computed on the
    concatenations, in fewer calls: the same numbers, see below)."""
    n, p, il, iu = fr.n, fr.p, fr.il, fr.iu
    xl, xu, s, nu, jh = st.sl, st.su, st.s, st.nu, st.jh
    nl, n_b = il.size, il.size + iu.size
    # the right-hand side [-rd - ..., -c] written into one array (no concatenation)
    rhs = np.empty(n + st.c.size)
    rhs_x = rhs[:n]
    np.negative(rd, out=rhs_x)
    if r_bounded is not None:
        q = r_bounded / st.primal_slacks[:n_b]  # [r_l/xl, r_u/xu]
        rhs_x[il] -= q[:nl]
        rhs_x[iu] += q[nl:]
    else:
        rhs_x[il] -= r_l / xl
        rhs_x[iu] += r_u / xu
    if p:
        rhs_x -= jh.T @ ((nu * (st.h + s) - r_s) / s)
    np.negative(st.c, out=rhs[n:])
    sol = kkt.solve(rhs)
    dx, dlam = sol[:n], sol[n:]
    # dx[il] and dx[iu] by one gather; dzl and dzu written into one array, [dzl, dzu], which is
    # the duals' concatenation the step bounds need when there is no dnu
    dxb = dx[fr.bounded]
    dv = dxb * fr.bound_sign  # the bound slacks' step [dx[il], -dx[iu]]
    if r_bounded is not None:
        # [-(r_l + zl dx_l), -(r_u - zu dx_u)] / [xl, xu]: -(a - b) and -a + b are the same
        # rounded number (b - a) up to the sign of an exact zero, which no use of dz sees
        # (each adds it to a dual or a product > 0, or tests it < 0)
        dz = -(r_bounded + st.duals[:n_b] * dv) / st.primal_slacks[:n_b]
        dzl, dzu = dz[:nl], dz[nl:]
    else:
        dz = np.empty(n_b)
        dzl, dzu = dz[:nl], dz[nl:]
        np.divide(-(r_l + st.zl * dxb[:nl]), xl, out=dzl)
        np.divide(-r_u + st.zu * dxb[nl:], xu, out=dzu)
    if p:
        ds = -(st.h + s) - jh @ dx
        dnu = -(r_s + nu * ds) / s
    else:
        ds = dnu = _NONE
    d = Direction(dx, dlam, dzl, dzu, ds, dnu)
    cache = d.__dict__
    cache["_dx_bounded"] = dxb
    if not p:
        cache["_duals"] = dz
        cache["_primal_step"] = dv
    return d


_NONE = np.zeros(0)  # the slack parts of a direction without inequalities (never written to)


def fraction_to_boundary(v: FloatArray, dv: FloatArray, tau: float) -> float:
    """Largest alpha in (0, 1] with v + alpha dv >= (1 - tau) v, for v > 0."""
    neg = dv < 0
    ratio = -tau * v[neg] / dv[neg]
    return float(min(1.0, _min(ratio))) if ratio.size else 1.0


def max_steps(fr: Frame, st: Iterate, d: Direction, tau: float) -> tuple[float, float]:
    """(primal, dual) step bounds of the fraction-to-the-boundary rule with parameter tau.

    One :func:`fraction_to_boundary` over all primal slacks and one over all duals (the same
    numbers as one per group: each ratio is computed alike and the minimum is exact)."""
    dv: FloatArray | None = None if fr.p else d.__dict__.get("_primal_step")
    if dv is None:
        dv = _dx_bounded(fr, d) * fr.bound_sign  # [dx[il], -dx[iu]]
        if fr.p:
            dv = np.concatenate((dv, d.ds))
        d.__dict__["_primal_step"] = dv  # for the caller that moves the slacks by it
    ap = fraction_to_boundary(st.primal_slacks, dv, tau)
    ad = fraction_to_boundary(st.duals, d.duals, tau)
    return ap, ad
