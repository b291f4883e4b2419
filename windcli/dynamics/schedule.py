"""The park controller's schedule of dispatches: the system operator's requests and the
re-dispatches of the request in force at each change of the wind, trip, stop, restart and change
of the grid frequency (each with its reason, ``AppliedRequest.reason``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from windcli.dynamics.events import OutageTimeline, RequestEvent
from windcli.dynamics.supervisor import FrequencySchedule, LfsmSettings


@dataclass
class DispatchSchedule:
    """The requests to dispatch in time order, the park controller's re-dispatches among them
    (``reasons``: time -> "wind", "trip", "stop", "restart" or "frequency").

    ``pre_request_pcc_mva``: P + jQ at the grid bus before any request [MW, MVAr], the base of a
    frequency response that comes before the first request."""

    requests: list[RequestEvent]
    pre_request_pcc_mva: complex
    reasons: dict[float, str] = field(default_factory=dict)

    @classmethod
    def build(
        cls,
        requests: Sequence[RequestEvent],
        *,
        timeline: OutageTimeline,
        t_end_s: float,
        on_wind_change: bool,
        frequency: FrequencySchedule | None,
        lfsm: LfsmSettings,
        installed_mw: float,
        pre_request_pcc_mva: complex,
    ) -> DispatchSchedule:
        """The requests and the re-dispatches of the request in force: at every change of the
        wind (``on_wind_change``, when there is a request), trip, stop and restart, and at every
        change of the grid frequency (at 0 too when the droop acts from the start)."""
        s = cls(sorted(requests, key=lambda e: e.t_s), pre_request_pcc_mva)
        if on_wind_change and s.requests:
            # wind changes at or after the end of the run change nothing in it
            for t_w in (float(t) for t in timeline.wind.t_s[1:] if t < t_end_s):
                s.redispatch(t_w, "wind")
        for t_trip in sorted({float(t) for t in timeline.trip_time_s if math.isfinite(t)}):
            s.redispatch(t_trip, "trip")
        for o in timeline.outs:  # the rest is dispatched again when a turbine stops, restarts
            if o.t_stop_s > 0.0:
                s.redispatch(o.t_stop_s, "stop")
            if o.t_restart_s < t_end_s:
                s.redispatch(o.t_restart_s, "restart")
        if frequency is not None:
            for t_f in (float(t) for t in frequency.t_s if t < t_end_s):
                if t_f > 0.0 or lfsm.delta_p_mw(frequency.at(0.0), installed_mw) != 0.0:
                    s.redispatch(t_f, "frequency")
        s.requests.sort(key=lambda e: e.t_s)
        return s

    def redispatch(self, t_new: float, why: str) -> None:
        """Dispatch the request in force again at ``t_new`` (unless an event is there)."""
        pending = self.requests
        in_force = [r for r in pending if r.t_s < t_new]
        if any(abs(r.t_s - t_new) < 1e-12 for r in pending):
            return
        if in_force:
            pending.append(RequestEvent(t_new, in_force[-1].p_mw, in_force[-1].q_mvar))
        elif why == "frequency":  # no request yet: the pre-request output is the base
            s_grid = self.pre_request_pcc_mva
            pending.append(RequestEvent(t_new, float(s_grid.real), float(s_grid.imag)))
        else:
            return
        self.reasons[t_new] = why
        pending.sort(key=lambda e: e.t_s)

    def reason(self, t_s: float) -> str:
        """Why the dispatch at ``t_s`` runs ("request": the system operator's)."""
        return self.reasons.get(t_s, "request")
