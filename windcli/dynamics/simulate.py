"""Time-domain (RMS) simulation of the park carrying out system operator requests (sec. III).

The run (this module) ties together the events (:mod:`windcli.dynamics.events`: requests,
trips, the wind and the stops it causes), the park controller's dispatch of each event and the
turbines' supervisory references between events (:mod:`windcli.dynamics.supervisor`: speed and
set-point ramps, the PCC ramp limit, the frequency droop), the DAE
(:mod:`windcli.dynamics.dae`) and the integrator (:mod:`windcli.dynamics.integrator`: one
trapezoidal step by Newton's method).

The park is a semi-explicit DAE: the turbines' states x (the turbine model, ``model=``:
``reduced``, :mod:`windcli.dynamics.machines.reduced`, or ``third-order``,
:mod:`windcli.dynamics.machines.third_order`) and the network's bus voltages y = [theta, |V|] of
every non-grid bus, with

    dx/dt = f(x, V_turbine, set-points, wind)
    0     = S(V) - S_inj(x, |V|)            S = V conj(Ybus V), the load-flow equations (Kundur)

The grid bus is an infinite bus (V, angle fixed). The network is the park's own Y-bus
(:func:`windcli.network.ybus.build_admittance`), its Jacobian the power flow's
(:class:`windcli.network.powerflow.PowerFlowModel`). Integration: implicit trapezoidal rule on the
stacked DAE with a fixed step, solved by Newton's method on the sparse Jacobian (analytic network
part; finite differences for each turbine's block and its injections, vectorised over turbines,
so any model of the :class:`windcli.dynamics.machines.reduced.TurbineModel` form fits), with the LU
factors
reused while Newton converges fast ("dishonest" Newton) and refreshed when it slows. Events
(requests, wind steps) are step boundaries: the integration restarts there with the new inputs.

Initialisation: the power flow of the pre-request operating point (every turbine at Po of its wind
speed, ``q_initial_mvar`` each; sec. III-A: 0.27 MVAr), and every state from it, so that the run
is flat until the first event. At each request the dispatch (1)-(9) is solved (our IPM) with the
wind at that time; each turbine gets its P and Q set-points, the speed reference (24) of its
set-point on the deloaded line (17)/(23) and the pitch loop's steady state from
:func:`windcli.turbine.operating.operating_points`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from windcli.core.errors import InputError
from windcli.core.types import FloatArray
from windcli.dynamics.dae import ParkDAE, _tile_params, turbine_params
from windcli.dynamics.events import (
    AERO_MIN_WIND_MS,
    BRAKE_TORQUE_PU,
    OVERSPEED_TRIP_PU,
    STOP_RAMP_S,
    Outage,
    RequestEvent,
    StopRecord,
    TripEvent,
    WindSchedule,
    _check_requests,
    _n_samples,
    _step_grid,
    check_wind,
    outages,
)
from windcli.dynamics.integrator import NewtonState, trapezoid_step
from windcli.dynamics.machines import reduced as dfig
from windcli.dynamics.machines.reduced import ControlGains, Setpoints, TurbineParams
from windcli.dynamics.machines.registry import DEFAULT_MODEL, MODELS, machine_model
from windcli.dynamics.supervisor import (
    DispatchRule,
    DispatchSetpoints,
    FrequencySchedule,
    LfsmSettings,
    SetpointRamp,
    SpeedRamp,
    WindcliDispatch,
    falling_speed_ramp,
    setpoint_ramp,
)
from windcli.network.park import Park

if TYPE_CHECKING:
    from windcli.dispatch.problem import Weights
    from windcli.resource.availability import Availability

__all__ = [
    "DEFAULT_MODEL",
    "MODELS",
    "OVERSPEED_TRIP_PU",
    "STOP_RAMP_S",
    "AppliedRequest",
    "RequestEvent",
    "SimulationResult",
    "TripEvent",
    "WindSchedule",
    "_step_grid",
    "simulate",
]

#: the paper's pre-request reactive injection of every turbine, sec. III-A [MVAr]
Q_INITIAL_MVAR = 0.27

#: set-points within this of Po are "give all you have": the turbine stays on the optimum curve
#: (14) (as windcli.turbine.operating.SETPOINT_TOL_MW: the IPM meets its bounds to ~1e-8 MW)
AT_PO_TOL_MW = 1e-6

#: the most values the sampled trajectories may hold (states, P, Q and the bus voltages of every
#: sample): 5e7 float64 = 400 MB, several times that during post-processing. The paper park
#: stores 79 values a sample: 6.3e5 samples, 1.7 hours at 10 ms (30 s is 3000 samples)
MAX_STORED_VALUES = 50_000_000


@dataclass(frozen=True)
class AppliedRequest:
    """What one request made of the turbines (park order) [MW, MVAr, pu, deg]."""

    t_s: float
    p_request_mw: float
    q_request_mvar: float
    p_set_mw: FloatArray
    q_set_mvar: FloatArray
    omega_ref_pu: FloatArray  #: the speed reference (24) of each set-point
    pitch_steady_deg: FloatArray  #: the pitch loop's steady state at omega_ref (turbine issue)
    dispatch_status: str
    dispatch_pcc_p_mw: float
    dispatch_pcc_q_mvar: float
    #: why the park controller dispatched: "request", "wind" (a wind change), "trip",
    #: "frequency" (a change of the grid frequency, --frequency-file)
    reason: str = "request"
    #: the grid frequency in force [Hz] (None: no frequency series)
    f_hz: float | None = None
    #: the PCC P of the request without frequency response, and the droop's change on top of it
    #: (LFSM-O/U, supervisor.lfsm_delta_p_mw) [MW] (None: no frequency series)
    base_pcc_p_mw: float | None = None
    droop_delta_p_mw: float | None = None


@dataclass(frozen=True)
class SimulationResult:
    """Sampled trajectories (one row per step, park order of turbines) and the run's outcome.

    ``status`` is "completed" or "newton_failed" (then ``message`` names the time and reason and
    the arrays hold what was computed up to the last converged step).
    """

    status: str
    message: str
    park_name: str
    turbine_names: tuple[str, ...]
    step_s: float
    t_end_s: float
    t_s: FloatArray  #: (n_samples,)
    p_mw: FloatArray  #: (n_samples, n_turbine) turbine output at its bus
    q_mvar: FloatArray
    omega_pu: FloatArray
    pitch_deg: FloatArray
    v_pu: FloatArray  #: turbine bus voltage magnitude
    i_dr_pu: FloatArray
    i_qr_pu: FloatArray
    p_mec_mw: FloatArray  #: aerodynamic power (10)
    pcc_p_mw: FloatArray  #: (n_samples,) delivered to the grid at the grid bus
    pcc_q_mvar: FloatArray
    states: FloatArray  #: (n_samples, n_turbine, n_states of the model), machine pu / deg
    h_s: FloatArray  #: inertia constants (for energy balances) [s]
    rated_mw: FloatArray
    requests: tuple[AppliedRequest, ...]
    wind: WindSchedule
    wall_time_s: float
    newton_iterations: int
    factorizations: int
    extra: dict[str, object] = field(default_factory=dict)
    model: str = DEFAULT_MODEL  #: the turbine model (:data:`MODELS`)
    state_names: tuple[str, ...] = dfig.STATE_NAMES
    #: rotor copper loss R_r |i_r|^2 (None: a lossless model) [MW], (n_samples, n_turbine)
    rotor_loss_mw: FloatArray | None = None
    #: kinetic energy taken by the rotor brake of stopped turbines, per turbine (None: no
    #: restart) [MJ]
    brake_mj: FloatArray | None = None
    #: the turbines that stopped (wind outside cut-in..cut-out) and restarted
    stops: tuple[StopRecord, ...] = ()
    #: energy into the rotor's magnetic field since t = 0, the integral of
    #: Re(conj(i_r) d psi_r)/omega_b (None: flux not a state) [MJ], (n_samples, n_turbine)
    rotor_field_mj: FloatArray | None = None

    @property
    def success(self) -> bool:
        return self.status == "completed"

    @property
    def n_turbine(self) -> int:
        return len(self.turbine_names)


def _operating(
    park: Park,
    groups: dict[str, npt.NDArray[np.int64]],
    wind: FloatArray,
    p_set_mw: FloatArray | None,
    source: str,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(Po [MW], omega_ref [pu], steady pitch [deg]) per turbine from the turbine issue's model."""
    from windcli.turbine.model import load_turbine_model
    from windcli.turbine.operating import operating_points

    n = park.n_turbine
    po, w_ref, beta = np.empty(n), np.empty(n), np.empty(n)
    for name, sel in groups.items():
        m = load_turbine_model(name)
        op = operating_points(
            m,
            wind[sel],
            None if p_set_mw is None else p_set_mw[sel],
            park.turbine_deload_pct[sel],
            source=source,
            names=tuple(park.turbine_names[i] for i in sel),
        )
        po[sel], w_ref[sel], beta[sel] = op.po_mw, op.omega_ref_pu, op.pitch_deg
    return po, w_ref, beta


# --------------------------------------------------------------------------- the run
def simulate(
    park: Park,
    *,
    requests: Sequence[RequestEvent],
    weights: Weights,
    wind: WindSchedule,
    t_end_s: float,
    step_s: float,
    gains: ControlGains | None = None,
    model: str = DEFAULT_MODEL,
    q_initial_mvar: float = Q_INITIAL_MVAR,
    newton_tol: float = 1e-10,
    newton_max_iter: int = 20,
    progress: Callable[[float, float], None] | None = None,
    redispatch_on_wind_change: bool = True,
    trips: Sequence[TripEvent] = (),
    ramp_limit_pct_per_min: float | None = None,
    frequency: FrequencySchedule | None = None,
    lfsm: LfsmSettings | None = None,
    dispatch: DispatchRule | None = None,
) -> SimulationResult:
    """Simulate the park from its pre-request operating point through ``requests``.

    Parameters
    ----------
    requests : sequence of RequestEvent
        System operator requests; each one runs the dispatch (1)-(9) with ``weights``.
    weights : windcli.dispatch.problem.Weights
    wind : WindSchedule
        Wind per turbine over time [m/s].
    t_end_s, step_s : float
        Length of the run and the integration step [s].
    newton_tol : float
        Newton stops when the largest residual (states in their units, network in pu) is below.
    newton_max_iter : int
        Newton iterations per step at most; beyond, the run stops with status "newton_failed".
    model : str
        The turbine model, one of :data:`MODELS` (``gains`` default to the model's own).
    progress : callable(t_done_s, t_end_s), optional
    redispatch_on_wind_change : bool
        The supervisory controller re-runs the dispatch of the request in force at every change
        of the wind (each appears in ``requests`` of the result at the wind's time).
    trips : sequence of TripEvent
        Turbines that trip: from its time on a tripped turbine injects nothing and its states are
        held; the request in force is dispatched again without it (P and Q limits 0).
    ramp_limit_pct_per_min : float, optional
        Ramp-rate limit of the PCC active power [% of the installed power per minute]: the
        supervisory controller moves the set-points of every event linearly over the time that
        keeps the PCC within it (``supervisor.SetpointRamp``). Changes of the wind between
        events are not limited (a drop cannot be without reserve).
    frequency : FrequencySchedule, optional
        The grid frequency over time [Hz]; at each change the park controller adds the droop's
        change of P (``lfsm``, LFSM-O above 50.2 Hz, LFSM-U below 49.8 Hz by default) to the
        PCC P of the request in force and dispatches again. The machines' own speed is not
        coupled to it (the grid bus stays an infinite bus at its nominal frequency).
    lfsm : LfsmSettings, optional
        The droop's thresholds and droops (default :class:`LfsmSettings`, RfG).
    dispatch : DispatchRule, optional
        The park controller's dispatch, called at every event with the request (the droop's
        change included) and the turbines' availability at the event's wind (tripped, stopping
        and stopped turbines marked ``stopped``); returns the set-points
        (:class:`~windcli.dynamics.supervisor.DispatchSetpoints`). Default: windcli's dispatch
        (1)-(9) with ``weights`` (:class:`~windcli.dynamics.supervisor.WindcliDispatch`).
    """
    from windcli.dispatch import resolve_availability
    from windcli.dispatch.problem import Request

    t_wall = time.perf_counter()
    tm = machine_model(model, gains)
    if not (math.isfinite(step_s) and step_s > 0):
        raise InputError("--step", "step", step_s, "a positive number of seconds")
    if not (math.isfinite(t_end_s) and t_end_s > 0):
        raise InputError("--t-end", "t_end", t_end_s, "a positive number of seconds")
    if step_s > t_end_s:
        raise InputError("--step", "step", step_s, f"at most the run length {t_end_s:g} s")
    for ev in requests:
        if not (math.isfinite(ev.t_s) and 0.0 <= ev.t_s < t_end_s):
            raise InputError(
                "--request-at", "request time", ev.t_s, f"a time in [0, {t_end_s:g}) s (the run)"
            )
    n_samples = _n_samples(
        [ev.t_s for ev in requests]
        + [float(t) for t in wind.t_s[1:]]
        + [tr.t_s for tr in trips if math.isfinite(tr.t_s)],
        t_end_s,
        step_s,
    )
    per_sample = park.n_turbine * (len(tm.state_names) + 4) + 2 * park.n_bus
    if n_samples * per_sample > MAX_STORED_VALUES:
        most = MAX_STORED_VALUES // per_sample
        raise InputError(
            "--t-end/--step",
            "samples",
            n_samples,
            f"at most {most} (what this park's {park.n_turbine} turbines can keep in memory; "
            "give a larger --step or a shorter --t-end)",
        )
    params, groups = turbine_params(park)
    running = check_wind(park, groups, wind)
    outs = outages(wind, running, t_end_s, STOP_RAMP_S)
    installed_mw = float(np.sum(params.rated_mw))
    _check_requests(requests, weights, installed_mw)
    ramp_limit_mw_s = None
    if ramp_limit_pct_per_min is not None:
        if not (math.isfinite(ramp_limit_pct_per_min) and ramp_limit_pct_per_min > 0):
            raise InputError(
                "--ramp-limit", "ramp limit", ramp_limit_pct_per_min, "a positive % per minute"
            )
        ramp_limit_mw_s = ramp_limit_pct_per_min / 100.0 * installed_mw / 60.0
    lfsm = lfsm or LfsmSettings()
    trip_time = np.full(park.n_turbine, np.inf)
    for tr in trips:
        if tr.name not in park.turbine_names:
            raise InputError(
                "--trip", "turbine", tr.name, f"one of {', '.join(park.turbine_names)}"
            )
        if not (math.isfinite(tr.t_s) and 0.0 < tr.t_s < t_end_s):
            raise InputError("--trip", "trip time", tr.t_s, f"a time in (0, {t_end_s:g}) s")
        i = park.turbine_names.index(tr.name)
        trip_time[i] = min(trip_time[i], tr.t_s)
    nt = park.n_turbine
    names = park.turbine_names
    rated = params.rated_mw

    def running_at(t: float) -> npt.NDArray[np.bool_]:
        k = int(np.searchsorted(wind.t_s, t, side="right")) - 1
        return np.asarray(running[max(k, 0)])

    def out_of_dispatch(t: float) -> npt.NDArray[np.bool_]:
        """Tripped, stopping or stopped at ``t``: no set-point from the dispatch."""
        out = trip_time <= t + 1e-12
        for o in outs:
            if o.t_stop_s <= t + 1e-12 < o.t_restart_s:
                out[o.index] = True
        return out

    def breaker_open(t: float) -> npt.NDArray[np.bool_]:
        """Tripped, or stopped (after its stop ramp) and not yet restarted, from ``t`` on."""
        out = trip_time <= t + 1e-12
        for o in outs:
            if o.t_off_s <= t + 1e-12 < o.t_restart_s:
                out[o.index] = True
        return out

    # ---- pre-request operating point: Po of each wind speed, q_initial each (sec. III-A)
    w0 = wind.at(0.0)
    po0, omega0, beta0 = _operating(park, groups, w0, None, "--wind")
    # a turbine stopped from the start: no output, its (held) rotor at 1 pu, blades feathered
    po0 = np.nan_to_num(po0, nan=0.0)
    omega0 = np.where(np.isfinite(omega0), omega0, 1.0)
    beta0 = np.where(np.isfinite(beta0), beta0, params.pitch_max_deg)
    q0_mvar = np.where(running_at(0.0), q_initial_mvar, 0.0)
    dae = ParkDAE(park, params, tm)
    # the output is Po less the model's losses (which depend on V): a few power flows until the
    # output and the voltages agree (one for the lossless model)
    p_out0 = po0 / rated
    # the shaft takes the optimum mechanical power (Po is the output after the rotor loss)
    p_mec0 = np.where(
        po0 > 0, dfig.aero_power_pu(params, omega0, beta0, np.maximum(w0, AERO_MIN_WIND_MS)), 0
    )
    for _ in range(10):
        s_spec = np.zeros(park.n_bus, dtype=complex)
        np.add.at(s_spec, park.turbine_bus, (p_out0 * rated + 1j * q0_mvar) / park.s_mva)
        pf = dae.pf.solve(s_spec)
        if not pf.converged:
            raise InputError(
                park.source,
                "initial power flow",
                pf.max_mismatch_pu,
                "a park whose power flow solves",
            )
        v_t0 = pf.v_pu[park.turbine_bus]
        x, p_new = tm.steady_state(params, v_t0, p_mec0, q0_mvar / rated, omega0, beta0)
        done = bool(np.max(np.abs(p_new - p_out0)) < 1e-14)
        p_out0 = p_new
        if done:
            break
    on0 = (~breaker_open(0.0)).astype(float)
    setp = Setpoints(
        p_set_pu=np.where(on0 > 0, np.inf, 0.0),  # no set-point: follow the optimum curve (14)
        q_set_pu=q0_mvar / rated,
        omega_ref_pu=omega0,
        wind_ms=np.maximum(w0, AERO_MIN_WIND_MS),
        online=None if on0.all() else on0,
    )

    # ---- the dispatch of every request (with the wind at its time), before integrating; with
    # redispatch_on_wind_change the request in force is dispatched again at each wind change
    reasons: dict[float, str] = {}
    pending = sorted(requests, key=lambda e: e.t_s)

    def add_redispatch(t_new: float, why: str) -> None:
        """Dispatch the request in force again at ``t_new`` (unless an event is there)."""
        in_force = [r for r in pending if r.t_s < t_new]
        if any(abs(r.t_s - t_new) < 1e-12 for r in pending):
            return
        if in_force:
            pending.append(RequestEvent(t_new, in_force[-1].p_mw, in_force[-1].q_mvar))
        elif why == "frequency":  # no request yet: the pre-request output is the base
            s_grid = -dae.pf.form.value(pf.v_pu, pf.theta_rad)[park.grid_bus] * park.s_mva
            pending.append(RequestEvent(t_new, float(s_grid.real), float(s_grid.imag)))
        else:
            return
        reasons[t_new] = why
        pending.sort(key=lambda e: e.t_s)

    if redispatch_on_wind_change and pending:
        # wind changes at or after the end of the run change nothing in it
        for t_w in (float(t) for t in wind.t_s[1:] if t < t_end_s):
            add_redispatch(t_w, "wind")
    for t_trip in sorted({float(t) for t in trip_time if math.isfinite(t)}):
        add_redispatch(t_trip, "trip")
    for o in outs:  # the rest is dispatched again when a turbine stops and when it restarts
        if o.t_stop_s > 0.0:
            add_redispatch(o.t_stop_s, "stop")
        if o.t_restart_s < t_end_s:
            add_redispatch(o.t_restart_s, "restart")
    if frequency is not None:
        for t_f in (float(t) for t in frequency.t_s if t < t_end_s):
            if t_f > 0.0 or lfsm.delta_p_mw(frequency.at(0.0), installed_mw) != 0.0:
                add_redispatch(t_f, "frequency")
    pending.sort(key=lambda e: e.t_s)
    applied: list[AppliedRequest] = []
    rule: DispatchRule = WindcliDispatch(park, weights) if dispatch is None else dispatch

    def dispatch_at(request: Request, availability: Availability) -> DispatchSetpoints:
        """The rule's set-points, checked; the PCC from the load flow of the set-points when
        the rule gives none."""
        out = rule(request, availability)
        if not out.success:
            return out
        p = np.asarray(out.p_mw, dtype=float)
        q = np.asarray(out.q_mvar, dtype=float)
        if (
            p.shape != (nt,)
            or q.shape != (nt,)
            or not (np.isfinite(p).all() and np.isfinite(q).all())
        ):
            raise InputError(
                "dispatch",
                "set-points",
                f"P {p.shape}, Q {q.shape}",
                f"{nt} finite values each (one per turbine, park order)",
            )
        p = np.where(availability.stopped, 0.0, p)
        q = np.where(availability.stopped, 0.0, q)
        if out.pcc_p_mw is None or out.pcc_q_mvar is None:
            s_spec = np.zeros(park.n_bus, dtype=complex)
            np.add.at(s_spec, park.turbine_bus, (p + 1j * q) / park.s_mva)
            flow = dae.pf.solve(s_spec)
            if not flow.converged:
                return dataclasses.replace(
                    out, success=False, message="the load flow of its set-points did not solve"
                )
            s_g = -dae.pf.form.value(flow.v_pu, flow.theta_rad)[park.grid_bus] * park.s_mva
            out = dataclasses.replace(out, pcc_p_mw=float(s_g.real), pcc_q_mvar=float(s_g.imag))
        return dataclasses.replace(out, p_mw=p, q_mvar=q)

    for ev in pending:
        w_r = wind.at(ev.t_s)
        avail = resolve_availability(park, wind_ms=list(w_r))
        off = out_of_dispatch(ev.t_s)  # tripped, stopping or stopped: no P, no Q
        run_now = running_at(ev.t_s)
        avail = dataclasses.replace(
            avail,
            p_max_mw=np.where(run_now, np.nan_to_num(avail.p_max_mw), 0.0),
            p_min_mw=np.where(run_now, np.nan_to_num(avail.p_min_mw), 0.0),
        )
        # tripped, stopping or stopped: out of the dispatch (stopped: Po = Pmin = 0, Q 0..0)
        avail_d = dataclasses.replace(
            avail,
            p_max_mw=np.where(off, 0.0, avail.p_max_mw),
            p_min_mw=np.where(off, 0.0, avail.p_min_mw),
            stopped=avail.stopped | off,
        )
        p_req = ev.p_mw
        f_now = base_pcc = droop = None
        try:
            res = dispatch_at(Request(p_req, ev.q_mvar), avail_d)
            if frequency is not None and res.success:
                # P(f) at the park level: the droop's change on top of what the request gives
                f_now = frequency.at(ev.t_s)
                base_pcc = float(res.pcc_p_mw)  # type: ignore[arg-type]
                droop = lfsm.delta_p_mw(f_now, installed_mw)
                if droop != 0.0:
                    p_req = base_pcc + droop
                    res = dispatch_at(Request(p_req, ev.q_mvar), avail_d)
        except (OverflowError, FloatingPointError, ZeroDivisionError) as exc:
            why = f"numerical failure ({type(exc).__name__}: {exc})"
            return _failed_before_start(park, ev, why, step_s, t_end_s, wind, t_wall)
        if not res.success:
            return _failed_before_start(park, ev, res.message, step_s, t_end_s, wind, t_wall)
        p_set = np.where(off, 0.0, np.clip(res.p_mw, 0.0, avail_d.p_max_mw))
        # the operating point of a turbine out of the dispatch is not used: Po (0 if stopped)
        p_ops = np.where(off, avail.p_max_mw, p_set)
        _, w_ref, beta_ss = _operating(park, groups, w_r, p_ops, "dispatch set-point")
        applied.append(
            AppliedRequest(
                t_s=ev.t_s,
                p_request_mw=p_req,
                q_request_mvar=ev.q_mvar,
                p_set_mw=p_set,
                q_set_mvar=np.where(off, 0.0, np.asarray(res.q_mvar, dtype=float)),
                omega_ref_pu=w_ref,
                pitch_steady_deg=beta_ss,
                dispatch_status=res.status,
                dispatch_pcc_p_mw=float(res.pcc_p_mw),  # type: ignore[arg-type]
                dispatch_pcc_q_mvar=float(res.pcc_q_mvar),  # type: ignore[arg-type]
                reason=reasons.get(ev.t_s, "request"),
                f_hz=f_now,
                base_pcc_p_mw=base_pcc,
                droop_delta_p_mw=droop,
            )
        )

    # ---- events and samples
    events = sorted(
        {
            *(a.t_s for a in applied),
            *(float(t) for t in wind.t_s[1:] if t < t_end_s),
            *(float(t) for t in trip_time if math.isfinite(t)),
            *(o.t_stop_s for o in outs),
            *(o.t_off_s for o in outs),
            *(o.t_restart_s for o in outs if o.t_restart_s < t_end_s),
        }
    )
    frequency_times = {a.t_s for a in applied if a.reason == "frequency"}
    t_grid = _step_grid(events, t_end_s, step_s)
    n_s = t_grid.size
    states = np.full((n_s, nt, dae.ns), np.nan)
    p_hist = np.full((n_s, nt), np.nan)
    q_hist = np.full((n_s, nt), np.nan)
    vm_hist = np.full((n_s, park.n_bus), np.nan)
    va_hist = np.full((n_s, park.n_bus), np.nan)
    z = np.concatenate([x.ravel(), pf.theta_rad[dae.pq], pf.v_pu[dae.pq]])
    states[0], (_, vm_hist[0], va_hist[0]) = x, dae.split(z)[:3]

    def setpoints_at(
        t: float,
        x_now: FloatArray,
        p_now: FloatArray,
        omega_ref_now: FloatArray,
        p_set_now: FloatArray,
    ) -> tuple[Setpoints, SpeedRamp | None, SetpointRamp | None]:
        """Inputs in force from ``t`` on (events at t included), the speed ramp and the
        set-point ramp (the PCC ramp limit) that start at ``t`` from the states ``x_now`` with
        outputs ``p_now``, the speed reference ``omega_ref_now`` and the P set-points
        ``p_set_now`` (inf: the optimum curve) in force until ``t`` (None: no ramp). [pu]"""
        w = wind.at(t)
        out = out_of_dispatch(t)
        last = [a for a in applied if a.t_s <= t + 1e-12]
        if last:
            a = last[-1]
            at_po = (a.p_set_mw >= _po(w) - AT_PO_TOL_MW) & ~out
            p_set = np.where(at_po, np.inf, a.p_set_mw)
            q_set = a.q_set_mvar
        else:
            p_set, q_set = np.full(nt, np.inf), np.full(nt, q_initial_mvar)
        p_set = np.where(out, 0.0, p_set)
        q_set = np.where(out, 0.0, q_set)
        online = (~breaker_open(t)).astype(float)  # tripped or stopped: breaker open
        # a turbine out of the dispatch has no set-point of its own: Po (0 if stopped) in its
        # place for the operating point (its speed reference is held, below)
        p_cmd = np.where(np.isfinite(p_set) & ~out, p_set, np.nan)
        _, w_ref, _ = _operating(
            park, groups, w, None if not np.isfinite(p_cmd).any() else _fill(p_cmd, w), "set-point"
        )
        w_ref = np.where(out | ~np.isfinite(w_ref), omega_ref_now, w_ref)
        # the power reference's cap: the available power, or the output before the event when
        # that was more (a wind drop: the rotor's kinetic energy eases the fall; supervisor.py)
        p_avail = _po(w) / rated
        p_avail = np.maximum(p_avail, p_now / (1.0 + dfig.P_AVAIL_MARGIN))
        s = Setpoints(
            p_set_pu=p_set / rated,
            q_set_pu=q_set / rated,
            omega_ref_pu=w_ref,
            wind_ms=np.maximum(w, AERO_MIN_WIND_MS),
            online=None if online.all() else online,
            p_avail_pu=p_avail,
        )
        s = apply_stops(s, t)
        sp_ramp = None
        ramp = None
        # the set-points ramp under the PCC ramp limit (the frequency response is exempt:
        # windcli's reading, a droop delayed by a ramp limit is no droop), and over the stop ramp
        # when a turbine stops (the rest take over its output as it ramps down)
        limited = ramp_limit_mw_s is not None and t not in frequency_times
        stopping = any(
            (abs(o.t_stop_s - t) < 1e-12 and o.t_off_s > o.t_stop_s)
            or abs(o.t_restart_s - t) < 1e-12
            for o in outs
        )
        if limited or stopping:
            p_from = np.where(np.isfinite(p_set_now), p_set_now, p_now)
            to_opt = ~np.isfinite(s.p_set_pu)
            p_to = np.where(to_opt, _po(w) / rated, s.p_set_pu)
            # a turbine out of the dispatch goes at once (tripped) or along its own stop ramp
            p_from = np.where(out, p_to, p_from)
            sp_ramp = setpoint_ramp(
                t,
                ramp_limit_mw_s if limited else None,
                rated,
                p_from,
                p_to,
                omega_ref_now,
                w_ref,
                to_opt,
                min_duration_s=step_s,
                duration_s=STOP_RAMP_S if stopping else 0.0,
            )
        if sp_ramp is not None:
            p0, w0_ref = sp_ramp.at(t)
            s = apply_stops(dataclasses.replace(s, p_set_pu=p0, omega_ref_pu=w0_ref), t)
        else:
            ramp = speed_ramp(t, x_now, omega_ref_now, s)
            if ramp is not None:
                s = dataclasses.replace(s, omega_ref_pu=ramp.at(t))
        return s, ramp, sp_ramp

    #: the stopping turbines: index -> (P, Q at the stop [pu], speed at the stop [pu], t_stop)
    stop_from: dict[int, tuple[float, float, float, float]] = {}

    def apply_stops(s: Setpoints, t: float) -> Setpoints:
        """A stopping turbine's output ramps linearly to zero over STOP_RAMP_S from what it gave
        at its stop; its speed reference is zero, so the pitch loop feathers the blades at the
        pitch rate limit (the aerodynamic brake)."""
        if not stop_from:
            return s
        p, q, w_r = s.p_set_pu.copy(), s.q_set_pu.copy(), s.omega_ref_pu.copy()
        for i, (p0, q0, _, t_stop) in stop_from.items():
            k = max(0.0, 1.0 - (t - t_stop) / STOP_RAMP_S)
            p[i], q[i], w_r[i] = p0 * k, q0 * k, 0.0
        return dataclasses.replace(s, p_set_pu=p, q_set_pu=q, omega_ref_pu=w_r)

    def speed_ramp(
        t: float,
        x_now: FloatArray,
        omega_ref_now: FloatArray,
        s: Setpoints,
        on_optimum: npt.NDArray[np.bool_] | None = None,
    ) -> SpeedRamp | None:
        """The ramp of a falling speed reference, from ``omega_ref_now`` to ``s.omega_ref_pu``
        (supervisor.py)."""
        omega_now = x_now[:, dfig.OMEGA]
        return falling_speed_ramp(
            t,
            omega_now,
            omega_ref_now,
            s.omega_ref_pu,
            dfig.p_reference_pu(params, s.omega_ref_pu, s),  # the power at the new speed
            dfig.aero_power_pu(params, omega_now, x_now[:, dfig.PITCH], s.wind_ms),
            params.h_s,
            s.online,
            on_optimum=~np.isfinite(s.p_set_pu) if on_optimum is None else on_optimum,
        )

    po_cache: dict[bytes, FloatArray] = {}

    def _po(w: FloatArray) -> FloatArray:
        key = w.tobytes()
        if key not in po_cache:  # a stopped turbine has none: 0
            po_cache[key] = np.nan_to_num(_operating(park, groups, w, None, "--wind")[0])
        return po_cache[key]

    def _fill(p_cmd: FloatArray, w: FloatArray) -> FloatArray:
        """Turbines without a set-point take Po (their optimum point)."""
        return np.where(np.isnan(p_cmd), _po(w), np.minimum(p_cmd, _po(w)))

    def restart(
        idx: list[int], t: float, x_now: FloatArray, z_now: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Turbines ``idx`` restart at ``t``: the rotor at the optimum speed and pitch of the wind
        then, no output yet (P = Q = 0); the set-point then ramps up over STOP_RAMP_S while the
        pitch loop holds the speed (the spinning-up from standstill and the pitching from
        feather are not modelled: the rotor is at its speed at once)."""
        w = wind.at(t)
        po, w_r0, b0 = _operating(park, groups, w, None, "--wind")
        _, vm_now, _ = dae.split(z_now)
        ok = np.isfinite(po)
        x_ss, _ = tm.steady_state(
            params,
            vm_now[park.turbine_bus],
            np.zeros(nt),
            np.zeros(nt),
            np.where(ok, w_r0, 1.0),
            np.where(ok, b0, 0.0),
        )
        x_new = x_now.copy()
        x_new[idx] = x_ss[idx]
        # the kinetic energy the rotor brake took between the stop and the restart (the held
        # speed to the restart's): kept for the energy balance (summary.energy_balance)
        ke = params.h_s * rated * (x_now[:, dfig.OMEGA] ** 2 - x_new[:, dfig.OMEGA] ** 2)
        brake_mj[idx] += ke[idx]
        z_new = z_now.copy()
        z_new[: dae.nx] = x_new.ravel()
        return x_new, z_new

    brake_mj = np.zeros(nt)
    brake = np.zeros(nt)  #: the rotor brake's torque in force [pu]
    cut_out_ms = np.empty(nt)
    for name, sel in groups.items():
        from windcli.turbine.model import load_turbine_model

        cut_out_ms[sel] = load_turbine_model(name).cut_out_ms

    def _overspeed(x_now: FloatArray, p_e: FloatArray, s: Setpoints) -> bool:
        """The overspeed trip of the stopping turbines: the rotor brake engages above
        OVERSPEED_TRIP_PU and releases once the rotor is back at its speed at the stop with
        the wind's power below the generator's (the pitch has shed enough: it slows unbraked).
        True when the brake changed."""
        changed = False
        omega = x_now[:, dfig.OMEGA]
        p_mec = dfig.aero_power_pu(params, omega, x_now[:, dfig.PITCH], s.wind_ms)
        for i, (_, _, w_stop, _) in stop_from.items():
            if brake[i] == 0.0 and omega[i] > OVERSPEED_TRIP_PU:
                brake[i], changed = BRAKE_TORQUE_PU, True
            elif brake[i] > 0.0 and omega[i] <= w_stop and p_mec[i] <= p_e[i]:
                brake[i], changed = 0.0, True
        if changed:
            dae.set_brake(brake)
        return changed

    ramp: SpeedRamp | None = None
    sp_ramp: SetpointRamp | None = None
    if any(a.t_s <= 0.0 for a in applied):
        setp, ramp, sp_ramp = setpoints_at(0.0, x, p_out0, omega0, setp.p_set_pu)
    else:
        setp = dataclasses.replace(setp, p_avail_pu=po0 / rated)
    event_set = set(events)
    x_n = x
    f_n = dae.state_derivatives(x_n, v_t0, setp)
    p_hist[0], q_hist[0] = tm.electrical_pq(params, x_n, v_t0, setp)
    newton = NewtonState()
    status, message = "completed", "completed"
    last = 0
    report_every = max(1, n_s // 200)
    for k in range(1, n_s):
        t0, t1 = t_grid[k - 1], t_grid[k]
        if t0 in event_set and t0 > 0.0:  # restart with the inputs in force from t0
            for o in outs:
                if abs(o.t_stop_s - t0) < 1e-12 and o.t_off_s > o.t_stop_s:
                    i = o.index
                    stop_from[i] = (p_hist[k - 1, i], q_hist[k - 1, i], x_n[i, dfig.OMEGA], t0)
                    if wind.at(t0)[i] > cut_out_ms[i]:  # a storm stop: braked from the stop on
                        brake[i] = BRAKE_TORQUE_PU
                        dae.set_brake(brake)
                if abs(o.t_off_s - t0) < 1e-12:
                    stop_from.pop(o.index, None)
                    brake[o.index] = 0.0  # the breaker open: the states are held
                    dae.set_brake(brake)
            restarting = [o.index for o in outs if abs(o.t_restart_s - t0) < 1e-12]
            if restarting:
                x_n, z = restart(restarting, t0, x_n, z)
                w_held = setp.omega_ref_pu.copy()
                w_held[restarting] = x_n[restarting, dfig.OMEGA]
                setp = dataclasses.replace(setp, omega_ref_pu=w_held)
            setp, ramp, sp_ramp = setpoints_at(
                t0, x_n, p_hist[k - 1], setp.omega_ref_pu, setp.p_set_pu
            )
            _, vm0, _ = dae.split(z)
            f_n = dae.state_derivatives(x_n, vm0[park.turbine_bus], setp)
            newton.forget()
        if sp_ramp is not None and t0 >= sp_ramp.t1_s:
            # the set-points have arrived: a speed reference held up during the ramp falls now
            target = dataclasses.replace(setp, omega_ref_pu=sp_ramp.omega_to_pu)
            ramp = speed_ramp(t0, x_n, setp.omega_ref_pu, target, sp_ramp.to_optimum)
            setp = target if ramp is None else dataclasses.replace(target, omega_ref_pu=ramp.at(t0))
            sp_ramp = None
        if sp_ramp is not None:  # the ramped set-points and speed references at the step's end
            p_k, w_k = sp_ramp.at(t1)
            setp = dataclasses.replace(setp, p_set_pu=p_k, omega_ref_pu=w_k)
        elif ramp is not None:  # the ramped speed reference at the step's end (trapezoidal rule)
            setp = dataclasses.replace(setp, omega_ref_pu=ramp.at(t1))
        setp = apply_stops(setp, t1)
        if ramp is not None and t0 >= ramp.t_end_s:
            ramp = None
        h = t1 - t0
        step = trapezoid_step(dae, z, h, x_n, f_n, setp, newton, newton_tol, newton_max_iter)
        z_new, f, norm, it = step.z, step.f, step.residual, step.iterations
        if not step.converged:
            status = "newton_failed"
            why = "non-finite residual" if not math.isfinite(norm) else f"residual {norm:.3g}"
            message = (
                f"Newton did not converge at t = {t1:.6g} s (step from {t0:.6g} s) after {it} "
                f"iterations: {why} > tol {newton_tol:g}"
            )
            break
        z = z_new
        if dae._brake_on:  # the brake's work over the step (its torque constant in it) [MJ]
            w_mid = 0.5 * (x_n[:, dfig.OMEGA] + z[: dae.nx].reshape(nt, dae.ns)[:, dfig.OMEGA])
            brake_mj += brake * w_mid * rated * h
        x_n = z[: dae.nx].reshape(nt, dae.ns).copy()
        f_n = f
        states[k] = x_n
        _, vm_hist[k], va_hist[k] = dae.split(z)
        # the output at the converged z with the inputs of this step (the last residual's)
        p_hist[k], q_hist[k] = dae.last_pq
        if stop_from and _overspeed(x_n, p_hist[k], setp):
            # the brake engaged or released at this sample: the next step starts with it
            f_n = dae.state_derivatives(x_n, vm_hist[k][park.turbine_bus], setp)
            newton.forget()
        last = k
        if progress is not None and (k % report_every == 0 or k == n_s - 1):
            progress(float(t1), t_end_s)

    keep = slice(0, last + 1)
    result = _result(
        park,
        params,
        dae,
        status,
        message,
        step_s,
        t_end_s,
        t_grid[keep],
        states[keep],
        p_hist[keep],
        q_hist[keep],
        vm_hist[keep],
        va_hist[keep],
        tuple(applied),
        wind,
        time.perf_counter() - t_wall,
        newton.iterations,
        newton.factorizations,
        names,
        _off_samples(t_grid[keep], trip_time, outs),
    )
    return dataclasses.replace(
        result,
        extra={"ramp_limit_pct_per_min": ramp_limit_pct_per_min},
        brake_mj=brake_mj if brake_mj.any() else None,
        stops=tuple(StopRecord(names[o.index], o.t_stop_s, o.t_off_s, o.t_restart_s) for o in outs),
    )


def _result(
    park: Park,
    params: TurbineParams,
    dae: ParkDAE,
    status: str,
    message: str,
    step_s: float,
    t_end_s: float,
    t: FloatArray,
    states: FloatArray,
    p_pu: FloatArray,
    q_pu: FloatArray,
    vm: FloatArray,
    va: FloatArray,
    applied: tuple[AppliedRequest, ...],
    wind: WindSchedule,
    wall: float,
    n_newton: int,
    n_fact: int,
    names: tuple[str, ...],
    off: npt.NDArray[np.bool_] | None = None,
) -> SimulationResult:
    """Post-process the sampled states into MW, MVAr, pu and deg (vectorised over samples)."""
    ns, nt = states.shape[0], states.shape[1]
    flat = states.reshape(ns * nt, dae.ns)
    tile = _tile_params(params, ns)
    v_t = vm[:, park.turbine_bus]
    tm = dae.model
    i_dr, i_qr = tm.rotor_currents(tile, flat, v_t.ravel())
    loss = tm.rotor_loss(tile, flat, v_t.ravel()).reshape(ns, nt)
    psi = tm.rotor_flux(tile, flat, v_t.ravel())
    rated = params.rated_mw
    field_mj = None
    if psi is not None:
        from windcli.dynamics.machines.third_order import OMEGA_B_RAD_S

        # energy into the rotor field: integral of Re(conj(i_r) d psi_r)/omega_b, the
        # trapezoidal rule on the samples (i_r at the interval's mid-point) [pu s -> MJ]
        psi2, i_r = psi.reshape(ns, nt), (i_dr + 1j * i_qr).reshape(ns, nt)
        inc = np.real(np.conj(0.5 * (i_r[1:] + i_r[:-1])) * np.diff(psi2, axis=0))
        field_mj = np.vstack([np.zeros((1, nt)), np.cumsum(inc, axis=0)]) * rated / OMEGA_B_RAD_S
    rows = np.maximum(np.searchsorted(wind.t_s, t, side="right") - 1, 0)  # WindSchedule.at
    winds = wind.wind_ms[rows] if ns else np.zeros((0, nt))
    p_mec = dfig.aero_power_pu(tile, flat[:, dfig.OMEGA], flat[:, dfig.PITCH], winds.ravel())
    if off is not None and off.any():
        # a tripped or stopped turbine (breaker open) is out: no power, no current
        on = (~off).astype(float)
        p_mec = p_mec * on.ravel()
        i_dr, i_qr = i_dr * on.ravel(), i_qr * on.ravel()
        loss = loss * on
    # S at the grid bus of every sample at once: V_g conj(Y_g,: V) (the form's value, vectorised)
    v = vm * np.exp(1j * va)
    y_grid = dae.pf.adm.ybus[park.grid_bus]
    s_grid = v[:, park.grid_bus] * np.conj(np.asarray(y_grid @ v.T).ravel())
    pcc = -s_grid * park.s_mva if ns else np.zeros(0, complex)
    return SimulationResult(
        status=status,
        message=message,
        park_name=park.name,
        turbine_names=names,
        step_s=step_s,
        t_end_s=t_end_s,
        t_s=t,
        p_mw=p_pu * rated,
        q_mvar=q_pu * rated,
        omega_pu=states[:, :, dfig.OMEGA],
        pitch_deg=states[:, :, dfig.PITCH],
        v_pu=v_t,
        i_dr_pu=i_dr.reshape(ns, nt),
        i_qr_pu=i_qr.reshape(ns, nt),
        p_mec_mw=p_mec.reshape(ns, nt) * rated,
        pcc_p_mw=np.asarray(pcc.real),
        pcc_q_mvar=np.asarray(pcc.imag),
        states=states,
        h_s=params.h_s,
        rated_mw=rated,
        requests=applied,
        wind=wind,
        wall_time_s=wall,
        newton_iterations=n_newton,
        factorizations=n_fact,
        model=tm.name,
        state_names=tm.state_names,
        rotor_loss_mw=loss * rated,  # both models pay R_r |i_r|^2 (docs/dynamics.md)
        rotor_field_mj=field_mj,
    )


def _off_samples(
    t: FloatArray, trip_time: FloatArray, outs: Sequence[Outage]
) -> npt.NDArray[np.bool_]:
    """(samples, turbines): the breaker open at the sample (a sample at an event's time still
    holds what the step before computed: the breaker opens after it)."""
    off = t[:, None] > trip_time[None, :] + 1e-12
    for o in outs:
        if o.t_off_s == 0.0:  # stopped from the start
            off[:, o.index] |= t <= o.t_restart_s + 1e-12
        else:
            off[:, o.index] |= (t > o.t_off_s + 1e-12) & (t <= o.t_restart_s + 1e-12)
    return off


def _failed_before_start(
    park: Park,
    r: RequestEvent,
    why: str,
    step_s: float,
    t_end_s: float,
    wind: WindSchedule,
    t_wall: float,
) -> SimulationResult:
    nt = park.n_turbine
    empty = np.zeros((0, nt))
    return SimulationResult(
        status="dispatch_failed",
        message=f"the dispatch of the request at t = {r.t_s:g} s did not converge: {why}",
        park_name=park.name,
        turbine_names=park.turbine_names,
        step_s=step_s,
        t_end_s=t_end_s,
        t_s=np.zeros(0),
        p_mw=empty,
        q_mvar=empty,
        omega_pu=empty,
        pitch_deg=empty,
        v_pu=empty,
        i_dr_pu=empty,
        i_qr_pu=empty,
        p_mec_mw=empty,
        pcc_p_mw=np.zeros(0),
        pcc_q_mvar=np.zeros(0),
        states=np.zeros((0, nt, len(dfig.STATE_NAMES))),
        h_s=np.zeros(nt),
        rated_mw=np.zeros(nt),
        requests=(),
        wind=wind,
        wall_time_s=time.perf_counter() - t_wall,
        newton_iterations=0,
        factorizations=0,
    )
