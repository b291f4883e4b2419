"""The paper's dispatch problem, eqs. (1)-(9), as a generic sparse NLP.

Variables (all per unit on the park's ``s_mva``)::

    x = [theta (non-grid buses) | V (non-grid buses) | P_inj (turbines) | Q_inj (turbines)
         | P_d | Q_d | L (line branches)]

* ``P_d``, ``Q_d``: what the park delivers to the grid at the grid bus (the paper's Pd, Qd).
* ``L_k``: active loss of line branch k, P_from + P_to (the paper's P_out_i - P_S_{i-1}, i.e. the
  active power entering a line section minus the power leaving it).

Objective, eq. (1)::

    f = p1 (P_d - P_total)^2 + p2 (Q_d - Q_total)^2 + p3 sum_k L_k^2

Equalities (2)-(5), the load flow equations written as bus power balances (Kundur [9])::

    Re S_i(V, theta) - sum_{turbines at i} P_inj = 0     every non-grid bus i     (2), (4)
    Im S_i(V, theta) - sum_{turbines at i} Q_inj = 0                              (3), (5)
    P_d + Re S_grid(V, theta) = 0,  Q_d + Im S_grid(V, theta) = 0    (delivered = -injection)
    L_k - Re(S_from,k + S_to,k)(V, theta) = 0        line branches k

Bounds: (6) Pmin_i <= P_inj_i <= Po_i, (7) Q limits, (8) V limits on every non-grid bus,
(9) angle limits.

Departures from the paper, said here and in docs/paper-deviations.md: the paper writes the
branch flows of its one radial feeder explicitly; we use the bus-injection form, which is the same
equations for a radial park and also covers several feeders and meshed networks. The loss and
delivered-power terms are auxiliary variables with defining equalities, so that the objective is
a separable quadratic (its Hessian is diagonal) and the network non-linearity sits in the
constraints only. The grid bus voltage is fixed (infinite bus), so (8)-(9) apply to the others.

A Thevenin grid (``[grid] s_sc_mva``, docs/control-modes.md; a departure from the paper, which
has the infinite bus only): the equations see the network of
:func:`~windcli.network.thevenin.thevenin_network`, the source bus appended as the slack and Z_th
between it and the PCC. The PCC becomes a free bus (its V, angle, (8) and (9), a power balance
with no injection), and the delivered-power row measures P_d, Q_d as the power entering Z_th at
the PCC, so the request stays where the operator measures it. Without s_sc_mva nothing changes.

Multipliers (sign convention of :mod:`windcli.optimize.nlp`): the power-balance multiplier of bus
i is d f*/d(extra withdrawal at i) in objective-pu per pu, i.e. each bus's marginal value of power.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from windcli.core.pattern import Pattern
from windcli.core.types import BoolArray, ComplexArray, FloatArray, IntArray
from windcli.network.forms import VoltageForm
from windcli.network.park import Park
from windcli.network.powerflow import PowerFlowModel
from windcli.network.thevenin import thevenin_network
from windcli.network.ybus import build_admittance
from windcli.optimize.nlp import StoredBounds


@dataclass(frozen=True)
class Weights:
    """Weight factors p1, p2, p3 of eq. (1)."""

    p1: float
    p2: float
    p3: float

    @classmethod
    def case(cls, name: str) -> Weights:
        """The paper's cases: a = (1, 0.5, 0), b = (1, 0.5, 0.5) (sec. II-A)."""
        return {"a": cls(1.0, 0.5, 0.0), "b": cls(1.0, 0.5, 0.5)}[name]

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.p1, self.p2, self.p3)


@dataclass(frozen=True)
class Request:
    """The system operator's request at the grid connection [MW, MVAr].

    ``p_mw`` is the active power eq. (1) tracks. The operator sends it as a set-point (the
    paper's Pd, eq. (1)) or as a limit, a curtailment cap (``p_limit_mw``: deliver what the
    wind allows up to it; above it is a violation), or both; where both are given the limit
    wins and the set-point is tracked below it, so ``p_mw = min(set-point, limit)``
    (:meth:`of`; docs/dispatch-problem.md, "Request kinds"). ``p_setpoint`` is False where
    only a limit was given. The verdict judges P against that kind
    (windcli/dispatch/verdict.py).
    """

    p_mw: float
    q_mvar: float
    #: the curtailment cap [MW] (None: no limit)
    p_limit_mw: float | None = None
    #: False: only a limit was given (``p_mw`` is the limit)
    p_setpoint: bool = True

    @classmethod
    def of(
        cls, p_setpoint_mw: float | None, q_mvar: float, p_limit_mw: float | None = None
    ) -> Request:
        """The request of a set-point, a limit or both (at least one) [MW, MVAr]."""
        if p_setpoint_mw is None:
            if p_limit_mw is None:
                raise ValueError("a request needs a P set-point, a P limit or both")
            return cls(float(p_limit_mw), q_mvar, float(p_limit_mw), False)
        if p_limit_mw is None:
            return cls(float(p_setpoint_mw), q_mvar)
        return cls(min(float(p_setpoint_mw), float(p_limit_mw)), q_mvar, float(p_limit_mw))

    @property
    def kind(self) -> str:
        """ "setpoint", "limit" or "setpoint+limit"."""
        if self.p_limit_mw is None:
            return "setpoint"
        return "setpoint+limit" if self.p_setpoint else "limit"


@dataclass(frozen=True)
class Layout:
    """Index ranges of the variable vector."""

    n_bus_free: int
    n_turbine: int
    n_line: int

    @property
    def va(self) -> slice:
        return slice(0, self.n_bus_free)

    @property
    def vm(self) -> slice:
        return slice(self.n_bus_free, 2 * self.n_bus_free)

    @property
    def pg(self) -> slice:
        o = 2 * self.n_bus_free
        return slice(o, o + self.n_turbine)

    @property
    def qg(self) -> slice:
        o = 2 * self.n_bus_free + self.n_turbine
        return slice(o, o + self.n_turbine)

    @property
    def pd(self) -> int:
        return 2 * self.n_bus_free + 2 * self.n_turbine

    @property
    def qd(self) -> int:
        return self.pd + 1

    @property
    def loss(self) -> slice:
        return slice(self.pd + 2, self.pd + 2 + self.n_line)

    @property
    def n(self) -> int:
        return self.pd + 2 + self.n_line


class _Slices:
    """The layout's index ranges as plain attributes (the properties of :class:`Layout` build a
    slice per access, which the evaluations of an IPM iteration did some thirty times)."""

    __slots__ = ("loss", "n", "pd", "pg", "qd", "qg", "va", "vm")

    def __init__(self, lay: Layout) -> None:
        self.va, self.vm, self.pg, self.qg = lay.va, lay.vm, lay.pg, lay.qg
        self.pd, self.qd, self.loss, self.n = lay.pd, lay.qd, lay.loss, lay.n


class PreparedPark:
    """The parts of eqs. (1)-(9) that depend on the park alone, built once and shared.

    Y-bus and branch admittances, the bus ordering, the variable layout, the turbine -> bus
    incidence, the voltage (8) and angle (9) bounds, the sparsity patterns of the Jacobian and
    the Hessian and the power-flow model (with its own Jacobian pattern) do not change when the
    request, the weights or the availability change. :meth:`problem` then makes a
    :class:`DispatchProblem` from them in microseconds (bound vectors and the objective's
    diagonal only): build once, solve many (a sweep, a simulation, a study).

    Every :class:`DispatchProblem` built from one prepared park shares these (read-only) arrays;
    nothing in a problem writes to them.
    """

    def __init__(self, park: Park) -> None:
        self.park = park
        # the network the equations see: the park, or the park with a Thevenin source bus and
        # Z_th appended (windcli/network/thevenin.py); without [grid] s_sc_mva it is the park
        self.net = net = thevenin_network(park)
        self.pcc_bus = park.grid_bus  # where the request is measured (the file's grid bus)
        self.adm = build_admittance(net)
        nb = net.n_bus
        self.slack = net.grid_bus
        self.free = np.flatnonzero(np.arange(nb) != self.slack)  # every bus but the slack, in order
        self.order = np.concatenate([self.free, [self.slack]])  # row order of the balance equations
        self.lines = loss_branches(park)
        self.layout = Layout(self.free.size, park.n_turbine, self.lines.size)
        self._slices = _Slices(self.layout)
        ng = park.n_turbine
        # turbine -> bus incidence, rows in balance-equation order (the grid row is empty)
        pos = np.empty(nb, dtype=np.int64)
        pos[self.order] = np.arange(nb)
        self.cg = sp.csr_matrix(
            (np.ones(ng), (pos[park.turbine_bus], np.arange(ng))), shape=(nb, ng)
        )
        self.v_slack = park.grid_v_pu * np.exp(1j * park.grid_theta_rad)
        lay = self.layout
        lo = np.full(lay.n, -np.inf)
        hi = np.full(lay.n, np.inf)
        lo[lay.va], hi[lay.va] = park.theta_min_rad, park.theta_max_rad  # (9)
        lo[lay.vm], hi[lay.vm] = park.v_min_pu, park.v_max_pu  # (8)
        self.x_lower_network, self.x_upper_network = lo, hi  # (6)-(7) are filled per problem
        self.power_flow = PowerFlowModel(park, self.adm)
        self._build_patterns()

    @property
    def thevenin(self) -> bool:
        """True when the grid is a Thevenin source (the PCC is then a free bus)."""
        return self.net is not self.park

    @property
    def pcc_free_index(self) -> int | None:
        """Position of the PCC among the free buses (its V is ``x[layout.vm][i]``), or None for
        an infinite bus (the PCC voltage is then fixed)."""
        if not self.thevenin:
            return None
        return int(np.flatnonzero(self.free == self.pcc_bus)[0])

    def polar(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """|V| and angle of every bus of :attr:`net` at a point ``x`` (n,) or at k points
        (k, n), the slack's fixed: shape (..., n_bus) each [pu, rad]."""
        lay = self._slices
        shape = (*x.shape[:-1], self.net.n_bus)
        vm = np.empty(shape)
        va = np.empty(shape)
        vm[..., self.free], va[..., self.free] = x[..., lay.vm], x[..., lay.va]
        vm[..., self.slack], va[..., self.slack] = self.park.grid_v_pu, self.park.grid_theta_rad
        return vm, va

    def complete_state(self, x: FloatArray) -> None:
        """Write P_d, Q_d and the line losses of a point (n,) or of k points (k, n) from their
        voltages and angles (the delivered-power and loss equalities met exactly)."""
        lay = self._slices
        vm, va = self.polar(x)
        s = self.sbus.value(vm, va)
        x[..., lay.pd] = -s[..., self.slack].real
        x[..., lay.qd] = -s[..., self.slack].imag
        x[..., lay.loss] = self.loss.value(vm, va).real

    # ---- the fixed structure of eqs. (2)-(5), read only, for evaluators of many points
    # (windcli/dispatch/evaluate.py)
    @property
    def jacobian_pattern(self) -> Pattern:
        """The Jacobian's fixed CSR pattern; its triplets are ``[Re, Re, Im, Im]`` of (d/dtheta,
        d/d|V|) of the kept power-form triplets, ``-Re`` of the kept loss-form triplets, then
        :attr:`jacobian_constants`."""
        return self._jac

    @property
    def hessian_pattern(self) -> Pattern:
        """The Lagrangian Hessian's fixed CSR pattern (network part, then the objective's
        diagonal from ``layout.pd`` on)."""
        return self._hess

    @property
    def jacobian_kept(self) -> tuple[BoolArray, BoolArray]:
        """Which triplets of :meth:`VoltageForm.jacobian_triplets` of the power form and of the
        loss form enter the Jacobian (those whose bus is free)."""
        return self._s_keep, self._l_keep

    @property
    def hessian_kept(self) -> BoolArray:
        """Which triplets of both forms' :meth:`VoltageForm.hessian_triplets` (power form
        first) enter the Hessian (both buses free)."""
        return self._h_keep

    @property
    def jacobian_constants(self) -> FloatArray:
        """The Jacobian's constant entries: -C_g (P, Q), +1 for P_d, Q_d and each loss."""
        return self._jac_const

    def problem(
        self,
        request: Request,
        weights: Weights,
        p_max_mw: FloatArray,
        p_min_mw: FloatArray,
        q_min_mvar: FloatArray | None = None,
        q_max_mvar: FloatArray | None = None,
    ) -> DispatchProblem:
        """The dispatch problem of this park for one request, weights and availability (the
        arguments of :class:`DispatchProblem`), without rebuilding anything of the park."""
        return DispatchProblem(
            self.park, request, weights, p_max_mw, p_min_mw, q_min_mvar, q_max_mvar, prepared=self
        )

    # ---- fixed sparsity patterns (built once; every evaluation only fills values)
    def _build_patterns(self) -> None:
        park, lay, a = self.net, self.layout, self.adm
        nb, ng = park.n_bus, park.n_turbine
        nl = self.lines.size
        self.sbus = VoltageForm.bus_injections(a.ybus)
        if self.thevenin:
            self.sbus = _delivery_at_pcc(self.sbus, a, self.pcc_bus, self.slack, nb)
        f, t = park.branch_from[self.lines], park.branch_to[self.lines]
        rows = np.arange(nl)
        # plain arrays, also when the park has no line (all transformers: no loss term)
        self.loss = VoltageForm.branch_loss(
            f,
            t,
            a.y_ff[self.lines],
            a.y_ft[self.lines],
            a.y_tf[self.lines],
            a.y_tt[self.lines],
            nb,
        )
        col_th = np.full(nb, -1)
        col_vm = np.full(nb, -1)
        col_th[self.free] = np.arange(lay.va.start, lay.va.stop)
        col_vm[self.free] = np.arange(lay.vm.start, lay.vm.stop)
        self._col_th, self._col_vm = col_th, col_vm
        pos = np.empty(nb, dtype=np.int64)
        pos[self.order] = np.arange(nb)
        ones, zeros = np.ones(nb), np.zeros(nb)
        # Jacobian triplets
        sr, sb, _, _ = self.sbus.jacobian_triplets(ones, zeros)
        lr, lb, _, _ = self.loss.jacobian_triplets(ones, zeros)
        self._s_keep = col_th[sb] >= 0
        self._l_keep = col_th[lb] >= 0
        sr, sb = pos[sr[self._s_keep]], sb[self._s_keep]
        lr, lb = lr[self._l_keep], lb[self._l_keep]
        tb = pos[park.turbine_bus]
        pg_cols = np.arange(lay.pg.start, lay.pg.stop)
        qg_cols = np.arange(lay.qg.start, lay.qg.stop)
        loss_cols = np.arange(lay.loss.start, lay.loss.stop)
        j_rows = np.concatenate(
            [
                sr,
                sr,
                sr + nb,
                sr + nb,
                2 * nb + lr,
                2 * nb + lr,
                tb,
                tb + nb,
                [nb - 1, 2 * nb - 1],
                2 * nb + rows,
            ]
        )
        j_cols = np.concatenate(
            [
                col_th[sb],
                col_vm[sb],
                col_th[sb],
                col_vm[sb],
                col_th[lb],
                col_vm[lb],
                pg_cols,
                qg_cols,
                [lay.pd, lay.qd],
                loss_cols,
            ]
        )
        self._jac = Pattern.from_triplets(j_rows, j_cols, (2 * nb + nl, lay.n))
        self._jac_const = np.concatenate([-np.ones(ng), -np.ones(ng), [1.0, 1.0], np.ones(nl)])
        # Hessian triplets: network part (both forms) and the objective's diagonal
        hi_s, hj_s, *_ = self.sbus.hessian_triplets(ones, zeros, np.ones(nb, dtype=complex))
        hi_l, hj_l, *_ = self.loss.hessian_triplets(ones, zeros, np.ones(nl, dtype=complex))
        hi, hj = np.concatenate([hi_s, hi_l]), np.concatenate([hj_s, hj_l])
        self._h_keep = (col_th[hi] >= 0) & (col_th[hj] >= 0)
        hi, hj = hi[self._h_keep], hj[self._h_keep]
        obj = np.arange(lay.pd, lay.n)
        h_rows = np.concatenate([col_th[hi], col_th[hi], col_vm[hj], col_vm[hi], obj])
        h_cols = np.concatenate([col_th[hj], col_vm[hj], col_th[hi], col_vm[hj], obj])
        self._hess = Pattern.from_triplets(h_rows, h_cols, (lay.n, lay.n))
        self._build_gathers()
        # the patterns' validated CSR matrices (windcli.core.pattern.with_data), built with
        # the patterns, once per prepared park: lazily, they were built by the first
        # evaluation, i.e. inside the first solve of every new park (two scipy constructions)
        _ = self._jac.csr_template, self._hess.csr_template

    def _build_gathers(self) -> None:
        """Index maps that evaluate the Jacobian and Hessian values in one gather each.

        ``eq_jacobian`` and ``lagrangian_hessian`` used to concatenate, mask and negate a dozen
        arrays of the derivative triplets per call (~40 numpy calls on arrays of 34 terms on the
        paper park: call overhead, not arithmetic). Each triplet value is one of a few primitive
        vectors per form (T, jT/|V_a|, ... below) times +1 or -1, or zero; these maps say which
        entry and which sign, so that a call computes the primitives, concatenates them once
        and gathers: ``values = base[gather] * sign``. The same numbers as the triplet forms of
        :class:`~windcli.network.forms.VoltageForm` (negation and the multiplication by -1 are
        the same operation in IEEE arithmetic; an entry that is zero there is a gathered zero
        here, up to the sign of zero, which the summation into the pattern removes), summed in
        the same order, so the same matrices to the bit (tests/dispatch/test_problem_gather.py).
        """
        nb = self.net.n_bus
        pos = np.empty(nb, dtype=np.int64)
        pos[self.order] = np.arange(nb)
        self._sbus_row_pos = pos[self.sbus.row]  # S's rows in balance-equation order
        self._cg_rows = pos[self.park.turbine_bus]  # the rows of C_g, turbine by turbine
        # the balance (P, Q) and loss multipliers of each term's row, as positions in lam_eq
        self._hess_lam_p = self._sbus_row_pos
        self._hess_lam_q = nb + self._sbus_row_pos
        self._hess_lam_l = 2 * nb + self.loss.row
        # ---- Jacobian: per form, the complex d/dtheta and d/d|V| arrays viewed as floats
        # (re, im interleaved): base = [S_th | S_vm | L_th | L_vm | constants]
        e_s, e_l = self.sbus.a.size, self.loss.a.size
        o_svm = 4 * e_s  # floats of S_th (2 e_s complex values)
        o_lth = 8 * e_s
        o_lvm = o_lth + 4 * e_l
        o_const = o_lvm + 4 * e_l
        ks, kl = np.flatnonzero(self._s_keep), np.flatnonzero(self._l_keep)
        gather = np.concatenate(
            [
                2 * ks,  # S_th.real
                o_svm + 2 * ks,  # S_vm.real
                2 * ks + 1,  # S_th.imag
                o_svm + 2 * ks + 1,  # S_vm.imag
                o_lth + 2 * kl,  # -L_th.real
                o_lvm + 2 * kl,  # -L_vm.real
                o_const + 2 * np.arange(self._jac_const.size),  # stored as complex (c + 0j)
            ]
        )
        sign = np.ones(gather.size)
        sign[4 * ks.size : 4 * ks.size + 2 * kl.size] = -1.0
        self._jac_gather, self._jac_sign = gather, sign
        self._jac_base_size = 4 * e_s + 4 * e_l + self._jac_const.size  # complex entries
        self._jac_const_c = self._jac_const.astype(complex)
        # ---- Hessian: per form with E terms, primitives [Re T | Q_a | Q_b | C | 2C] (E each:
        # T = mu T_e, Q_a = Re(jT)/|V_a|, Q_b = Re(jT)/|V_b|, C = Re T/(|V_a||V_b|)), sbus
        # first, then loss, then the objective's diagonal, then one zero
        blocks = []
        offset = 0
        for form in (self.sbus, self.loss):
            e = form.a.size
            ar = np.arange(e)
            off = ~form.diag
            blocks.append((offset, e, ar, off))
            offset += 5 * e
        n_obj = self.layout.n - self.layout.pd
        self._hess_obj_offset = offset
        zero = offset + n_obj
        self._hess_base_size = zero + 1

        def part(which: str) -> tuple[IntArray, FloatArray]:
            idx, sgn = [], []
            for o, e, ar, off in blocks:
                tr, qa, qb, cr, cr2 = (
                    o + ar,
                    o + e + ar,
                    o + 2 * e + ar,
                    o + 3 * e + ar,
                    o + 4 * e + ar,
                )
                z = np.full(e, zero)
                if which == "aa":  # [-tr, tr, tr, -tr], tr zero where a == b
                    g = np.where(off, tr, z)
                    idx.append(np.concatenate([g, g, g, g]))
                    sgn.append(np.repeat([-1.0, 1.0, 1.0, -1.0], e))
                elif which == "av":  # [Q_a, Q_b, -Q_a, -Q_b], zero where a == b
                    ga, gb = np.where(off, qa, z), np.where(off, qb, z)
                    idx.append(np.concatenate([ga, gb, ga, gb]))
                    sgn.append(np.repeat([1.0, 1.0, -1.0, -1.0], e))
                else:  # vv: [2C where a == b, C where a != b, the same, 0]
                    gc = np.where(off, cr, z)
                    idx.append(np.concatenate([np.where(off, z, cr2), gc, gc, z]))
                    sgn.append(np.ones(4 * e))
            return np.concatenate(idx)[self._h_keep], np.concatenate(sgn)[self._h_keep]

        (g_aa, s_aa), (g_av, s_av), (g_vv, s_vv) = part("aa"), part("av"), part("vv")
        obj = offset + np.arange(n_obj)
        self._hess_gather = np.concatenate([g_aa, g_av, g_av, g_vv, obj])
        self._hess_sign = np.concatenate([s_aa, s_av, s_av, s_vv, np.ones(n_obj)])
        self._build_one_term_list(e_s, e_l, gather)

    def _build_one_term_list(self, e_s: int, e_l: int, jac_gather: IntArray) -> None:
        """Both forms' terms as one list (bus injections first, then losses), for evaluations
        that compute the terms, the Jacobian's primitives and the Hessian's once per call
        instead of once per form (half the numpy calls on the paper park; docs/ipm.md, "Cost on
        small problems"). Every value is computed by the same elementwise operations as per
        form, so the same numbers; the gathers above are re-pointed into the combined layout.
        """
        nb, park = self.net.n_bus, self.park
        e = e_s + e_l
        self._n_terms_s = e_s
        a = np.concatenate([self.sbus.a, self.loss.a])
        b = np.concatenate([self.sbus.b, self.loss.b])
        self._terms_yc = np.concatenate([self.sbus.yc, self.loss.yc])
        # [|V_a| | |V_b| | theta_a | theta_b] of every term by one gather from [x | theta_slack,
        # |V_slack|] (the values DispatchProblem._polar puts in vm and va)
        n = self.layout.n
        col_th = np.where(self._col_th >= 0, self._col_th, n)
        col_vm = np.where(self._col_vm >= 0, self._col_vm, n + 1)
        self._slack_polar = np.array([park.grid_theta_rad, park.grid_v_pu], dtype=float)
        self._terms_gather = np.concatenate([col_vm[a], col_vm[b], col_th[a], col_th[b]])
        # mu of every term as floats (re, im interleaved), one gather from lam_eq times a sign:
        # bus injections lam_p - j lam_q, losses -lam_L (+ 0j: the imaginary part gathers
        # lam_L again, times 0)
        mu_gather = np.empty(2 * e, dtype=np.int64)
        mu_gather[0 : 2 * e_s : 2] = self._hess_lam_p
        mu_gather[1 : 2 * e_s : 2] = self._hess_lam_q
        mu_gather[2 * e_s :: 2] = self._hess_lam_l
        mu_gather[2 * e_s + 1 :: 2] = self._hess_lam_l
        mu_sign = np.empty(2 * e)
        mu_sign[0 : 2 * e_s : 2], mu_sign[1 : 2 * e_s : 2] = 1.0, -1.0
        mu_sign[2 * e_s :: 2], mu_sign[2 * e_s + 1 :: 2] = -1.0, 0.0
        self._mu_gather, self._mu_sign = mu_gather, mu_sign
        # eq_constraints: Re S (balance rows), Im S (nb further) and Re of the loss terms (2 nb
        # further) summed by one bincount over the terms viewed as floats (re, im
        # interleaved); the losses' imaginary parts go to one extra bin, dropped
        m = 2 * nb + self.lines.size
        rows_f = np.empty(2 * e, dtype=np.int64)
        rows_f[0 : 2 * e_s : 2] = self._sbus_row_pos
        rows_f[1 : 2 * e_s : 2] = nb + self._sbus_row_pos
        rows_f[2 * e_s :: 2] = 2 * nb + self.loss.row
        rows_f[2 * e_s + 1 :: 2] = m
        self._c_rows, self._c_size = rows_f, m + 1
        #: C_g [P_inj; Q_inj] (x[pg], x[qg] are contiguous) into the P then the Q rows
        self._cg_rows_pq = np.concatenate([self._cg_rows, nb + self._cg_rows])
        lay = self.layout
        self._pq_slice = slice(lay.pg.start, lay.qg.stop)

        def remap(blocks: int, tail: int) -> IntArray:
            # position in the per-form layout (blocks of e_s, then of e_l) -> combined layout
            old = np.empty(blocks * e + tail, dtype=np.int64)
            for k in range(blocks):
                old[k * e_s : (k + 1) * e_s] = k * e + np.arange(e_s)
                old[blocks * e_s + k * e_l : blocks * e_s + (k + 1) * e_l] = (
                    k * e + e_s + np.arange(e_l)
                )
            old[blocks * e :] = blocks * e + np.arange(tail)
            return old

        # Jacobian base: [jT | -jT | T/|V_a| | T/|V_b|] of all terms, then the constants
        # (complex entries; the gather indexes floats: 2 k + re/im)
        jac_map = remap(4, self._jac_const.size)
        self._jac_gather_one = 2 * jac_map[jac_gather // 2] + jac_gather % 2
        # Hessian base: [Re T | Q_a | Q_b | C | 2C] of all terms, the objective's diagonal, 0
        n_obj = self.layout.n - self.layout.pd
        self._hess_gather_one = remap(5, n_obj + 1)[self._hess_gather]
        # lagrangian_hessian writes Im(T)/|V| where the per-form code has Re(jT)/|V| = -Im(T)/|V|
        # (Re(jT) = 0 Re T - Im T): those entries (blocks 1, 2) take the opposite sign
        block = self._hess_gather_one // e
        flip = (self._hess_gather_one < 5 * e) & ((block == 1) | (block == 2))
        self._hess_sign_one = np.where(flip, -self._hess_sign, self._hess_sign)


#: the choices of eq. (1)'s loss term (``Park.loss_term``; ``losses=`` in windcli.api)
LOSS_TERMS = ("lines", "all")


def loss_branches(park: Park) -> IntArray:
    """The branches of eq. (1)'s loss term (one loss variable L_k each): the lines, as in the
    paper (``park.loss_term == "lines"``, the default), or every branch of the park, its
    transformers too (``"all"``: their series and no-load losses; a departure said in
    docs/paper-deviations.md). A Thevenin grid's Z_th, appended after the park's branches, is
    never one: it is the grid's, not the park's."""
    if park.loss_term == "lines":
        return np.flatnonzero(park.branch_is_line)
    if park.loss_term == "all":
        return np.arange(park.n_branch)
    raise ValueError(f"loss_term: expected one of {LOSS_TERMS}, got {park.loss_term!r}")


def objective_gradient(
    x: FloatArray,
    layout: Layout | _Slices,
    weights: tuple[Any, Any, Any],
    p_total_pu: Any,
    q_total_pu: Any,
) -> FloatArray:
    """The gradient of eq. (1) at one point ``x`` (n,) or at k points (k, n): the weights
    (p1, p2, p3) and the requests [pu] are numbers or (k,) arrays. The only non-zeros are
    2 p1 (P_d - P_total), 2 p2 (Q_d - Q_total) and 2 p3 L_k."""
    lay = layout
    p1, p2, p3 = weights
    g = np.zeros_like(x)
    xt, gt = x.T, g.T  # the variable first: one indexing for one point and for k
    gt[lay.pd] = 2.0 * p1 * (xt[lay.pd] - p_total_pu)
    gt[lay.qd] = 2.0 * p2 * (xt[lay.qd] - q_total_pu)
    gt[lay.loss] = 2.0 * p3 * xt[lay.loss]
    return g


def objective_hessian_diagonal(layout: Layout, weights: Weights) -> FloatArray:
    """The diagonal of eq. (1)'s Hessian (n,): 2 p1 at P_d, 2 p2 at Q_d, 2 p3 at each loss."""
    hdiag = np.zeros(layout.n)
    hdiag[layout.pd] = 2.0 * weights.p1
    hdiag[layout.qd] = 2.0 * weights.p2
    hdiag[layout.loss] = 2.0 * weights.p3
    return hdiag


def _delivery_at_pcc(sbus: VoltageForm, adm: Any, pcc: int, slack: int, nb: int) -> VoltageForm:
    """The bus-injection form with the source bus's row replaced by minus the power entering
    Z_th at the PCC, so that the delivered-power row ``P_d + Re(row) = 0`` measures P_d at the
    PCC (the request's point), not at the source. Z_th is the last branch, PCC -> source:
    S_th = V_pcc conj(y_ff V_pcc + y_ft V_src) (windcli/network/thevenin.py)."""
    keep = sbus.row != slack
    k = adm.y_ff.size - 1
    return VoltageForm(
        np.concatenate([sbus.row[keep], [slack, slack]]),
        np.concatenate([sbus.a[keep], [pcc, pcc]]),
        np.concatenate([sbus.b[keep], [pcc, slack]]),
        np.concatenate([np.conj(sbus.yc[keep]), [-adm.y_ff[k], -adm.y_ft[k]]]),
        nb,
        nb,
    )


def _per_turbine_pu(values: FloatArray, n: int, base: float, what: str) -> FloatArray:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n,):
        raise ValueError(f"{what}: expected {n} values (one per turbine), got shape {arr.shape}")
    return arr / base


class DispatchProblem(StoredBounds):
    """Eqs. (1)-(9) for ``park``; implements :class:`~windcli.optimize.nlp.NonlinearProgram`.

    Parameters
    ----------
    park : Park
    request : Request
        P_total [MW] and Q_total [MVAr] asked at the grid connection.
    weights : Weights
        p1, p2, p3 of eq. (1).
    p_max_mw : array, shape (n_turbine,)
        Available power Po of each turbine [MW], eq. (6).
    p_min_mw : array, shape (n_turbine,)
        Minimum deloaded power Pmin of each turbine [MW], eq. (6).
    q_min_mvar, q_max_mvar : array, shape (n_turbine,), optional
        Reactive power limits of each turbine [MVAr], eq. (7) (an :class:`Availability`'s: where
        the turbine is stopped, its converter's range at standstill, 0..0 unless its model runs
        the grid-side converter as a STATCOM; docs/dispatch-problem.md). Default: the park's
        limits where Po > 0 and 0..0 where Po = 0 (a turbine without wind is stopped: no P, no
        Q).
    prepared : PreparedPark, optional
        The park's prepared parts (:meth:`prepare`); built here when not given.

    The park's equations at k points are :class:`~windcli.dispatch.evaluate.ParkEquations`;
    this problem's equalities, Jacobian, Hessian and gradient are its k = 1 row to the bit
    (tests/dispatch/test_evaluate.py), computed here by one gather per call instead, for the serial
    interior point method's speed (windcli/dispatch/evaluate.py says why, and what differs).

    Attributes
    ----------
    p_min_pu, p_max_pu, q_min_pu, q_max_pu : array
        Bounds (6)-(7) of this problem [pu]; ``park.turbine_q_*_pu`` stay the park's data.
    running : bool array
        Turbines that may inject: False where P and Q are both fixed at 0 (stopped; a stopped
        turbine whose converter runs as a STATCOM has Q free and counts as running).
    """

    def __init__(
        self,
        park: Park,
        request: Request,
        weights: Weights,
        p_max_mw: FloatArray,
        p_min_mw: FloatArray,
        q_min_mvar: FloatArray | None = None,
        q_max_mvar: FloatArray | None = None,
        *,
        prepared: PreparedPark | None = None,
    ) -> None:
        if prepared is None:
            prepared = PreparedPark(park)
        elif prepared.park is not park:
            raise ValueError("the prepared park is not the park of this problem")
        self.prepared = prepared
        self.park = park
        self.request = request
        self.weights = weights
        base = park.s_mva
        ng = park.n_turbine
        self.p_total_pu = request.p_mw / base
        self.q_total_pu = request.q_mvar / base
        self.p_max_pu = _per_turbine_pu(p_max_mw, ng, base, "p_max_mw")
        self.p_min_pu = _per_turbine_pu(p_min_mw, ng, base, "p_min_mw")
        no_wind = self.p_max_pu <= 0.0
        if q_min_mvar is None:
            self.q_min_pu = np.where(no_wind, 0.0, park.turbine_q_min_pu)
        else:
            self.q_min_pu = _per_turbine_pu(q_min_mvar, ng, base, "q_min_mvar")
        if q_max_mvar is None:
            self.q_max_pu = np.where(no_wind, 0.0, park.turbine_q_max_pu)
        else:
            self.q_max_pu = _per_turbine_pu(q_max_mvar, ng, base, "q_max_mvar")
        self.running = ~(
            (self.p_min_pu == 0.0)
            & (self.p_max_pu == 0.0)
            & (self.q_min_pu == 0.0)
            & (self.q_max_pu == 0.0)
        )
        # the park's parts, shared with every problem of the prepared park (read only)
        pp = prepared
        self.net, self.pcc_bus = pp.net, pp.pcc_bus
        self.adm, self.slack, self.free, self.order = pp.adm, pp.slack, pp.free, pp.order
        self.lines, self.layout, self.cg, self.v_slack = pp.lines, pp.layout, pp.cg, pp.v_slack
        self.power_flow, self.sbus, self.loss = pp.power_flow, pp.sbus, pp.loss
        self._jac, self._jac_const, self._hess = pp._jac, pp._jac_const, pp._hess
        self._s_keep, self._l_keep, self._h_keep = pp._s_keep, pp._l_keep, pp._h_keep
        lay = self.layout
        lo = pp.x_lower_network.copy()
        hi = pp.x_upper_network.copy()
        lo[lay.pg], hi[lay.pg] = self.p_min_pu, self.p_max_pu  # (6)
        lo[lay.qg], hi[lay.qg] = self.q_min_pu, self.q_max_pu  # (7)
        self._lo, self._hi = lo, hi
        self._obj_hess_diag = objective_hessian_diagonal(lay, weights)
        #: the last point's (x, terms, |V_a|, |V_b|, |V_a||V_b|) (:meth:`_network`): the line
        #: search's accepted point is where the Jacobian, and next the Hessian, are evaluated
        self._net_cache: (
            tuple[FloatArray, ComplexArray, FloatArray, FloatArray, FloatArray] | None
        ) = None
        #: the primitive arrays of eq_jacobian_values and lagrangian_hessian, kept between
        #: calls with their constant parts written once (what they return is a gather from
        #: them, a new array: nothing outside sees these); not for concurrent calls on one
        #: problem, as the point cache is not
        self._jac_buf: ComplexArray | None = None
        self._hess_buf: FloatArray | None = None
        self._hess_buf_factor = float("nan")

    @staticmethod
    def prepare(park: Park) -> PreparedPark:
        """Build the park's parts once (:class:`PreparedPark`); ``.problem(...)`` then makes a
        problem per request, weights and availability without rebuilding them."""
        return PreparedPark(park)

    # ---- NonlinearProgram protocol
    @property
    def n(self) -> int:
        return self.layout.n

    @property
    def m_eq(self) -> int:
        return 2 * self.net.n_bus + self.lines.size

    @property
    def m_ineq(self) -> int:
        return 0

    def voltage(self, x: FloatArray) -> npt.NDArray[np.complex128]:
        """Complex bus voltages of ``x`` (grid bus fixed), one per bus of :attr:`net` (with a
        Thevenin grid the source bus is the last)."""
        lay = self.layout
        v = np.empty(self.net.n_bus, dtype=complex)
        v[self.free] = x[lay.vm] * np.exp(1j * x[lay.va])
        v[self.slack] = self.v_slack
        return v

    def initial_point(self) -> FloatArray:
        """Turbines mid-range in P and Q, network state from the power flow at that point."""
        lay = self.layout
        x = np.zeros(lay.n)
        pg = 0.5 * (self.p_min_pu + self.p_max_pu)
        qg = 0.5 * (self.q_min_pu + self.q_max_pu)
        return self.state_from_injections(pg, qg, x)

    def state_from_injections(
        self, pg: FloatArray, qg: FloatArray, x: FloatArray | None = None
    ) -> FloatArray:
        """A point of the equalities (2)-(5) with turbine injections ``pg``, ``qg`` [pu]."""
        lay = self.layout
        x = np.zeros(lay.n) if x is None else x.copy()
        x[lay.pg], x[lay.qg] = pg, qg
        s_spec = np.zeros(self.net.n_bus, dtype=complex)
        np.add.at(s_spec, self.park.turbine_bus, pg + 1j * qg)
        pf = self.power_flow.solve(s_spec)
        if pf.converged:
            x[lay.va] = pf.theta_rad[self.free]
            x[lay.vm] = pf.v_pu[self.free]
        else:  # flat start
            x[lay.va] = 0.0
            x[lay.vm] = 1.0
        self.prepared.complete_state(x)
        return x

    def objective(self, x: FloatArray) -> float:
        """Eq. (1) [pu^2]."""
        lay, w = self.prepared._slices, self.weights
        dp = x[lay.pd] - self.p_total_pu
        dq = x[lay.qd] - self.q_total_pu
        loss = x[lay.loss]
        return float(w.p1 * dp**2 + w.p2 * dq**2 + w.p3 * loss @ loss)

    def gradient(self, x: FloatArray) -> FloatArray:
        return objective_gradient(
            x[: self.layout.n],
            self.prepared._slices,
            self.weights.as_tuple(),
            self.p_total_pu,
            self.q_total_pu,
        )

    def _polar(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        return self.prepared.polar(x)

    def _network(self, x: FloatArray) -> tuple[ComplexArray, FloatArray, FloatArray, FloatArray]:
        """(terms of both forms, |V_a|, |V_b|, |V_a||V_b| per term) at ``x``
        (PreparedPark._build_one_term_list: bus injections first, then losses), kept for the
        next call at the same x (compared by value: a caller may reuse its array). The same
        arrays each time: read only. The terms are :meth:`VoltageForm.terms`' arithmetic."""
        c = self._net_cache
        if c is not None and c[0].shape == x.shape and bool((c[0] == x).all()):
            return c[1:]
        pp = self.prepared
        e = pp._terms_yc.size
        # x[:n]: a wrapping problem may pass its longer x (windcli/dispatch/variants/reserve.py)
        g = np.concatenate((x[: pp.layout.n], pp._slack_polar))[pp._terms_gather]
        vm_a, vm_b = g[:e], g[e : 2 * e]
        vm_ab = vm_a * vm_b
        t = vm_ab * pp._terms_yc * np.exp(1j * (g[2 * e : 3 * e] - g[3 * e :]))
        self._net_cache = (x.copy(), t, vm_a, vm_b, vm_ab)
        return t, vm_a, vm_b, vm_ab

    def eq_constraints(self, x: FloatArray) -> FloatArray:
        """Power balances (2)-(5), delivered-power and line-loss definitions."""
        pp = self.prepared
        lay = pp._slices
        nb = self.net.n_bus
        t = self._network(x)[0]
        # Re and Im of S = sbus.value(vm, va) summed straight into balance-equation order and
        # the losses' Re into theirs by one bincount, C_g P_inj and C_g Q_inj by another: the
        # same sums in the same order as per form and per part (PreparedPark._build_gathers,
        # _build_one_term_list), a few calls fewer
        sums = cast(
            FloatArray, np.bincount(pp._c_rows, weights=t.view(np.float64), minlength=pp._c_size)
        )
        out = sums[: pp._c_size - 1]
        out[: 2 * nb] -= np.bincount(pp._cg_rows_pq, weights=x[pp._pq_slice], minlength=2 * nb)
        out[nb - 1] += x[lay.pd]
        out[2 * nb - 1] += x[lay.qd]
        np.subtract(x[lay.loss], out[2 * nb :], out=out[2 * nb :])
        return out

    def eq_jacobian(self, x: FloatArray) -> sp.csr_matrix:
        """Sparse Jacobian of :meth:`eq_constraints` (same pattern at every x)."""
        return self._jac.matrix(self.eq_jacobian_values(x))

    def eq_jacobian_values(self, x: FloatArray) -> FloatArray:
        """The triplet values of :meth:`eq_jacobian` on the fixed pattern ``_jac`` (its
        ``data`` is ``_jac.data(values)``), for callers that keep the pattern themselves:
        d/dtheta and d/d|V| of both forms, one gather (PreparedPark._build_gathers)."""
        t, vm_a, vm_b, _ = self._network(x)
        pp = self.prepared
        e = t.size
        base = self._jac_buf  # the constants written once (the values returned are a gather)
        if base is None:
            base = self._jac_buf = np.empty(pp._jac_base_size, dtype=complex)
            base[4 * e :] = pp._jac_const_c
        # VoltageForm.jacobian_values (j T, -j T, T/|V_a|, T/|V_b|) of both forms at once
        np.multiply(1j, t, out=base[:e])
        np.multiply(-1j, t, out=base[e : 2 * e])
        np.divide(t, vm_a, out=base[2 * e : 3 * e])
        np.divide(t, vm_b, out=base[3 * e : 4 * e])
        return base.view(np.float64)[pp._jac_gather_one] * pp._jac_sign

    def ineq_constraints(self, x: FloatArray) -> FloatArray:
        return np.zeros(0)

    def ineq_jacobian(self, x: FloatArray) -> sp.csr_matrix:
        return sp.csr_matrix((0, self.layout.n))

    def lagrangian_hessian(
        self, x: FloatArray, obj_factor: float, lam_eq: FloatArray, lam_ineq: FloatArray
    ) -> sp.csr_matrix:
        """Hessian of obj_factor f + lam^T c (same pattern at every x and lam)."""
        terms, vm_a, vm_b, vm_ab = self._network(x)
        # Re(mu S) = lam_p P + lam_q Q with mu = lam_p - j lam_q (lam_p, lam_q: the balance
        # multipliers of each bus); the losses enter with -lam_L. mu is gathered per term
        # straight from lam_eq (the same numbers as mu of each bus, then mu[row])
        pp = self.prepared
        e = terms.size
        # mu per term by one gather and one product (PreparedPark._build_one_term_list): the
        # same non-zero numbers as lam_p - 1j lam_q and -(lam_L + 0j), which they are computed
        # as per form; only a zero's sign can differ, and it cannot reach the matrix (zeros
        # stay zeros through the products and quotients below, and the slot sums start at +0)
        mu = (lam_eq[pp._mu_gather] * pp._mu_sign).view(complex)
        # VoltageForm.hessian_parts of both forms at once, and 2C
        base = self._hess_buf  # the objective's part and the zero rewritten only for a new
        if base is None or self._hess_buf_factor != obj_factor:  # obj_factor (a gather returns)
            base = self._hess_buf = np.empty(pp._hess_base_size)
            base[5 * e : -1] = obj_factor * self._obj_hess_diag[pp._slices.pd :]
            base[-1] = 0.0
            self._hess_buf_factor = obj_factor
        t = mu * terms
        blk = base[: 5 * e].reshape(5, e)
        tr, ti = t.real, t.imag
        blk[0] = tr
        # Im T/|V| with the sign flipped in the gather: Re(jT) = 0 Re T - Im T is -Im T up to
        # the sign of a zero (PreparedPark._build_one_term_list), one complex product fewer
        np.divide(ti, vm_a, out=blk[1])
        np.divide(ti, vm_b, out=blk[2])
        np.divide(tr, vm_ab, out=blk[3])
        np.multiply(2.0, blk[3], out=blk[4])
        return self._hess.matrix(base[pp._hess_gather_one] * pp._hess_sign_one)
