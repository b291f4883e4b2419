"""A park's turbines as per-turbine parameter arrays: "a fleet".

A park names a turbine model per turbine (``[[turbine]] model``); most computations want the
model's parameters per turbine (an array over the turbines) or want to apply a model function to
the turbines of each model. :class:`Fleet` holds the distinct models once, the index of each
turbine's model, and the parameters as arrays; :meth:`Fleet.groups` is the one place that groups
the turbines by model, and :meth:`Fleet.available_power_mw` the park's Po of eq. (6).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from windcli.core.errors import InputError
from windcli.core.types import BoolArray, FloatArray, IntArray
from windcli.turbine.model import TurbineModel, load_turbine_model
from windcli.turbine.operating import available_power_mw


@dataclass(frozen=True)
class Fleet:
    """The turbine models of a park's turbines, per turbine.

    Attributes
    ----------
    models : tuple of TurbineModel
        The distinct models, in the order of their names (sorted).
    model_names : tuple of str
        The name each of ``models`` was loaded by (``[[turbine]] model``).
    model_index : int array, shape (n_turbine,)
        Each turbine's model, an index into ``models``.
    rated_power_mw : float array, shape (n_turbine,)
        Each turbine's rated power [MW].
    """

    models: tuple[TurbineModel, ...]
    model_names: tuple[str, ...]
    model_index: IntArray
    rated_power_mw: FloatArray

    @classmethod
    def of(cls, turbine_model: Sequence[str], source: str) -> Fleet:
        """The fleet of turbines whose models are named ``turbine_model`` (one per turbine).

        A model that does not load is bad input of ``source``'s first turbine naming it
        (``turbine[i].model``), with what the model loader expected.
        """
        names = tuple(sorted(set(turbine_model)))
        per = np.asarray(turbine_model)
        index = np.zeros(per.size, dtype=np.int64)
        models = []
        for k, name in enumerate(names):
            sel = per == name
            try:
                models.append(load_turbine_model(name))
            except InputError as exc:
                i = int(np.flatnonzero(sel)[0])
                raise InputError(source, f"turbine[{i}].model", name, exc.expected) from None
            index[sel] = k
        rated = np.array([m.rated_power_mw for m in models], dtype=float)[index]
        return cls(tuple(models), names, index, rated)

    @property
    def n_turbine(self) -> int:
        return int(self.model_index.size)

    def groups(self) -> Iterator[tuple[TurbineModel, IntArray]]:
        """Each distinct model and the turbines (indices, ascending) that use it."""
        for k, model in enumerate(self.models):
            yield model, np.flatnonzero(self.model_index == k)

    def per_turbine(self, parameter: Callable[[TurbineModel], float]) -> FloatArray:
        """``parameter(model)`` of every turbine's model, shape (n_turbine,)."""
        return np.array([parameter(m) for m in self.models], dtype=float)[self.model_index]

    def available_power_mw(self, wind_ms: FloatArray) -> tuple[FloatArray, BoolArray]:
        """Po of every turbine at its wind speed [MW] (0 where stopped) and the stopped mask:
        :func:`~windcli.turbine.operating.available_power_mw` per model. ``wind_ms`` has the
        turbines last, shape (..., n_turbine) [m/s]."""
        wind = np.asarray(wind_ms, dtype=float)
        p_max = np.zeros(wind.shape)
        stopped = np.zeros(wind.shape, dtype=bool)
        for model, sel in self.groups():
            p_max[..., sel], stopped[..., sel] = available_power_mw(model, wind[..., sel])
        return p_max, stopped
