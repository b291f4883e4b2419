"""Power curves against generator speed: the paper's Fig. 3 (optimum and deloaded curves with the
beta = 0 power of each wind speed) and Fig. 4 (the deloaded line between them), as data.

References
----------
.. [1] R. G. de Almeida, E. D. Castronuovo, J. A. Pecas Lopes, "Optimum Generation Control in
   Wind Parks When Carrying Out System Operator Requests", IEEE Trans. Power Systems, Figs. 3-4.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from windcli.core.types import FloatArray
from windcli.turbine.aero import aerodynamic_power_pu, k_opt_pu, optimum_speed_pu
from windcli.turbine.model import TurbineModel
from windcli.turbine.operating import (
    OperatingLine,
    check_wind,
    deloaded_point,
    operating_line,
    optimum_speed_power,
)

#: wind speeds of the operating line drawn in Fig. 3 (cut-in to cut-out on this grid) [m/s]
LINE_STEP_MS = 0.05


@dataclass(frozen=True)
class PowerCurves:
    """Curves in MW against omega_r in pu, one row per wind speed where the name says so.

    ``p_wind_mw[i, k]``: aerodynamic power at beta = 0 for wind ``i`` and speed ``omega_pu[k]``
    (eq. (10)); ``p_optimum_mw`` = k_opo omega^3 (14) and ``p_deloaded_mw`` = k_op1 omega^3 (20),
    both capped at the rated power; the points and lines of Fig. 4 per wind speed. ``line``: the
    operating line (the optimum point of every wind speed, cut-in to cut-out) in the speed window
    [``speed_min_pu``, ``speed_max_pu``] (a departure: the paper has no minimum speed).
    """

    model_name: str
    calibration: str
    deload_pct: float
    wind_speed_ms: FloatArray
    omega_pu: FloatArray
    p_wind_mw: FloatArray
    p_optimum_mw: FloatArray
    p_deloaded_mw: FloatArray
    k_opo_mw: float  #: MW / pu^3
    k_op1_mw: float  #: MW / pu^3 (below rated wind; the unlimited deloaded points lie on it)
    omega_r0_pu: FloatArray
    po_mw: FloatArray
    omega_r1_pu: FloatArray
    omega_r1_unlimited_pu: FloatArray
    p1_mw: FloatArray
    speed_min_pu: float
    speed_max_pu: float
    synchronous_speed_rpm: float
    line: OperatingLine

    @property
    def stopped(self) -> npt.NDArray[np.bool_]:
        """True for the wind speeds at which the turbine is stopped (outside cut-in/cut-out)."""
        return np.isnan(self.po_mw)

    def csv_rows(self) -> list[dict[str, Any]]:
        """Long format: curve, wind_speed_ms (empty for the fixed curves), omega_pu, rpm, p_mw."""
        rows: list[dict[str, Any]] = []
        for k, w in enumerate(self.omega_pu):
            rows.append(self._row("optimum", None, w, self.p_optimum_mw[k]))
            rows.append(self._row("deloaded", None, w, self.p_deloaded_mw[k]))
        for i, u in enumerate(self.wind_speed_ms):
            for k, w in enumerate(self.omega_pu):
                rows.append(self._row("beta0", u, w, self.p_wind_mw[i, k]))
            if np.isfinite(self.po_mw[i]):
                rows.append(self._row("line", u, self.omega_r0_pu[i], self.po_mw[i]))
                rows.append(self._row("line", u, self.omega_r1_pu[i], self.p1_mw[i]))
        return rows

    def _row(self, curve: str, u: float | None, w: float, p: float) -> dict[str, Any]:
        return {
            "curve": curve,
            "wind_speed_ms": "" if u is None else float(u),
            "omega_pu": float(w),
            "generator_rpm": float(w) * self.synchronous_speed_rpm,
            "p_mw": float(p),
        }


def power_curves(
    model: TurbineModel,
    wind_speed_ms: npt.ArrayLike,
    deload_pct: float | None = None,
    n_points: int = 201,
) -> PowerCurves:
    """Fig. 3 and Fig. 4 of the paper as arrays, vectorised over wind speeds and speeds."""
    u = check_wind(wind_speed_ms)
    d = model.deload_pct if deload_pct is None else float(deload_pct)
    rated = model.rated_power_mw
    w = np.linspace(0.2, model.speed_max_pu + 0.1, n_points)
    p_wind = aerodynamic_power_pu(model, w[None, :], 0.0, u[:, None]) * rated  # Eq. (10)
    w0, po = optimum_speed_power(model, u)
    w1, w1_free, p1 = deloaded_point(model, u, d, w0, po)
    k_opo = k_opt_pu(model) * rated  # Eq. (15)
    # k_op1 (20): the unlimited deloaded point of a wind below rated, P1 / omega_r1^3 (one value),
    # at the lowest wind of the optimum-lambda segment: below it omega_r0 is held at speed_min
    # and the points leave the curves (14), (20) (a departure, docs/turbine.md "Speed window")
    u_mppt = model.speed_min_pu / float(optimum_speed_pu(model, 1.0))  # Eq. (13), (16)
    u_ref = np.array([max(model.cut_in_ms, u_mppt)])
    w0r, por = optimum_speed_power(model, u_ref)
    _, w1r, p1r = deloaded_point(model, u_ref, d, w0r, por)
    k_op1 = float(p1r[0] / w1r[0] ** 3) * rated  # Eq. (20)
    return PowerCurves(
        model_name=model.name,
        calibration=model.describe_calibration(),
        deload_pct=d,
        wind_speed_ms=u,
        omega_pu=w,
        p_wind_mw=np.maximum(p_wind, 0.0),
        p_optimum_mw=np.minimum(k_opo * w**3, rated),  # Eq. (14)
        p_deloaded_mw=np.minimum(k_op1 * w**3, rated),  # Eq. (20)
        k_opo_mw=k_opo,
        k_op1_mw=k_op1,
        omega_r0_pu=w0,
        po_mw=po * rated,
        omega_r1_pu=w1,
        omega_r1_unlimited_pu=w1_free,
        p1_mw=p1 * rated,
        speed_min_pu=model.speed_min_pu,
        speed_max_pu=model.speed_max_pu,
        synchronous_speed_rpm=model.synchronous_speed_rpm,
        line=operating_line(
            model, np.arange(model.cut_in_ms, model.cut_out_ms + LINE_STEP_MS / 2, LINE_STEP_MS)
        ),
    )


def plot_power_curves(curves: PowerCurves, path: str, output: Any = None) -> None:
    """Write Fig. 3 (left) and Fig. 4 (right) (``output``: a FigureOutput, default png)."""
    from windcli.core.plotting import pyplot, save_figure

    plt = pyplot()

    fig, (ax3, ax4) = plt.subplots(1, 2, figsize=(12, 5), constrained_layout=True)
    for ax in (ax3, ax4):
        for i, u in enumerate(curves.wind_speed_ms):
            ax.plot(curves.omega_pu, curves.p_wind_mw[i], color="0.6", lw=0.8)
            ax.annotate(
                f"{u:g} m/s",
                (curves.omega_pu[-1], curves.p_wind_mw[i, -1]),
                fontsize=7,
                color="0.4",
            )
        ax.plot(
            curves.omega_pu, curves.p_optimum_mw, "k-", lw=1.6, label="optimum P = k_opo ω_r³ (14)"
        )
        ax.plot(
            curves.omega_pu,
            curves.p_deloaded_mw,
            "b--",
            lw=1.4,
            label=f"{curves.deload_pct:g} % deloaded P = k_op1 ω_r³ (20)",
        )
        ax.axvline(curves.speed_max_pu, color="r", lw=0.8, ls=":", label="speed window")
        ax.axvline(curves.speed_min_pu, color="r", lw=0.8, ls=":")
        ax.set_xlabel(
            "rotor speed referred to the generator side ω_r "
            f"(pu of {curves.synchronous_speed_rpm:g} rpm)"
        )
        ax.set_ylabel("active power P (MW)")
        ax.grid(alpha=0.3)
    ln = curves.line
    ax3.plot(
        ln.omega_r0_pu, ln.po_mw, "m-", lw=2.2, alpha=0.6, label="operating line (speed window)"
    )
    ok = np.isfinite(curves.po_mw)
    ax4.plot(curves.omega_r0_pu[ok], curves.po_mw[ok], "ko", ms=4, label="(ω_r0, Po): optimum")
    ax4.plot(curves.omega_r1_pu[ok], curves.p1_mw[ok], "bs", ms=4, label="(ω_r1, P1): deloaded")
    for j in np.flatnonzero(ok):
        ax4.plot(
            [curves.omega_r0_pu[j], curves.omega_r1_pu[j]],
            [curves.po_mw[j], curves.p1_mw[j]],
            "g-",
            lw=1.4,
        )
    ax3.set_title("Fig. 3: optimum and deloaded power curves")
    ax4.set_title("Fig. 4: deloaded line P_del(ω_r) (17)/(23)")
    top = 1.15 * float(np.nanmax(np.append(curves.po_mw, curves.p_optimum_mw.max())))
    for ax in (ax3, ax4):
        ax.set_ylim(0, top)
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"Turbine {curves.model_name}: {curves.calibration}", fontsize=8)
    save_figure(fig, path, output)
