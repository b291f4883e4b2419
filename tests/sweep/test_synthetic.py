"""The synthetic series (windcli/sweep/synthetic.py): reproducible bytes, the Weibull marginal,
the lag-one autocorrelation, the turbines' correlation, the curtailment windows, the P and Q
columns, and the file read back by the sweep's reader.

Sampling errors used in the tolerances (n steps):

* Weibull maximum likelihood on n independent values: Var(k^) = 6 k^2 / (pi^2 n) = 0.608 k^2 / n
  and Var(c^) = (1 + 6 (1 - gamma)^2 / pi^2) c^2 / (k^2 n) = 1.109 c^2 / (k^2 n) (the inverse
  Fisher information). On an AR(1) series of Gaussian correlation phi_z the variance of a
  mean of any function of the values is at most (1 + phi_z) / (1 - phi_z) times the
  independent one (its lag-h correlation is a sum of phi_z^(m h) over the Hermite orders m >= 1,
  at most phi_z^h): n is replaced by n (1 - phi_z) / (1 + phi_z).
* the lag-one sample autocorrelation of an AR(1) series: Var(r1) = (1 - phi^2) / n (Bartlett).
* a sample correlation of n independent pairs: Var(r^) = (1 - r^2)^2 / n (normal pairs).

Each tolerance is four of these standard errors (a two-sided 6e-5 chance of a false failure for
a normal estimate; the seeds are fixed, so a test fails only if the generator changes).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from windcli.core.errors import InputError
from windcli.network.park import load_park
from windcli.resource.availability import park_fleet
from windcli.sweep.series import read_series
from windcli.sweep.synthetic import (
    AR1_10MIN,
    YEAR_STEPS,
    SeriesSpec,
    SyntheticSeries,
    gaussian_correlation,
    generate_series,
    parse_window,
    spec_from_options,
    weibull_correlation,
    weibull_scale_ms,
    write_series_csv,
)

PARK = load_park(None)
INSTALLED_MW = 3.3  # five 660 kW turbines (data/paper_park.toml)


def lag_one(x: np.ndarray) -> float:
    d = x - x.mean()
    return float(d[1:] @ d[:-1] / (d @ d))


@pytest.fixture(scope="module")
def year() -> SyntheticSeries:
    """The default year (52,560 10-minute steps, one wind column)."""
    return generate_series(PARK, SeriesSpec())


# ---- reproducible


def test_same_seed_same_bytes(tmp_path: Path) -> None:
    spec = spec_from_options(
        steps=2000,
        seed=7,
        per_turbine=True,
        curtail=["10-16:2.0"],
        curtail_rate_per_day=0.5,
        q_fraction=0.33,
    )
    a = write_series_csv(generate_series(PARK, spec), tmp_path / "a.csv").read_bytes()
    b = write_series_csv(generate_series(PARK, spec), tmp_path / "b.csv").read_bytes()
    assert a == b
    other = spec_from_options(
        steps=2000,
        seed=8,
        per_turbine=True,
        curtail=["10-16:2.0"],
        curtail_rate_per_day=0.5,
        q_fraction=0.33,
    )
    assert generate_series(PARK, other).csv_text().encode() != a


def test_windows_and_requests_leave_the_winds_as_they_were() -> None:
    """The winds draw from their own child of the seed."""
    plain = generate_series(PARK, SeriesSpec(steps=500, seed=3))
    more = generate_series(
        PARK,
        spec_from_options(
            steps=500, seed=3, curtail=["0-6:1.0"], curtail_rate_per_day=2, p_request_share=0.8
        ),
    )
    np.testing.assert_array_equal(plain.wind_ms, more.wind_ms)


# ---- the winds


def test_weibull_marginal_independent_steps() -> None:
    """ar1 = 0: independent Weibull(2, c) values; the fit's tolerance is 4 standard errors of
    the maximum likelihood estimates on n independent values (module docstring)."""
    n, k, mean = YEAR_STEPS, 2.0, 8.5
    s = generate_series(PARK, SeriesSpec(steps=n, ar1=0.0, weibull_k=k, mean_wind_ms=mean))
    k_fit, loc, c_fit = stats.weibull_min.fit(s.wind_ms[:, 0], floc=0.0)
    c = weibull_scale_ms(mean, k)
    assert loc == 0.0
    assert abs(k_fit - k) <= 4 * math.sqrt(0.608 / n) * k  # 1.4 %
    assert abs(c_fit - c) <= 4 * math.sqrt(1.109 / n) * c / k  # 0.9 %


def test_weibull_marginal_of_the_default_year(year: SyntheticSeries) -> None:
    """The default year (ar1 = 0.973): the same fit with n replaced by the effective number
    of independent values n (1 - phi_z) / (1 + phi_z), about 720 (module docstring)."""
    n = year.n_step
    phi_z = gaussian_correlation(AR1_10MIN, 2.0)
    n_eff = n * (1 - phi_z) / (1 + phi_z)
    k_fit, _, c_fit = stats.weibull_min.fit(year.wind_ms[:, 0], floc=0.0)
    c = weibull_scale_ms(8.5, 2.0)
    assert abs(k_fit - 2.0) <= 4 * math.sqrt(0.608 / n_eff) * 2.0  # 11.6 %
    assert abs(c_fit - c) <= 4 * math.sqrt(1.109 / n_eff) * c / 2.0  # 7.8 %


def test_lag_one_autocorrelation_of_the_default_year(year: SyntheticSeries) -> None:
    """Within 4 standard errors sqrt((1 - phi^2) / n) = 0.001 of the asked 0.973."""
    n, phi = year.n_step, AR1_10MIN
    assert abs(lag_one(year.wind_ms[:, 0]) - phi) <= 4 * math.sqrt((1 - phi**2) / n)


def test_lag_one_autocorrelation_is_that_of_the_winds_not_of_the_gaussian() -> None:
    """At k = 1.2 the quantile map lowers a Gaussian correlation of 0.5 to 0.469; the series
    corrects for it: its winds' r1 is within 4 standard errors (0.015) of 0.5, the uncorrected
    0.469 is not."""
    n, phi, k = YEAR_STEPS, 0.5, 1.2
    s = generate_series(PARK, SeriesSpec(steps=n, ar1=phi, weibull_k=k, seed=2))
    tol = 4 * math.sqrt((1 - phi**2) / n)
    assert abs(lag_one(s.wind_ms[:, 0]) - phi) <= tol
    assert abs(weibull_correlation(phi, k) - phi) > 2 * tol


def test_other_step_lengths_sample_the_same_process() -> None:
    """Hourly steps: r1 = 0.973^6 = 0.849, within 4 standard errors."""
    n = 8760
    s = generate_series(PARK, SeriesSpec(steps=n, step_s=3600, seed=4))
    phi = AR1_10MIN**6
    assert abs(lag_one(s.wind_ms[:, 0]) - phi) <= 4 * math.sqrt((1 - phi**2) / n)


def test_correlation_map_inverts() -> None:
    for k in (1.2, 2.0, 3.0):
        for rho in (0.3, 0.9, 0.973, 0.99):
            r = gaussian_correlation(rho, k)
            assert r >= rho  # the quantile map only lowers a correlation
            # brentq's xtol 1e-12 on r; the map's slope is near 1
            assert weibull_correlation(r, k) == pytest.approx(rho, abs=1e-9)


@pytest.mark.parametrize("r", [0.9, 0.98])
def test_per_turbine_columns(r: float) -> None:
    """One column per turbine, each with the park's marginal; two turbines' winds correlate by
    the asked r (ar1 = 0, independent steps: within 4 standard errors (1 - r^2) / sqrt(n))."""
    n = YEAR_STEPS
    s = generate_series(
        PARK, SeriesSpec(steps=n, ar1=0.0, per_turbine=True, turbine_correlation=r, seed=5)
    )
    assert s.wind_columns == tuple(f"wind_ms:{t}" for t in PARK.turbine_names)
    assert s.wind_ms.shape == (n, PARK.n_turbine)
    corr = np.corrcoef(s.wind_ms.T)[np.triu_indices(PARK.n_turbine, 1)]
    assert np.all(np.abs(corr - r) <= 4 * (1 - r**2) / math.sqrt(n))
    c = weibull_scale_ms(8.5, 2.0)
    for j in range(PARK.n_turbine):  # the same fit tolerance as for one column
        k_fit, _, c_fit = stats.weibull_min.fit(s.wind_ms[:, j], floc=0.0)
        assert abs(k_fit - 2.0) <= 4 * math.sqrt(0.608 / n) * 2.0
        assert abs(c_fit - c) <= 4 * math.sqrt(1.109 / n) * c / 2.0


# ---- curtailment, P and Q


def test_daily_windows_where_asked() -> None:
    """2.0 MW from 10:00 to 16:00, 50 % (1.65 MW) from 22:00 over midnight to 06:00, 1.0 MW
    from 12:00 to 13:00 inside the first (the lowest holds); elsewhere the installed 3.3 MW."""
    s = generate_series(
        PARK,
        spec_from_options(
            steps=3 * 144, start="2025-03-01T00:00", curtail=["10-16:2.0", "22-6:50%", "12-13:1"]
        ),
    )
    hour = (s.time - s.time.astype("datetime64[D]")).astype(float) / 3600.0
    expected = np.full(s.n_step, INSTALLED_MW)
    expected[(hour >= 10) & (hour < 16)] = 2.0
    expected[(hour >= 22) | (hour < 6)] = 1.65
    expected[(hour >= 12) & (hour < 13)] = 1.0
    assert s.p_limit_mw is not None
    np.testing.assert_allclose(s.p_limit_mw, expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(s.curtailed, expected < INSTALLED_MW)
    assert s.p_request_mw is None  # a limit without a set-point
    assert int(s.curtailed.sum()) == 3 * (6 + 8) * 6


def test_random_windows() -> None:
    """Poisson starts at 1 a day over a year: the count within 4 standard deviations
    (sqrt(365)) of 365; every window 3 h (18 steps) at 1.2 MW, nothing capped outside them."""
    s = generate_series(
        PARK,
        spec_from_options(
            steps=YEAR_STEPS, curtail_rate_per_day=1.0, curtail_hours=3.0, curtail_level="1.2"
        ),
    )
    w = s.random_windows
    assert abs(len(w) - 365) <= 4 * math.sqrt(365)
    assert np.all((w[:, 1] - w[:, 0] == 18) | (w[:, 1] == s.n_step))
    inside = np.zeros(s.n_step, dtype=bool)
    for first, end in w:
        inside[first:end] = True
    assert s.p_limit_mw is not None
    np.testing.assert_array_equal(s.curtailed, inside)
    np.testing.assert_array_equal(s.p_limit_mw[inside], 1.2)
    np.testing.assert_array_equal(s.p_limit_mw[~inside], INSTALLED_MW)


def test_no_window_no_set_point_is_the_installed_limit() -> None:
    s = generate_series(PARK, SeriesSpec(steps=10))
    assert s.p_limit_mw is not None and s.p_request_mw is None
    np.testing.assert_array_equal(s.p_limit_mw, INSTALLED_MW)
    assert not s.curtailed.any()
    np.testing.assert_array_equal(s.q_request_mvar, 0.0)


def test_set_point_share_and_q_fraction() -> None:
    """p_request = 0.9 Po and q = 0.33 min(Po, limit, request), Po from the fleet evaluated
    cell by cell (not through the generator's table of distinct winds)."""
    s = generate_series(
        PARK,
        spec_from_options(
            steps=1000,
            per_turbine=True,
            p_request_share=0.9,
            q_fraction=0.33,
            curtail=["10-16:0.5"],
        ),
    )
    po = park_fleet(PARK).available_power_mw(s.wind_ms)[0].sum(axis=1)
    assert s.p_request_mw is not None and s.p_limit_mw is not None
    # each written to 1e-6 (half of it, 5e-7, plus the products' rounding, < 1e-15)
    np.testing.assert_allclose(s.p_request_mw, 0.9 * po, rtol=0, atol=5e-7 + 1e-15)
    expected = np.minimum(np.minimum(po, s.p_limit_mw), s.p_request_mw)
    np.testing.assert_allclose(s.q_request_mvar, 0.33 * expected, rtol=0, atol=5e-7 + 1e-15)
    assert s.curtailed.any() and (s.q_request_mvar[s.curtailed] <= 0.33 * 0.5 + 5e-7).all()


def test_fixed_set_point_and_q() -> None:
    s = generate_series(PARK, SeriesSpec(steps=20, p_request_mw=2.5, q_request_mvar=-0.4))
    assert s.p_limit_mw is None  # a set-point without windows: the paper's request alone
    np.testing.assert_array_equal(s.p_request_mw, 2.5)
    np.testing.assert_array_equal(s.q_request_mvar, -0.4)


@pytest.mark.parametrize(
    ("spec", "named"),
    [
        (dict(steps=0), "steps"),
        (dict(weibull_k=0.1), "weibull_k"),
        (dict(ar1=1.0), "ar1"),
        (dict(mean_wind_ms=float("nan")), "mean_wind_ms"),
        (dict(start="noon"), "start"),
        (dict(p_request_mw=1.0, p_request_share=0.5), "p_request_mw"),
        (dict(curtail=("10-16:9",)), "curtail"),
        (dict(curtail=("10-10:1",)), "curtail"),
        (dict(curtail_level="150%"), "curtail_level"),
    ],
)
def test_bad_settings_name_the_field(spec: dict[str, object], named: str) -> None:
    with pytest.raises(InputError) as info:
        generate_series(PARK, spec_from_options(**spec))
    assert info.value.source == named


# ---- the file, read back by the sweep's reader


def test_time_column() -> None:
    s = generate_series(PARK, SeriesSpec(steps=3, start="2024-02-28T23:50"))
    assert s.csv_text().splitlines()[1:4][2].startswith("2024-02-29T00:10,")
    odd = generate_series(PARK, SeriesSpec(steps=2, step_s=90))
    assert odd.csv_text().splitlines()[2].startswith("2025-01-01T00:01:30,")


@pytest.mark.parametrize("per_turbine", [False, True])
def test_read_back_without_limit(tmp_path: Path, per_turbine: bool) -> None:
    """A set-point file (no p_limit_mw) as the sweep reads it: every cell as generated, to the
    written rounding (winds 1 mm/s, powers 1 W)."""
    s = generate_series(
        PARK,
        SeriesSpec(steps=300, per_turbine=per_turbine, p_request_share=0.9, q_fraction=0.33),
    )
    path = write_series_csv(s, tmp_path / "year.csv")
    back = read_series(path, PARK)
    assert back.n_step == 300 and back.kind == "wind_ms"
    np.testing.assert_array_equal(back.time, s.time.astype("datetime64[ns]"))
    assert s.p_request_mw is not None
    np.testing.assert_allclose(back.p_request_mw, s.p_request_mw, rtol=0, atol=5e-7)
    np.testing.assert_allclose(back.q_request_mvar, s.q_request_mvar, rtol=0, atol=5e-7)
    winds = s.wind_ms if per_turbine else np.repeat(s.wind_ms, PARK.n_turbine, axis=1)
    np.testing.assert_allclose(back.values, winds, rtol=0, atol=5e-4)


def test_read_back_with_limit(tmp_path: Path) -> None:
    """The curtailment file (p_limit_mw, no set-point) as the sweep reads it."""
    s = generate_series(PARK, spec_from_options(steps=300, curtail=["10-16:2.0"], q_fraction=0.33))
    back = read_series(write_series_csv(s, tmp_path / "year.csv"), PARK)
    assert back.n_step == 300
    assert s.p_limit_mw is not None
    np.testing.assert_allclose(back.p_limit_mw, s.p_limit_mw, rtol=0, atol=5e-7)  # type: ignore[attr-defined]
    np.testing.assert_allclose(back.q_request_mvar, s.q_request_mvar, rtol=0, atol=5e-7)


def test_window_text() -> None:
    w = parse_window("22-6:50%")
    assert (w.start_h, w.end_h, w.level.value, w.level.percent) == (22.0, 6.0, 50.0, True)
    assert w.level.mw(INSTALLED_MW) == pytest.approx(1.65, abs=1e-15)
    assert str(parse_window("10-16:2.0")) == "10-16:2"
    for bad in ("10-16", "10:2", "a-b:1", "10-25:1", "10-16:-1", "10-16:x%"):
        with pytest.raises(InputError):
            parse_window(bad)


def test_measured_winds_are_pywakes_year() -> None:
    """--measured pywake: the winds are PyWake's 10-minute record, rounded to 1 mm/s as the
    synthetic ones; the curtailment and Q options apply as to synthetic winds."""
    pytest.importorskip("py_wake")
    from windcli.sweep.synthetic import measured_wind_ms, spec_from_options

    ws = measured_wind_ms("pywake")
    assert ws.shape == (52_559,)
    spec = spec_from_options(measured="pywake", steps=None, q_fraction=0.2)
    assert spec.steps == 52_559  # the whole record by default
    s = generate_series(PARK, spec_from_options(measured="pywake", steps=500, q_fraction=0.2))
    np.testing.assert_array_equal(s.wind_ms[:, 0], np.round(ws[:500], 3))
    assert s.wind_columns == ("wind_ms",) and np.all(s.q_request_mvar >= 0)


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"steps": 60_000}, "steps"),
        ({"steps": 10, "step_s": 300}, "step_s"),
        ({"steps": 10, "per_turbine": True}, "per_turbine"),
        ({"steps": 10, "weibull_k": 3.0}, "weibull_k"),
    ],
)
def test_measured_winds_refuse_what_shapes_synthetic_ones(options, field) -> None:
    from windcli.core.errors import InputError
    from windcli.sweep.synthetic import spec_from_options

    with pytest.raises(InputError) as err:
        generate_series(PARK, spec_from_options(measured="pywake", **options))
    assert field in str(err.value)
