"""Reactive power at no wind (issue 20, item 4): a turbine model's converter at standstill, the
park's ``[[shunt]]`` reactors, and a zero-wind dispatch on a generated 66 kV array whose cable
charging the equipment must absorb."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from windcli.core.errors import InputError
from windcli.dispatch import Request, Weights, resolve_availability, solve_dispatch
from windcli.network.generate import generate_park_doc
from windcli.network.park import park_from_dict
from windcli.turbine.model import load_turbine_model, model_from_dict

PAPER_MODEL = Path(__file__).parents[2] / "data" / "turbines" / "paper-660kW.toml"


def _model_file(tmp_path: Path, name: str, converter: str) -> Path:
    """The paper's model file with a ``[converter]`` table appended, as ``name``.toml."""
    text = PAPER_MODEL.read_text(encoding="utf-8").replace(
        'name = "paper-660kW"', f'name = "{name}"'
    )
    path = tmp_path / f"{name}.toml"
    path.write_text(text + "\n[converter]\n" + converter + "\n", encoding="utf-8")
    return path


def test_converter_defaults_keep_a_stopped_turbine_without_q() -> None:
    m = load_turbine_model("paper-660kW")
    assert m.converter_kind == "dfig"
    assert m.converter_rating_kva == 100.0  # the [capability] gsc_rating_kva, its share
    assert not m.q_at_standstill and m.standstill_q_max_mvar == 0.0


def test_converter_table(tmp_path: Path) -> None:
    full = load_turbine_model(
        str(_model_file(tmp_path, "full", 'kind = "full"\nq_at_standstill = true'))
    )
    assert full.converter_kind == "full"
    assert full.standstill_q_max_mvar == pytest.approx(0.66, rel=1e-15)  # its rated power
    dfig = load_turbine_model(str(_model_file(tmp_path, "dfig", "q_at_standstill = true")))
    assert dfig.standstill_q_max_mvar == pytest.approx(0.1, rel=1e-15)  # its 100 kVA share


@pytest.mark.parametrize(
    ("converter", "says"),
    [
        ('kind = "half"', "converter.kind"),
        ("q_at_standstill = 1", "converter.q_at_standstill"),
        ("rating_kva = -5.0", "converter.rating_kva"),
        ("rating = 5.0", "rating_kva"),
    ],
)
def test_converter_errors(tmp_path: Path, converter: str, says: str) -> None:
    from windcli.core.validate import parse_toml

    path = _model_file(tmp_path, "bad", converter)
    with pytest.raises(InputError, match=says):
        model_from_dict(parse_toml(path.read_text(encoding="utf-8"), str(path)), str(path))


def test_standstill_q_box(tmp_path: Path) -> None:
    """A stopped turbine whose converter runs as a STATCOM gets |Q| <= S within the park's
    eq. (7) limits, P at 0; one without keeps 0..0."""
    _model_file(tmp_path, "dfig-statcom", "q_at_standstill = true")
    doc = generate_park_doc(1, 2)
    doc["turbine"][0]["model"] = "dfig-statcom.toml"
    park = park_from_dict(doc, source=str(tmp_path / "p.toml"), base_dir=tmp_path)
    av = resolve_availability(park, wind_ms=[2.0])  # below cut-in: both stopped
    assert av.stopped.all()
    assert av.p_max_mw.tolist() == [0.0, 0.0]
    assert av.q_min_mvar.tolist() == [-0.1, 0.0]  # the 100 kVA converter inside +-0.28
    assert av.q_max_mvar.tolist() == [0.1, 0.0]
    running = resolve_availability(park, wind_ms=[12.0])
    assert running.q_max_mvar.tolist() == [0.28, 0.28]  # running: the park's limits
    r = solve_dispatch(park, Request(0.0, -0.05), Weights.case("a"), av)
    assert r.success and r.verdict is not None and r.verdict.request_met
    np.testing.assert_array_equal(r.p_mw, [0.0, 0.0])
    assert r.q_mvar[1] == 0.0
