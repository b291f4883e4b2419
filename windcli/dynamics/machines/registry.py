"""The DFIG models of ``windcli simulate`` in one table: name -> class, its gains and the turbine
constants it reads (pvlib's ModelChain style: a model is chosen by name, what it requires is
tabled). A new machine model is a module in this folder and one row here (docs/dynamics.md).

==============  ================================================================================
``reduced``     :class:`~windcli.dynamics.machines.reduced.ReducedDFIG`: current-controlled,
                the rotor flux not a state
``third-order`` :class:`~windcli.dynamics.machines.third_order.ThirdOrderDFIG`: rotor flux
                transients, cascaded PI rotor-side control, converter limits
``fifth-order`` :class:`~windcli.dynamics.machines.fifth_order.FifthOrderDFIG`: the third-order
                model with the stator flux transients
==============  ================================================================================
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

from windcli.core.errors import InputError
from windcli.dynamics.machines.fifth_order import FifthOrderDFIG, FifthOrderGains
from windcli.dynamics.machines.reduced import (
    ControlGains,
    ReducedDFIG,
    TurbineModel,
    TurbineParams,
)
from windcli.dynamics.machines.third_order import ThirdOrderDFIG, ThirdOrderGains

#: the turbine constants (fields of TurbineParams) every model reads: the shaft (H), the
#: aerodynamics (10)-(16) and the optimum curve (14), the pitch limit, the stator circuit; the
#: rotor's self reactance X_rr only where the rotor flux is a state
_ROTOR_FLUX = ("xrr_pu",)
_COMMON = tuple(f.name for f in fields(TurbineParams) if f.name not in _ROTOR_FLUX)


@dataclass(frozen=True)
class MachineModel:
    """One row of :data:`MACHINE_MODELS`: how to build the model and what it requires."""

    name: str
    build: Callable[[ControlGains | None], TurbineModel]  #: gains (None: its defaults) -> model
    gains: type[ControlGains]  #: its gains; other gains are converted field by field
    requires: tuple[str, ...]  #: the TurbineParams fields it reads
    summary: str


def _reduced(gains: ControlGains | None) -> TurbineModel:
    return ReducedDFIG(gains)


def _third(gains: ControlGains | None) -> TurbineModel:
    assert gains is None or isinstance(gains, ThirdOrderGains)
    return ThirdOrderDFIG(gains)


def _fifth(gains: ControlGains | None) -> TurbineModel:
    return FifthOrderDFIG(gains)


#: the machine models by name (``simulate(model=...)``, ``windcli simulate --dfig``)
MACHINE_MODELS: dict[str, MachineModel] = {
    m.name: m
    for m in (
        MachineModel(
            "reduced",
            _reduced,
            ControlGains,
            _COMMON,
            "current-controlled, the rotor flux not a state",
        ),
        MachineModel(
            "third-order",
            _third,
            ThirdOrderGains,
            (*_COMMON, *_ROTOR_FLUX),
            "rotor flux transients, cascaded PI rotor-side control, converter limits",
        ),
        MachineModel(
            "fifth-order",
            _fifth,
            FifthOrderGains,
            (*_COMMON, *_ROTOR_FLUX),
            "the third-order model with the stator flux transients",
        ),
    )
}

#: the names of the machine models, in the table's order
MODELS = tuple(MACHINE_MODELS)
DEFAULT_MODEL = "reduced"


def machine_model(name: str, gains: ControlGains | None = None) -> TurbineModel:
    """The DFIG model called ``name`` (one of :data:`MODELS`) with ``gains`` (None: its own
    defaults; gains of another model are converted to the model's gains field by field, the
    missing ones at their defaults)."""
    row = MACHINE_MODELS.get(name)
    if row is None:
        raise InputError("model", "model", name, "one of " + ", ".join(MODELS))
    if gains is not None and not isinstance(gains, row.gains):
        gains = row.gains(**{f.name: getattr(gains, f.name) for f in fields(gains)})
    return row.build(gains)
