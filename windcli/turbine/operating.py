"""Optimum and deloaded operating points, speed reference and steady-state pitch, eqs. (14)-(25).

For a wind speed U the turbine has an optimum point (omega_r0, Po) on P = k_opo omega^3 (14), (21)
and a deloaded point (omega_r1, P1 = k_del Po) (18)-(20). windcli's reading of (20) (see
docs/turbine.md): the deloaded point is where the rotor, over-speeding at beta = 0, extracts
k_del Po, i.e. Cp(lambda_1, 0) = k_del Po / (0.5 rho A U^3) with lambda_1 > lambda_opt; below rated
wind that is one fixed curve P = k_op1 omega^3. A set-point P_set in [P1, Po] gives the speed
reference on the line (17)/(23) between the two points, and the pitch angle is the one at which
the aerodynamic power at that speed equals P_set: the steady state the pitch loop of (24) reaches.

Speed window (a departure: the paper has only the upper limit, sec. II-D; docs/turbine.md,
"Speed window"): the generator runs between ``speed_min_pu`` and ``speed_max_pu``. Along the wind
speed the optimum point (:func:`operating_speed_pu`) has four segments: from cut-in to the wind at
which lambda_opt reaches speed_min, constant speed speed_min with the power of Cp(lambda, 0) at
that lambda (above lambda_opt, so less than P_opt); the optimum-lambda segment (13)-(16) (MPPT,
the paper's); constant speed speed_max with Cp(lambda, 0) below lambda_opt up to the rated power;
the rated power with pitch (25). The deloaded point lies above the optimum speed (20), so the
deloaded line (17)/(23) starts at or above speed_min and is capped at speed_max: it stays in the
window.

Speed limit: omega_r1 is capped at ``speed_max_pu``; where the deloaded point would need more,
the line ends at (omega_max, P1) and pitch supplies the rest of the deload (``speed_limited``).
Above rated wind (the optimum power reaches the rated power), Po is the rated power, the speed
reference is that of (25), omega_ref = P_max / T_mec with omega on the optimum curve and capped at
the speed limit, and pitch limits the power.

References
----------
.. [1] R. G. de Almeida, E. D. Castronuovo, J. A. Pecas Lopes, "Optimum Generation Control in
   Wind Parks When Carrying Out System Operator Requests", IEEE Trans. Power Systems,
   sec. II-C, II-D.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from windcli.core.errors import InputError
from windcli.core.types import BoolArray, FloatArray
from windcli.turbine.aero import (
    aerodynamic_power_pu,
    lambda_opt,
    optimum_speed_pu,
    power_coefficient,
    tip_speed_ratio,
    wind_power_pu,
)
from windcli.turbine.losses import rotor_loss_of_output_pu, rotor_loss_pu
from windcli.turbine.model import TurbineModel

ArrayLike = npt.ArrayLike

#: a set-point within this distance of Po or P1 is taken as Po or P1 [MW]: the dispatch's
#: interior point method meets its bounds to ~1e-10 pu on 100 MVA = 1e-8 MW, so 1e-6 MW (1 W)
#: absorbs solver round-off without hiding a real excursion
SETPOINT_TOL_MW = 1e-6

#: grid of the pitch scan [deg]: Cp(lambda, beta) of (11)-(12) is not monotonic in beta for
#: lambda above about 7 (the 0.035/(beta^3 + 1) term), so the first root is bracketed on a scan
#: before it is refined by bisection
PITCH_SCAN_STEP_DEG = 0.05

#: bisection steps: the 0.05 deg bracket shrinks to 0.05 * 2^-60 deg, far below round-off
BISECTION_STEPS = 60


def operating_speed_pu(model: TurbineModel, wind_speed_ms: ArrayLike) -> FloatArray:
    """omega_r0, the speed of the optimum point: omega at lambda_opt, eqs. (13) and (16), held in
    the speed window [speed_min_pu, speed_max_pu]. [pu]

    Departure (docs/turbine.md, "Speed window"): the paper caps the speed at the limit of sec.
    II-D only; a DFIG's rotor converter, rated for a fraction of the machine's voltage, also sets
    a minimum speed (the largest slip it can feed), so below the wind at which lambda_opt reaches
    speed_min the rotor runs at speed_min and lambda > lambda_opt.
    """
    omega_opt = optimum_speed_pu(model, wind_speed_ms)  # Eq. (13), (16)
    # departure: the lower end of the window; inside it np.clip returns omega_opt bit for bit
    return np.clip(omega_opt, model.speed_min_pu, model.speed_max_pu)


def speed_window_error(
    model: TurbineModel, omega_pu: ArrayLike, what: str = "speed"
) -> InputError | None:
    """An :class:`InputError` naming the first speed outside the window (None when all are in):
    a point outside the machine said as such, not left to a solver."""
    w = np.atleast_1d(np.asarray(omega_pu, dtype=float))
    # 1e-9 pu: the window's ends are reached by np.clip and by the line (17), exact to round-off
    out = np.flatnonzero(
        np.isfinite(w) & ((w < model.speed_min_pu - 1e-9) | (w > model.speed_max_pu + 1e-9))
    )
    if not out.size:
        return None
    v = float(w[out[0]])
    return InputError(
        model.source,
        what,
        f"{v:.4g} pu ({v * model.synchronous_speed_rpm:.0f} rpm, slip {1 - v:+.3f})",
        f"a generator speed in the window {model.speed_min_pu:g}..{model.speed_max_pu:g} pu "
        f"({model.speed_min_pu * model.synchronous_speed_rpm:.0f}.."
        f"{model.speed_max_pu * model.synchronous_speed_rpm:.0f} rpm) of {model.name}",
    )


def optimum_point(
    model: TurbineModel, wind_speed_ms: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The optimum point (omega_r0, Po) of :func:`optimum_speed_power` and its pitch angle
    beta_0 for each wind speed: 0 below rated wind, above it from
    :func:`steady_state_pitch_deg` (the rotor takes the rated power plus its loss).

    Returns
    -------
    omega_r0_pu, po_pu, beta0_deg : numpy.ndarray
        [pu], [pu of rated power], [deg]; NaN where the turbine is stopped
    """
    running, u_run, omega0, po = _optimum_unmasked(model, wind_speed_ms)
    po_mec = po + rotor_loss_of_output_pu(model, po, omega0)  # = p_free below rated wind
    beta0 = steady_state_pitch_deg(model, omega0, u_run, po_mec)  # 0 below rated, (25) above
    nan = np.nan
    return np.where(running, omega0, nan), np.where(running, po, nan), np.where(running, beta0, nan)


def optimum_speed_power(
    model: TurbineModel, wind_speed_ms: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """The optimum point (omega_r0, Po) for each wind speed without its pitch angle: what the
    available power of eq. (6) needs (the pitch's scan and bisection were 6 % of the CPU of a
    profiled 2000-step sweep of the 74-turbine ROWP, every step above rated wind pitched).

    Po is the electrical output: the optimum power P_opt less the rotor copper loss at the
    reference reactive output and voltage (:mod:`windcli.turbine.losses`; a departure,
    docs/turbine.md). Below rated wind: omega_r0 on lambda_opt (13), (16), P_opt (10), (14),
    beta_0 = 0, with omega_r0 held in the speed window (:func:`operating_speed_pu`; a departure:
    at speed_min or speed_max the power is Cp(lambda, 0) of (11)-(12) at that speed's lambda,
    not Cp max). Above rated wind: Po = the rated power, omega_r0 the optimum speed capped at the
    speed limit (the reference of (25)); pitch limits the rotor (:func:`optimum_point`).
    Wind speeds outside [cut-in, cut-out] give NaN (the turbine is stopped).

    Returns
    -------
    omega_r0_pu, po_pu : numpy.ndarray
        [pu], [pu of rated power]
    """
    running, _, omega0, po = _optimum_unmasked(model, wind_speed_ms)
    return np.where(running, omega0, np.nan), np.where(running, po, np.nan)


def _optimum_unmasked(
    model: TurbineModel, wind_speed_ms: ArrayLike
) -> tuple[BoolArray, FloatArray, FloatArray, FloatArray]:
    """(running, the wind speeds with cut-in where stopped, omega_r0, Po): the optimum point's
    arithmetic on every element, before the stopped ones are masked."""
    from windcli.turbine.power_curve import require_cp_model

    require_cp_model(model, "the optimum point's speed and pitch")
    u = np.asarray(wind_speed_ms, dtype=float)
    running = running_mask(model, u)
    u_run = np.where(running, u, model.cut_in_ms)  # keep the arithmetic finite; masked below
    omega0 = operating_speed_pu(model, u_run)  # Eq. (16) in the speed window (a departure)
    p_free = aerodynamic_power_pu(model, omega0, 0.0, u_run)  # Eq. (10), (14) at beta = 0
    # departure (docs/turbine.md, "Rotor loss"): Po is the electrical output, the optimum
    # mechanical power less the rotor copper loss R_r |i_r|^2 at the reference Q and V, capped
    # at the rated power above rated wind
    po = np.minimum(p_free - rotor_loss_pu(model, p_free, omega0), 1.0)
    return running, u_run, omega0, po


#: the segments of the operating line along the wind speed (:func:`line_segment`)
SEGMENT_STOPPED, SEGMENT_SPEED_MIN, SEGMENT_MPPT, SEGMENT_SPEED_MAX, SEGMENT_RATED = range(5)
SEGMENT_NAMES = ("stopped", "speed-min", "mppt", "speed-max", "rated")


def line_segment(
    model: TurbineModel, wind_speed_ms: ArrayLike, po_pu: ArrayLike | None = None
) -> npt.NDArray[np.int_]:
    """Which segment of the operating line each wind speed is on (:data:`SEGMENT_NAMES`).

    ``speed-min``: omega_r0 held at speed_min (a departure, docs/turbine.md "Speed window");
    ``mppt``: lambda_opt, the paper's (13)-(16); ``speed-max``: held at the speed limit of sec.
    II-D below the rated power; ``rated``: the rated power with pitch (25). ``po_pu``: the
    optimum point's Po when already computed (else :func:`optimum_point`'s).
    """
    u = np.asarray(wind_speed_ms, dtype=float)
    po = optimum_speed_power(model, u)[1] if po_pu is None else np.asarray(po_pu, dtype=float)
    w_opt = optimum_speed_pu(model, u)  # Eq. (13), (16)
    seg = np.where(
        w_opt < model.speed_min_pu,
        SEGMENT_SPEED_MIN,
        np.where(w_opt > model.speed_max_pu, SEGMENT_SPEED_MAX, SEGMENT_MPPT),
    )
    seg = np.where(po >= 1.0, SEGMENT_RATED, seg)
    return np.asarray(np.where(np.isnan(po), SEGMENT_STOPPED, seg))


@dataclass(frozen=True)
class OperatingLine:
    """The optimum points along the wind speed (NaN where stopped): speed, power and segment."""

    model_name: str
    wind_speed_ms: FloatArray
    omega_r0_pu: FloatArray
    po_mw: FloatArray
    segment: npt.NDArray[np.int_]  #: index into :data:`SEGMENT_NAMES`

    def segment_names(self) -> tuple[str, ...]:
        return tuple(SEGMENT_NAMES[k] for k in self.segment)

    def segment_edges_ms(self) -> dict[str, tuple[float, float]]:
        """The first and last wind speed of each segment present on this grid. [m/s]"""
        out = {}
        for k, name in enumerate(SEGMENT_NAMES[1:], start=1):
            on = self.wind_speed_ms[self.segment == k]
            if on.size:
                out[name] = (float(on.min()), float(on.max()))
        return out


def operating_line(model: TurbineModel, wind_speed_ms: ArrayLike) -> OperatingLine:
    """The operating line of the turbine (the optimum point of every wind speed) with its
    segments: speed_min, the paper's optimum lambda (13)-(16), the speed limit, the rated power
    (25). Vectorised over the wind speeds."""
    u = check_wind(wind_speed_ms)
    w0, po = optimum_speed_power(model, u)
    return OperatingLine(
        model_name=model.name,
        wind_speed_ms=u,
        omega_r0_pu=w0,
        po_mw=po * model.rated_power_mw,
        segment=line_segment(model, u, po),
    )


def available_power_mw(
    model: TurbineModel, wind_speed_ms: ArrayLike
) -> tuple[FloatArray, BoolArray]:
    """The available power Po of eq. (6) at each wind speed [MW], 0 where the turbine is
    stopped, and the stopped mask: :func:`optimum_speed_power`'s Po times the rated power (the one
    place Po in MW is made; a park's, per turbine, is
    :meth:`windcli.turbine.fleet.Fleet.available_power_mw`)."""
    if model.power_curve is not None:  # a power-curve model: Po is its curve (power_curve.py)
        from windcli.turbine import power_curve

        return power_curve.available_power_mw(model, wind_speed_ms)
    _, po_pu = optimum_speed_power(model, wind_speed_ms)
    stopped = np.isnan(po_pu)
    return np.where(stopped, 0.0, po_pu) * model.rated_power_mw, stopped


def optimum_aero_power_pu(model: TurbineModel, wind_speed_ms: ArrayLike) -> FloatArray:
    """What the rotor takes at the optimum point: Po plus its rotor loss, eq. (10) at
    (omega_r0, beta_0) (NaN where stopped). [pu of rated power]"""
    u = np.asarray(wind_speed_ms, dtype=float)
    w0, po, beta0 = optimum_point(model, u)
    u_run = np.where(np.isnan(po), model.cut_in_ms, u)
    p_mec = aerodynamic_power_pu(model, np.nan_to_num(w0, nan=1.0), np.nan_to_num(beta0), u_run)
    return np.where(np.isnan(po), np.nan, p_mec)


def running_mask(model: TurbineModel, wind_speed_ms: ArrayLike) -> BoolArray:
    """True where the turbine runs: run_from <= U <= cut-out (both inclusive). run_from is the
    cut-in, or above it where the rotor at speed_min gives no power there (a departure,
    docs/turbine.md "Speed window"; the model loader sets it)."""
    u = np.asarray(wind_speed_ms, dtype=float)
    return (u >= model.run_from_ms) & (u <= model.cut_out_ms)


def running_range(model: TurbineModel) -> str:
    """Where the turbine runs, in words for messages (cut-in, and the speed window's start)."""
    if model.run_from_ms <= model.cut_in_ms:
        return f"cut-in {model.cut_in_ms:g} .. cut-out {model.cut_out_ms:g} m/s"
    return (
        f"{model.run_from_ms:.4g} .. cut-out {model.cut_out_ms:g} m/s (cut-in "
        f"{model.cut_in_ms:g} m/s, but below {model.run_from_ms:.4g} m/s the rotor at its "
        f"minimum speed {model.speed_min_pu:g} pu gives no power)"
    )


def deloaded_point(
    model: TurbineModel,
    wind_speed_ms: ArrayLike,
    deload_pct: ArrayLike,
    omega_r0_pu: ArrayLike,
    po_pu: ArrayLike,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The deloaded point (omega_r1, P1) of eqs. (18)-(22), speed limit applied.

    P1 = k_del Po (18)-(19), both electrical outputs. The unlimited omega_r1 is the speed above
    omega_r0 at which Cp(lambda, 0) 0.5 rho A U^3 = P1 + R_r |i_r|^2 (the over-speed reading of
    (20), with the rotor loss of :mod:`windcli.turbine.losses` at that speed); below rated wind
    and without the loss this equals (k_del k_opo / k_op1)^(1/3) omega_r0 of (22). When it
    exceeds the speed limit, omega_r1 is the limit and pitch does the rest.

    Returns
    -------
    omega_r1_pu, omega_r1_unlimited_pu, p1_pu : numpy.ndarray
        [pu], [pu], [pu of rated power]
    """
    u = np.asarray(wind_speed_ms, dtype=float)
    w0 = np.asarray(omega_r0_pu, dtype=float)
    po = np.asarray(po_pu, dtype=float)
    k_del = 1.0 - np.asarray(deload_pct, dtype=float) / 100.0  # Eq. (19)
    p1 = k_del * po  # Eq. (18)
    p_wind = wind_power_pu(model, u)
    omega_per_lambda = u / (model.rotor_radius_m * model.omega_turbine_base_rad_s)  # Eq. (13)
    # bisection on lambda in [lambda(omega_r0), 25]: Cp(lambda, 0) falls monotonically above
    # lambda_opt and is negative at 25 (1/lambda_i -> 0 there), so the root is bracketed (the
    # loss that P1 costs falls with the speed too, far more slowly: 1e-3 of the power's slope)
    lo = np.maximum(tip_speed_ratio(model, w0, u), lambda_opt())
    hi = np.full(np.broadcast(lo, p1, p_wind).shape, 25.0)
    lo = np.broadcast_to(lo, hi.shape).copy()
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        p_mec1 = p1 + rotor_loss_of_output_pu(model, p1, mid * omega_per_lambda)
        above = power_coefficient(mid, 0.0) * p_wind > p_mec1
        lo = np.where(above, mid, lo)
        hi = np.where(above, hi, mid)
    lam1 = 0.5 * (lo + hi)
    w1_free = np.maximum(lam1 * u / model.rotor_radius_m / model.omega_turbine_base_rad_s, w0)
    w1_free = np.where(k_del >= 1.0, w0, w1_free)  # no deload: the two points coincide
    w1 = np.minimum(w1_free, model.speed_max_pu)
    return w1, w1_free, p1


def deloaded_line_pu(
    omega_pu: ArrayLike,
    omega_r0_pu: ArrayLike,
    omega_r1_pu: ArrayLike,
    po_pu: ArrayLike,
    p1_pu: ArrayLike,
) -> FloatArray:
    """P_del(omega_r) on the line between (omega_r0, Po) and (omega_r1, P1), eq. (17). [pu]"""
    w = np.asarray(omega_pu, dtype=float)
    w0, w1 = np.asarray(omega_r0_pu, dtype=float), np.asarray(omega_r1_pu, dtype=float)
    po, p1 = np.asarray(po_pu, dtype=float), np.asarray(p1_pu, dtype=float)
    return p1 + (po - p1) / (w1 - w0) * (w1 - w)  # Eq. (17)


def deloaded_power_eq23(
    omega_pu: ArrayLike,
    omega_r0_pu: ArrayLike,
    po_pu: ArrayLike,
    k_del: ArrayLike,
    ratio: ArrayLike,
) -> FloatArray:
    """P_del(omega_r) in the paper's form (23), ratio = (k_del k_opo / k_op1)^(1/3) = w_r1/w_r0.

    Identical to (17) with omega_r1 = ratio * omega_r0 (22); kept to check the paper's algebra.
    """
    w = np.asarray(omega_pu, dtype=float)
    w0, po = np.asarray(omega_r0_pu, dtype=float), np.asarray(po_pu, dtype=float)
    k, r = np.asarray(k_del, dtype=float), np.asarray(ratio, dtype=float)
    return ((w - w0) * k + (r * w0 - w)) / ((r - 1.0) * w0) * po  # Eq. (23)


def speed_reference_pu(
    p_set_pu: ArrayLike,
    omega_r0_pu: ArrayLike,
    omega_r1_pu: ArrayLike,
    po_pu: ArrayLike,
    p1_pu: ArrayLike,
) -> FloatArray:
    """omega_ref with P_del(omega_ref) = P_set on the line (17), the reference of (24). [pu]

    Where the line is vertical (omega_r1 = omega_r0: no deload, or above rated wind at the speed
    limit) the reference is omega_r0 and pitch alone follows the set-point.
    """
    p = np.asarray(p_set_pu, dtype=float)
    w0, w1 = np.asarray(omega_r0_pu, dtype=float), np.asarray(omega_r1_pu, dtype=float)
    po, p1 = np.asarray(po_pu, dtype=float), np.asarray(p1_pu, dtype=float)
    span = po - p1
    flat = (w1 - w0 <= 0.0) | (span <= 0.0)
    frac = np.where(flat, 0.0, (po - p) / np.where(span > 0.0, span, 1.0))
    return np.where(flat, w0, w0 + frac * (w1 - w0))  # Eq. (17) solved for omega_r


def steady_state_pitch_deg(
    model: TurbineModel, omega_pu: ArrayLike, wind_speed_ms: ArrayLike, p_pu: ArrayLike
) -> FloatArray:
    """Pitch angle at which the aerodynamic power at omega equals ``p_pu``: the steady state of
    the pitch loop (24)-(25). [deg]

    The loop starts from beta = 0 and pitches up while the rotor accelerates, so the steady state
    is the smallest beta >= 0 with P_aero(omega, beta) = P. Cp(lambda, beta) of (11)-(12) is not
    monotonic in beta above lambda ~ 7, so that root is bracketed on a 0.05 deg scan of
    [0, pitch_max_deg] and refined by bisection. beta = 0 where the power at beta = 0 is already
    at or below P. NaN where no beta in the travel reaches P (or the input is NaN).
    """
    w, u, p = np.broadcast_arrays(
        np.asarray(omega_pu, dtype=float),
        np.asarray(wind_speed_ms, dtype=float),
        np.asarray(p_pu, dtype=float),
    )
    shape = w.shape
    w, u, p = w.ravel(), u.ravel(), p.ravel()
    grid = np.arange(0.0, model.pitch_max_deg + 0.5 * PITCH_SCAN_STEP_DEG, PITCH_SCAN_STEP_DEG)
    # 1e-12 relative: the end points of the deloaded line are at beta = 0 by construction and
    # their powers agree with P to round-off only
    tol = 1e-12 * np.abs(p)
    # the scan's first point, beta = 0, for all; the rest of the scan and the bisection only
    # where it is not crossed there (above rated wind): below rated beta = 0 at once. The same
    # elementwise arithmetic on fewer elements, so the same bits (tests/turbine/test_turbine.py);
    # the
    # whole scan for every step was a fifth of a profiled 144-step 40-turbine sweep chunk
    beta = np.zeros(len(p))
    pitch = ~(aerodynamic_power_pu(model, w, grid[0], u) - p <= tol)
    if pitch.any():
        w, u, p, tol = w[pitch], u[pitch], p[pitch], tol[pitch]
        excess = aerodynamic_power_pu(model, w[:, None], grid[None, :], u[:, None]) - p[:, None]
        crossed = excess <= tol[:, None]
        first = np.argmax(crossed, axis=1)
        found = crossed[np.arange(len(p)), first]
        lo = grid[np.maximum(first - 1, 0)]
        hi = grid[first]
        for _ in range(BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            still_above = aerodynamic_power_pu(model, w, mid, u) > p
            lo = np.where(still_above, mid, lo)
            hi = np.where(still_above, hi, mid)
        beta[pitch] = np.where(found, np.where(first == 0, 0.0, hi), np.nan)
    return beta.reshape(shape)


@dataclass(frozen=True)
class OperatingPoints:
    """Steady operating points of turbines (arrays in input order; NaN where ``stopped``).

    ``deload_pct`` is the deloaded curve in use (the search may have moved it above the model's
    or park's default, ``curve_moved``). ``speed_limited``: the deloaded point would need a speed
    above ``speed_max_pu``, so the line ends at the limit and pitch takes over. ``above_rated``:
    Po is the rated power and pitch limits it, speed reference (25).
    """

    model_name: str
    calibration: str
    wind_speed_ms: FloatArray
    stopped: BoolArray
    above_rated: BoolArray
    speed_limited: BoolArray
    #: omega_r0 held at speed_min_pu (low wind, lambda above lambda_opt; a departure from the
    #: paper, docs/turbine.md "Speed window")
    at_speed_min: BoolArray
    #: omega_r0 held at speed_max_pu below the rated power (lambda below lambda_opt)
    at_speed_max: BoolArray
    curve_moved: BoolArray
    deload_pct: FloatArray
    p_set_mw: FloatArray
    po_mw: FloatArray
    p1_mw: FloatArray
    omega_r0_pu: FloatArray
    omega_r1_pu: FloatArray
    omega_r1_unlimited_pu: FloatArray
    omega_ref_pu: FloatArray
    pitch_deg: FloatArray
    tip_speed_ratio: FloatArray
    cp: FloatArray
    p_aero_mw: FloatArray
    #: the rotor copper loss of the set-point at the reference Q and V (p_aero = p_set + loss)
    rotor_loss_mw: FloatArray
    t_mec_pu: FloatArray
    t_mec_knm: FloatArray
    generator_rpm: FloatArray

    def state(self) -> list[str]:
        """Per turbine: 'stopped', or 'operating' with the flags that apply."""
        out = []
        for i in range(len(self.wind_speed_ms)):
            if self.stopped[i]:
                out.append("stopped")
                continue
            flags = [
                name
                for name, on in (
                    ("above-rated", self.above_rated[i]),
                    ("speed-min", self.at_speed_min[i]),
                    ("speed-max", self.at_speed_max[i]),
                    ("speed-limited", self.speed_limited[i]),
                    ("new-curve", self.curve_moved[i]),
                )
                if on
            ]
            out.append("operating" + (f" ({', '.join(flags)})" if flags else ""))
        return out

    def row(self, i: int) -> dict[str, Any]:
        """One turbine's point; keys name the quantity and its unit; None where stopped."""

        def num(a: FloatArray) -> float | None:
            return None if self.stopped[i] else float(a[i])

        return {
            "state": "stopped" if self.stopped[i] else "operating",
            "wind_speed_ms": float(self.wind_speed_ms[i]),
            "above_rated": bool(self.above_rated[i]),
            "speed_limited": bool(self.speed_limited[i]),
            "at_speed_min": bool(self.at_speed_min[i]),
            "at_speed_max": bool(self.at_speed_max[i]),
            "curve_moved": bool(self.curve_moved[i]),
            "deload_pct": num(self.deload_pct),
            "p_set_mw": num(self.p_set_mw),
            "po_mw": num(self.po_mw),
            "p1_mw": num(self.p1_mw),
            "omega_r0_pu": num(self.omega_r0_pu),
            "omega_r1_pu": num(self.omega_r1_pu),
            "omega_r1_unlimited_pu": num(self.omega_r1_unlimited_pu),
            "omega_ref_pu": num(self.omega_ref_pu),
            "generator_rpm": num(self.generator_rpm),
            "pitch_deg": num(self.pitch_deg),
            "lambda": num(self.tip_speed_ratio),
            "cp": num(self.cp),
            "p_aero_mw": num(self.p_aero_mw),
            "rotor_loss_mw": num(self.rotor_loss_mw),
            "t_mec_pu": num(self.t_mec_pu),
            "t_mec_knm": num(self.t_mec_knm),
        }


def check_wind(wind_speed_ms: ArrayLike, source: str = "wind_speed_ms") -> FloatArray:
    """Finite, non-negative wind speeds, or an :class:`InputError`."""
    u = np.atleast_1d(np.asarray(wind_speed_ms, dtype=float))
    bad = np.flatnonzero(~np.isfinite(u) | (u < 0))
    if bad.size:
        raise InputError(
            source, "wind speed", float(u[bad[0]]), "a finite, non-negative speed [m/s]"
        )
    return u


def smallest_deload_pct(
    model: TurbineModel, po_mw: ArrayLike, p_set_mw: ArrayLike, deload_pct: ArrayLike
) -> FloatArray:
    """The deload search: the smallest pre-defined deloaded curve whose range holds P_set.

    The curves are ``deload_pct + k * deload_step_pct`` (k = 0, 1, ...), up to
    ``deload_max_pct``. Returns the deload for each turbine (``deload_pct`` itself when P_set is
    already in [P1, Po]); NaN when even the largest curve does not reach down to P_set. The range
    [k_del Po, Po] widens as the deload grows, so the first sufficient curve is found directly;
    the candidate and the one before it are checked against the range.
    """
    po = np.asarray(po_mw, dtype=float)
    p = np.asarray(p_set_mw, dtype=float)
    d0 = np.asarray(deload_pct, dtype=float)
    step = model.deload_step_pct

    def reaches(d: FloatArray) -> BoolArray:
        return (1.0 - d / 100.0) * po <= p + SETPOINT_TOL_MW  # Eq. (18)-(19)

    with np.errstate(divide="ignore", invalid="ignore"):
        needed = 100.0 * (1.0 - p / po)
    k = np.maximum(np.ceil((needed - d0) / step), 0.0)
    k = np.where(np.isfinite(k), k, 0.0)
    k = np.where((k > 0) & reaches(d0 + (k - 1) * step), k - 1, k)  # round-off in ceil
    k = np.where(reaches(d0 + k * step), k, k + 1)
    d = d0 + k * step
    return np.where(d <= model.deload_max_pct + 1e-9, d, np.nan)


def operating_points(
    model: TurbineModel,
    wind_speed_ms: ArrayLike,
    p_set_mw: ArrayLike | None = None,
    deload_pct: ArrayLike | None = None,
    *,
    search: bool = True,
    source: str = "p_set_mw",
    names: tuple[str, ...] | None = None,
) -> OperatingPoints:
    """Steady operating points for wind speeds and active power set-points (vectorised).

    Parameters
    ----------
    wind_speed_ms : array_like
        Wind speed per turbine; outside [cut-in, cut-out] the turbine is stopped. [m/s]
    p_set_mw : array_like, optional
        Active power set-point (default: Po). Above Po is bad input; below P1 the deload search
        picks a new curve (``search``) or it is bad input. [MW]
    deload_pct : array_like, optional
        The deloaded curve in use before any search (default: the model's). [%]
    names : tuple of str, optional
        Turbine names for error messages.
    """
    u = check_wind(wind_speed_ms)
    n = u.size
    d_in = np.broadcast_to(
        np.asarray(model.deload_pct if deload_pct is None else deload_pct, dtype=float), (n,)
    ).copy()
    w0, po = optimum_speed_power(model, u)
    stopped = np.isnan(po)
    segment = line_segment(model, u, po)
    rated = model.rated_power_mw
    po_mw = po * rated
    if p_set_mw is None:
        p_set = np.where(stopped, 0.0, po_mw)
    else:
        p_set = np.broadcast_to(np.asarray(p_set_mw, dtype=float), (n,)).copy()
    label = (lambda i: names[i]) if names is not None else (lambda i: f"turbine {i}")
    bad = np.flatnonzero(~np.isfinite(p_set) | (p_set < -SETPOINT_TOL_MW))
    if bad.size:
        i = int(bad[0])
        raise InputError(source, f"set-point of {label(i)}", float(p_set[i]), "a power >= 0 [MW]")
    po_or_zero = np.where(stopped, 0.0, po_mw)
    over = np.flatnonzero(p_set > po_or_zero + SETPOINT_TOL_MW)
    if over.size:
        i = int(over[0])
        why = (
            f"the turbine is stopped at {u[i]:g} m/s (runs within {running_range(model)}): 0 MW"
            if stopped[i]
            else f"at most Po = {po_mw[i]:.6g} MW at {u[i]:g} m/s"
        )
        raise InputError(source, f"set-point of {label(i)}", float(p_set[i]), why)
    p_set = np.where(stopped, np.nan, np.minimum(p_set, po_mw))
    d_use = np.where(stopped, np.nan, d_in)
    p1_mw = (1.0 - d_in / 100.0) * po_mw  # Eq. (18)-(19)
    below = ~stopped & (p_set < p1_mw - SETPOINT_TOL_MW)
    if below.any():
        found = smallest_deload_pct(model, po_mw, p_set, d_in)
        short = np.flatnonzero(below & (np.isnan(found) | ~search))
        if short.size:
            i = int(short[0])
            expected = (
                f"at least P1 = {p1_mw[i]:.6g} MW ({d_in[i]:g} % deload) at {u[i]:g} m/s"
                if not search
                else (
                    f"at least {(1 - model.deload_max_pct / 100) * po_mw[i]:.6g} MW, the "
                    f"largest deloaded curve ({model.deload_max_pct:g} %) at {u[i]:g} m/s"
                )
            )
            raise InputError(source, f"set-point of {label(i)}", float(p_set[i]), expected)
        d_use = np.where(below, found, d_use)
    moved = ~stopped & (d_use > d_in)
    w1, w1_free, p1 = deloaded_point(model, u, np.where(stopped, 0.0, d_use), w0, po)
    p_pu = p_set / rated
    p_pu = np.where(stopped, np.nan, np.maximum(p_pu, p1))  # a set-point a hair below P1 is P1
    w_ref = speed_reference_pu(p_pu, w0, w1, po, p1)  # Eq. (17), (24)
    # the line (17) runs from omega_r0 (in the window) up to omega_r1 (capped at speed_max): a
    # reference outside the window would be a point outside the machine, said as such
    outside = speed_window_error(model, w_ref, "speed reference (24)")
    if outside is not None:
        raise outside
    # the rotor takes the set-point plus the rotor loss it costs (departure: docs/turbine.md)
    loss = np.where(stopped, np.nan, rotor_loss_of_output_pu(model, p_pu, w_ref))
    beta = steady_state_pitch_deg(model, w_ref, u, p_pu + loss)  # Eq. (24)-(25), steady state
    lam = tip_speed_ratio(model, w_ref, u)  # Eq. (13)
    cp = power_coefficient(lam, beta)  # Eq. (11)-(12)
    p_aero = aerodynamic_power_pu(model, w_ref, beta, u)  # Eq. (10)
    t_pu = p_aero / w_ref  # Eq. (24): omega_ref = P / T_mec
    t_knm = p_aero * model.rated_power_kw / (w_ref * model.generator_base_rad_s)
    return OperatingPoints(
        model_name=model.name,
        calibration=model.describe_calibration(),
        wind_speed_ms=u,
        stopped=stopped,
        above_rated=~stopped & (po >= 1.0),
        speed_limited=~stopped & (w1_free > model.speed_max_pu),
        at_speed_min=~stopped & (segment == SEGMENT_SPEED_MIN),
        at_speed_max=~stopped & (segment == SEGMENT_SPEED_MAX),
        curve_moved=moved,
        deload_pct=d_use,
        p_set_mw=p_set,
        po_mw=po_mw,
        p1_mw=p1 * rated,
        omega_r0_pu=w0,
        omega_r1_pu=np.where(stopped, np.nan, w1),
        omega_r1_unlimited_pu=np.where(stopped, np.nan, w1_free),
        omega_ref_pu=w_ref,
        pitch_deg=beta,
        tip_speed_ratio=lam,
        cp=cp,
        p_aero_mw=p_aero * rated,
        rotor_loss_mw=loss * rated,
        t_mec_pu=t_pu,
        t_mec_knm=t_knm,
        generator_rpm=w_ref * model.synchronous_speed_rpm,
    )
