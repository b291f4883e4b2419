"""Typed results of a dispatch (MW, MVAr, kV and pu on the park base, as named)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from windcli.core.status import SolverStatus
from windcli.core.types import FloatArray
from windcli.dispatch.problem import Request, Weights
from windcli.dispatch.verdict import Verdict
from windcli.optimize.kkt import KKTReport
from windcli.optimize.records import IterationRecord, Residuals

#: a limit counts as binding within this distance [MW or MVAr]; the IPM converges to ~1e-12 pu
BINDING_TOL = 1e-6


#: limit kinds that sit at a bus (the others at a turbine)
BUS_KINDS = ("v_max", "v_min", "angle")


@dataclass(frozen=True)
class DispatchResult:
    """The set-points of every turbine and what the park then delivers.

    Per-turbine arrays are in park file order. ``lam_p_bus`` / ``lam_q_bus`` are the power-balance
    multipliers of each bus: the change of the optimal objective (eq. (1), pu) per pu of extra
    active / reactive withdrawal at that bus (the grid bus row is the delivered-power equation).
    """

    status: SolverStatus
    message: str
    solver: str
    park_name: str
    s_mva: float
    request: Request
    weights: Weights
    turbine_names: tuple[str, ...]
    turbine_buses: tuple[str, ...]
    p_mw: FloatArray
    q_mvar: FloatArray
    v_pu: FloatArray
    p_min_mw: FloatArray
    p_max_mw: FloatArray
    q_min_mvar: FloatArray
    q_max_mvar: FloatArray
    pcc_p_mw: float
    pcc_q_mvar: float
    objective: float  #: eq. (1) in pu^2, unscaled
    objective_terms: tuple[float, float, float]  #: p1 dP^2, p2 dQ^2, p3 sum L^2 [pu^2]
    line_losses_kw: float  #: sum of the line branches' active losses
    bus_names: tuple[str, ...]
    bus_v_pu: FloatArray
    bus_theta_rad: FloatArray
    lam_p_bus: FloatArray
    lam_q_bus: FloatArray
    iterations: int
    build_time_s: float
    solve_time_s: float
    residuals: Residuals
    power_flow_mismatch_pu: float  #: max |PCC P, Q (power flow) - PCC P, Q (optimiser)|
    history: tuple[IterationRecord, ...] = ()
    kkt: KKTReport | None = None  #: the shared KKT checker's verdict on this point
    extra: dict[str, Any] = field(default_factory=dict)
    #: is the request met, by how much is it missed, which limits are responsible
    verdict: Verdict | None = None
    #: per turbine: False where the turbine is stopped (P = Q = 0 by its bounds)
    running: npt.NDArray[np.bool_] | None = None
    #: what the checks measured against (status ``inaccurate`` when a check fails its tolerance)
    check_tolerances: dict[str, float] = field(default_factory=dict)
    #: the solver's point in the problem's variable layout (pu), for warm starts; not in JSON
    x: FloatArray | None = field(default=None, repr=False)
    #: per branch: its loading [% of its rating] (nan: no rating); None: the park rates none
    branch_loading_pct: FloatArray | None = None
    branch_names: tuple[str, ...] = ()
    #: the transformers' no-load (core) losses [kW] (``[[branch]] no_load_kw`` at the
    #: answer's voltages; 0 where the park gives none): part of :attr:`transformer_losses_kw`
    no_load_losses_kw: float = 0.0

    @property
    def success(self) -> bool:
        return self.status.success

    @property
    def injected_p_mw(self) -> float:
        return float(np.sum(self.p_mw))

    @property
    def injected_q_mvar(self) -> float:
        return float(np.sum(self.q_mvar))

    @property
    def losses_kw(self) -> float:
        """Injected minus delivered active power [kW] (all park losses)."""
        return 1e3 * (self.injected_p_mw - self.pcc_p_mw)

    @property
    def transformer_losses_kw(self) -> float:
        """The losses outside the lines [kW]: the transformers' series resistance (eq. (1)'s
        loss term is over the lines, as in the paper; the park's shunt banks take no P)."""
        return self.losses_kw - self.line_losses_kw

    @property
    def transformer_series_losses_kw(self) -> float:
        """The transformers' series (copper) losses [kW]: those outside the lines less the
        no-load losses."""
        return self.transformer_losses_kw - self.no_load_losses_kw

    @property
    def request_met(self) -> bool:
        return self.verdict is not None and self.verdict.request_met

    @property
    def shortfall_p_mw(self) -> float:
        """Delivered minus requested P [MW] (nan without a point)."""
        return float("nan") if self.verdict is None else self.verdict.shortfall_p_mw

    @property
    def shortfall_q_mvar(self) -> float:
        """Delivered minus requested Q [MVAr] (nan without a point)."""
        return float("nan") if self.verdict is None else self.verdict.shortfall_q_mvar

    @property
    def is_running(self) -> npt.NDArray[np.bool_]:
        n = len(self.turbine_names)
        return np.ones(n, dtype=bool) if self.running is None else self.running

    def binding(self) -> list[str]:
        """Per turbine, the limits that bind ('Po', 'Pmin', 'Qmax', 'Qmin' joined by ','), its
        bus voltage limit ('Vmax', 'Vmin') too; 'stopped' for a stopped turbine."""
        marks: dict[str, list[str]] = {n: [] for n in self.turbine_names}
        if self.verdict is not None:
            for lim in self.verdict.binding:
                if lim.kind not in BUS_KINDS and lim.where in marks:
                    marks[lim.where].append(lim.label)
        bus_marks = self.bus_binding()
        out = []
        for i, name in enumerate(self.turbine_names):
            if not self.is_running[i]:
                out.append("stopped")
                continue
            at_bus = bus_marks.get(self.turbine_buses[i], "")
            out.append(",".join([*marks[name], *([at_bus] if at_bus else [])]))
        return out

    def bus_binding(self) -> dict[str, str]:
        """Bus name -> voltage and angle limits that bind there ('Vmax', 'Vmin', 'angle')."""
        out: dict[str, list[str]] = {}
        if self.verdict is not None:
            for lim in self.verdict.binding:
                if lim.kind in BUS_KINDS:
                    out.setdefault(lim.where, []).append(lim.label)
        return {k: ",".join(v) for k, v in out.items()}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (RFC 8259: no NaN); keys carry their units.

        A result that is not a success carries no set-points (``turbines[*].p_mw`` and the rest
        are null, with ``point_reported`` false): the terminal does not report them either.
        """
        ok = self.success
        marks = self.binding()
        running = self.is_running

        def pt(v: Any) -> float | None:  # a value of the point: reported only on success
            return _finite(v) if ok else None

        verdict = (
            self.verdict.to_dict()
            if self.verdict is not None
            else {"request_met": False, "shortfall_p_mw": None, "shortfall_q_mvar": None}
        )
        if not ok:
            verdict["shortfall_p_mw"] = verdict["shortfall_q_mvar"] = None
        return {
            "status": self.status.value,
            "message": self.message,
            "solver": self.solver,
            "park": self.park_name,
            "s_mva": self.s_mva,
            # q_mvar null: a voltage set-point asks no Q (windcli/dispatch/variants/modes.py)
            "request": {
                "p_mw": self.request.p_mw,  # the P eq. (1) tracks (set-point, limit, or the lower)
                "q_mvar": _finite(self.request.q_mvar),
                "kind": self.request.kind,
                "p_limit_mw": self.request.p_limit_mw,
            },
            "weights": list(self.weights.as_tuple()),
            **verdict,
            "point_reported": ok,
            "iterations": self.iterations,
            "objective": pt(self.objective),
            "objective_terms": {
                "p_deviation": pt(self.objective_terms[0]),
                "q_deviation": pt(self.objective_terms[1]),
                "losses": pt(self.objective_terms[2]),
            },
            "turbines": [
                {
                    "name": self.turbine_names[i],
                    "bus": self.turbine_buses[i],
                    "running": bool(running[i]),
                    "p_mw": pt(self.p_mw[i]),
                    "q_mvar": pt(self.q_mvar[i]),
                    "v_pu": pt(self.v_pu[i]),
                    "p_min_mw": _finite(self.p_min_mw[i]),
                    "p_max_mw": _finite(self.p_max_mw[i]),
                    "q_min_mvar": _finite(self.q_min_mvar[i]),
                    "q_max_mvar": _finite(self.q_max_mvar[i]),
                    "binding": marks[i] if ok else "",
                }
                for i in range(len(self.turbine_names))
            ],
            "binding": [lim.to_dict() for lim in self.verdict.binding]
            if (ok and self.verdict is not None)
            else [],
            "injected": {"p_mw": pt(self.injected_p_mw), "q_mvar": pt(self.injected_q_mvar)},
            "pcc": {"p_mw": pt(self.pcc_p_mw), "q_mvar": pt(self.pcc_q_mvar)},
            "losses_kw": pt(self.losses_kw),
            "line_losses_kw": pt(self.line_losses_kw),
            "transformer_losses_kw": pt(self.transformer_losses_kw),
            "transformer_series_losses_kw": pt(self.transformer_series_losses_kw),
            "no_load_losses_kw": pt(self.no_load_losses_kw),
            "branch_loading_pct": None
            if self.branch_loading_pct is None or not self.success
            else {
                n: _finite(float(v))
                for n, v in zip(self.branch_names, self.branch_loading_pct, strict=True)
            },
            # the branch ratings that bind (windcli/dispatch/variants/ratings.py): the verdict's
            # limits of kind "rating", met or not
            "ratings_binding": [
                lim.to_dict()
                for lim in (self.verdict.binding if self.verdict is not None else ())
                if lim.kind == "rating"
            ],
            "buses": [
                {
                    "name": self.bus_names[k],
                    "v_pu": pt(self.bus_v_pu[k]),
                    "theta_rad": pt(self.bus_theta_rad[k]),
                    "lam_p": pt(self.lam_p_bus[k]),
                    "lam_q": pt(self.lam_q_bus[k]),
                }
                for k in range(len(self.bus_names))
            ],
            "residuals": {
                "feasibility": _finite(self.residuals.feasibility),
                "stationarity": _finite(self.residuals.stationarity),
                "complementarity": _finite(self.residuals.complementarity),
                "primal_abs_pu": _finite(self.residuals.primal_abs),
                "dual_abs": _finite(self.residuals.dual_abs),
                "complementarity_abs": _finite(self.residuals.complementarity_abs),
            },
            "build_time_s": self.build_time_s,
            "solve_time_s": self.solve_time_s,
            "power_flow_mismatch_pu": _finite(self.power_flow_mismatch_pu),
            **(
                {}
                if np.isfinite(self.power_flow_mismatch_pu)
                else {
                    "power_flow_mismatch_reason": "no point to check"
                    if np.isnan(self.power_flow_mismatch_pu)
                    else "the verifying power flow did not converge at the dispatched injections"
                }
            ),
            "kkt": None
            if self.kkt is None
            else {
                "feasibility": _finite(self.kkt.feasibility),
                "stationarity": _finite(self.kkt.stationarity),
                "complementarity": _finite(self.kkt.complementarity),
                "active_bounds": self.kkt.n_active,
            },
            "check_tolerances": dict(self.check_tolerances),
            **_json_ready(self.extra),
        }


def _finite(v: Any) -> float | None:
    """A float for JSON, or None where it is not finite (RFC 8259 has no NaN)."""
    v = float(v)
    return v if np.isfinite(v) else None


def _json_ready(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None (recursively)."""
    if isinstance(obj, dict):
        return {k: _json_ready(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_ready(v) for v in obj]
    if isinstance(obj, float | np.floating):
        return _finite(obj)
    if isinstance(obj, np.ndarray):
        return _json_ready(obj.tolist())
    return obj
