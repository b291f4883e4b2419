"""The fleet (windcli/turbine/fleet.py): a park's turbine models as per-turbine arrays, and Po of
every turbine by the one available-power function."""

from __future__ import annotations

import numpy as np
import pytest

from windcli.core.errors import InputError
from windcli.turbine.fleet import Fleet
from windcli.turbine.model import load_turbine_model
from windcli.turbine.operating import available_power_mw, optimum_point

NAMES = ("vestas-v80", "paper-660kW", "vestas-v80", "paper-660kW", "paper-660kW")


def test_per_turbine_arrays_follow_each_turbines_model() -> None:
    fleet = Fleet.of(NAMES, "park.toml")
    assert fleet.model_names == ("paper-660kW", "vestas-v80")
    assert fleet.n_turbine == len(NAMES)
    for i, name in enumerate(NAMES):
        model = load_turbine_model(name)
        assert fleet.models[fleet.model_index[i]] is model
        assert fleet.rated_power_mw[i] == model.rated_power_mw
    np.testing.assert_array_equal(
        fleet.per_turbine(lambda m: m.cut_out_ms),
        [load_turbine_model(n).cut_out_ms for n in NAMES],
    )
    groups = {m.name: sel.tolist() for m, sel in fleet.groups()}
    assert sorted(i for sel in groups.values() for i in sel) == list(range(len(NAMES)))


def test_available_power_is_each_models_po_for_one_step_and_many() -> None:
    fleet = Fleet.of(NAMES, "park.toml")
    wind = np.array([[12.0, 12.0, 2.0, 30.0, 8.0], [5.0, 20.0, 11.0, 3.5, 15.0]])
    p_mw, stopped = fleet.available_power_mw(wind)
    for k in range(wind.shape[0]):
        one, one_stopped = fleet.available_power_mw(wind[k])
        np.testing.assert_array_equal(one, p_mw[k])
        np.testing.assert_array_equal(one_stopped, stopped[k])
        for i, name in enumerate(NAMES):
            model = load_turbine_model(name)
            po, off = available_power_mw(model, wind[k, i : i + 1])
            assert p_mw[k, i] == po[0] and stopped[k, i] == off[0]
            _, po_pu, _ = optimum_point(model, wind[k, i : i + 1])
            assert off[0] == bool(np.isnan(po_pu[0]))
            assert po[0] == (0.0 if off[0] else po_pu[0] * model.rated_power_mw)
    assert stopped[0, 2] and stopped[0, 3] and p_mw[0, 2] == 0.0


def test_a_model_that_does_not_load_names_its_first_turbine() -> None:
    with pytest.raises(InputError, match=r"turbine\[1\]\.model"):
        Fleet.of(("paper-660kW", "no-such-model", "no-such-model"), "park.toml")
