"""The verdict on a dispatch: is the request met, by how much is it missed, and which limit is
responsible.

The objective (1) is a penalty: a point can be optimal and still deliver less (or more) than the
system operator asked. The verdict says so in the user's units:

* ``request_met``: the PCC P and Q are within ``met_tol_mw`` / ``met_tol_mvar`` of the request
  (default 1 kW and 1 kVAr, :data:`MET_TOL_MW`);
* ``shortfall_p_mw``, ``shortfall_q_mvar``: delivered minus requested (signed: negative = less
  than asked);
* ``limits``: the limits (6)-(9) that stop the request being met, ranked by their marginal value:
  the bound multiplier of the KKT point, i.e. the decrease of eq. (1) [pu^2] per pu of relaxing
  that bound (MW and MVAr on the park base, V in pu, angle in rad). Only bounds that are active
  with a positive multiplier count; at a met request the list is empty. A binding branch rating
  (windcli/dispatch/variants/ratings.py) is the limit ``rating`` at the branch, its marginal per
  pu of the branch's current limit;
* ``binding``: every active limit (for the Binding column), with the same marginal.

For a point of local infeasibility (no operating point meets the limits) the limits are the
active bounds at the least-infeasible point, ranked by how much relaxing each would reduce the
infeasibility ||c(x)||^2 / 2 (the bound multipliers of that feasibility problem, J^T c).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from windcli.core.types import FloatArray

#: default tolerances of ``request_met`` [MW, MVAr]: 1 kW and 1 kVAr (the issue's default; the
#: metering class of a park's PCC is coarser than this)
MET_TOL_MW = 1e-3
MET_TOL_MVAR = 1e-3
#: a bound counts as active within this distance, in its own unit (MW, MVAr, pu, rad) after
#: conversion from pu; the IPM converges to ~1e-12 pu, SCP's interior QP solves ~1e-8 pu inside
ACTIVE_TOL = 1e-6
#: a multiplier below this fraction of the largest objective gradient entry counts as zero
#: (a degenerate active bound stops nothing)
MARGINAL_FLOOR = 1e-6

#: the paper's symbols, for the verdict line and the Binding column
LIMIT_LABELS = {
    "p_max": "Po",
    "p_min": "Pmin",
    "q_max": "Qmax",
    "q_min": "Qmin",
    "v_max": "Vmax",
    "v_min": "Vmin",
    "angle": "angle",
    "reserve": "reserve",  # dispatch --reserve-mw (windcli/dispatch/variants/reserve.py)
    # a branch's thermal rating (windcli/dispatch/variants/ratings.py): where is the branch's
    # name, bound its rating [MVA], the marginal per pu of its current limit I_max
    "rating": "rating",
}


@dataclass(frozen=True)
class Limit:
    """One active limit: which kind, where, its bound and its marginal value.

    ``bound`` is in MW (p_*), MVAr (q_*), pu (v_*), rad (angle) or MVA (rating: the branch's
    rating, sqrt(3) V_n I_max). ``marginal`` is the decrease of
    eq. (1) [pu^2] per pu of relaxing the bound (None where no multiplier is known).
    """

    kind: str
    where: str
    bound: float
    marginal: float | None

    @property
    def label(self) -> str:
        return LIMIT_LABELS[self.kind]

    def to_dict(self) -> dict[str, Any]:
        """{kind, where, bound, marginal}, its fields in order."""
        return asdict(self)


@dataclass(frozen=True)
class ControlCheck:
    """The operator's control mode at the PCC, judged (windcli/dispatch/variants/modes.py).

    Besides a (P, Q) request the operator may ask for P with a power factor, a PCC voltage or a
    Q(V) droop line instead of Q. ``deviation`` is achieved minus target in ``unit`` (MVAr for
    the power factor, as Q_d - tan(phi) P_d, and for the droop, as Q_d - Q_droop(V_pcc); pu for
    the voltage set-point, as V_pcc - V_set); ``met`` is ``|deviation| <= tol``.
    """

    mode: str  #: "pf", "v_set" or "droop"
    target: str  #: the target in words ("pf 0.95 lagging", "V_pcc 1.02 pu", ...)
    achieved: str  #: what the PCC shows ("pf 0.950000 lagging", "V_pcc 1.0194 pu", ...)
    deviation: float  #: achieved - target [unit]
    tol: float  #: met when |deviation| <= tol [unit]
    unit: str  #: "MVAr" or "pu"
    values: tuple[tuple[str, float], ...] = ()  #: the figures behind it, for the JSON

    @property
    def met(self) -> bool:
        return bool(np.isfinite(self.deviation) and abs(self.deviation) <= self.tol)

    def to_dict(self) -> dict[str, Any]:
        return {
            "mode": self.mode,
            "target": self.target,
            "achieved": self.achieved,
            "met": self.met,
            "deviation": _finite(self.deviation),
            "deviation_unit": self.unit,
            "tol": self.tol,
            **{k: _finite(v) for k, v in self.values},
        }


#: the three outcomes of a quantity (P, Q or a control mode's target)
OUTCOMES = ("met", "short", "over")

#: the limits that can hold a quantity below (short) or above (over) its target: a P or Q bound
#: of that direction, the network's (V, angle) and the reserve both ways. A Pmin cannot cause a
#: shortfall, nor Po an excess, nor a Q bound a deviation of P. A branch's rating caps the
#: current it carries, |S| / |V|: it can hold P below its target (a P shortfall) and |Q| below
#: its target either way (a Q shortfall, or an excess where the request absorbs Q and the
#: cable's charging or the current of P leaves less room), but never push P above it.
DIRECTIONS = {
    ("P", "short"): frozenset({"p_max", "v_max", "v_min", "angle", "reserve", "rating"}),
    ("P", "over"): frozenset({"p_min", "v_max", "v_min", "angle", "reserve"}),
    ("Q", "short"): frozenset({"q_max", "v_max", "v_min", "angle", "rating"}),
    ("Q", "over"): frozenset({"q_min", "v_max", "v_min", "angle", "rating"}),
}


@dataclass(frozen=True)
class Outcome:
    """One quantity of the request, judged: met, short (less delivered than asked, signed) or
    over (more delivered than asked, or a limit exceeded).

    ``deviation`` is delivered minus target in ``unit``; ``limits`` are the active limits that
    act in the direction of the deviation (:data:`DIRECTIONS`), most valuable first (empty
    when met); ``reason`` says why in words ("the wind allows no more", "every running turbine
    at Pmin", the loss trade-off of p3).
    """

    quantity: str  #: "P" or "Q"
    #: "setpoint", "limit", "setpoint+limit", "capped setpoint" (both, the limit the lower)
    #: (P); "setpoint" or a mode (Q)
    kind: str
    outcome: str  #: one of :data:`OUTCOMES`
    target: float  #: what eq. (1) tracks [unit]
    deviation: float  #: delivered - target [unit]
    tol: float  #: met within this [unit]
    unit: str
    limits: tuple[Limit, ...] = ()
    reason: str = ""

    @property
    def met(self) -> bool:
        return self.outcome == "met"

    def to_dict(self) -> dict[str, Any]:
        return {
            "quantity": self.quantity,
            "kind": self.kind,
            "outcome": self.outcome,
            "target": _finite(self.target),
            "deviation": _finite(self.deviation),
            "tol": self.tol,
            "unit": self.unit,
            "limits": [lim.to_dict() for lim in self.limits],
            "reason": self.reason,
        }

    def phrase(self) -> str:
        """'P 0.4132 MW over the request' / 'Q met' for the verdict line."""
        if self.outcome == "met":
            return f"{self.quantity} met"
        side = "below" if self.deviation < 0 else "above"
        what = "the limit" if self.kind in ("limit", "capped setpoint") else "the request"
        return f"{self.quantity} {abs(self.deviation):.4g} {self.unit} {side} {what}"


@dataclass(frozen=True)
class Verdict:
    """Whether the request is met, the signed shortfall, and the limits responsible."""

    request_met: bool
    shortfall_p_mw: float  #: delivered - requested [MW]
    shortfall_q_mvar: float  #: delivered - requested [MVAr]
    met_tol_mw: float
    met_tol_mvar: float
    limits: tuple[Limit, ...]  #: what stops the request being met, most valuable first
    binding: tuple[Limit, ...]  #: every active limit
    loss_weight: bool = False  #: p3 > 0: eq. (1) trades the deviation against the losses
    infeasible: bool = False  #: no operating point meets the limits
    hint: str = ""  #: what the user can try, when one thing clearly helps
    #: what the hint suggests, by name ("deload_search": the search of sec. II-C); :meth:`line`
    #: names its Python function (:data:`SUGGESTIONS`), or the CLI's flag for it (``flags``)
    suggest: str = ""
    #: the control mode's target instead of Q (None: a (P, Q) request). With a mode,
    #: ``request_met`` is P met and the mode's target met, and ``shortfall_q_mvar`` is measured
    #: against the mode's Q target at the delivered point (nan for the voltage set-point, which
    #: asks no Q)
    control: ControlCheck | None = None
    #: P and Q (or the control mode's target) each judged: met, short or over
    p: Outcome | None = None
    q: Outcome | None = None

    @property
    def outcomes(self) -> tuple[Outcome, ...]:
        return tuple(o for o in (self.p, self.q) if o is not None)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "request_met": self.request_met,
            "shortfall_p_mw": _finite(self.shortfall_p_mw),
            "shortfall_q_mvar": _finite(self.shortfall_q_mvar),
            "met_tol_mw": self.met_tol_mw,
            "met_tol_mvar": self.met_tol_mvar,
            "limits": [lim.to_dict() for lim in self.limits],
            "p": None if self.p is None else self.p.to_dict(),
            "q": None if self.q is None else self.q.to_dict(),
        }
        if self.control is not None:
            out["control"] = self.control.to_dict()
        return out

    def line(self, flags: Mapping[str, str] | None = None) -> str:
        """One sentence for the terminal. ``flags`` maps Python parameters to the command-line
        flags that set them (windcli/cli/params.py): a suggestion then names the flag the user
        types (``try --deload-search``) instead of the parameter (``try deload_search=True``)."""
        if self.control is not None:
            return self._control_line(self.control)
        if self.infeasible:
            return "request not met: no operating point meets the limits" + (
                f"; cannot meet {_group(self.limits)}" if self.limits else ""
            )
        if not (np.isfinite(self.shortfall_p_mw) and np.isfinite(self.shortfall_q_mvar)):
            return "request not met: no set-points (the solve failed)"
        if self.request_met:
            return (
                f"request met (within {_kw(self.met_tol_mw)} and {_kvar(self.met_tol_mvar)})"
                + "".join(f"; {o.quantity}: {o.reason}" for o in self.outcomes if o.reason)
            )
        parts = []
        for o in self.outcomes:
            if o.met:
                continue
            text = f"{o.quantity} {o.outcome}: {abs(o.deviation):.4g} {o.unit} " + (
                "below" if o.deviation < 0 else "above"
            )
            text += " the limit" if o.kind in ("limit", "capped setpoint") else " the request"
            # the verdict's limits (a variant may add its own rows: reserve, machine) that act
            # in this direction
            kinds = DIRECTIONS[(o.quantity, o.outcome)]
            acting = tuple(lim for lim in self.limits if lim.kind in kinds)
            if acting:
                text += f", limited by {_group(acting)}"
            if o.reason:
                text += f" ({o.reason})"
            parts.append(text)
        return "request not met: " + "; ".join(parts) + self._hint_text(flags)

    def _hint_text(self, flags: Mapping[str, str] | None) -> str:
        if not self.hint or (self.p is not None and self.hint == self.p.reason):
            return ""  # said in P's outcome
        if not self.suggest:
            return f" ({self.hint})"
        names = self.suggest.split(",")
        ways = [(flags or {}).get(n) or SUGGESTIONS[n] for n in names]
        return f" ({self.hint}: try {' or '.join(ways)})"

    def _control_line(self, c: ControlCheck) -> str:
        """The sentence of a control mode: P and the mode's target, met or not."""
        if self.infeasible:
            return f"request not met: no operating point meets the limits and {c.target}" + (
                f"; cannot meet {_group(self.limits)}" if self.limits else ""
            )
        if not np.isfinite(self.shortfall_p_mw):
            return "request not met: no set-points (the solve failed)"
        if self.request_met:
            return (
                f"request met: P within {1e3 * self.met_tol_mw:g} kW, {c.achieved} "
                f"(target {c.target}, within {c.tol:g} {c.unit})"
            )
        missed = []
        if abs(self.shortfall_p_mw) > self.met_tol_mw:
            side = "below" if self.shortfall_p_mw < 0 else "above"
            missed.append(f"{abs(self.shortfall_p_mw):.4g} MW {side} the request")
        if not c.met:
            missed.append(f"{c.achieved} against {c.target} ({c.deviation:+.4g} {c.unit})")
        else:
            missed.append(f"{c.achieved} (target {c.target} met)")
        text = "request not met: " + "; ".join(missed)
        if self.limits:
            text += f"; limited by {_group(self.limits)}"
        if self.loss_weight:
            text += "; the loss weight p3 trades the deviation against the losses"
        return text + (f" ({self.hint})" if self.hint else "")


def _finite(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def _kw(mw: float) -> str:
    return f"{1e3 * mw:.4g} kW"


def _kvar(mvar: float) -> str:
    return f"{1e3 * mvar:.4g} kVAr"


def _group(limits: tuple[Limit, ...], most: int = 4) -> str:
    """'Pmin at WT02, WT04; Vmax at MV' - limits grouped by kind in rank order."""
    groups: dict[str, list[str]] = {}
    for lim in limits:
        groups.setdefault(lim.label, []).append(lim.where)
    out = []
    for label, places in groups.items():
        shown = ", ".join(places[:most]) + (
            f" and {len(places) - most} more" if len(places) > most else ""
        )
        out.append(f"{label} at {shown}")
    return "; ".join(out)


_AT_PMIN = "every running turbine at Pmin"
_AT_PO = "every running turbine at Po: the wind allows no more"

#: a suggestion's name -> how a Python user runs it (the CLI maps the name to its flag)
SUGGESTIONS = {
    "deload_search": "windcli.dispatch.variants.deload.dispatch_with_deload_search",
    "allow_stop": "windcli.dispatch.variants.startstop.dispatch_with_start_stop",
}


def _hint(limits: tuple[Limit, ...], shortfall_p_mw: float, n_running: int) -> str:
    """A hint when every running turbine sits at the same P limit, or none runs."""
    if n_running == 0:
        return "every turbine is stopped: no available power (wind outside cut-in..cut-out?)"
    at = {k: {lim.where for lim in limits if lim.kind == k} for k in ("p_min", "p_max")}
    if n_running and len(at["p_min"]) == n_running and shortfall_p_mw > 0:
        return _AT_PMIN
    if n_running and len(at["p_max"]) == n_running and shortfall_p_mw < 0:
        return _AT_PO
    return ""


def _directed(quantity: str, side: str, ranked: list[Limit]) -> tuple[Limit, ...]:
    """The ranked limits with a positive marginal that act on ``quantity`` in ``side``."""
    kinds = DIRECTIONS[(quantity, side)]
    return tuple(lim for lim in ranked if lim.kind in kinds and (lim.marginal or 0.0) > 0.0)


def _p_outcome(
    dp: float,
    *,
    p_kind: str,
    target_mw: float,
    tol_mw: float,
    ranked: list[Limit],
    n_running: int,
    loss_weight: bool,
) -> Outcome:
    """P judged against its kind (windcli/dispatch/problem.py, Request): a set-point is met
    within the tolerance either way; a limit is met at or below it where the wind allows no
    more (every running turbine at Po), and over above it."""
    at_po = {lim.where for lim in ranked if lim.kind == "p_max"}
    # every running turbine at Po, or none running (no wind: cut-in..cut-out, Po = 0)
    wind_limited = len(at_po) >= n_running
    if not np.isfinite(dp):
        return Outcome("P", p_kind, "short", target_mw, dp, tol_mw, "MW")
    if dp > tol_mw:
        side = "over"
    elif dp < -tol_mw and not (p_kind == "limit" and wind_limited):
        side = "short"
    else:
        side = "met"
    reason = ""
    if side == "met" and dp < -tol_mw:  # a limit, below it where the wind allows no more
        reason = f"{abs(dp):.4g} MW below the limit: the wind allows no more" + (
            " (every turbine stopped)" if n_running == 0 else ""
        )
    elif side == "met" and loss_weight and abs(dp) > 1e-6:
        reason = (
            f"{_kw(abs(dp))} {'below' if dp < 0 else 'above'} the target: the loss weight p3 "
            "of eq. (1) trades it against the losses"
        )
    limits: tuple[Limit, ...] = () if side == "met" else _directed("P", side, ranked)
    if side != "met" and not reason:
        reason = _hint(limits, dp, n_running)
        if loss_weight and not reason:
            reason = "the loss weight p3 trades the deviation against the losses"
    return Outcome("P", p_kind, side, target_mw, dp, tol_mw, "MW", limits, reason)


def _q_outcome(
    dq: float, *, kind: str, target: float, tol: float, unit: str, ranked: list[Limit]
) -> Outcome:
    if not np.isfinite(dq):
        return Outcome("Q", kind, "short", target, dq, tol, unit)
    side = "over" if dq > tol else "short" if dq < -tol else "met"
    limits = () if side == "met" else _directed("Q", side, ranked)
    return Outcome("Q", kind, side, target, dq, tol, unit, limits)


def assess(
    *,
    pcc_p_mw: float,
    pcc_q_mvar: float,
    request_p_mw: float,
    request_q_mvar: float,
    active: list[Limit],
    met_tol_mw: float = MET_TOL_MW,
    met_tol_mvar: float = MET_TOL_MVAR,
    loss_weight: bool = False,
    infeasible: bool = False,
    n_running: int = 0,
    control: ControlCheck | None = None,
    p_kind: str = "setpoint",
) -> Verdict:
    """The verdict of a point: ``active`` are its active limits with their marginal values;
    ``n_running`` the number of running turbines (for the hint); ``p_kind`` the request's P
    kind (:attr:`~windcli.dispatch.problem.Request.kind`).

    Each quantity is met, short or over (:class:`Outcome`); the request is met when both are.
    With a control mode (``control``), ``request_q_mvar`` is the mode's Q target at the point
    (nan for the voltage set-point) and Q's outcome is the mode's target's.
    """
    dp = pcc_p_mw - request_p_mw
    dq = pcc_q_mvar - request_q_mvar
    ranked = sorted(active, key=lambda lim: -(lim.marginal or 0.0))
    finite = bool(np.isfinite(dp) and (np.isfinite(dq) or control is not None))
    p_out = _p_outcome(
        float(dp),
        p_kind=p_kind,
        target_mw=request_p_mw,
        tol_mw=met_tol_mw,
        ranked=ranked,
        n_running=n_running,
        loss_weight=loss_weight,
    )
    if control is None:
        q_out = _q_outcome(
            float(dq),
            kind="setpoint",
            target=request_q_mvar,
            tol=met_tol_mvar,
            unit="MVAr",
            ranked=ranked,
        )
    else:
        q_out = _q_outcome(
            float(control.deviation),
            kind=control.mode,
            target=float("nan"),
            tol=control.tol,
            unit=control.unit,
            ranked=ranked,
        )
    met = finite and not infeasible and p_out.met and q_out.met
    if met:
        limits: tuple[Limit, ...] = ()
    elif infeasible:
        limits = tuple(ranked)
    else:
        limits = tuple(lim for lim in ranked if any(lim in o.limits for o in (p_out, q_out)))
    hint = "" if (met or infeasible or not finite) else _hint(limits, float(dp), n_running)
    suggest = ""
    if hint == _AT_PMIN:  # an excess no Q split removes (no losses are burnt to come closer)
        hint, suggest = "deload deeper or stop turbines", "deload_search,allow_stop"
    return Verdict(
        request_met=met,
        control=control,
        shortfall_p_mw=float(dp),
        shortfall_q_mvar=float(dq),
        met_tol_mw=met_tol_mw,
        met_tol_mvar=met_tol_mvar,
        limits=limits,
        binding=tuple(active),
        loss_weight=loss_weight and not met and not infeasible,
        infeasible=infeasible,
        hint=hint,
        suggest=suggest,
        p=p_out if finite and not infeasible else None,
        q=q_out if finite and not infeasible else None,
    )


def active_limits(
    problem: Any,
    x: FloatArray,
    marginal_lower: FloatArray,
    marginal_upper: FloatArray,
) -> list[Limit]:
    """The active bounds (6)-(9) of ``problem`` (a DispatchProblem) at ``x``, named.

    ``marginal_lower`` / ``marginal_upper`` are per variable (the multiplier of each bound, in
    eq. (1)'s pu^2 per pu; ignored where the bound is inactive). Variables whose two bounds
    coincide (a stopped turbine's P = Q = 0) are states, not limits, and are left out.
    """
    park, lay = problem.park, problem.layout
    base = park.s_mva
    lo, hi = problem.x_lower, problem.x_upper
    bus_of_free = [park.bus_names[k] for k in problem.free]
    segments = (  # (slice, kind below, kind above, names, unit factor from pu)
        (lay.va, "angle", "angle", bus_of_free, 1.0),
        (lay.vm, "v_min", "v_max", bus_of_free, 1.0),
        (lay.pg, "p_min", "p_max", park.turbine_names, base),
        (lay.qg, "q_min", "q_max", park.turbine_names, base),
    )
    out: list[Limit] = []
    for sl, kind_lo, kind_hi, names, unit in segments:
        xs, los, his = x[sl], lo[sl], hi[sl]
        fixed = his - los <= ACTIVE_TOL / unit
        at_lo = np.flatnonzero(~fixed & np.isfinite(los) & ((xs - los) * unit <= ACTIVE_TOL))
        at_hi = np.flatnonzero(~fixed & np.isfinite(his) & ((his - xs) * unit <= ACTIVE_TOL))
        zl, zu = marginal_lower[sl], marginal_upper[sl]
        for idx, kind, bounds, z in ((at_lo, kind_lo, los, zl), (at_hi, kind_hi, his, zu)):
            out.extend(
                Limit(kind, names[i], float(bounds[i] * unit), _finite(float(z[i])))
                for i in idx.tolist()
            )
    return out


def objective_marginals(
    problem: Any, x: FloatArray, z_lower: FloatArray, z_upper: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Bound multipliers of eq. (1) with the degenerate ones (below :data:`MARGINAL_FLOOR` of
    the largest objective gradient entry) set to zero."""
    floor = MARGINAL_FLOOR * float(np.max(np.abs(problem.gradient(x)), initial=0.0))
    zl = np.where(np.abs(z_lower) > floor, z_lower, 0.0)
    zu = np.where(np.abs(z_upper) > floor, z_upper, 0.0)
    return zl, zu


def infeasibility_marginals(problem: Any, x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Bound multipliers of min ||c(x)||^2 / 2 over the bounds: how much relaxing each bound
    would reduce the infeasibility at a least-infeasible point (J^T c, split by sign)."""
    g = problem.eq_jacobian(x).T @ problem.eq_constraints(x)
    return np.maximum(g, 0.0), np.maximum(-g, 0.0)
