"""The parameters of one turbine type (a turbine model), as one frozen dataclass.

The lowest module of :mod:`windcli.turbine`: the aerodynamics (:mod:`~windcli.turbine.aero`),
the rotor loss (:mod:`~windcli.turbine.losses`) and the loader that reads and calibrates models
(:mod:`~windcli.turbine.model`, which also exports this class) all read it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class PowerCurve:
    """A tabulated power and thrust curve, as a windIO turbine gives it (the power-curve model,
    docs/turbine.md "Power-curve turbines"): Po(U) and Ct(U) by linear interpolation. Tuples, so
    that a model stays hashable."""

    wind_speeds_ms: tuple[float, ...]
    power_kw: tuple[float, ...]
    ct_wind_speeds_ms: tuple[float, ...]
    ct: tuple[float, ...]


@dataclass(frozen=True)
class TurbineModel:
    """One turbine type, SI units and percentages as named; derived per-unit bases as properties.

    ``rotor_radius_m`` is the radius the aerodynamics use; ``calibration`` says where it came from
    (the appendix's diameter cannot give the paper's 0.5685 MW at 12 m/s, see docs/turbine.md).
    """

    name: str
    source: str
    notes: str
    rated_power_kw: float
    rated_voltage_v: float
    rs_pu: float
    xs_pu: float
    rr_pu: float
    xr_pu: float
    xm_pu: float
    synchronous_speed_rpm: float
    poles: int
    rated_slip_pct: float
    dc_voltage_v: float
    dc_capacitor_uf: float
    blades: int
    diameter_printed_m: float
    rotor_radius_m: float
    cut_in_ms: float
    cut_out_ms: float
    #: the lowest wind at which the turbine runs: cut_in_ms, or above it the wind at which the
    #: rotor at speed_min first gives more than its rotor loss (docs/turbine.md, "Speed window";
    #: set by the loader) [m/s]
    run_from_ms: float
    air_density_kgm3: float
    inertia_h_s: float
    gearbox_ratio: float
    #: the generator speed window [speed_min_pu, speed_max_pu] (docs/turbine.md, "Speed window";
    #: the paper gives only the upper limit, sec. II-D) [pu of the synchronous speed]
    speed_min_pu: float
    speed_max_pu: float
    deload_pct: float
    deload_step_pct: float
    deload_max_pct: float
    pitch_max_deg: float
    calibration: str
    #: the converter (``[converter]`` of the model file, docs/turbine.md "Reactive power at
    #: standstill"): "dfig" (the paper's: a partial converter on the rotor, the grid-side
    #: converter rated for the slip power) or "full" (a full converter between the generator and
    #: the grid)
    converter_kind: str = "dfig"
    #: the grid-side converter's apparent-power rating [kVA]: a full converter's is the
    #: turbine's (its default, the rated power); a DFIG's its share ([capability]
    #: gsc_rating_kva by default); nan where the model gives none
    converter_rating_kva: float = math.nan
    #: True where the grid-side converter may run as a STATCOM with the turbine stopped (wind
    #: below cut-in or above cut-out, no available power): its Q range is then
    #: [-S, +S] with S = converter_rating_kva (P fixed at 0). False (the default): a stopped
    #: turbine has no reactive capability (Q fixed at 0), as before
    q_at_standstill: bool = False
    #: hub height [m] (informative: windIO export, wake models; NaN where the file gives none)
    hub_height_m: float = math.nan
    #: a power-curve model's curve (its Po and Ct); None for the paper's Cp model, whose Po comes
    #: from the aerodynamics (10)-(16). A power-curve model has no generator, drive-train or
    #: speed-window data: those fields are NaN (0 for the counts)
    power_curve: PowerCurve | None = None

    @property
    def rated_power_mw(self) -> float:
        return self.rated_power_kw / 1e3

    @property
    def area_m2(self) -> float:
        return math.pi * self.rotor_radius_m**2

    @property
    def omega_base_el_rad_s(self) -> float:
        """Synchronous electrical speed (p/2) * omega_sync,mech: the base of omega_r [rad/s]."""
        return self.poles / 2 * self.synchronous_speed_rpm * 2 * math.pi / 60

    @property
    def omega_turbine_base_rad_s(self) -> float:
        """Rotor (turbine side) speed at omega_r = 1 pu, from eq. (16) [rad/s]."""
        return self.omega_base_el_rad_s / (self.poles / 2 * self.gearbox_ratio)  # Eq. (16)

    @property
    def generator_base_rad_s(self) -> float:
        """Mechanical generator shaft speed at 1 pu [rad/s] (1500 rpm for the paper's machine)."""
        return self.synchronous_speed_rpm * 2 * math.pi / 60

    @property
    def standstill_q_max_mvar(self) -> float:
        """The largest |Q| of the turbine stopped [MVAr]: the grid-side converter's rating where
        it may run as a STATCOM (:attr:`q_at_standstill`), else 0 (docs/turbine.md, "Reactive
        power at standstill")."""
        if not self.q_at_standstill or not math.isfinite(self.converter_rating_kva):
            return 0.0
        return self.converter_rating_kva / 1e3

    def describe_calibration(self) -> str:
        return f"{self.calibration}; R = {self.rotor_radius_m:.4f} m"
