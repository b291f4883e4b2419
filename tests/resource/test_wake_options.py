"""The wake-model choices: the direction uncertainty (Gaussian sector average), superposition,
expansion, and their options on ``windcli park wake`` and ``park wake-sweep``."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from windcli.cli import cli, main
from windcli.core.errors import InputError
from windcli.network.park import load_park

pytest.importorskip("py_wake")

from windcli.resource import wake

EXACT = replace(wake.DEFAULT_WAKE, direction_sigma_deg=0.0)


def test_direction_weights() -> None:
    offsets, weights = wake.direction_weights(5.0)
    assert offsets[0] == -15.0 and offsets[-1] == 15.0 and np.all(np.diff(offsets) == 1.0)
    assert weights.sum() == pytest.approx(1.0, abs=1e-15)  # normalised, to round-off
    # symmetric about the direction, so a mirrored layout gives mirrored numbers
    np.testing.assert_array_equal(weights, weights[::-1])
    # the variance of the sampled Gaussian: below sigma^2 by the tails cut at 3 sigma (2.7 %
    # of the variance for the continuous one; measured 0.980 sigma^2 on the 1 deg grid)
    var = float(np.sum(weights * offsets**2))
    assert 0.97 * 25.0 < var < 25.0
    o1, _ = wake.direction_weights(1.0)  # finer steps below sigma = 2 deg
    assert o1[1] - o1[0] == 0.5 and o1[-1] == 3.0
    np.testing.assert_array_equal(wake.direction_weights(0.0)[1], [1.0])


def test_the_sector_average_is_the_weighted_mean_of_the_exact_directions() -> None:
    park = load_park()  # the paper's row, wind along it
    offsets, weights = wake.direction_weights(wake.DEFAULT_DIRECTION_SIGMA_DEG)
    exact = wake.wake_availability_sweep(park, 10.0, 270.0 + offsets, wake=EXACT)
    mean_po = np.einsum("o,ot->t", weights, np.array([c.p_available_mw for c in exact]))
    avg = wake.wake_availability(park, 10.0, 270.0)
    # the mean itself, and our power curve at the reported wind gives it: the bisection ends
    # within 35 / 2^60 m/s, far below round-off of the power
    np.testing.assert_allclose(avg.p_available_mw, mean_po, rtol=1e-12)
    model = wake.park_fleet(park).models[0]  # the paper park: one turbine model
    np.testing.assert_allclose(
        avg.p_available_mw, wake.available_power_mw(model, avg.effective_wind_ms), rtol=1e-15
    )
    # averaging over directions takes the deep wake of the exact axis away: more power behind
    assert np.all(avg.p_available_mw[1:] > exact[len(offsets) // 2].p_available_mw[1:])


@pytest.mark.parametrize("superposition", sorted(wake.SUPERPOSITIONS))
def test_superpositions_order_the_deficits(superposition: str) -> None:
    """Behind several turbines: linear >= squared and max deficits (the linear sum adds every
    deficit, RSS and max are below it), each the PyWake class of its name."""
    park = load_park(Path(__file__).resolve().parents[2] / "data" / "horns_rev1.toml")
    lin = wake.wake_availability(park, 8.0, 270.0, wake=replace(EXACT, superposition="linear"))
    this = wake.wake_availability(
        park, 8.0, 270.0, wake=replace(EXACT, superposition=superposition)
    )
    assert this.settings.superposition_name == superposition
    assert np.all(this.effective_wind_ms >= lin.effective_wind_ms - 1e-12)  # round-off
    assert this.effective_wind_ms[0] == 8.0  # the first column is free whatever the sum


def test_expansion_choices() -> None:
    park = load_park()
    base = wake.wake_availability(park, 10.0, 270.0, wake=EXACT)
    wide = wake.wake_availability(park, 10.0, 270.0, wake=replace(EXACT, expansion=0.08))
    # a wider wake (larger k) is shallower at 310 m
    assert np.all(wide.effective_wind_ms[1:] > base.effective_wind_ms[1:])
    ti = replace(EXACT, expansion="ti")
    lo = wake.wake_availability(park, 10.0, 270.0, wake=replace(ti, turbulence_intensity=0.04))
    hi = wake.wake_availability(park, 10.0, 270.0, wake=replace(ti, turbulence_intensity=0.12))
    # the turbulence-based k grows with TI: more turbulence, more recovery
    assert np.all(hi.effective_wind_ms[1:] > lo.effective_wind_ms[1:])
    assert "TI" in ti.expansion_text and "k = 0.0324555" in EXACT.expansion_text


@pytest.mark.parametrize(
    ("changes", "name"),
    [
        ({"model": "fuga"}, "wake_model"),
        ({"superposition": "cubic"}, "wake_superposition"),
        ({"expansion": 0.0}, "wake_expansion"),
        ({"expansion": "wide"}, "wake_expansion"),
        ({"model": "niayifar", "expansion": 0.04}, "wake_expansion"),
        ({"direction_sigma_deg": -1.0}, "direction_sigma_deg"),
        ({"direction_sigma_deg": float("nan")}, "direction_sigma_deg"),
        ({"turbulence_intensity": 2.0}, "turbulence_intensity"),
    ],
)
def test_bad_settings_name_the_parameter(changes: dict[str, object], name: str) -> None:
    with pytest.raises(InputError, match=name):
        wake.WakeSettings(**changes)  # type: ignore[arg-type]


def test_cli_park_wake_options(tmp_path: Path) -> None:
    out = tmp_path / "w.json"
    args = ["park", "wake", "--wind", "10", "--wind-direction", "270", "--json", str(out)]
    extra = ["--wake-superposition", "linear", "--direction-sigma", "0", "--wake-expansion", "0.05"]
    res = CliRunner().invoke(cli, args + extra, catch_exceptions=False)
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    assert doc["wake_superposition"] == "linear" and doc["direction_sigma_deg"] == 0.0
    assert doc["wake_expansion"] == "k = 0.05"
    want = wake.wake_availability(
        load_park(), 10.0, 270.0, wake=replace(EXACT, superposition="linear", expansion=0.05)
    )
    assert [t["p_available_mw"] for t in doc["turbines"]] == want.p_available_mw.tolist()
    assert "direction sigma 0 deg" in res.stdout


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["--wake-expansion", "nan"], "--wake-expansion"),
        (["--wake-model", "niayifar", "--wake-expansion", "0.05"], "--wake-expansion"),
        (["--direction-sigma", "45"], "--direction-sigma"),
        (["--wake-superposition", "cubic"], "--wake-superposition"),
    ],
)
def test_cli_bad_wake_options(
    args: list[str], flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as info:
        main(["park", "wake", "--wind-direction", "270", *args])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert flag in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_cli_wake_sweep_passes_the_options(tmp_path: Path) -> None:
    res = CliRunner().invoke(
        cli,
        ["park", "wake-sweep", "--directions", "270", "--direction-sigma", "0", "--wake-model",
         "noj", "--out", str(tmp_path)],
        catch_exceptions=False,
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    rows = (tmp_path / "wake_sweep.csv").read_text().splitlines()[1:]
    exact = wake.wake_availability(load_park(), 12.0, 270.0, wake=replace(EXACT, model="noj"))
    got = [float(r.split(",")[2]) for r in rows]  # p_available_mw, 6 decimals
    np.testing.assert_allclose(got, exact.p_available_mw, atol=5e-7)
