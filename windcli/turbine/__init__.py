"""The turbine side of the paper: aerodynamics (10)-(16), optimum and deloaded operating points
(17)-(23), the speed reference and steady-state pitch (24)-(25), the deload search.

Turbine models are data (``data/turbines/*.toml``), loaded by :func:`load_turbine_model`.
"""

from windcli.turbine.model import DEFAULT_MODEL, TurbineModel, load_turbine_model, model_names
from windcli.turbine.operating import OperatingPoints, operating_points, smallest_deload_pct

__all__ = [
    "DEFAULT_MODEL",
    "OperatingPoints",
    "TurbineModel",
    "load_turbine_model",
    "model_names",
    "operating_points",
    "smallest_deload_pct",
]
