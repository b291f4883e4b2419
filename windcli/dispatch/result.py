"""Typed results of a dispatch (MW, MVAr, kV and pu on the park base, as named)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from windcli.dispatch.problem import Request, Weights
from windcli.optimize.ipm import IterationRecord, Residuals
from windcli.optimize.kkt import KKTReport
from windcli.status import SolverStatus

FloatArray = npt.NDArray[np.float64]

#: a limit counts as binding within this distance [MW or MVAr]; the IPM converges to ~1e-12 pu
BINDING_TOL = 1e-6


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

    def binding(self) -> list[str]:
        """Per turbine, the limits that bind: 'Po', 'Pmin', 'Qmax', 'Qmin' joined by ','."""
        marks = []
        for i in range(len(self.turbine_names)):
            m = []
            if self.p_max_mw[i] - self.p_mw[i] <= BINDING_TOL:
                m.append("Po")
            if self.p_mw[i] - self.p_min_mw[i] <= BINDING_TOL:
                m.append("Pmin")
            if self.q_max_mvar[i] - self.q_mvar[i] <= BINDING_TOL:
                m.append("Qmax")
            if self.q_mvar[i] - self.q_min_mvar[i] <= BINDING_TOL:
                m.append("Qmin")
            marks.append(",".join(m))
        return marks

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary; keys carry their units."""
        marks = self.binding()
        return {
            "status": self.status.value,
            "message": self.message,
            "solver": self.solver,
            "park": self.park_name,
            "s_mva": self.s_mva,
            "request": {"p_mw": self.request.p_mw, "q_mvar": self.request.q_mvar},
            "weights": list(self.weights.as_tuple()),
            "iterations": self.iterations,
            "objective": self.objective,
            "objective_terms": {
                "p_deviation": self.objective_terms[0],
                "q_deviation": self.objective_terms[1],
                "losses": self.objective_terms[2],
            },
            "turbines": [
                {
                    "name": self.turbine_names[i],
                    "bus": self.turbine_buses[i],
                    "p_mw": float(self.p_mw[i]),
                    "q_mvar": float(self.q_mvar[i]),
                    "v_pu": float(self.v_pu[i]),
                    "p_min_mw": float(self.p_min_mw[i]),
                    "p_max_mw": float(self.p_max_mw[i]),
                    "q_min_mvar": float(self.q_min_mvar[i]),
                    "q_max_mvar": float(self.q_max_mvar[i]),
                    "binding": marks[i],
                }
                for i in range(len(self.turbine_names))
            ],
            "injected": {"p_mw": self.injected_p_mw, "q_mvar": self.injected_q_mvar},
            "pcc": {"p_mw": self.pcc_p_mw, "q_mvar": self.pcc_q_mvar},
            "losses_kw": self.losses_kw,
            "line_losses_kw": self.line_losses_kw,
            "buses": [
                {
                    "name": self.bus_names[k],
                    "v_pu": float(self.bus_v_pu[k]),
                    "theta_rad": float(self.bus_theta_rad[k]),
                    "lam_p": float(self.lam_p_bus[k]),
                    "lam_q": float(self.lam_q_bus[k]),
                }
                for k in range(len(self.bus_names))
            ],
            "residuals": {
                "feasibility": self.residuals.feasibility,
                "stationarity": self.residuals.stationarity,
                "complementarity": self.residuals.complementarity,
                "primal_abs_pu": self.residuals.primal_abs,
                "dual_abs": self.residuals.dual_abs,
                "complementarity_abs": self.residuals.complementarity_abs,
            },
            "build_time_s": self.build_time_s,
            "solve_time_s": self.solve_time_s,
            "power_flow_mismatch_pu": self.power_flow_mismatch_pu,
            "kkt": None
            if self.kkt is None
            else {
                "feasibility": self.kkt.feasibility,
                "stationarity": self.kkt.stationarity,
                "complementarity": self.kkt.complementarity,
                "active_bounds": self.kkt.n_active,
            },
            **self.extra,
        }
