"""What the park can offer at the grid connection: the P-Q chart at the PCC (docs/capability.md).

For a PCC active power P the chart gives the least and the largest PCC reactive power the park can
deliver within every turbine's P range (6), its Q capability ((7): the paper's box, or the DFIG
machine capability of :mod:`windcli.turbine.capability`) and the voltage and angle limits (8)-(9),
with the collection grid's losses and reactive consumption in the power flow (2)-(5). Each end is
one AC optimal power flow, solved by our interior point method::

    minimise  +-Q_d    subject to  (2)-(9) of the dispatch problem,  P_d = P
                                   [machine capability h(P_i, Q_i, V_i) <= 0 per turbine]

The network part is :class:`~windcli.dispatch.problem.DispatchProblem` as it stands, extended
(windcli/optimize/compose.py) by :class:`ChartTarget`: its equalities, bounds and Hessian are
used, its objective (1) is replaced; the machine capability rows are
:class:`~windcli.capability.machine.MachineConstraints`. The deliverable range of
P is found first by two more solves (maximise and minimise P_d, Q free).

With the box capability and no reserve the chart's problems are solved many at once: the range
solves of every grid voltage in one call of the batched interior point method, every interior
point's ends in another (windcli/capability/chart_batch.py; :func:`_ends_batched`); the machine
capability, a reserve and ``batched=False`` solve each end alone (:func:`_ends_serial`). A
point's ``solve_time_s`` is then its blocks' shares of the batched calls' wall time.

The binding limit at each end is read from the multipliers: each active bound or capability
inequality is a :class:`Limit` (``kind``: p_max, p_min, q_max, q_min, v_max, v_min, angle;
``where``: the turbine or bus; ``marginal``: how much the end of the chart moves per unit of that
limit, MVAr per MW, MVAr, pu or rad), ranked by its marginal.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

# the machine-capability dispatch lives in windcli/capability/machine.py; its entry point is
# still importable from here (windcli/cli/dispatch.py imports it so)
from windcli.capability.machine import WIDE_Q, MachineConstraints, machine_arrays
from windcli.core.errors import InputError
from windcli.core.status import SolverStatus
from windcli.core.types import FloatArray, IntArray
from windcli.dispatch.problem import DispatchProblem, Layout, Request, Weights
from windcli.dispatch.variants.ratings import (
    RATING_TOL,
    HeldRatings,
    RatedDispatchProblem,
    RatingsArg,
    check_ratings,
    enforced,
    rated_branches,
    rating_limits,
    unrated,
    with_ratings,
)
from windcli.dispatch.variants.reserve import ReserveProblem
from windcli.dispatch.variants.variant import DispatchLike
from windcli.network.park import Park
from windcli.optimize.compose import ExtendedProblem, Extension
from windcli.optimize.ipm.interface import IPMOptions
from windcli.optimize.ipm.serial import solve_ipm
from windcli.optimize.nlp import NonlinearProgram
from windcli.resource.availability import Availability, park_fleet
from windcli.turbine.capability import LIMITS, CapabilityArrays

Q_CAPABILITIES = ("box", "machine")

#: a multiplier above this (in the units of :attr:`Limit.marginal`) marks an active limit: the
#: interior point method ends with inactive multipliers of the order of its barrier parameter
#: (< 1e-9 at tol = 1e-10), active ones are O(1e-3..1)
ACTIVE_MARGINAL = 1e-6

#: starts tried for each end of the chart (docs/capability.md, "Local optima"): the previous
#: point's solution (warm) and the turbines' P filled farthest-first (q_min) or nearest-first
#: (q_max); "far", "near" and "cold" (the problem's own initial point) may be added
STARTS = ("warm", "heuristic", "cold")


@dataclass(frozen=True)
class Limit:
    """One active limit at an end of the chart (the verdict's {kind, where, bound, marginal})."""

    kind: str  #: p_max, p_min, q_max, q_min, v_max, v_min, angle, reserve, rating
    where: str  #: the turbine, bus or (rating) branch name
    bound: float  #: the limit's value [MW, MVAr, pu, rad or (rating) MVA]
    #: d(chart end)/d(limit) [MVAr per MW, per MVAr, per pu, per rad or per MVA of rating]
    marginal: float
    detail: str = ""  #: the machine limit (stator_current, rotor_current, rotor_voltage) or 'box'

    def as_dict(self) -> dict[str, Any]:
        """Its fields in order, ``detail`` only where there is one (written out, not
        ``dataclasses.asdict``, whose deep copy was 0.4 s of the ROWP chart's JSON: 16,000
        limits)."""
        out: dict[str, Any] = {
            "kind": self.kind,
            "where": self.where,
            "bound": self.bound,
            "marginal": self.marginal,
        }
        if self.detail:
            out["detail"] = self.detail
        return out


@dataclass(frozen=True)
class EndPoint:
    """One solved end (q_min or q_max) of a chart point."""

    status: SolverStatus
    message: str
    q_mvar: float
    limits: tuple[Limit, ...]
    iterations: int
    solve_time_s: float
    x: FloatArray = field(repr=False)
    p_turbine_mw: FloatArray = field(repr=False)
    q_turbine_mvar: FloatArray = field(repr=False)
    #: the most loaded rated branch at this end: its loading [% of its rating] and name (nan
    #: and "" where the park rates none or the solve failed)
    max_loading_pct: float = float("nan")
    max_loading_branch: str = ""


@dataclass(frozen=True)
class ChartPoint:
    """The chart at one (grid voltage, PCC active power). ``None`` where it cannot be delivered."""

    v_grid_pu: float
    p_mw: float
    q_min_mvar: float | None
    q_max_mvar: float | None
    limit_q_min: Limit | None
    limit_q_max: Limit | None
    limits_q_min: tuple[Limit, ...] = ()
    limits_q_max: tuple[Limit, ...] = ()
    reason: str | None = None
    iterations: int = 0  #: both ends together
    solve_time_s: float = 0.0  #: both ends together [s]
    #: the most loaded rated branch at each end [% of its rating] and its name (nan and ""
    #: where the park rates none or the point is not delivered; docs/capability.md, "Branch
    #: ratings")
    max_loading_pct_q_min: float = float("nan")
    max_loading_branch_q_min: str = ""
    max_loading_pct_q_max: float = float("nan")
    max_loading_branch_q_max: str = ""

    @property
    def delivered(self) -> bool:
        return self.q_min_mvar is not None and self.q_max_mvar is not None

    @property
    def max_loading_pct(self) -> float:
        """The larger of the two ends' most loaded branch [% of its rating] (nan: none)."""
        ends = [v for v in (self.max_loading_pct_q_min, self.max_loading_pct_q_max) if v == v]
        return max(ends) if ends else float("nan")

    def as_dict(self) -> dict[str, Any]:
        return {
            "v_grid_pu": self.v_grid_pu,
            "p_mw": self.p_mw,
            "q_min_mvar": self.q_min_mvar,
            "q_max_mvar": self.q_max_mvar,
            "limit_q_min": None if self.limit_q_min is None else self.limit_q_min.as_dict(),
            "limit_q_max": None if self.limit_q_max is None else self.limit_q_max.as_dict(),
            "limits_q_min": [lim.as_dict() for lim in self.limits_q_min],
            "limits_q_max": [lim.as_dict() for lim in self.limits_q_max],
            "reason": self.reason,
            "iterations": self.iterations,
            "solve_time_s": self.solve_time_s,
            "max_loading_pct_q_min": _finite(self.max_loading_pct_q_min),
            "max_loading_branch_q_min": self.max_loading_branch_q_min or None,
            "max_loading_pct_q_max": _finite(self.max_loading_pct_q_max),
            "max_loading_branch_q_max": self.max_loading_branch_q_max or None,
        }


def _finite(v: float) -> float | None:
    """``v``, None where it is nan (JSON has no nan)."""
    return None if not np.isfinite(v) else float(v)


@dataclass(frozen=True)
class PRange:
    """The PCC active power the park can deliver at one grid voltage [MW]."""

    v_grid_pu: float
    p_min_mw: float | None
    p_max_mw: float | None
    q_at_p_min_mvar: float | None
    q_at_p_max_mvar: float | None
    reason: str | None = None

    @property
    def ok(self) -> bool:
        return self.p_min_mw is not None and self.p_max_mw is not None


@dataclass(frozen=True)
class CapabilityChart:
    """The PCC P-Q chart of a park for one availability and several grid voltages."""

    park_name: str
    q_capability: str
    availability_source: str
    wind_ms: tuple[float, ...] | None
    available_mw: tuple[float, ...]
    installed_mw: float  #: sum of the turbines' rated power (P_b,inst of the grid codes)
    v_grid_pu: tuple[float, ...]
    ranges: tuple[PRange, ...]
    points: tuple[ChartPoint, ...]
    solver: str = "ipm"
    total_time_s: float = 0.0
    reserve_mw: float = 0.0  #: headroom kept below the available power [MW]
    #: the branch ratings: "enforce" (every point within them), "ignore" (the paper's problem,
    #: the loading still reported) or "none" (the park rates no branch)
    ratings: str = "none"
    #: the rated branches whose rows the chart's problems carry (constraint generation: those
    #: some end of the chart overloaded without them; docs/capability.md, "Branch ratings")
    rows_for: tuple[str, ...] = ()

    def points_at(self, v_grid_pu: float) -> tuple[ChartPoint, ...]:
        return tuple(p for p in self.points if p.v_grid_pu == v_grid_pu)

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "park": self.park_name,
            "q_capability": self.q_capability,
            "availability_source": self.availability_source,
        }
        if self.wind_ms is not None:
            out["wind_ms"] = list(self.wind_ms)
        out["available_mw"] = list(self.available_mw)
        out["installed_mw"] = self.installed_mw
        out["reserve_mw"] = self.reserve_mw
        out["solver"] = self.solver
        out["ratings"] = self.ratings
        out["rating_rows_for"] = list(self.rows_for)
        out["ranges"] = [dataclasses.asdict(r) for r in self.ranges]
        out["points"] = [p.as_dict() for p in self.points]
        return out

    def csv_rows(self) -> list[dict[str, Any]]:
        """A row per chart point, and one per grid voltage at which nothing can be delivered
        (no P range: null values and the reason)."""
        rows = []
        for r in self.ranges:
            if not r.ok:
                rows.append(
                    {
                        "v_grid_pu": r.v_grid_pu,
                        "p_mw": "",
                        "q_min_mvar": "",
                        "q_max_mvar": "",
                        "limit_q_min": "",
                        "limit_q_max": "",
                        "reason": r.reason or "no deliverable P range",
                        **_loading_cells(None),
                    }
                )
        for p in self.points:
            rows.append(
                {
                    "v_grid_pu": p.v_grid_pu,
                    "p_mw": p.p_mw,
                    "q_min_mvar": "" if p.q_min_mvar is None else p.q_min_mvar,
                    "q_max_mvar": "" if p.q_max_mvar is None else p.q_max_mvar,
                    "limit_q_min": _limit_text(p.limit_q_min),
                    "limit_q_max": _limit_text(p.limit_q_max),
                    "reason": p.reason or "",
                    **_loading_cells(p),
                }
            )
        return rows


def _loading_cells(p: ChartPoint | None) -> dict[str, Any]:
    """The CSV's loading columns of a point (empty where there is no loading)."""
    if p is None:
        return dict.fromkeys(LOADING_COLUMNS, "")
    vals = (
        p.max_loading_pct_q_min,
        p.max_loading_branch_q_min,
        p.max_loading_pct_q_max,
        p.max_loading_branch_q_max,
    )
    return {
        k: ("" if isinstance(v, float) and not np.isfinite(v) else v)
        for k, v in zip(LOADING_COLUMNS, vals, strict=True)
    }


#: the CSV's columns of the most loaded rated branch at each end
LOADING_COLUMNS = (
    "max_loading_pct_q_min",
    "max_loading_branch_q_min",
    "max_loading_pct_q_max",
    "max_loading_branch_q_max",
)


def _limit_text(lim: Limit | None) -> str:
    if lim is None:
        return ""
    detail = f" ({lim.detail})" if lim.detail and lim.detail != "box" else ""
    return f"{lim.kind}@{lim.where}{detail}"


# ------------------------------------------------------------------------------------------
# The NLPs
# ------------------------------------------------------------------------------------------


class ChartTarget(Extension):
    """The chart's additions: the objective sense * y in place of eq. (1) and, for a Q end, the
    row P_d - P = 0. ``y`` is Q_d (``target = "q"``) or P_d (``target = "p"``, the range
    solves)."""

    replaces_objective = True

    def __init__(self, layout: Layout, target: str, sense: float, p_pu: float) -> None:
        self.sense = float(sense)
        self.p_pu = float(p_pu)
        self.pd = layout.pd
        self.col = layout.qd if target == "q" else layout.pd
        self.m_eq = 1 if target == "q" else 0
        self._grad = (np.array([self.col]), np.array([self.sense]))

    def objective(self, x: FloatArray) -> float:
        return self.sense * float(x[self.col])

    def gradient(self, x: FloatArray) -> tuple[IntArray, FloatArray]:
        return self._grad

    def eq_values(self, x: FloatArray) -> FloatArray:
        return np.array([x[self.pd] - self.p_pu])

    def eq_pattern(self) -> tuple[IntArray, IntArray]:
        return np.zeros(1, dtype=np.int64), np.array([self.pd])

    def eq_jacobian_values(self, x: FloatArray) -> FloatArray:
        return np.ones(1)


class ChartProblem(ExtendedProblem[NonlinearProgram, ChartTarget]):
    """min sense * y  s.t. the dispatch constraints (2)-(9), [P_d = P], [machine capability].

    ``y`` is Q_d (``target = "q"``, with P_d fixed at ``p_pu``) or P_d (``target = "p"``, the
    range solves): :class:`ChartTarget` on the dispatch problem (or its reserve variant),
    itself extended by the machine capability rows when ``machine`` is given (the
    linear objective leaves the constraints' curvature alone in the Hessian).
    """

    def __init__(
        self,
        base: DispatchLike,
        machine: MachineConstraints | None,
        target: str,
        sense: float,
        p_pu: float = 0.0,
    ) -> None:
        self.dispatch = base
        self.machine = machine
        self.target = target
        inner: NonlinearProgram = base if machine is None else ExtendedProblem(base, machine)
        super().__init__(inner, ChartTarget(base.layout, target, sense, p_pu))

    @property
    def sense(self) -> float:
        return self.extension.sense

    @property
    def p_pu(self) -> float:
        return self.extension.p_pu

    @property
    def layout(self) -> Layout:
        return self.dispatch.layout


# ------------------------------------------------------------------------------------------
# Building the problems for a park
# ------------------------------------------------------------------------------------------


@dataclass
class ChartModel:
    """The network problem at one grid voltage and, optionally, the machine capability.

    ``base`` is the problem the chart's ends solve: :attr:`network` (eqs. (2)-(9), or its
    reserve variant) or that with the rating rows of the branches in ``held``
    (windcli/dispatch/variants/ratings.py, ``with_ratings``: the dispatch's rows)."""

    base: DispatchLike
    machine: MachineConstraints | None
    _reactance: FloatArray | None = None
    held: tuple[int, ...] = ()

    def problem(self, target: str, sense: float, p_pu: float = 0.0) -> ChartProblem:
        return ChartProblem(self.base, self.machine, target, sense, p_pu)

    @property
    def network(self) -> DispatchProblem | ReserveProblem:
        """The problem under the rating rows (``base`` itself where it has none)."""
        net = unrated(self.base)
        assert isinstance(net, DispatchProblem | ReserveProblem)
        return net

    def holding(self, held: Iterable[int]) -> ChartModel:
        """This model with the rating rows of the rated branches ``held`` (indices into the
        park's branches; none: the network problem itself)."""
        h = tuple(sorted(int(k) for k in held))
        # the machine capability's rows go on top of these (ChartProblem): the rows' form is
        # that of a problem with general inequalities where there is a machine
        base = with_ratings(self.network, HeldRatings(h), inequalities=self.machine is not None)
        return dataclasses.replace(self, base=base, held=h)

    def lift(self, x: FloatArray | None) -> FloatArray | None:
        """A point of :attr:`network` (or of this model with other rows) as a point of
        ``base``: the network's variables, the rows' loadings at their start."""
        if x is None:
            return None
        xn = np.asarray(x)[..., : self.network.n]
        if isinstance(self.base, RatedDispatchProblem):
            if xn.ndim == 2:  # one lift per start (their var_start takes one point)
                return np.stack([self.base.lift(row) for row in xn])
            return self.base.lift(xn)
        return xn

    def loading_pct(self, x: FloatArray) -> FloatArray | None:
        """Each branch's loading [% of its rating] at the point ``x`` of ``base`` (nan: not
        rated; None: the park rates none): the dispatch's ``branch_loading_pct``."""
        from windcli.dispatch.solve import branch_loading_pct

        if self.base.park.branch_rating_mva is None:
            return None
        return branch_loading_pct(self.base, self.base.voltage(np.asarray(x)))

    @property
    def reactance_to_grid(self) -> FloatArray:
        """Driving-point reactance Im Z_ii of each turbine bus seen from the grid bus [pu]:
        how far a turbine's current travels through the collection grid."""
        if self._reactance is None:
            import scipy.sparse.linalg as spla

            base = self.base
            y = sp.csc_matrix(base.adm.ybus[base.free][:, base.free])
            pos = np.full(base.park.n_bus, -1)
            pos[base.free] = np.arange(base.free.size)
            cols = pos[base.park.turbine_bus]
            z = np.zeros(base.park.n_turbine)
            ok = cols >= 0
            if np.any(ok):
                rhs = np.zeros((base.free.size, int(ok.sum())), dtype=complex)
                rhs[cols[ok], np.arange(int(ok.sum()))] = 1.0
                sol = spla.splu(y).solve(rhs)
                z[ok] = sol[cols[ok], np.arange(int(ok.sum()))].imag
            self._reactance = z
        return self._reactance

    def heuristic_start(self, p_inj_pu: float, sense: float, far_first: bool) -> FloatArray:
        """A start with the turbines' P filled from Pmin towards Po, farthest (or nearest)
        turbine first, until their sum is ``p_inj_pu``, and every Q at the end of its range
        that the objective pushes towards; the network state from the power flow (the batch
        of one of :meth:`heuristic_starts`)."""
        return self.heuristic_starts([p_inj_pu], [sense], [far_first])[0]

    def heuristic_starts(
        self, p_inj_pu: Sequence[float], sense: Sequence[float], far_first: Sequence[bool]
    ) -> FloatArray:
        """:meth:`heuristic_start` for k starts at once, (k, n): the fills over a leading axis
        of starts and their power flows in one batched Newton solve
        (:func:`~windcli.network.powerflow.solve_power_flow_batch`; the serial solves of the
        chart's starts were 0.15 s of the paper park's 0.64 s chart, 100 starts, in a profile)."""
        base = self.base
        p_inj = np.asarray(p_inj_pu, dtype=float).reshape(-1)
        sg = np.asarray(sense, dtype=float).reshape(-1)
        far = np.asarray(far_first, dtype=bool).reshape(-1)
        k = p_inj.size
        lo, hi = base.p_min_pu, base.p_max_pu
        x_grid = self.reactance_to_grid
        order = np.where(far[:, None], np.argsort(-x_grid)[None, :], np.argsort(x_grid)[None, :])
        room = (hi - lo)[order]  # (k, turbines) in each start's filling order
        need = np.maximum(p_inj - float(lo.sum()), 0.0)
        fill = np.clip(need[:, None] - (np.cumsum(room, axis=1) - room), 0.0, room)
        pg = np.tile(lo, (k, 1))
        rows = np.arange(k)[:, None]
        pg[rows, order] += fill
        park = base.park
        q_box = np.where(sg[:, None] < 0, park.turbine_q_max_pu, park.turbine_q_min_pu)
        if self.machine is not None:
            from windcli.turbine.capability import q_range

            mc = self.machine
            for j in range(k):  # per start: q_range takes one operating point per turbine
                rng = q_range(mc.arr, mc.alpha * pg[j], 1.0)
                q_m = rng.q_max_pu if sg[j] < 0 else rng.q_min_pu
                q_box[j] = np.where(np.isfinite(q_m), 0.9 * q_m, 0.0) / mc.alpha
        qg = 0.999 * q_box
        net = self.network
        if not isinstance(net, DispatchProblem):  # a variant: its own lift of each state
            xs = np.stack([net.state_from_injections(pg[j], qg[j]) for j in range(k)])
        else:
            xs = _states_from_injections(net, pg, qg)
        out = self.lift(xs)
        assert out is not None
        return out


def _states_from_injections(base: DispatchProblem, pg: FloatArray, qg: FloatArray) -> FloatArray:
    """:meth:`DispatchProblem.state_from_injections` for k injections (k, turbines) at once:
    the power flows in one batched Newton solve (each case what the serial solve gives, to
    rounding), a case that does not converge at the flat start, as there."""
    from windcli.network.powerflow import solve_power_flow_batch

    lay = base.layout
    k = pg.shape[0]
    x = np.zeros((k, lay.n))
    x[:, lay.pg], x[:, lay.qg] = pg, qg
    s_spec = np.zeros((k, base.net.n_bus), dtype=complex)
    np.add.at(s_spec, (np.arange(k)[:, None], base.park.turbine_bus[None, :]), pg + 1j * qg)
    pf = solve_power_flow_batch(base.power_flow, s_spec)
    ok = pf.converged[:, None]
    x[:, lay.va] = np.where(ok, pf.theta_rad[:, base.free], 0.0)
    x[:, lay.vm] = np.where(ok, pf.v_pu[:, base.free], 1.0)
    base.prepared.complete_state(x)
    return x


def build_chart_model(
    park: Park,
    availability: Availability,
    v_grid_pu: float,
    q_capability: str = "box",
    machine: tuple[CapabilityArrays, FloatArray] | None = None,
    reserve_mw: float = 0.0,
) -> ChartModel:
    """The problem data at grid voltage ``v_grid_pu``: the park with that grid set-point and,
    for ``q_capability = "machine"``, wide Q bounds (7) and the capability inequalities."""
    if q_capability not in Q_CAPABILITIES:
        raise InputError("q_capability", "value", q_capability, f"one of {Q_CAPABILITIES}")
    changes: dict[str, Any] = {"grid_v_pu": float(v_grid_pu)}
    if q_capability == "machine":
        arr, s_machine = machine if machine is not None else machine_arrays(park, availability)
        wide = WIDE_Q * s_machine / park.s_mva
        changes["turbine_q_min_pu"] = -wide
        changes["turbine_q_max_pu"] = wide
    p = dataclasses.replace(park, **changes)
    network = DispatchProblem(
        p, Request(0.0, 0.0), Weights(0.0, 0.0, 0.0), availability.p_max_mw, availability.p_min_mw
    )
    base = ReserveProblem(network, reserve_mw) if reserve_mw > 0.0 else network
    mc = None
    if q_capability == "machine":
        mc = MachineConstraints(base, arr, s_machine)
    return ChartModel(base, mc)


# ------------------------------------------------------------------------------------------
# Reading the binding limits
# ------------------------------------------------------------------------------------------


def active_limits(model: ChartModel, res: Any) -> tuple[Limit, ...]:
    """Every active bound and capability inequality of a solved end, ranked by its marginal."""
    base = model.base
    park, lay = base.park, base.layout
    s = park.s_mva
    x = np.asarray(res.x)
    zl = np.asarray(res.z_lower)
    zu = np.asarray(res.z_upper)
    out: list[Limit] = []

    def add(
        z: FloatArray,
        sl: slice,
        kind: str,
        names: Sequence[str],
        scale: float,
        value: FloatArray,
        unit_scale: float,
        detail: str = "",
    ) -> None:
        zz = z[sl] * scale
        for i in np.flatnonzero(zz > ACTIVE_MARGINAL):
            out.append(
                Limit(kind, names[int(i)], float(value[i] * unit_scale), float(zz[i]), detail)
            )

    # the objective is pu of Q_d; a bound in pu of P or Q moves it by z pu per pu = MVAr per
    # MW/MVAr; a voltage bound by z pu per pu = z * s MVAr per pu; an angle bound likewise per rad
    tn = park.turbine_names
    bus_free = [park.bus_names[i] for i in base.free]
    lo, hi = base.x_lower, base.x_upper
    add(zu, lay.pg, "p_max", tn, 1.0, hi[lay.pg], s)
    add(zl, lay.pg, "p_min", tn, 1.0, lo[lay.pg], s)
    if model.machine is None:
        add(zu, lay.qg, "q_max", tn, 1.0, hi[lay.qg], s, "box")
        add(zl, lay.qg, "q_min", tn, 1.0, lo[lay.qg], s, "box")
    add(zu, lay.vm, "v_max", bus_free, s, hi[lay.vm], 1.0)
    add(zl, lay.vm, "v_min", bus_free, s, lo[lay.vm], 1.0)
    add(zu, lay.va, "angle", bus_free, s, hi[lay.va], 1.0, "upper")
    add(zl, lay.va, "angle", bus_free, s, lo[lay.va], 1.0, "lower")
    net = model.network
    reserve = net.reserve_mw if isinstance(net, ReserveProblem) else 0.0
    if reserve > 0.0 and zl.size > lay.n and zl[lay.n] > ACTIVE_MARGINAL:
        # the reserve's slack at 0: sum(Po - P) = R binds; z is pu of the objective per pu
        out.append(Limit("reserve", "park", float(reserve), float(zl[lay.n]), "sum(Po - P) >= R"))
    lam_ineq = np.asarray(res.lam_ineq, dtype=float)
    if model.machine is not None and np.size(lam_ineq):
        # the machine's rows come after the base's (ChartProblem): the rating rows in their
        # inequality form, where the chart holds ratings
        at = base.m_ineq
        nu = lam_ineq[at : at + model.machine.m].reshape(-1, 6)
        # h is in machine pu of Q: relaxing it by e moves the objective nu e (park pu), i.e.
        # nu * s_park / s_machine MVAr per MVAr (alpha = s_park / s_machine)
        marg = nu * model.machine.alpha[:, None]
        q = x[lay.qg] * s
        for i, k in zip(*np.nonzero(marg > ACTIVE_MARGINAL), strict=True):
            kind = "q_max" if k < 3 else "q_min"
            out.append(Limit(kind, tn[i], float(q[i]), float(marg[i, k]), LIMITS[k % 3]))
    # a rated branch at its rating (the dispatch's reading of the rows' multipliers): its
    # marginal is the objective's change [pu] per pu of I_max, i.e. MVAr per MVA of rating
    for lim in rating_limits(base, x, zu, ACTIVE_MARGINAL, lam_ineq):
        out.append(Limit(lim.kind, lim.where, lim.bound, float(lim.marginal or 0.0)))
    out.sort(key=lambda lim: -lim.marginal)
    return tuple(out)


# ------------------------------------------------------------------------------------------
# The chart
# ------------------------------------------------------------------------------------------


def _start_point(
    model: ChartModel, name: str, sense: float, x_warm: FloatArray | None, p_inj_pu: float
) -> FloatArray | None:
    """The start ``name`` of an end: "warm" the given point, "cold" None (the problem's own
    initial point), else a heuristic fill: farthest-first for q_min (the grid's reactive
    consumption grows with the distance the current travels), nearest-first for q_max."""
    if name == "warm":
        return x_warm
    if name == "cold":
        return None
    far = name == "far" or (name == "heuristic" and sense > 0)
    return model.heuristic_start(p_inj_pu, sense, far_first=far)


def _start_points(
    curves: Sequence[_Curve], todo: Sequence[tuple[_Key, str]]
) -> list[FloatArray | None]:
    """:func:`_start_point` (no warm one) of each (end, start name), the heuristic fills of
    each curve in one :meth:`ChartModel.heuristic_starts` call."""
    out: list[FloatArray | None] = [None] * len(todo)
    for c, cv in enumerate(curves):
        at = [j for j, ((ck, _, _), name) in enumerate(todo) if ck == c and name != "cold"]
        if not at:
            continue
        keys = [todo[j] for j in at]
        sense = [k[2] for k, _ in keys]
        far = [n == "far" or (n == "heuristic" and k[2] > 0) for k, n in keys]
        xs = cv.model.heuristic_starts([cv.p_inj_pu[k[1]] for k, _ in keys], sense, far)
        for j, x0 in zip(at, xs, strict=True):
            out[j] = x0
    return out


def _solve_multistart(
    model: ChartModel,
    prob: ChartProblem,
    options: IPMOptions,
    x_warm: FloatArray | None,
    p_inj_pu: float,
    starts: Sequence[str],
    cold_tried: bool = False,
) -> tuple[Any, int, float]:
    """Solve from each start; keep the best successful point (the least objective).

    Returns the best result (or the last failure), the iterations and the time of all starts.
    While no start has succeeded, a failed start is followed once by the problem's own initial
    point (cold), unless ``cold_tried`` (the caller has solved it alone already).
    """
    best = None
    last = None
    its = 0
    t = 0.0
    tried_cold = cold_tried
    for name in starts:
        x0 = _start_point(model, name, prob.sense, x_warm, p_inj_pu)
        res = solve_ipm(prob, options, x0=x0)
        its += res.iterations
        t += res.solve_time_s
        last = res
        if not res.status.success and not tried_cold and best is None:
            tried_cold = True
            res = solve_ipm(prob, options)
            its += res.iterations
            t += res.solve_time_s
            last = res
        if res.status.success and (best is None or res.objective < best.objective):
            best = res
    return (best if best is not None else last), its, t


def _end_point(model: ChartModel, res: Any, its: int, t: float) -> EndPoint:
    """The chart's end from a solve ``res`` (an IPMResult or a ChartSolve), with the
    iterations and time of all its starts."""
    base = model.base
    lay, s = base.layout, base.park.s_mva
    x = np.asarray(res.x)
    pct, branch = most_loaded(model, x) if res.status.success else (float("nan"), "")
    return EndPoint(
        status=res.status,
        message=res.message,
        q_mvar=float(x[lay.qd] * s),
        limits=active_limits(model, res) if res.status.success else (),
        iterations=its,
        solve_time_s=t,
        x=x,
        p_turbine_mw=x[lay.pg] * s,
        q_turbine_mvar=x[lay.qg] * s,
        max_loading_pct=pct,
        max_loading_branch=branch,
    )


#: loadings this close to the largest [% of a rating] are ties (a held rating is met to about
#: 1e-9 %: "no end more than 1.1e-9 % over" on the ROWP, docs/capability.md)
LOADING_TIE_PCT = 1e-6


def most_loaded(model: ChartModel, x: FloatArray | None) -> tuple[float, str]:
    """The most loaded rated branch at the point ``x`` of ``model.base``: its loading [% of its
    rating] and name; (nan, "") where the park rates none. Of branches loaded within
    :data:`LOADING_TIE_PCT` of the largest (several held at their rating) the first in the
    park's order is named, so that round-off does not choose (it did: on the ROWP's chart,
    where up to a dozen turbine transformers sit at 100 %, the same chart split between two
    processes named other ties at 18 ends)."""
    pct = None if x is None else model.loading_pct(x)
    if pct is None or not np.any(np.isfinite(pct)):
        return float("nan"), ""
    top = float(np.nanmax(pct))
    with np.errstate(invalid="ignore"):
        k = int(np.flatnonzero(pct >= top - LOADING_TIE_PCT)[0])
    return top, model.base.park.branch_names[k]


def _over(model: ChartModel, x: FloatArray | None) -> set[int]:
    """The rated branches over their rating at the point ``x`` of ``model.base`` (above
    ``RATING_TOL`` of it, as the dispatch's ``overloaded``)."""
    pct = None if x is None else model.loading_pct(x)
    if pct is None:
        return set()
    with np.errstate(invalid="ignore"):
        return {int(k) for k in np.flatnonzero(pct > 100.0 * (1.0 + RATING_TOL))}


def _end(
    model: ChartModel,
    prob: ChartProblem,
    options: IPMOptions,
    x0: FloatArray | None,
    p_inj_pu: float,
    starts: Sequence[str] = STARTS,
) -> EndPoint:
    res, its, t = _solve_multistart(model, prob, options, x0, p_inj_pu, starts)
    return _end_point(model, res, its, t)


def batchable(model: ChartModel) -> bool:
    """True where the batched interior point method takes the chart's problems: the box
    capability (7) without reserve (windcli/capability/chart_batch.py says why)."""
    return model.machine is None and isinstance(model.network, DispatchProblem)


#: an end of one chart curve: (curve, point, sense)
_Key = tuple[int, int, float]


def _solve_jobs(
    models: Sequence[ChartModel],
    jobs: Sequence[tuple[int, float, float, FloatArray | None]],
    options: IPMOptions,
) -> list[Any]:
    """The Q ends (model, sense, p_pu, start) of the chart's grid voltages in one batched
    call. A block the batch hands back (it would need the restoration phase, which is not
    batched) is marked ``restoration_needed`` (:func:`_settle` decides whether the serial
    method solves it)."""
    from windcli.capability.chart_batch import solve_chart_batch

    return list(solve_chart_batch([m.base for m in models], "q", jobs, options))


def _settle(
    curves: Sequence[_Curve],
    runs: dict[_Key, list[Any]],
    starts_of: dict[_Key, list[FloatArray | None]],
    options: IPMOptions,
    alone: set[tuple[_Key, int]],
) -> None:
    """Of an end none of whose blocks succeeded, the blocks that needed the restoration
    phase are solved again by the serial method from their own start (its iterations and
    time include the batch's; each (end, block) so solved is added to ``alone``). Where
    another start of the end succeeded they are left failed: a failed start of a multi-start
    (measured on a 70-turbine array: these serial solves took a fifth of the chart's time, and
    the ends kept were the other starts' anyway)."""
    for key, rs in runs.items():
        if any(r.status.success for r in rs):
            continue
        c, i, sense = key
        for k, r in enumerate(rs):
            if getattr(r, "restoration_needed", False):
                prob = curves[c].model.problem("q", sense, curves[c].p_pu[i])
                res = solve_ipm(prob, options, x0=starts_of[key][k])
                rs[k] = dataclasses.replace(
                    res,
                    iterations=res.iterations + r.iterations,
                    solve_time_s=res.solve_time_s + r.solve_time_s,
                )
                alone.add((key, k))


@dataclass(frozen=True)
class RangeSolve:
    """The two range solves at one grid voltage."""

    p_range: PRange
    x_low: FloatArray | None
    x_high: FloatArray | None
    limits_low: tuple[Limit, ...] = ()
    limits_high: tuple[Limit, ...] = ()
    #: the most loaded rated branch at the least and the largest P_d [%, name]
    loading_low: tuple[float, str] = (float("nan"), "")
    loading_high: tuple[float, str] = (float("nan"), "")


def _low_starts(model: ChartModel) -> tuple[FloatArray | None, ...]:
    """The least P_d wastes the most power in losses: nonconvex (the losses grow with |Q|
    either way), so it is solved from the initial point and from every turbine at Pmin with
    all Q absorbed and with all Q delivered; the best is kept."""
    p_low = float(np.sum(model.base.p_min_pu))
    absorbed, delivered = model.heuristic_starts([p_low, p_low], [+1.0, -1.0], [True, True])
    return (None, absorbed, delivered)


def p_range(model: ChartModel, options: IPMOptions | None = None) -> RangeSolve:
    """The deliverable PCC P at this grid voltage (two solves: max and min P_d, Q free)."""
    opt = options or IPMOptions()
    hi = solve_ipm(model.problem("p", -1.0), opt)
    lo_prob = model.problem("p", +1.0)
    return _range_solve(model, hi, [solve_ipm(lo_prob, opt, x0=x0) for x0 in _low_starts(model)])


def p_ranges_batched(models: Sequence[ChartModel], options: IPMOptions) -> list[RangeSolve]:
    """:func:`p_range` at each grid voltage (:func:`batchable` models of one park), the four
    solves of every voltage in one batched call, each block the serial solve from its start.
    A block that needs the restoration phase (not batched) is solved by the serial method,
    unless it is a start of the least P_d and another start of it succeeded (as
    :func:`_settle` does for the chart's ends: on the 74-turbine ROWP five of the twelve
    blocks needed it, another start had succeeded at every voltage, and their serial solves,
    1.3 s of a 7.7 s command, all ended failed or with a larger P_d)."""
    from windcli.capability.chart_batch import solve_chart_batch

    jobs: list[tuple[int, float, float, FloatArray | None]] = []
    for c, model in enumerate(models):
        jobs.append((c, -1.0, 0.0, None))
        jobs.extend((c, +1.0, 0.0, x0) for x0 in _low_starts(model))
    out: list[Any] = solve_chart_batch([m.base for m in models], "p", jobs, options)
    low_ok = [any(r.status.success for r in out[4 * c + 1 : 4 * c + 4]) for c in range(len(models))]
    for k, r in enumerate(out):
        if r.restoration_needed and not (k % 4 and low_ok[k // 4]):
            c, sense, _, x0 = jobs[k]
            alone = solve_ipm(models[c].problem("p", sense), options, x0=x0)
            out[k] = dataclasses.replace(alone, iterations=alone.iterations + r.iterations)
    return [_range_solve(m, out[4 * c], out[4 * c + 1 : 4 * c + 4]) for c, m in enumerate(models)]


def _range_solve(model: ChartModel, hi: Any, lo_runs: Sequence[Any]) -> RangeSolve:
    """The range from the largest-P_d solve and the least-P_d solves (the first successful one
    with the least P_d is kept)."""
    base = model.base
    lay, s = base.layout, base.park.s_mva
    v = base.park.grid_v_pu
    lo = None
    for r in lo_runs:
        if lo is None or (
            r.status.success and (not lo.status.success or r.objective < lo.objective)
        ):
            lo = r
    assert lo is not None
    if not (hi.status.success and lo.status.success):
        bad = hi if not hi.status.success else lo
        reason = f"no operating point found at this grid voltage: {bad.status}: {bad.message}"
        return RangeSolve(PRange(v, None, None, None, None, reason), None, None)
    # the multipliers of max/min P_d are in pu of P per unit of the limit: MW per MW, ...
    return RangeSolve(
        PRange(
            v,
            float(lo.x[lay.pd] * s),
            float(hi.x[lay.pd] * s),
            float(lo.x[lay.qd] * s),
            float(hi.x[lay.qd] * s),
        ),
        np.asarray(lo.x),
        np.asarray(hi.x),
        active_limits(model, lo),
        active_limits(model, hi),
        most_loaded(model, np.asarray(lo.x)),
        most_loaded(model, np.asarray(hi.x)),
    )


def installed_mw(park: Park) -> float:
    return float(sum(park_fleet(park).rated_power_mw.tolist()))


def _check_requested(ranges: Sequence[PRange], p_mw: Sequence[float]) -> None:
    """:class:`InputError` for a requested PCC P outside every voltage's deliverable range."""
    ok = [r for r in ranges if r.ok]
    if ok:
        lo_all = min(r.p_min_mw for r in ok if r.p_min_mw is not None)
        hi_all = max(r.p_max_mw for r in ok if r.p_max_mw is not None)
        tol = 1e-9 * max(1.0, abs(hi_all))
        for p in p_mw:
            if not (np.isfinite(p) and lo_all - tol <= p <= hi_all + tol):
                raise InputError(
                    "p_mw",
                    "value",
                    p,
                    f"a PCC active power the park can deliver: {lo_all:.6g} .. {hi_all:.6g} MW "
                    "(at the given grid voltages and availability)",
                )


@dataclass(frozen=True)
class _Curve:
    """The interior points of one grid voltage's chart: their PCC P [pu] in increasing order
    and the turbines' total injection for the heuristic starts [pu]."""

    model: ChartModel
    rs: RangeSolve
    p_pu: list[float]
    p_inj_pu: list[float]
    senses: tuple[float, ...] = (+1.0, -1.0)  #: the ends solved (both, or one solved again)
    #: an end solved again with more rating rows: each point's answer without them (its warm
    #: start, in place of the neighbour's, and in the batch a start of its own)
    own: tuple[FloatArray, ...] = ()

    def own_start(self, i: int) -> FloatArray | None:
        """Point ``i``'s earlier answer as a start of :attr:`model` (None: there is none)."""
        return self.model.lift(self.own[i]) if self.own else None

    def chains(self) -> tuple[tuple[float, list[int], FloatArray | None], ...]:
        """(sense, order, first warm start): each end follows its own curve from the range end
        it grows out of: the q_min ends upwards from the least P (whose point absorbs), the
        q_max ends downwards from the largest P (continuation: the warm start is the neighbour
        on that side)."""
        idx = list(range(len(self.p_pu)))
        lift = self.model.lift  # the range may have been solved with fewer rating rows
        both = ((+1.0, idx, lift(self.rs.x_low)), (-1.0, idx[::-1], lift(self.rs.x_high)))
        return tuple(c for c in both if c[0] in self.senses)


def _ends_serial(
    curve: _Curve, opt: IPMOptions, warm_start: bool, starts: Sequence[str]
) -> dict[tuple[int, float], EndPoint]:
    """Each end by the serial method, one after the other along its chain, from every start
    (the warm one the neighbour's solution)."""
    model = curve.model
    ends: dict[tuple[int, float], EndPoint] = {}
    for sense, order, x_first in curve.chains():
        x_prev = x_first if warm_start else None
        for i in order:
            prob = model.problem("q", sense, curve.p_pu[i])
            x_warm = curve.own_start(i) if curve.own else x_prev
            end_pt = _end(model, prob, opt, x_warm, curve.p_inj_pu[i], starts)
            ends[(i, sense)] = end_pt
            if warm_start and end_pt.status.success:
                x_prev = end_pt.x
    return ends


def _ends_batched(
    curves: Sequence[_Curve], opt: IPMOptions, warm_pass: bool, starts: Sequence[str]
) -> list[dict[tuple[int, float], EndPoint]]:
    """Every end of every curve (one per grid voltage) by the batched method: one call for
    every start but the warm one (all independent, all voltages together); with
    ``warm_pass`` a second call for the warm start of each q_min end from its neighbour's best
    of the first (the chain's first from the range solve), as the serial chain takes it but
    from the first call's best (docs/capability.md, "Batched": on the ROWP it lowered 12
    q_min ends by up to 0.024 MVAr, to the serial chart's, at about 1.35x the time, so it is
    off by default; the q_max ends, one optimum where measured, get no warm block). The best
    successful block of each end is kept. An end none of whose blocks succeeded is solved
    again by the serial multi-start from its neighbour's best (today's path, whose cold retry
    it then also gets), from the starts not yet solved alone by :func:`_settle` (the serial
    solve from one start gives the same result twice: on the paper park's chart at three
    voltages the one undelivered point's end was solved alone six times, three of them
    again from a start of the first three)."""
    models = [cv.model for cv in curves]
    keys: list[_Key] = [
        (c, i, sense)
        for c, cv in enumerate(curves)
        for sense, order, _ in cv.chains()
        for i in order
    ]
    cold_starts = list(dict.fromkeys(n for n in starts if n != "warm"))
    runs: dict[_Key, list[Any]] = {k: [] for k in keys}
    starts_of: dict[_Key, list[FloatArray | None]] = {k: [] for k in keys}
    names_of: dict[_Key, list[str]] = {k: [] for k in keys}
    alone: set[tuple[_Key, int]] = set()

    def run(todo: list[tuple[_Key, str]], x0s: list[FloatArray | None]) -> None:
        pairs = zip(todo, x0s, strict=True)
        jobs = [(k[0], k[2], curves[k[0]].p_pu[k[1]], x0) for (k, _), x0 in pairs]
        for (k, name), x0, r in zip(todo, x0s, _solve_jobs(models, jobs, opt), strict=True):
            runs[k].append(r)
            starts_of[k].append(x0)
            names_of[k].append(name)
        _settle(curves, runs, starts_of, opt, alone)

    first = [(k, name) for k in keys for name in cold_starts]
    own = [(k, "own") for k in keys if curves[k[0]].own]  # an end solved again: its answer
    x_own = [curves[k[0]].own_start(k[1]) for k, _ in own]
    run(first + own, _start_points(curves, first) + x_own)
    best = {k: _best(rs) for k, rs in runs.items()}
    warm_from: dict[_Key, FloatArray | None] = {}
    for c, cv in enumerate(curves):
        for sense, order, x_first in cv.chains():
            x_prev = x_first
            for i in order:
                # an end solved again: its own earlier answer, as the serial chain takes it
                warm_from[(c, i, sense)] = cv.own_start(i) if cv.own else x_prev
                b = best[(c, i, sense)]
                x_prev = b.x if b is not None else x_prev
    if warm_pass and "warm" in starts:
        lows = [k for k in keys if k[2] > 0]  # the q_min ends: the local optima are theirs
        run([(k, "warm") for k in lows], [warm_from[k] for k in lows])
    ends: list[dict[tuple[int, float], EndPoint]] = [{} for _ in curves]
    for k in keys:
        c, i, sense = k
        model, b = models[c], _best(runs[k])
        its = sum(r.iterations for r in runs[k])
        t = sum(r.solve_time_s for r in runs[k])
        done = {names_of[k][j] for j in range(len(runs[k])) if (k, j) in alone}
        rest = [n for n in starts if n not in done]
        if b is None and rest:  # nothing settled: the serial multi-start
            prob = model.problem("q", sense, curves[c].p_pu[i])
            res, its2, t2 = _solve_multistart(
                model, prob, opt, warm_from[k], curves[c].p_inj_pu[i], rest, "cold" in done
            )
            ends[c][(i, sense)] = _end_point(model, res, its + its2, t + t2)
        elif b is None:  # every start solved alone already: its last failure
            ends[c][(i, sense)] = _end_point(model, runs[k][-1], its, t)
        else:
            ends[c][(i, sense)] = _end_point(model, b, its, t)
    return ends


def _best(results: Sequence[Any]) -> Any:
    """The successful result with the least objective (the first of equals), or None."""
    best = None
    for r in results:
        if r.status.success and (best is None or r.objective < best.objective):
            best = r
    return best


@dataclass(frozen=True)
class _Plan:
    """One grid voltage's chart before its ends are solved: the PCC powers [MW], the points
    settled without a solve (outside the range, at its ends), and the curve of the others."""

    v: float
    targets: list[float]
    fixed: dict[int, ChartPoint]
    solve_at: list[int]
    curve: _Curve | None


def _plan(model: ChartModel, rs: RangeSolve, p_mw: Sequence[float] | None, n_points: int) -> _Plan:
    """The chart points at one grid voltage (its range solve ``rs`` done): which are settled
    by the range solves and which need their two ends solved."""
    r = rs.p_range
    v = model.base.park.grid_v_pu
    s = model.base.park.s_mva
    if not r.ok:
        ps = list(p_mw) if p_mw is not None else []
        none = {
            j: ChartPoint(v, float(p), None, None, None, None, reason=r.reason)
            for j, p in enumerate(ps)
        }
        return _Plan(v, [float(p) for p in ps], none, [], None)
    assert r.p_min_mw is not None and r.p_max_mw is not None
    if p_mw is not None:
        targets = sorted(float(p) for p in p_mw)
    else:
        targets = [float(p) for p in np.linspace(r.p_min_mw, r.p_max_mw, n_points)]
    lay = model.base.layout
    loss_lo = loss_hi = 0.0
    if rs.x_low is not None and rs.x_high is not None:
        loss_lo = float(rs.x_low[lay.pg].sum() - rs.x_low[lay.pd])
        loss_hi = float(rs.x_high[lay.pg].sum() - rs.x_high[lay.pd])
    span = r.p_max_mw - r.p_min_mw
    edge = 1e-9 * max(1.0, abs(r.p_max_mw))
    fixed: dict[int, ChartPoint] = {}
    solve_at: list[int] = []
    for j, p in enumerate(targets):
        if p < r.p_min_mw - edge or p > r.p_max_mw + edge:
            fixed[j] = ChartPoint(
                v,
                p,
                None,
                None,
                None,
                None,
                reason=f"outside the deliverable range at this grid voltage: "
                f"{r.p_min_mw:.6g} .. {r.p_max_mw:.6g} MW",
            )
            continue
        at_end = (p_mw is None and (j == 0 or j == len(targets) - 1)) or span <= edge
        if at_end or abs(p - r.p_min_mw) <= edge or abs(p - r.p_max_mw) <= edge:
            # the end of the range: the feasible set is the one point of the range solve
            top = abs(p - r.p_max_mw) <= abs(p - r.p_min_mw)
            q = r.q_at_p_max_mvar if top else r.q_at_p_min_mvar
            lims = rs.limits_high if top else rs.limits_low
            first = lims[0] if lims else None
            ld, name = rs.loading_high if top else rs.loading_low
            fixed[j] = ChartPoint(
                v, p, q, q, first, first, lims, lims, None, 0, 0.0, ld, name, ld, name
            )
            continue
        solve_at.append(j)

    # the turbines' total injection for the heuristic starts: P plus the losses,
    # interpolated between those of the two range ends
    p_bottom = float(r.p_min_mw)
    p_inj = [
        (1 - (targets[j] - p_bottom) / span) * loss_lo
        + (targets[j] - p_bottom) / span * loss_hi
        + targets[j] / s
        for j in solve_at
    ]
    curve = _Curve(model, rs, [targets[j] / s for j in solve_at], p_inj)
    return _Plan(v, targets, fixed, solve_at, curve if solve_at else None)


def _assemble(plan: _Plan, got: dict[tuple[int, float], EndPoint]) -> list[ChartPoint]:
    """The chart points of one grid voltage from its plan and its solved ends."""
    v = plan.v
    ends = {(plan.solve_at[i], sense): e for (i, sense), e in got.items()}
    points: list[ChartPoint] = []
    for j, p in enumerate(plan.targets):
        if j in plan.fixed:
            points.append(plan.fixed[j])
            continue
        lo_end, hi_end = ends[(j, +1.0)], ends[(j, -1.0)]
        its = lo_end.iterations + hi_end.iterations
        tsolve = lo_end.solve_time_s + hi_end.solve_time_s
        if not (lo_end.status.success and hi_end.status.success):
            bad = lo_end if not lo_end.status.success else hi_end
            which = "q_min" if bad is lo_end else "q_max"
            points.append(
                ChartPoint(
                    v,
                    p,
                    None,
                    None,
                    None,
                    None,
                    reason=f"{which}: {bad.status}: {bad.message}",
                    iterations=its,
                    solve_time_s=tsolve,
                )
            )
            continue
        points.append(
            ChartPoint(
                v_grid_pu=v,
                p_mw=p,
                q_min_mvar=lo_end.q_mvar,
                q_max_mvar=hi_end.q_mvar,
                limit_q_min=lo_end.limits[0] if lo_end.limits else None,
                limit_q_max=hi_end.limits[0] if hi_end.limits else None,
                limits_q_min=lo_end.limits,
                limits_q_max=hi_end.limits,
                iterations=its,
                solve_time_s=tsolve,
                max_loading_pct_q_min=lo_end.max_loading_pct,
                max_loading_branch_q_min=lo_end.max_loading_branch,
                max_loading_pct_q_max=hi_end.max_loading_pct,
                max_loading_branch_q_max=hi_end.max_loading_branch,
            )
        )
    return points


def _ranges(
    models: Sequence[ChartModel], use_batch: Sequence[bool], opt: IPMOptions, at: Sequence[int]
) -> list[RangeSolve]:
    """The range solves of the grid voltages ``at``: the batchable ones in one batched call,
    the others by :func:`p_range`."""
    in_batch = [k for k in at if use_batch[k]]
    batch = dict(zip(in_batch, p_ranges_batched([models[k] for k in in_batch], opt), strict=True))
    return [batch[k] if k in batch else p_range(models[k], opt) for k in at]


def _ranges_held(
    models: list[ChartModel], use_batch: Sequence[bool], opt: IPMOptions, rated: bool
) -> tuple[list[ChartModel], list[RangeSolve]]:
    """The range solves, with the rated branches held by constraint generation (as the
    dispatch's ``hold_ratings``, over the chart: one set of rows for every grid voltage, so
    that their problems stay one batch): solved without rows, then the voltages whose range
    ends overload a branch again with the rows of every branch so far overloaded, until none
    is. A range end that holds every rating is one of the problem with the rows too."""
    solves = _ranges(models, use_batch, opt, range(len(models)))
    held: set[int] = set()
    for _ in range(rated_branches(models[0].base.park).size if rated and models else 0):
        over = [
            _over(m, rs.x_low) | _over(m, rs.x_high) for m, rs in zip(models, solves, strict=True)
        ]
        new = set().union(*over) - held
        if not new:
            break
        held |= new
        models = [m.holding(held) for m in models]
        redo = [k for k, o in enumerate(over) if o]
        for k, rs in zip(redo, _ranges(models, use_batch, opt, redo), strict=True):
            solves[k] = rs
    return models, solves


def _solve_curves(
    items: Sequence[tuple[int, _Curve]],
    use_batch: Sequence[bool],
    opt: IPMOptions,
    warm_start: bool,
    batch_warm: bool,
    starts: Sequence[str],
) -> list[dict[tuple[int, float], EndPoint]]:
    """The ends of the curves ``items`` ((grid voltage, curve)): the batchable voltages' in one
    batched call (:func:`_ends_batched`), the others by :func:`_ends_serial`."""
    out: list[dict[tuple[int, float], EndPoint]] = [{} for _ in items]
    together = [j for j, (k, _) in enumerate(items) if use_batch[k]]
    solved = _ends_batched([items[j][1] for j in together], opt, warm_start and batch_warm, starts)
    for j, e in zip(together, solved, strict=True):
        out[j] = e
    for j, (k, cv) in enumerate(items):
        if not use_batch[k]:
            out[j] = _ends_serial(cv, opt, warm_start, starts)
    return out


def _ends_held(
    plans: Sequence[_Plan],
    models: list[ChartModel],
    use_batch: Sequence[bool],
    rated: bool,
    solve: Any,
) -> tuple[list[ChartModel], list[dict[tuple[int, float], EndPoint]]]:
    """Every plan's ends, ``solve(items)`` (:func:`_solve_curves`), with the rated branches
    held by constraint generation: the ends that overload a branch are solved again, alone of
    their curve, with the rows of every branch overloaded so far (at most one round per rated
    branch); an end that holds every rating is kept (an answer of the problem with the rows
    too). The iterations and times of an end solved again include its earlier solves'."""
    items = [(k, pl.curve) for k, pl in enumerate(plans) if pl.curve is not None]
    got: list[dict[tuple[int, float], EndPoint]] = [{} for _ in plans]
    for (k, _), e in zip(items, solve(items), strict=True):
        got[k] = e
    held = set(models[0].held) if models else set()
    for _ in range(rated_branches(models[0].base.park).size if rated and models else 0):
        over = {
            (k, key): o
            for k, g in enumerate(got)
            for key, e in g.items()
            if e.status.success and (o := _over(models[k], e.x))
        }
        new = set().union(*over.values()) - held
        if not new:
            break
        held |= new
        models = [m.holding(held) for m in models]
        again: list[tuple[int, _Curve]] = []
        index: list[list[int]] = []
        for k, pl in enumerate(plans):
            cv = pl.curve
            for sense in (+1.0, -1.0):
                sub = [i for (kk, (i, sg)) in over if kk == k and sg == sense]
                if cv is None or not sub:
                    continue
                sub.sort()
                pu, inj = [cv.p_pu[i] for i in sub], [cv.p_inj_pu[i] for i in sub]
                own = tuple(got[k][(i, sense)].x for i in sub)
                again.append((k, _Curve(models[k], cv.rs, pu, inj, (sense,), own)))
                index.append(sub)
        for (k, _), sub, e in zip(again, index, solve(again), strict=True):
            for (j, sense), end in e.items():
                old = got[k][(sub[j], sense)]
                got[k][(sub[j], sense)] = dataclasses.replace(
                    end,
                    iterations=end.iterations + old.iterations,
                    solve_time_s=end.solve_time_s + old.solve_time_s,
                )
    return models, got


def capability_chart(
    park: Park,
    availability: Availability,
    v_grid_pu: Sequence[float] = (0.95, 1.0, 1.05),
    p_mw: Sequence[float] | None = None,
    n_points: int = 21,
    q_capability: str = "box",
    options: IPMOptions | None = None,
    warm_start: bool = True,
    starts: Sequence[str] = STARTS,
    reserve_mw: float = 0.0,
    batched: bool = True,
    batch_warm: bool = False,
    ratings: RatingsArg = "enforce",
) -> CapabilityChart:
    """The PCC P-Q chart: for each grid voltage and PCC active power, the Q range [MVAr].

    ``p_mw`` gives the PCC powers; otherwise ``n_points`` span the deliverable range at each grid
    voltage (its two ends are the range solves themselves: there the Q range is one point).
    A requested P outside every voltage's deliverable range is an :class:`InputError`; outside
    one voltage's range only, that point is reported not delivered, with the reason.

    ``batched`` (the default): where the batched interior point method takes the problems
    (:func:`batchable`: the box capability without reserve), each grid voltage's points' ends
    are one batched call, from every start but the warm one
    (``batch_warm``: and a second call for the warm starts along the curve;
    :func:`_ends_batched`); ``batched=False``, the machine capability and a reserve solve
    each end alone, one start after the other, warm along the curve (:func:`_ends_serial`).

    ``ratings`` as the dispatch's: "enforce" (the default) keeps every rated branch
    (``[[branch]] rating_mva``) within its rating at every point, its range ends included, by
    the dispatch's rating rows (windcli/dispatch/variants/ratings.py) added where an answer
    without them overloads a branch (:func:`_ranges_held`, :func:`_ends_held`); "ignore" the
    chart of the paper's problem. Either way each point reports its most loaded branch.
    """
    t0 = time.perf_counter()
    opt = options or IPMOptions()
    for v in v_grid_pu:
        if not (np.isfinite(v) and v > 0):
            raise InputError("v_grid_pu", "value", v, "a positive grid voltage [pu]")
    if p_mw is None and n_points < 2:
        raise InputError("n_points", "value", n_points, "at least 2 points")
    rated = enforced(park, check_ratings(ratings))
    machine = machine_arrays(park, availability) if q_capability == "machine" else None
    models = [
        build_chart_model(park, availability, v, q_capability, machine, reserve_mw)
        for v in v_grid_pu
    ]
    use_batch = [batched and batchable(model) for model in models]
    models, solves = _ranges_held(models, use_batch, opt, rated)
    ranges = [rs.p_range for rs in solves]
    if p_mw is not None:
        _check_requested(ranges, p_mw)
    plans = [_plan(m, rs, p_mw, n_points) for m, rs in zip(models, solves, strict=True)]

    def solve(items: Sequence[tuple[int, _Curve]]) -> list[dict[tuple[int, float], EndPoint]]:
        return _solve_curves(items, use_batch, opt, warm_start, batch_warm, starts)

    models, got = _ends_held(plans, models, use_batch, rated, solve)
    points = [pt for pl, g in zip(plans, got, strict=True) for pt in _assemble(pl, g)]
    wind = None if availability.wind_ms is None else tuple(float(w) for w in availability.wind_ms)
    held = models[0].held if models else ()
    return CapabilityChart(
        park_name=park.name,
        q_capability=q_capability,
        availability_source=availability.source,
        wind_ms=wind,
        available_mw=tuple(float(p) for p in availability.p_max_mw),
        installed_mw=installed_mw(park),
        v_grid_pu=tuple(float(v) for v in v_grid_pu),
        ranges=tuple(ranges),
        points=tuple(points),
        total_time_s=time.perf_counter() - t0,
        reserve_mw=float(reserve_mw),
        ratings="none" if not rated_branches(park).size else ("enforce" if rated else "ignore"),
        rows_for=tuple(park.branch_names[k] for k in held),
    )


def plot_chart(
    chart: CapabilityChart,
    path: str,
    grid_code: Any = None,
    pf_slope_q_over_p: float | None = None,
    output: Any = None,
) -> None:
    """The PCC P-Q chart against the grid code, written to ``path``
    (windcli/capability/chart_figure.py; ``output``: a FigureOutput, default png)."""
    from windcli.capability.chart_figure import plot_chart as draw

    draw(chart, path, grid_code, pf_slope_q_over_p, output)
