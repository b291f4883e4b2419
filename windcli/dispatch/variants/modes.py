"""The operator's control modes at the PCC besides a (P, Q) request (docs/control-modes.md).

The paper's request is a pair (P_total, Q_total) in eq. (1). A grid operator often asks for P
and, instead of a Q, one of

* a fixed **power factor** pf at the PCC, lagging (the park delivers reactive power,
  overexcited; generator convention Q > 0) or leading (it absorbs):
  r(x) = Q_d - k P_d,  k = +tan(acos pf) lagging, -tan(acos pf) leading;
* a **voltage set-point** V_set at the PCC: r(x) = (V_pcc - V_set) / |Z_th|, the reactive power
  [pu] that would correct the deviation through the grid impedance (so that p2 weighs a
  Q-equivalent in every mode);
* a **Q(V) droop** line: r(x) = Q_d - Q_droop(V_pcc), with (generator convention)

      Q_droop(V) = -(Q_ref / s) * clip(dz(V - V_set), -s, s),   dz(e) = sign(e) max(|e| - db, 0)

  s = slope / 100 (the voltage change, in pu, that moves Q through Q_ref), db the deadband [pu],
  Q_ref the reactive power of the full line (default: the sum of the turbines' q_max_mvar, the
  park's installed capability). Above the set-point the park absorbs, below it delivers.

Each mode changes the targets of eq. (1) (departures from the paper, said beside the lines and in
docs/control-modes.md):

    f = p1 (P_d - P_total)^2 + p2 r(x)^2 + p3 sum_k L_k^2          (eq. (1), Q term replaced)

and holds the target exactly with the equality r(x) = 0 (what the park's controller does when the
limits allow; the term p2 r^2 is then zero at every feasible point and only shapes the Newton
steps). When the limits do not allow it (the IPM ends at a point of local infeasibility), the
dispatch is solved again with the target as the penalty p2 r^2 alone ("soft"), and the verdict
says by how much the target is missed and which limits stop it. ``--mode-hold soft`` asks for the
penalty from the start.

The droop's kinks (deadband edges, the clip at +-Q_ref) are smoothed for the interior point
method's Newton steps: max(u, 0) ~ (u + sqrt(u^2 + eps^2)) / 2 with eps chosen so that the
smoothed line is within DROOP_SMOOTH_MVAR of the exact one everywhere (the error is largest,
Q_ref / s * eps / 2, at a kink). The verdict judges the point against the exact line.

:class:`ModeProblem` is the :class:`~windcli.dispatch.problem.DispatchProblem` with the
additions of :class:`ModeTarget` (one objective term and one equality row, no new variable:
windcli/optimize/compose.py), so the shared KKT checker and
:func:`~windcli.dispatch.solve.result_from_point` apply. A voltage mode needs a grid that
responds: a Thevenin grid in the park file (``[grid] s_sc_mva``, ``x_over_r``); on an infinite
bus the PCC voltage is fixed, so ``v_set`` is refused and the droop gives a constant Q.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from windcli.core.errors import InputError
from windcli.core.types import FloatArray, IntArray
from windcli.dispatch.problem import DispatchProblem, Request, Weights
from windcli.dispatch.variants.variant import DispatchVariant, dispatch_problem
from windcli.dispatch.verdict import MET_TOL_MVAR, ControlCheck
from windcli.network.park import Park
from windcli.optimize.compose import Extension
from windcli.resource.availability import Availability

PF_SENSES = ("lagging", "leading")
#: how the mode's target is held: "hard" (the equality r(x) = 0; soft when infeasible), "soft"
#: (the penalty p2 r(x)^2 of eq. (1) only)
HOLDS = ("hard", "soft")
#: the largest distance between the smoothed droop line and the exact one [MVAr]: a tenth of the
#: default met tolerance (1 kVAr), so the smoothing cannot decide the verdict
DROOP_SMOOTH_MVAR = 1e-4
#: the default tolerance of the voltage set-point [pu]: 1e-4 pu (6.3 V at 63 kV), below the
#: accuracy of a class 0.2 voltage transformer (2e-3)
MET_TOL_V_PU = 1e-4
#: ranges of the mode inputs: a set-point inside the widest limits a park file accepts; a droop
#: slope between 0.1 % and 100 % (grid codes ask 2-7 %, ENTSO-E RfG Art. 21(3)(d)); a deadband
#: below 0.5 pu
V_SET_RANGE = (0.5, 1.5)
SLOPE_PCT_RANGE = (0.1, 100.0)
DEADBAND_RANGE = (0.0, 0.5)


def pf_slope(pf: float, sense: str) -> float:
    """k = Q/P of a power factor: +tan(acos pf) lagging (Q delivered), - leading."""
    if not (math.isfinite(pf) and 0.0 < pf <= 1.0):
        raise InputError("pf", "value", pf, "a power factor in (0, 1]")
    if sense not in PF_SENSES:
        raise InputError("pf_sense", "value", sense, f"one of {PF_SENSES}")
    k = math.tan(math.acos(pf))
    return k if sense == "lagging" else -k


def _smooth_max(u: FloatArray, eps: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """max(u, 0) smoothed, (u + sqrt(u^2 + eps^2)) / 2, with its first and second derivative."""
    root = np.sqrt(u * u + eps * eps)
    return 0.5 * (u + root), 0.5 * (1.0 + u / root), 0.5 * eps * eps / root**3


class Mode(Protocol):
    """A control mode: the residual r(P_d, Q_d, V_pcc) of its target and its judgement."""

    @property
    def kind(self) -> str: ...

    def residual(self, pd: float, qd: float, v: float, s_mva: float) -> float: ...

    def partials(self, pd: float, qd: float, v: float, s_mva: float) -> tuple[float, ...]: ...

    def needs_v(self) -> bool: ...

    def q_target_mvar(self, p_mw: float, v_pu: float) -> float: ...

    def check(self, p_mw: float, q_mvar: float, v_pu: float, met_tol: float) -> ControlCheck: ...

    def describe(self) -> str: ...


@dataclass(frozen=True)
class PowerFactor:
    """A fixed power factor at the PCC: Q_d = k P_d, k = +-tan(acos pf)."""

    pf: float
    sense: str = "lagging"
    kind: str = "pf"

    def __post_init__(self) -> None:
        pf_slope(self.pf, self.sense)  # checks both

    @property
    def k(self) -> float:
        return pf_slope(self.pf, self.sense)

    def needs_v(self) -> bool:
        return False

    def residual(self, pd: float, qd: float, v: float, s_mva: float) -> float:
        return qd - self.k * pd

    def partials(self, pd: float, qd: float, v: float, s_mva: float) -> tuple[float, ...]:
        """(dr/dP_d, dr/dQ_d, dr/dV, d2r/dV2)."""
        return (-self.k, 1.0, 0.0, 0.0)

    def q_target_mvar(self, p_mw: float, v_pu: float) -> float:
        return self.k * p_mw

    def describe(self) -> str:
        return "pf 1" if self.pf == 1.0 else f"pf {self.pf:g} {self.sense}"

    def check(self, p_mw: float, q_mvar: float, v_pu: float, met_tol: float) -> ControlCheck:
        s = math.hypot(p_mw, q_mvar)
        pf = abs(p_mw) / s if s > 0 else float("nan")
        # no sense at unity (|Q| below a micro-VAr: round-off either side of zero)
        sense = "" if abs(q_mvar) < 1e-6 else (" lagging" if q_mvar > 0 else " leading")
        dev = q_mvar - self.k * p_mw
        return ControlCheck(
            mode=self.kind,
            target=self.describe(),
            achieved=f"pf {pf:.6f}{sense}" if math.isfinite(pf) else "pf undefined (S = 0)",
            deviation=dev,
            tol=met_tol,
            unit="MVAr",
            values=(
                ("pf_target", self.pf),
                ("pf_achieved", pf),
                ("q_over_p", q_mvar / p_mw if p_mw != 0 else float("nan")),
                ("q_target_mvar", self.k * p_mw),
            ),
        )


@dataclass(frozen=True)
class VoltageSetpoint:
    """A voltage set-point at the PCC: V_pcc = V_set (needs a Thevenin grid)."""

    v_set_pu: float
    kind: str = "v_set"

    def __post_init__(self) -> None:
        lo, hi = V_SET_RANGE
        if not (math.isfinite(self.v_set_pu) and lo <= self.v_set_pu <= hi):
            raise InputError(
                "v_set_pu", "value", self.v_set_pu, f"a voltage in [{lo:g}, {hi:g}] pu"
            )

    def needs_v(self) -> bool:
        return True

    def residual(self, pd: float, qd: float, v: float, s_mva: float) -> float:
        return v - self.v_set_pu

    def partials(self, pd: float, qd: float, v: float, s_mva: float) -> tuple[float, ...]:
        return (0.0, 0.0, 1.0, 0.0)

    def q_target_mvar(self, p_mw: float, v_pu: float) -> float:
        return float("nan")  # no Q is asked: whatever Q holds the voltage

    def describe(self) -> str:
        return f"V_pcc {self.v_set_pu:g} pu"

    def check(self, p_mw: float, q_mvar: float, v_pu: float, met_tol: float) -> ControlCheck:
        return ControlCheck(
            mode=self.kind,
            target=self.describe(),
            achieved=f"V_pcc {v_pu:.6f} pu",
            deviation=v_pu - self.v_set_pu,
            tol=met_tol,
            unit="pu",
            values=(("v_set_pu", self.v_set_pu), ("v_pcc_pu", v_pu)),
        )


@dataclass(frozen=True)
class Droop:
    """Q(V) droop at the PCC (module docstring): Q_d = Q_droop(V_pcc)."""

    v_set_pu: float
    slope_pct: float
    deadband_pu: float = 0.0
    q_ref_mvar: float = 1.0
    kind: str = "droop"

    def __post_init__(self) -> None:
        for name, value, (lo, hi), what in (
            ("v_set", self.v_set_pu, V_SET_RANGE, "a set-point voltage [pu]"),
            ("slope_pct", self.slope_pct, SLOPE_PCT_RANGE, "a slope [%]"),
            ("deadband_pu", self.deadband_pu, DEADBAND_RANGE, "a deadband [pu]"),
        ):
            if not (math.isfinite(value) and lo <= value <= hi):
                raise InputError("droop", name, value, f"{what} in [{lo:g}, {hi:g}]")
        if not (math.isfinite(self.q_ref_mvar) and self.q_ref_mvar > 0):
            raise InputError("droop_q_ref_mvar", "value", self.q_ref_mvar, "a positive Q [MVAr]")

    @property
    def s_pu(self) -> float:
        """The slope as the voltage change [pu] that moves Q through Q_ref."""
        return self.slope_pct / 100.0

    @property
    def eps_pu(self) -> float:
        """Smoothing width [pu of V]: the smoothed line is within DROOP_SMOOTH_MVAR of the exact
        one (the error Q_ref / s * eps / 2 is largest at a kink)."""
        return 2.0 * DROOP_SMOOTH_MVAR * self.s_pu / self.q_ref_mvar

    def needs_v(self) -> bool:
        return True

    def _knots(self) -> tuple[FloatArray, FloatArray]:
        """g(e) = sum_j c_j max(sigma_j e - a_j, 0): the deadband and the clip as four kinks."""
        db, s = self.deadband_pu, self.s_pu
        sigma = np.array([1.0, -1.0, 1.0, -1.0])
        a = np.array([db, db, db + s, db + s])
        return sigma, a

    def q_exact_mvar(self, v_pu: float) -> float:
        """The exact (piecewise-linear) droop line [MVAr], what the verdict judges against."""
        e = v_pu - self.v_set_pu
        db, s = self.deadband_pu, self.s_pu
        dz = math.copysign(max(abs(e) - db, 0.0), e)
        return -self.q_ref_mvar * max(-1.0, min(1.0, dz / s))

    def q_smooth_mvar(self, v_pu: float) -> tuple[float, float, float]:
        """The smoothed line and its first two derivatives in V [MVAr, MVAr/pu, MVAr/pu^2]."""
        sigma, a = self._knots()
        c = np.array([1.0, -1.0, -1.0, 1.0])
        e = v_pu - self.v_set_pu
        m, dm, d2m = _smooth_max(sigma * e - a, self.eps_pu)
        g = float(c @ m)
        dg = float(c @ (sigma * dm))
        d2g = float(c @ d2m)  # sigma^2 = 1
        f = -self.q_ref_mvar / self.s_pu
        return f * g, f * dg, f * d2g

    def residual(self, pd: float, qd: float, v: float, s_mva: float) -> float:
        return qd - self.q_smooth_mvar(v)[0] / s_mva

    def partials(self, pd: float, qd: float, v: float, s_mva: float) -> tuple[float, ...]:
        _, dq, d2q = self.q_smooth_mvar(v)
        return (0.0, 1.0, -dq / s_mva, -d2q / s_mva)

    def q_target_mvar(self, p_mw: float, v_pu: float) -> float:
        return self.q_exact_mvar(v_pu)

    def describe(self) -> str:
        return (
            f"Q(V) droop {self.slope_pct:g} % about {self.v_set_pu:g} pu "
            f"(deadband {self.deadband_pu:g} pu, Q_ref {self.q_ref_mvar:g} MVAr)"
        )

    def check(self, p_mw: float, q_mvar: float, v_pu: float, met_tol: float) -> ControlCheck:
        q_line = self.q_exact_mvar(v_pu)
        return ControlCheck(
            mode=self.kind,
            target=f"the droop line ({q_line:.4f} MVAr at V_pcc {v_pu:.4f} pu)",
            achieved=f"Q {q_mvar:.4f} MVAr at V_pcc {v_pu:.4f} pu",
            deviation=q_mvar - q_line,
            tol=met_tol,
            unit="MVAr",
            values=(
                ("v_set_pu", self.v_set_pu),
                ("slope_pct", self.slope_pct),
                ("deadband_pu", self.deadband_pu),
                ("q_ref_mvar", self.q_ref_mvar),
                ("v_pcc_pu", v_pu),
                ("q_target_mvar", q_line),
            ),
        )


def installed_q_ref_mvar(park: Park) -> float:
    """The default Q_ref of a droop: the sum of the turbines' q_max_mvar [MVAr]."""
    return float(np.sum(park.turbine_q_max_pu) * park.s_mva)


def check_mode_applies(park: Park, mode: Mode | None, solver: str = "ipm") -> None:
    """:class:`InputError` when the mode cannot be studied on this park or with this solver."""
    if mode is not None and mode.kind == "v_set" and not park.has_thevenin:
        raise InputError(
            "v_set_pu",
            "park",
            park.source,
            "a park whose grid responds: a Thevenin grid ([grid] s_sc_mva, x_over_r; "
            "docs/control-modes.md); on the infinite bus the PCC voltage is fixed",
        )
    # socp and ipopt write their own equations of eq. (1) (a Thevenin grid alone is refused by
    # their applies_to, so that windcli compare skips them); scp solves the problem's own
    # equations, but its QP subproblems need an objective with a diagonal Hessian, and a mode's
    # term p2 r(x)^2 couples P_d, Q_d (and V_pcc): refused here rather than failing inside SCP
    if mode is not None and solver != "ipm":
        raise InputError(
            "solver",
            "value",
            solver,
            "ipm with a control mode (scp's subproblems need an objective with a diagonal "
            "Hessian, which a mode's target term is not; docs/control-modes.md)",
        )


class ModeTarget(Extension):
    """The mode's additions to eq. (1): the term p2 r(x)^2 and, when ``hard``, the row r(x) = 0
    (no new variable). ``cols`` are the columns r depends on: P_d, Q_d [, V_pcc]."""

    def __init__(
        self, base: DispatchProblem, mode: Mode, p2: float, hard: bool, v_col: int | None
    ) -> None:
        lay = base.layout
        self.mode = mode
        self.p2 = p2
        self.m_eq = 1 if hard else 0
        self.pd, self.qd, self.s_mva = lay.pd, lay.qd, base.park.s_mva
        self.grid_v_pu = base.park.grid_v_pu
        self.v_col = v_col
        #: the voltage set-point's residual is (V_pcc - V_set) / |Z_th| [pu of power]: the
        #: reactive power that would correct the deviation through the grid impedance, so that
        #: p2 weighs a Q-equivalent in every mode (departure from eq. (1): its Q term is on Q)
        self.r_scale = 1.0
        if mode.kind == "v_set" and base.park.has_thevenin:
            self.r_scale = 1.0 / abs(base.park.thevenin_z_pu)
        cols = [lay.pd, lay.qd] + ([] if v_col is None else [v_col])
        self.cols = np.array(cols, dtype=np.int64)

    def v_pcc(self, x: FloatArray) -> float:
        return float(x[self.v_col]) if self.v_col is not None else self.grid_v_pu

    def r(self, x: FloatArray) -> tuple[float, FloatArray, float]:
        """r(x), its gradient on ``self.cols`` and d2r/dV2."""
        pd, qd, v = float(x[self.pd]), float(x[self.qd]), self.v_pcc(x)
        c = self.r_scale
        r = c * self.mode.residual(pd, qd, v, self.s_mva)
        dp, dq, dv, d2v = (c * d for d in self.mode.partials(pd, qd, v, self.s_mva))
        g = np.array([dp, dq] + ([] if self.v_col is None else [dv]))
        return r, g, d2v

    def objective(self, x: FloatArray) -> float:
        # eq. (1) with the Q term on the mode's residual: departure, module docstring
        r = self.r(x)[0]
        return self.p2 * r * r

    def gradient(self, x: FloatArray) -> tuple[IntArray, FloatArray]:
        r, g, _ = self.r(x)
        return self.cols, 2.0 * self.p2 * r * g

    def eq_values(self, x: FloatArray) -> FloatArray:
        return np.array([self.r(x)[0]])

    def eq_pattern(self) -> tuple[IntArray, IntArray]:
        return np.zeros(self.cols.size, dtype=np.int64), self.cols

    def eq_jacobian_values(self, x: FloatArray) -> FloatArray:
        return self.r(x)[1]

    def hessian_pattern(self) -> tuple[IntArray, IntArray]:
        k = self.cols.size
        return np.repeat(self.cols, k), np.tile(self.cols, k)

    def hessian_values(
        self, x: FloatArray, obj_factor: float, lam_eq: FloatArray, lam_ineq: FloatArray
    ) -> FloatArray:
        r, g, d2v = self.r(x)
        # obj_factor p2 (2 g g^T + 2 r H_r) + lam_r H_r; H_r has the V_pcc diagonal only
        block = 2.0 * obj_factor * self.p2 * np.outer(g, g)
        if self.v_col is not None:
            lam_r = float(lam_eq[0]) if self.m_eq else 0.0
            block[-1, -1] += (2.0 * obj_factor * self.p2 * r + lam_r) * d2v
        return block.ravel()


class ModeProblem(DispatchVariant[ModeTarget]):
    """The dispatch problem with a control mode's target (module docstring).

    ``base`` must be built with the Q weight p2 = 0 (:func:`mode_problem` does so): the
    extension :class:`ModeTarget` adds p2 r(x)^2 with the user's p2 (``weights``), and the
    equality r(x) = 0 when ``hard``.
    """

    def __init__(
        self,
        base: DispatchProblem,
        mode: Mode,
        weights: Weights,
        request: Request,
        *,
        hard: bool = True,
    ) -> None:
        if base.weights.p2 != 0.0:
            raise ValueError("the base problem of a control mode has no Q term (p2 = 0)")
        self.mode = mode
        self.hard = hard
        vi = base.prepared.pcc_free_index
        if mode.needs_v() and vi is None and mode.kind == "v_set":
            raise ValueError("v_set needs a Thevenin grid (check_mode_applies)")
        #: column of V_pcc in x, or None on an infinite bus (V_pcc = grid v, fixed)
        self.v_col = None if vi is None else base.layout.vm.start + vi
        # the user's weights (the base's p2 is 0); P as requested and Q the mode's target at it
        # (nan where it depends on V_pcc)
        target = ModeTarget(base, mode, weights.p2, hard, self.v_col)
        super().__init__(base, target, request=request, weights=weights)

    def v_pcc(self, x: FloatArray) -> float:
        return self.extension.v_pcc(x)

    def objective_terms(self, x: FloatArray) -> tuple[float, float, float]:
        """(p1 dP^2, p2 r^2, p3 sum L^2) of eq. (1) with the mode's Q term [pu^2]."""
        lay, w = self.base.layout, self.weights
        r = self.extension.r(x)[0]
        loss = x[lay.loss]
        return (
            float(w.p1 * (x[lay.pd] - self.base.p_total_pu) ** 2),
            float(w.p2 * r * r),
            float(w.p3 * loss @ loss),
        )


def mode_problem(
    park: Park,
    request: Request,
    weights: Weights,
    availability: Availability,
    mode: Mode,
    *,
    hard: bool = True,
) -> ModeProblem:
    """The dispatch problem of ``mode``: eq. (1) with the Q term on the mode's residual.

    ``request.q_mvar`` is not a target in a mode; the problem's request carries the Q the mode
    asks at the requested P (pf) or nan (v_set, droop: it depends on V_pcc).
    """
    base = dispatch_problem(
        park, Request(request.p_mw, 0.0), dataclasses.replace(weights, p2=0.0), availability
    )
    q = mode.q_target_mvar(request.p_mw, park.grid_v_pu) if mode.kind == "pf" else float("nan")
    return ModeProblem(base, mode, weights, Request(request.p_mw, q), hard=hard)


def mode_check(problem: ModeProblem, x: FloatArray, met_tol: float) -> ControlCheck:
    """The mode's target judged at ``x`` (PCC P, Q in MW, MVAr; V_pcc in pu)."""
    lay, s = problem.base.layout, problem.base.park.s_mva
    return problem.mode.check(float(x[lay.pd]) * s, float(x[lay.qd]) * s, problem.v_pcc(x), met_tol)


__all__ = [
    "HOLDS",
    "MET_TOL_MVAR",
    "MET_TOL_V_PU",
    "Droop",
    "Mode",
    "ModeProblem",
    "PowerFactor",
    "VoltageSetpoint",
    "check_mode_applies",
    "installed_q_ref_mvar",
    "mode_check",
    "mode_problem",
    "pf_slope",
]
