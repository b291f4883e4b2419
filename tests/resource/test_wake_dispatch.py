"""windcli dispatch --wind W --wind-direction D: the availability behind the wakes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from windcli.cli import cli, main
from windcli.network.park import load_park

pytest.importorskip("py_wake")


def test_dispatch_uses_the_wake_availability(tmp_path) -> None:
    from windcli.resource.wake import wake_available_mw

    js = tmp_path / "w.json"
    args = ["dispatch", "--wind", "12", "--wind-direction", "270", "--case", "b", "--json", str(js)]
    res = CliRunner().invoke(cli, args, catch_exceptions=False)
    assert res.exit_code == 0, res.output
    po = [t["p_max_mw"] for t in json.loads(js.read_text())["turbines"]]
    want = wake_available_mw(load_park(None), 12.0, 270.0)
    # the same power curve at the same effective wind speeds: equal to round-off
    np.testing.assert_allclose(po, want, rtol=1e-12)
    assert po[0] > po[-1]  # wind from the west: WT02 (west end) is free, the rest in its wake


@pytest.mark.parametrize("wind", [[], ["--wind", "12,11,10,9,8"]])
def test_wind_direction_needs_one_wind_speed(wind, capsys) -> None:
    with pytest.raises(SystemExit) as exc:  # through the entry point: one line, exit status 2
        main(["dispatch", *wind, "--wind-direction", "270"])
    assert exc.value.code == 2
    assert "--wind-direction needs one --wind value" in capsys.readouterr().err
