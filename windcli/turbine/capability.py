r"""Reactive power capability of a DFIG turbine from its machine data (docs/capability.md).

The paper gives every turbine a fixed Q box, eq. (7) (+-0.28 MVAr). A doubly fed induction
generator's Q range depends on its active power, its terminal voltage and its slip; this module
derives it from the steady-state equivalent circuit, after the standard derivation of Lund,
Sorensen and Eek [1] (also [2], ch. 4), with the stator and rotor resistances neglected (a
departure, said in docs/capability.md: the appendix's Rs = 0.067 pu would change P_s by at most
Rs Is^2 = 0.067 pu, but it is not needed for the circles below to be exact in the lossless case).

Per unit on the machine's base (rated power, taken as the stator's rated apparent power, at the
rated voltage); generator convention (P, Q > 0 delivered, Q > 0 overexcited). Reactances:
X_ss = X_ls + X_m (stator), X_rr = X_lr + X_m (rotor), sigma X_rr = X_rr - X_m^2 / X_ss.

With V_s = V (real reference) and the lossless circuit V_s = j (X_ss I_s + X_m I_r) (motor
convention for the currents), the stator's output S_s = P_s + j Q_s satisfies::

    P_s + j (Q_s + V^2 / X_ss) = (X_m / X_ss) V conj(I_r)                            [1, (3)-(6)]
    V_r = s (X_m / X_ss) V + j s sigma X_rr I_r                                      (R_r = 0)

so each limit is a circle  P_s^2 + (Q_s - c_k)^2 <= r_k^2  in the stator's P-Q plane:

* stator current  |I_s| <= I_s,max:   c = 0,                 r = V I_s,max
* rotor current   |I_r| <= I_r,max:   c = -V^2 / X_ss,        r = (X_m / X_ss) V I_r,max
* rotor voltage   |V_r| <= V_r,max:   c = -(V^2 / X_ss)(1 + X_m^2 / (X_ss X_rr - X_m^2)),
                                      r = V_r,max X_m V / (|s| sigma X_rr X_ss)

The slip comes from the operating point: the turbine runs on the paper's deloaded line (17)/(23)
between (omega_r0, Po) and (omega_r1, P1), so omega_r(P) = a + b P is affine in the turbine's
output P and s = 1 - omega_r. The lossless power split is P_s = P / omega_r (stator) and
P_g = P - P_s = -s P_s (rotor power, through the converters to the grid). The grid-side
converter (rating S_g) adds Q_g with Q_g^2 + P_g^2 <= S_g^2 in either direction, so the turbine's
reactive power Q = Q_s + Q_g lies in::

    max_k (c_k - sqrt(r_k^2 - P_s^2)) - G  <=  Q  <=  min_k (c_k + sqrt(r_k^2 - P_s^2)) + G,
    G = sqrt(S_g^2 - P_g^2)

which :func:`inequalities` writes as six smooth inequalities h(P, Q, V) <= 0 per turbine, with
their gradients and Hessians, for the dispatch's interior point method.

References
----------
.. [1] T. Lund, P. Sorensen, J. Eek, "Reactive power capability of a wind turbine with doubly fed
   induction generator", Wind Energy 10(4), 379-394, 2007.
.. [2] G. Abad, J. Lopez, M. Rodriguez, L. Marroyo, G. Iwanski, Doubly Fed Induction Machine,
   Wiley-IEEE Press, 2011.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from windcli.core import shipped
from windcli.core.errors import InputError
from windcli.core.types import FloatArray
from windcli.core.validate import checked_number
from windcli.turbine.model import TURBINE_DIR, TurbineModel

#: the three circles, in the row order of :func:`inequalities` (upper ends, then lower ends)
LIMITS = ("stator_current", "rotor_current", "rotor_voltage")
#: names of the six inequality rows per turbine
ROWS = tuple(f"{name}:q_max" for name in LIMITS) + tuple(f"{name}:q_min" for name in LIMITS)
#: what the chart reports when the converter share, not a circle, is all that is left
_R_FLOOR = 1e-12  #: floor of r^2 - P_s^2 [pu^2]: keeps sqrt finite outside a circle (infeasible)
_S_FLOOR = 1e-6  #: floor of |s| in the rotor voltage circle: at s = 0 the limit vanishes
#: below this |s| the rotor voltage circle's 1/s^2 is continued by a quadratic in s^2 (value and
#: two derivatives matched at the knee, :func:`_voltage_factor`): 1/s^2 and its derivatives in P
#: (1/s^3, 1/s^4) grow without bound at synchronous speed, where the circle cannot bind (its
#: radius is at least V_r,max X_m V / (0.05 sigma X_rr X_ss), 72 pu for the paper's machine
#: against ~1 pu of the current circles), and made the interior point method fail near s = 0
#: (``--q-capability machine`` at 8-10 m/s, where the deloaded line crosses the synchronous
#: speed). At |s| >= the knee the circle is exactly as before, bit for bit
_S_KNEE = 0.05


@dataclass(frozen=True)
class MachineCapability:
    """The machine data the capability needs, per unit on the machine base (module docstring).

    All numbers come from the model file's ``[generator]`` and ``[capability]`` tables.
    """

    model_name: str
    s_base_mva: float  #: machine base: rated power, as the stator's rated apparent power [MVA]
    x_ls_pu: float  #: stator leakage reactance X_ls (xs_pu of the appendix)
    x_lr_pu: float  #: rotor leakage reactance X_lr (xr_pu)
    x_m_pu: float  #: magnetising reactance X_m
    i_s_max_pu: float  #: stator current limit
    i_r_max_pu: float  #: rotor current limit, referred to the stator
    v_r_max_pu: float  #: rotor voltage limit, referred to the stator
    s_g_max_pu: float  #: grid-side converter rating

    @property
    def x_ss(self) -> float:
        return self.x_ls_pu + self.x_m_pu

    @property
    def x_rr(self) -> float:
        return self.x_lr_pu + self.x_m_pu

    @property
    def sigma_x_rr(self) -> float:
        return self.x_rr - self.x_m_pu**2 / self.x_ss

    def centre_coefficients(self) -> FloatArray:
        """kappa_k with c_k = -kappa_k V^2, for the three circles. [1/pu]"""
        xss, xm = self.x_ss, self.x_m_pu
        return np.array([0.0, 1.0 / xss, (1.0 / xss) * (1.0 + xm**2 / (xss * self.x_rr - xm**2))])

    def radius_coefficients(self) -> FloatArray:
        """rho_k with r_k^2 = rho_k V^2 (times 1/s^2 for the rotor voltage circle). [-]"""
        xss, xm = self.x_ss, self.x_m_pu
        return np.array(
            [
                self.i_s_max_pu**2,
                (xm / xss * self.i_r_max_pu) ** 2,
                (self.v_r_max_pu * xm / (self.sigma_x_rr * xss)) ** 2,
            ]
        )


def _model_document(model: TurbineModel) -> dict[str, Any]:
    path = Path(model.source)
    if path.suffix == ".toml" and path.is_file():
        return tomllib.loads(path.read_text(encoding="utf-8"))
    stem = path.name[:-5] if path.name.endswith(".toml") else model.name
    res = shipped.files("windcli.data").joinpath(TURBINE_DIR, f"{stem}.toml")
    return tomllib.loads(res.read_text(encoding="utf-8"))


def load_capability(model: TurbineModel) -> MachineCapability:
    """The :class:`MachineCapability` of ``model`` from its file's ``[capability]`` table.

    Raises :class:`~windcli.core.errors.InputError` when the table or a key is missing.
    """
    doc = _model_document(model)
    table = doc.get("capability")
    if not isinstance(table, dict):
        raise InputError(
            model.source,
            "[capability]",
            None,
            "a [capability] table (stator_current_max_pu, rotor_current_max_pu, "
            "rotor_voltage_max_v, rotor_stator_turns_ratio, gsc_rating_kva) for the machine "
            "capability (docs/capability.md)",
        )

    def num(key: str) -> float:
        if key not in table:
            raise InputError(model.source, f"capability.{key}", None, "a number (missing)")
        return checked_number(model.source, f"capability.{key}", table[key], positive=True)

    ratio = num("rotor_stator_turns_ratio")
    return MachineCapability(
        model_name=model.name,
        s_base_mva=model.rated_power_mw,
        x_ls_pu=model.xs_pu,
        x_lr_pu=model.xr_pu,
        x_m_pu=model.xm_pu,
        i_s_max_pu=num("stator_current_max_pu"),
        i_r_max_pu=num("rotor_current_max_pu"),
        # referred to the stator: V_r' = V_r / ratio, per unit on the rated voltage
        v_r_max_pu=num("rotor_voltage_max_v") / ratio / model.rated_voltage_v,
        s_g_max_pu=num("gsc_rating_kva") / model.rated_power_kw,
    )


@dataclass(frozen=True)
class SpeedLine:
    """omega_r(P) = a + b P, the deloaded line (17)/(23) in the machine's pu (P on rated power)."""

    a: FloatArray  #: [pu]
    b: FloatArray  #: [pu speed per pu power]

    def omega_pu(self, p_pu: npt.ArrayLike) -> FloatArray:
        return np.asarray(self.a + self.b * np.asarray(p_pu, dtype=float), dtype=float)

    def slip(self, p_pu: npt.ArrayLike) -> FloatArray:
        return 1.0 - self.omega_pu(p_pu)


def speed_line(
    model: TurbineModel, wind_speed_ms: npt.ArrayLike, deload_pct: npt.ArrayLike
) -> SpeedLine:
    """The affine speed reference omega_r(P) of (17) between (omega_r0, Po) and (omega_r1, P1).

    A stopped turbine (wind outside cut-in/cut-out) gets omega_r = 1 (s = 0): its P range is 0.
    """
    from windcli.turbine.operating import deloaded_point, optimum_speed_power

    u = np.atleast_1d(np.asarray(wind_speed_ms, dtype=float))
    w0, po = optimum_speed_power(model, u)
    stopped = np.isnan(po)
    w0 = np.where(stopped, 1.0, w0)
    po = np.where(stopped, 0.0, po)
    w1, _, p1 = deloaded_point(model, np.where(stopped, model.cut_in_ms, u), deload_pct, w0, po)
    span = po - p1
    flat = (span <= 0.0) | (w1 - w0 == 0.0)
    b = np.where(flat, 0.0, (w1 - w0) / np.where(flat, 1.0, -span))  # Eq. (17) solved for omega
    a = w0 - b * po
    return SpeedLine(a=np.asarray(a, dtype=float), b=np.asarray(b, dtype=float))


def wind_for_available_power(model: TurbineModel, p_mw: npt.ArrayLike) -> FloatArray:
    """The wind speed at which the optimum power Po equals ``p_mw`` (below rated wind). [m/s]

    Used when the availability is given in MW (``--available``) and the slip is still needed:
    Po(U) rises monotonically from cut-in to rated wind, so bisection finds U. Po = 0 gives a
    stopped turbine (NaN), Po at rated power gives the rated wind speed.
    """
    from windcli.turbine.aero import rated_wind_ms
    from windcli.turbine.operating import optimum_speed_power

    p = np.atleast_1d(np.asarray(p_mw, dtype=float)) / model.rated_power_mw
    lo = np.full(p.shape, model.run_from_ms)
    hi = np.full(p.shape, min(rated_wind_ms(model), model.cut_out_ms))
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        _, po = optimum_speed_power(model, mid)
        below = po < p
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return np.where(p <= 0.0, np.nan, 0.5 * (lo + hi))


@dataclass(frozen=True)
class CapabilityArrays:
    """Per-turbine machine coefficients for the vectorised inequalities (machine pu)."""

    kappa: FloatArray  #: (n, 3) circle centres c_k = -kappa V^2
    rho: FloatArray  #: (n, 3) radii r_k^2 = rho V^2 (/ s^2 for the rotor voltage circle)
    s_g_max: FloatArray  #: (n,) grid-side converter rating
    line: SpeedLine  #: (n,) omega_r(P)

    @classmethod
    def of(cls, caps: list[MachineCapability], line: SpeedLine) -> CapabilityArrays:
        return cls(
            kappa=np.array([c.centre_coefficients() for c in caps]).reshape(-1, 3),
            rho=np.array([c.radius_coefficients() for c in caps]).reshape(-1, 3),
            s_g_max=np.array([c.s_g_max_pu for c in caps], dtype=float),
            line=line,
        )


@dataclass(frozen=True)
class Inequalities:
    """h(P, Q, V) <= 0, six rows per turbine (:data:`ROWS`), and derivatives in (P, Q, V).

    ``h``: (n, 6). ``grad``: (n, 6, 3) in the order (P, Q, V). ``hess``: (n, 6, 3) holding the
    (P,P), (P,V), (V,V) second derivatives (Q enters linearly).
    """

    h: FloatArray
    grad: FloatArray
    hess: FloatArray


def _power_split(
    arr: CapabilityArrays, p: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    a, b = arr.line.a, arr.line.b
    w = a + b * p
    ps = p / w  # stator power P_s = P / omega_r (lossless)
    ps1 = a / w**2
    ps2 = -2.0 * a * b / w**3
    pg = p - ps  # rotor power through the converters, -s P_s
    g2 = arr.s_g_max**2 - pg**2
    g = np.sqrt(np.maximum(g2, _R_FLOOR))
    pg1 = 1.0 - ps1
    g1 = -pg * pg1 / g
    g_2 = -(pg1**2 - pg * ps2) / g - (pg * pg1) ** 2 / g**3  # pg'' = -ps''
    return w, ps, ps1, ps2, g, g1, g_2


def _voltage_factor(s: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """u(P) = 1/s^2 that multiplies rho V^2 in the rotor voltage circle, and du/dP, d2u/dP2
    (s = 1 - a - b P, ds/dP = -b). Below :data:`_S_KNEE` the quadratic continuation in t = s^2
    u = 1/t_k - (t - t_k)/t_k^2 + (t - t_k)^2/t_k^3 (C2 at the knee, between 1/t_k and 3/t_k,
    falling in t: the circle is never smaller than at the knee)."""
    s_abs = np.maximum(np.abs(s), _S_FLOOR)
    sign = np.sign(np.where(s == 0.0, 1.0, s))
    exact = (1.0 / s_abs**2, 2.0 * b / s_abs**3 * sign, 6.0 * b**2 / s_abs**4)  # s' = -b
    tk = _S_KNEE**2
    t = s * s
    u_t = -1.0 / tk**2 + 2.0 * (t - tk) / tk**3
    u_tt = 2.0 / tk**3
    t_p = -2.0 * s * b  # dt/dP
    blend = (
        1.0 / tk - (t - tk) / tk**2 + (t - tk) ** 2 / tk**3,
        u_t * t_p,
        u_tt * t_p**2 + u_t * 2.0 * b**2,
    )
    knee = np.abs(s) >= _S_KNEE
    u, u1, u2 = (np.where(knee, e, q) for e, q in zip(exact, blend, strict=True))
    return u, u1, u2


def inequalities(
    arr: CapabilityArrays, p_pu: FloatArray, q_pu: FloatArray, v_pu: FloatArray
) -> Inequalities:
    """The six capability inequalities of every turbine and their derivatives (machine pu).

    Rows k = 0..2 (upper ends):  Q - G - c_k - sqrt(R_k) <= 0
    Rows k = 3..5 (lower ends):  c_k - sqrt(R_k) - G - Q <= 0,   R_k = r_k^2 - P_s^2
    """
    p = np.asarray(p_pu, dtype=float)
    q = np.asarray(q_pu, dtype=float)
    v = np.asarray(v_pu, dtype=float)
    n = p.size
    w, ps, ps1, ps2, g, g1, g2 = _power_split(arr, p)
    s = 1.0 - w
    # u(P) multiplies rho V^2: 1 for the current circles, 1/s^2 for the rotor voltage circle
    u = np.ones((n, 3))
    u1 = np.zeros((n, 3))
    u2 = np.zeros((n, 3))
    u[:, 2], u1[:, 2], u2[:, 2] = _voltage_factor(s, arr.line.b)
    rho, kappa = arr.rho, arr.kappa
    v2 = v[:, None] ** 2
    c = -kappa * v2
    c_v = -2.0 * kappa * v[:, None]
    c_vv = -2.0 * kappa
    r_raw = rho * v2 * u - ps[:, None] ** 2
    big = np.maximum(r_raw, _R_FLOOR)
    root = np.sqrt(big)
    r_p = rho * v2 * u1 - 2.0 * (ps * ps1)[:, None]
    r_v = 2.0 * rho * v[:, None] * u
    r_pp = rho * v2 * u2 - 2.0 * (ps1**2 + ps * ps2)[:, None]
    r_pv = 2.0 * rho * v[:, None] * u1
    r_vv = 2.0 * rho * u
    s_p = r_p / (2 * root)
    s_v = r_v / (2 * root)
    s_pp = r_pp / (2 * root) - r_p**2 / (4 * root**3)
    s_pv = r_pv / (2 * root) - r_p * r_v / (4 * root**3)
    s_vv = r_vv / (2 * root) - r_v**2 / (4 * root**3)
    h = np.empty((n, 6))
    grad = np.empty((n, 6, 3))
    hess = np.empty((n, 6, 3))
    h[:, :3] = q[:, None] - g[:, None] - c - root
    h[:, 3:] = c - root - g[:, None] - q[:, None]
    grad[:, :3, 0] = -g1[:, None] - s_p
    grad[:, 3:, 0] = -g1[:, None] - s_p
    grad[:, :3, 1] = 1.0
    grad[:, 3:, 1] = -1.0
    grad[:, :3, 2] = -c_v - s_v
    grad[:, 3:, 2] = c_v - s_v
    hess[:, :3, 0] = -g2[:, None] - s_pp
    hess[:, 3:, 0] = -g2[:, None] - s_pp
    hess[:, :3, 1] = -s_pv
    hess[:, 3:, 1] = -s_pv
    hess[:, :3, 2] = -c_vv - s_vv
    hess[:, 3:, 2] = c_vv - s_vv
    return Inequalities(h=h, grad=grad, hess=hess)


@dataclass(frozen=True)
class QRange:
    """The turbine's reactive power range at (P, V) and what sets each end (machine pu)."""

    q_min_pu: FloatArray
    q_max_pu: FloatArray
    limit_q_min: tuple[str, ...]  #: one of :data:`LIMITS` per point
    limit_q_max: tuple[str, ...]
    slip: FloatArray
    p_stator_pu: FloatArray
    p_rotor_pu: FloatArray  #: through the converters, -s P_s
    q_converter_max_pu: FloatArray  #: G = sqrt(S_g^2 - P_g^2), the converter's share either way
    circle_q_min_pu: FloatArray  #: (n, 3) each circle's lower end of Q_s (NaN: P_s outside)
    circle_q_max_pu: FloatArray  #: (n, 3) each circle's upper end of Q_s
    feasible: npt.NDArray[np.bool_]  #: P_s inside every circle and P_g within the converter


def q_range(arr: CapabilityArrays, p_pu: npt.ArrayLike, v_pu: npt.ArrayLike) -> QRange:
    """Q range of each turbine at active power P and terminal voltage V (machine pu)."""
    p = np.atleast_1d(np.asarray(p_pu, dtype=float))
    v = np.broadcast_to(np.asarray(v_pu, dtype=float), p.shape)
    w, ps, *_ = _power_split(arr, p)
    pg = p - ps
    s = 1.0 - w
    u = np.ones((p.size, 3))
    u[:, 2] = _voltage_factor(s, arr.line.b)[0]
    v2 = v[:, None] ** 2
    c = -arr.kappa * v2
    r_raw = arr.rho * v2 * u - ps[:, None] ** 2
    inside = r_raw >= 0.0
    root = np.sqrt(np.where(inside, r_raw, np.nan))
    hi = c + root
    lo = c - root
    g2 = arr.s_g_max**2 - pg**2
    g = np.sqrt(np.maximum(g2, 0.0))
    k_hi = np.nanargmin(np.where(inside, hi, np.inf), axis=1)
    k_lo = np.nanargmax(np.where(inside, lo, -np.inf), axis=1)
    rows = np.arange(p.size)
    q_max = hi[rows, k_hi] + g
    q_min = lo[rows, k_lo] - g
    feasible = np.all(inside, axis=1) & (g2 >= 0.0) & (q_min <= q_max)
    return QRange(
        q_min_pu=np.where(feasible, q_min, np.nan),
        q_max_pu=np.where(feasible, q_max, np.nan),
        limit_q_min=tuple(LIMITS[k] for k in k_lo),
        limit_q_max=tuple(LIMITS[k] for k in k_hi),
        slip=s,
        p_stator_pu=ps,
        p_rotor_pu=pg,
        q_converter_max_pu=g,
        circle_q_min_pu=lo,
        circle_q_max_pu=hi,
        feasible=feasible,
    )


#: grid of the reach check (:func:`reachable`): P points over [Pmin, Po] and V points over the
#: voltage limits. A turbine whose feasible set is smaller than one cell would be missed, but
#: then it is a sliver no dispatch could hold either
REACH_P_POINTS = 21
REACH_V_POINTS = 5


def reachable(
    arr: CapabilityArrays,
    p_lo_pu: npt.ArrayLike,
    p_hi_pu: npt.ArrayLike,
    v_lo_pu: float,
    v_hi_pu: float,
) -> npt.NDArray[np.bool_]:
    """Per turbine: does any point of P in [p_lo, p_hi] (on its speed line) at a terminal voltage
    in [v_lo, v_hi] lie inside the machine (every circle, the converter)? A grid of
    :data:`REACH_P_POINTS` x :data:`REACH_V_POINTS` points, vectorised. (machine pu)"""
    lo = np.atleast_1d(np.asarray(p_lo_pu, dtype=float))
    hi = np.atleast_1d(np.asarray(p_hi_pu, dtype=float))
    n = lo.size
    f = np.linspace(0.0, 1.0, REACH_P_POINTS)
    v = np.linspace(v_lo_pu, v_hi_pu, REACH_V_POINTS)
    p = lo[:, None, None] + (hi - lo)[:, None, None] * f[None, :, None]  # (n, nP, 1)
    shape = (n, REACH_P_POINTS, REACH_V_POINTS)
    p_all = np.broadcast_to(p, shape).ravel()
    v_all = np.broadcast_to(v[None, None, :], shape).ravel()
    k = REACH_P_POINTS * REACH_V_POINTS
    tiled = CapabilityArrays(
        kappa=np.repeat(arr.kappa, k, axis=0),
        rho=np.repeat(arr.rho, k, axis=0),
        s_g_max=np.repeat(arr.s_g_max, k),
        line=SpeedLine(np.repeat(arr.line.a, k), np.repeat(arr.line.b, k)),
    )
    ok = q_range(tiled, p_all, v_all).feasible.reshape(n, k)
    return np.asarray(ok.any(axis=1))


@dataclass(frozen=True)
class MachineEnvelope:
    """The machine's Q range over P in 0..Pn at one rotor speed held (the usual DFIG chart),
    at one terminal voltage, and the limit that sets each end [MW, MVAr, pu]."""

    omega_pu: float
    v_pu: float
    p_mw: FloatArray  #: (n,)
    q_min_mvar: FloatArray  #: (n,) NaN where no Q is feasible
    q_max_mvar: FloatArray
    limit_q_min: tuple[str, ...]  #: of :data:`LIMITS`, or "infeasible"
    limit_q_max: tuple[str, ...]


def machine_envelope(
    cap: MachineCapability, omega_pu: float, v_pu: float = 1.0, n_points: int = 81
) -> MachineEnvelope:
    """The Q range over P in 0..Pn (Pn: the machine base) at rotor speed ``omega_pu`` held
    (the slip does not follow the deloaded line here: a machine chart at one speed)."""
    p = np.linspace(0.0, 1.0, n_points)
    arr = CapabilityArrays.of(
        [cap] * p.size, SpeedLine(np.full(p.size, omega_pu), np.zeros(p.size))
    )
    rng = q_range(arr, p, v_pu)
    ok = rng.feasible
    s = cap.s_base_mva
    return MachineEnvelope(
        omega_pu=float(omega_pu),
        v_pu=float(v_pu),
        p_mw=p * s,
        q_min_mvar=np.where(ok, rng.q_min_pu, np.nan) * s,
        q_max_mvar=np.where(ok, rng.q_max_pu, np.nan) * s,
        limit_q_min=tuple(
            k if f else "infeasible" for k, f in zip(rng.limit_q_min, ok, strict=True)
        ),
        limit_q_max=tuple(
            k if f else "infeasible" for k, f in zip(rng.limit_q_max, ok, strict=True)
        ),
    )


@dataclass(frozen=True)
class TurbineChart:
    """The P-Q chart of one turbine at one wind speed, for several terminal voltages [MW, MVAr]."""

    model_name: str
    wind_speed_ms: float
    deload_pct: float
    v_pu: tuple[float, ...]
    p_mw: FloatArray  #: (n_p,)
    slip: FloatArray  #: (n_p,)
    q_min_mvar: FloatArray  #: (n_v, n_p)
    q_max_mvar: FloatArray  #: (n_v, n_p)
    limit_q_min: tuple[tuple[str, ...], ...]  #: (n_v, n_p)
    limit_q_max: tuple[tuple[str, ...], ...]
    q_converter_max_mvar: FloatArray  #: (n_p,)
    assumptions: dict[str, float]
    #: the machine's chart over 0..Pn at the rotor speed of Po (for the figure), or None
    envelope: MachineEnvelope | None = None

    def csv_rows(self) -> list[dict[str, Any]]:
        rows = []
        for i, v in enumerate(self.v_pu):
            for j, p in enumerate(self.p_mw):
                rows.append(
                    {
                        "v_pu": v,
                        "p_mw": float(p),
                        "slip": float(self.slip[j]),
                        "q_min_mvar": float(self.q_min_mvar[i, j]),
                        "q_max_mvar": float(self.q_max_mvar[i, j]),
                        "limit_q_min": self.limit_q_min[i][j],
                        "limit_q_max": self.limit_q_max[i][j],
                        "q_converter_max_mvar": float(self.q_converter_max_mvar[j]),
                    }
                )
        return rows


def turbine_chart(
    model: TurbineModel,
    wind_speed_ms: float,
    v_pu: tuple[float, ...] = (0.95, 1.0, 1.05),
    deload_pct: float | None = None,
    n_points: int = 41,
) -> TurbineChart:
    """Q range over P in [P1, Po] at ``wind_speed_ms``, one curve per terminal voltage."""
    from windcli.turbine.operating import (
        check_wind,
        optimum_speed_power,
        running_mask,
        running_range,
    )

    u = check_wind([wind_speed_ms])
    if not bool(running_mask(model, u)[0]):
        raise InputError(
            "wind_speed_ms",
            "value",
            wind_speed_ms,
            f"a wind speed within {running_range(model)} (the turbine is stopped outside)",
        )
    for v in v_pu:
        if not (math.isfinite(v) and v > 0):
            raise InputError("v_pu", "value", v, "a positive terminal voltage [pu]")
    cap = load_capability(model)
    deload = model.deload_pct if deload_pct is None else float(deload_pct)
    line = speed_line(model, u, [deload])
    _, po = optimum_speed_power(model, u)
    p = np.linspace((1.0 - deload / 100.0) * po[0], po[0], n_points)
    arr = CapabilityArrays.of(
        [cap] * p.size, SpeedLine(np.full(p.size, line.a[0]), np.full(p.size, line.b[0]))
    )
    q_min, q_max, l_min, l_max = [], [], [], []
    rng = q_range(arr, p, 1.0)
    for v in v_pu:
        rng = q_range(arr, p, v)
        q_min.append(rng.q_min_pu)
        q_max.append(rng.q_max_pu)
        l_min.append(
            tuple(
                k if f else "infeasible" for k, f in zip(rng.limit_q_min, rng.feasible, strict=True)
            )
        )
        l_max.append(
            tuple(
                k if f else "infeasible" for k, f in zip(rng.limit_q_max, rng.feasible, strict=True)
            )
        )
    s = cap.s_base_mva
    return TurbineChart(
        model_name=model.name,
        wind_speed_ms=float(u[0]),
        deload_pct=deload,
        v_pu=tuple(float(v) for v in v_pu),
        p_mw=p * s,
        slip=rng.slip,
        q_min_mvar=np.array(q_min) * s,
        q_max_mvar=np.array(q_max) * s,
        limit_q_min=tuple(l_min),
        limit_q_max=tuple(l_max),
        q_converter_max_mvar=rng.q_converter_max_pu * s,
        assumptions={
            "s_base_mva": s,
            "stator_current_max_pu": cap.i_s_max_pu,
            "rotor_current_max_pu": cap.i_r_max_pu,
            "rotor_voltage_max_pu": cap.v_r_max_pu,
            "gsc_rating_pu": cap.s_g_max_pu,
        },
        envelope=machine_envelope(cap, float(line.omega_pu(po[0])[0])),
    )


def plot_turbine_chart(chart: TurbineChart, path: str, output: Any = None) -> None:
    """The turbine's P-Q chart (windcli/turbine/chart_figure.py); ``output``: a FigureOutput."""
    from windcli.turbine.chart_figure import plot_turbine_chart as draw

    draw(chart, path, output)
