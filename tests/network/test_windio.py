"""windIO plant files as parks (windcli/network/windio.py): the IEA Wind 740-10-MW reference
offshore plants (tests/data/windio/rowp, copies of github.com/IEAWindTask37/IEA-Wind-740-10-ROWP
at e88ba1d) and the shipped parks written from them."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from windcli.core import shipped
from windcli.core.errors import InputError
from windcli.network.park import load_park, park_from_dict
from windcli.network.windio import plant_park_doc, plant_park_toml, read_plant

ROWP = Path(__file__).parent.parent / "data" / "windio" / "rowp"
LAYOUTS = {"regular": "ROWP_Regular.yaml", "irregular": "ROWP_Irregular.yaml"}

pytest.importorskip("yaml")


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_the_shipped_park_is_what_the_importer_writes(layout: str) -> None:
    name = f"rowp_{layout}.toml"
    shipped_text = shipped.files("windcli.data").joinpath(name).read_text(encoding="utf-8")
    assert plant_park_toml(ROWP / LAYOUTS[layout], out=name) == shipped_text


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_the_plant_becomes_its_tree(layout: str) -> None:
    plant = read_plant(ROWP / LAYOUTS[layout])
    assert plant.n_turbine == 74 and plant.turbine.rated_power_mw == pytest.approx(10.0)
    park = park_from_dict(plant_park_doc(plant))
    lines = np.flatnonzero(park.branch_is_line).tolist()
    assert len(lines) == 74  # one cable feeds each turbine's node (a tree)
    # lengths are the straight distances of the file's coordinates between the edge's ends
    xy = {f"C{i + 1:02d}": (plant.x_m[i], plant.y_m[i]) for i in range(plant.n_turbine)}
    xy["OSS1"] = (plant.substation_x_m[0], plant.substation_y_m[0])
    names = park.bus_names
    for i in lines:
        a, b = names[park.branch_from[i]], names[park.branch_to[i]]
        km = math.dist(xy[a], xy[b]) / 1e3
        # 1e-6 km: the file rounds lengths to 6 decimals (the park format's informative field)
        assert park.branch_length_km[i] == pytest.approx(km, abs=1e-6)
    # the ratings are the file's current capacities at 66 kV: 300, 480, 655 A
    assert park.branch_rating_mva is not None
    amps = {round(park.branch_rating_mva[i] / (math.sqrt(3) * 66.0) * 1e3, 3) for i in lines}
    assert amps == {300.0, 480.0, 655.0}
    # the regular layout's tree: 139 km of cable (the figure; straight lines, 139.48 km)
    total = sum(park.branch_length_km[i] for i in lines)
    expected = {"regular": 139.48, "irregular": 134.90}[layout]
    assert total == pytest.approx(expected, abs=0.01)  # 0.01 km: the figures' rounding


def test_the_rowp_loads_and_its_strings_carry_at_most_seven_turbines() -> None:
    park = load_park(str(shipped.files("windcli.data").joinpath("rowp_regular.toml")))
    assert park.n_turbine == 74
    # every turbine's path to the substation: at most 7 turbines on one string's first cable
    plant = read_plant(ROWP / LAYOUTS["regular"])
    from windcli.network.windio import _tree_order

    up, _, order = _tree_order(plant)
    below = np.ones(plant.n_turbine, dtype=int)
    for i in order[::-1].tolist():
        if up[i] >= 0:
            below[up[i]] += below[i]
    assert below[up < 0].max() <= 7  # "turbines_supplied" of the largest cable type


def test_a_broken_tree_is_refused_in_one_line(tmp_path: Path) -> None:
    text = (ROWP / "ROWP_Regular.yaml").read_text(encoding="utf-8")
    bad = text.replace("[0, 2, 0], ", "", 1)  # turbine 0 left unconnected
    (tmp_path / "IEA37_10MW_turbine.yaml").write_text(
        (ROWP / "IEA37_10MW_turbine.yaml").read_text(encoding="utf-8"), encoding="utf-8"
    )
    path = tmp_path / "plant.yaml"
    path.write_text(bad, encoding="utf-8")
    with pytest.raises(InputError, match=r"electrical_collection_array\.edges"):
        read_plant(path)
