"""Horns Rev 1 against the measurements: the default wake model's row profile at 270 deg, 8 m/s,
within what the literature's best-documented model reaches (docs/wake.md, "Horns Rev 1 against
the measurements"; the figures in tests/data/horns_rev1_row_270deg_8ms.json with their source)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from windcli.network.park import load_park

pytest.importorskip("py_wake")

from windcli.resource import wake

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = json.loads(
    (ROOT / "tests" / "data" / "horns_rev1_row_270deg_8ms.json").read_text(encoding="utf-8")
)
#: the measurement's direction bin, 270 +- 2.5 deg (the data file's header), sampled at whole
#: degrees: the model is averaged over the bin as the measurements are
BIN_DEG = (268.0, 269.0, 270.0, 271.0, 272.0)


def measured_profile() -> np.ndarray:
    rows = np.array(REFERENCE["measured"]["rows"], dtype=float)
    return rows[:, 1] / rows[0, 1]  # normalised by turbine 1 of the row, as PyWake's RowPlot


def rans_profile() -> np.ndarray:
    return np.array(REFERENCE["rans"]["rows"], dtype=float)[:, 2]  # Gaussian-averaged column


def row_profile(settings: wake.WakeSettings) -> np.ndarray:
    """Po of turbines 1..10 of a row (west to east), mean over the 6 inner rows, over the
    measurement's bin, normalised by turbine 1. Our park numbers the turbines column by column
    from the west, north to south (windcli/network/horns_rev.py): index = 8 column + row."""
    park = load_park(ROOT / "data" / "horns_rev1.toml")
    cases = wake.wake_availability_sweep(park, 8.0, BIN_DEG, wake=settings)
    p = np.mean([c.p_available_mw for c in cases], axis=0).reshape(10, 8)[:, 1:7].mean(axis=1)
    return np.asarray(p / p[0])


def test_the_default_matches_the_horns_rev_rows_as_well_as_rans() -> None:
    measured = measured_profile()
    # the tolerance: the largest deviation from the measurements of the RANS model with its
    # direction average (van der Laan et al. 2014, the reference PyWake validates against):
    # 0.079, at turbine 7 (0.592 against 0.671); an engineering model doing as well as RANS is
    # what the literature shows is reachable (docs/wake.md). Ours: 0.067, at turbine 2
    tolerance = float(np.max(np.abs(rans_profile() - measured)))
    assert 0.075 < tolerance < 0.08  # the reference file read as documented
    ours = row_profile(wake.DEFAULT_WAKE)
    assert np.max(np.abs(ours - measured)) <= tolerance
    # and not by levelling everything: the second turbine loses at least 25 % (measured 30 %)
    assert ours[1] < 0.75


def test_without_the_direction_uncertainty_the_rows_are_far_too_deep() -> None:
    """The benchmark can fail: the same model without the direction Gaussian (the measurement's
    bin only) is 0.25 below the measurements at turbine 2 (0.45 against 0.70)."""
    from dataclasses import replace

    exact = row_profile(replace(wake.DEFAULT_WAKE, direction_sigma_deg=0.0))
    deviation = float(np.max(np.abs(exact - measured_profile())))
    assert deviation > 0.2  # measured 0.246
