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


# --- windIO's own examples (the windio package), the side file, the schema, routing ----------

windIO = pytest.importorskip("windIO")
EXAMPLES = Path(windIO.__file__).parent / "examples" / "plant" / "plant_wind_farm"
#: every example plant with turbines and a layout, its turbine count (the files' x lists)
EXAMPLE_COUNTS = {
    "IEA37_case_study_1_2_wind_farm.yaml": 16,
    "IEA37_case_study_3_wind_farm.yaml": 25,
    "IEA37_case_study_4_wind_farm.yaml": 81,
    "multiple_types.yaml": 25,
}


@pytest.mark.parametrize("name", sorted(EXAMPLE_COUNTS))
def test_every_windio_example_plant_imports_with_a_routed_tree(name: str) -> None:
    from windcli.network import routing
    from windcli.network.windio import import_plant, read_yaml

    # esau-williams: fast and the same where optiwindnet is installed (its test is marked slow)
    doc, plant = import_plant(EXAMPLES / name, turbine_model="iea-10mw", router="esau-williams")
    park = park_from_dict(doc)
    n = EXAMPLE_COUNTS[name]
    assert park.n_turbine == plant.n_turbine == n
    # positions: the file's, shifted to the south-west corner
    raw = read_yaml(EXAMPLES / name)["layouts"][0]["coordinates"]
    assert park.turbine_x_m is not None and park.turbine_y_m is not None
    x = np.asarray(raw["x"]) - min(raw["x"])
    y = np.asarray(raw["y"]) - min(raw["y"])
    order = np.argsort([int(t[2:]) for t in park.turbine_names])
    # 1e-3 m: the park file rounds positions to mm
    np.testing.assert_allclose(park.turbine_x_m[order], x, atol=1e-3)
    np.testing.assert_allclose(park.turbine_y_m[order], y, atol=1e-3)
    assert int(park.branch_is_line.sum()) == n  # a tree: one cable per turbine
    assert plant.edges.size != 0 and plant.routing  # the files have no collection array
    # no string carries more than the largest 66 kV copper cable
    up = plant.edges[:, 1]
    carried = routing.downstream_mw(up, plant.rated_power_mw())
    cap = routing.string_capacity_mw(66.0, "copper")
    assert carried[up < 0].max() <= cap * (1 + 1e-12)  # 1e-12: the join test's round-off slack
    # each section's cable holds the current of what it carries at 66 kV, unity power factor
    amps = plant.cable_current_capacity_a[plant.edges[:, 2]]
    assert np.all(amps >= carried * 1e3 / (math.sqrt(3) * 66.0))


def test_two_turbine_types_keep_their_ratings() -> None:
    from windcli.network.windio import read_plant

    plant = read_plant(EXAMPLES / "multiple_types.yaml")
    kinds, index = plant.types()
    assert kinds[0].rated_power_mw == pytest.approx(10.0)
    # the 15 MW type has a Cp curve and no rated power: the curve's highest, above 15 MW
    assert kinds[1].rated_power_mw > 15.0
    expected = [1, 0, 0, 0, 0, 0, 1, 1, 1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 1, 0, 0, 1, 0, 1, 1]
    assert index.tolist() == expected  # the file's layouts.turbine_types


def test_routing_keeps_strings_within_a_small_capacity() -> None:
    from windcli.network import routing

    rng = np.random.default_rng(7)
    x, y = rng.uniform(0, 5000, 40), rng.uniform(0, 5000, 40)
    w = np.full(40, 10.0)
    up = routing.esau_williams(x, y, np.array([2500.0]), np.array([2500.0]), w, 45.0)
    carried = routing.downstream_mw(up, w)
    assert carried[up < 0].max() <= 40.0  # at most 4 turbines of 10 MW under 45 MW
    assert (up < 0).sum() >= 10  # 40 turbines, at most 4 per string: at least 10 strings
    # the tree is shorter than a star (every turbine its own cable to the substation)
    star = np.hypot(x - 2500, y - 2500).sum()
    tree = sum(
        math.hypot(x[i] - (x[u] if u >= 0 else 2500), y[i] - (y[u] if u >= 0 else 2500))
        for i, u in enumerate(up.tolist())
    )
    assert tree < 0.7 * star


def test_the_side_file_sets_what_the_plant_does_not_hold(tmp_path: Path) -> None:
    from windcli.network.windio import electrical_from_file, import_plant

    side = tmp_path / "el.toml"
    side.write_text('array_kv = 33\ngrid_kv = 150\nsubstation_mva = 250\nmodel = "x"\n')
    el = electrical_from_file(side)
    assert (el.array_kv, el.grid_kv, el.substation_mva) == (33.0, 150.0, 250.0)
    doc, _ = import_plant(
        EXAMPLES / "IEA37_case_study_3_wind_farm.yaml", el, "iea-10mw", router="esau-williams"
    )
    park = park_from_dict(doc)
    assert sorted(set(park.bus_kv.tolist())) == [0.69, 33.0, 150.0]
    side.write_text("array_kv = -1\n")
    with pytest.raises(InputError, match="array_kv"):
        electrical_from_file(side)
    side.write_text("array_voltage = 33\n")
    with pytest.raises(InputError, match="array_voltage"):
        electrical_from_file(side)


def test_a_plant_against_the_schema_is_refused_in_one_line(tmp_path: Path) -> None:
    from windcli.network.windio import read_plant

    text = (EXAMPLES / "IEA37_case_study_1_2_wind_farm.yaml").read_text(encoding="utf-8")
    (tmp_path / "bad.yaml").write_text(text.replace("name: IEA Wind", "title: IEA Wind", 1))
    with pytest.raises(InputError, match="required") as info:
        read_plant(tmp_path / "bad.yaml")
    assert "\n" not in str(info.value) and "bad.yaml" in str(info.value)


def _main(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """The entry point's exit code and stderr (as tests/cli/test_cli.py's run_main)."""
    from windcli.cli import main

    with pytest.raises(SystemExit) as info:
        main(argv)
        raise SystemExit(0)
    code = info.value.code
    return (0 if code is None else int(code)), capsys.readouterr().err


def test_park_import_windio_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "p.toml"
    code, err = _main(["park", "import", str(ROWP / "ROWP_Regular.yaml"), "-o", str(out)], capsys)
    assert code == 0, err
    assert "windIO 1.x" in err  # the older forms it read are said
    assert load_park(str(out)).n_turbine == 74
    plant = str(EXAMPLES / "multiple_types.yaml")
    code, err = _main(["park", "import", plant, "-o", str(out)], capsys)
    assert code == 2 and "15MW" in err  # no shipped Cp model of the 15 MW turbine
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def _branches(park: object) -> dict[str, tuple[object, ...]]:
    """Each branch by name: its ends (bus names), kind, r, x, b [pu], length [km], rating."""
    from windcli.network.park import Park

    assert isinstance(park, Park) and park.branch_rating_mva is not None
    names = park.bus_names
    return {
        n: (
            names[park.branch_from[k]],
            names[park.branch_to[k]],
            bool(park.branch_is_line[k]),
            float(park.branch_r_pu[k]),
            float(park.branch_x_pu[k]),
            float(park.branch_b_pu[k]),
            float(park.branch_length_km[k]),
            float(park.branch_rating_mva[k]),
        )
        for k, n in enumerate(park.branch_names)
    }


@pytest.mark.parametrize(
    "plant", [ROWP / "ROWP_Regular.yaml", EXAMPLES / "IEA37_case_study_3_wind_farm.yaml"]
)
def test_round_trip_windio_park_windio_park_gives_the_same_park(
    plant: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    first, back, second = tmp_path / "a.toml", tmp_path / "a.yaml", tmp_path / "b.toml"
    args = ["--turbine-model", "iea-10mw", "--router", "esau-williams"]
    assert _main(["park", "import", str(plant), *args, "-o", str(first)], capsys)[0] == 0
    code, err = _main(["park", "export", str(first), "--format", "windio", "-o", str(back)], capsys)
    assert code == 0, err
    windIO.validate(str(back), "plant/wind_farm", restrictive=False)  # raises if not valid
    assert _main(["park", "import", str(back), *args, "-o", str(second)], capsys)[0] == 0
    a, b = load_park(str(first)), load_park(str(second))
    assert a.turbine_names == b.turbine_names and a.turbine_model == b.turbine_model
    assert a.bus_names == b.bus_names or sorted(a.bus_names) == sorted(b.bus_names)
    ba, bb = _branches(a), _branches(b)
    assert ba.keys() == bb.keys()
    for name, ra in ba.items():
        rb = bb[name]
        assert ra[:3] == rb[:3]  # the same tree: ends and kind of every branch
        # 2 mm: positions are written to the mm and lengths to 1e-6 km (the substation is found
        # from its cables' lengths), so a length agrees to 2 mm and R, X, B (in proportion)
        # to 2 mm of it; plus 1e-12 pu, the park file's rounding of impedances
        km = float(ra[6])  # NaN for a transformer (no length): compared as NaN == NaN
        np.testing.assert_allclose(rb[6], km, atol=2e-6, rtol=0.0)
        rel = 2e-6 / km if ra[2] else 0.0
        np.testing.assert_allclose(ra[3:6], rb[3:6], rtol=rel, atol=1e-12)
        assert ra[7] == pytest.approx(rb[7], rel=1e-9)  # ratings: 6-decimal MVA both ways
    np.testing.assert_allclose(a.turbine_x_m, b.turbine_x_m, atol=1e-3)  # mm, as written


def test_export_windio_refuses_what_windio_cannot_hold_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = _main(
        ["park", "export", "--format", "windio", "-o", str(tmp_path / "x.yaml")], capsys
    )
    # the paper's park: its 15 kV cable has no rating (windIO's cables need a capacity)
    assert code == 2 and "rating_mva" in err and len(err.strip().splitlines()) == 1


EW = ["--router", "esau-williams"]  # fast, and the same with optiwindnet installed


def test_generate_routes_a_csv_layout_and_a_windio_layout(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lay = tmp_path / "lay.csv"
    rows = [f"{1000 * (i % 5)},{1000 * (i // 5)}" for i in range(20)]
    lay.write_text("x_m,y_m,kind\n" + "\n".join(rows) + "\n2000,-800,substation\n")
    out = tmp_path / "g.toml"
    code, err = _main(["park", "generate", "--layout", str(lay), *EW, "-o", str(out)], capsys)
    assert code == 0, err
    park = load_park(str(out))
    assert park.n_turbine == 20 and set(park.turbine_model) == {"iea-10mw"}
    assert int(park.branch_is_line.sum()) == 20  # a tree
    # 33 kV: the largest copper cable carries 40.9 MW, so at most 4 turbines of 10 MW a string
    code, err = _main(
        ["park", "generate", "--layout", str(lay), "--array-kv", "33", *EW, "-o", str(out)],
        capsys,
    )
    assert code == 0, err
    park = load_park(str(out))
    assert park.branch_rating_mva is not None
    first = [
        k
        for k in np.flatnonzero(park.branch_is_line)
        if park.bus_names[park.branch_from[k]] == "OSS1"
    ]
    assert len(first) >= 5  # 20 turbines, at most 4 per string
    # a windIO plant's positions: its tree set aside, a tree of its own routed
    code, err = _main(
        ["park", "generate", "--layout", str(ROWP / "ROWP_Regular.yaml"), *EW, "-o", str(out)],
        capsys,
    )
    assert code == 0 and "set aside" in err
    assert load_park(str(out)).n_turbine == 74
    lay.write_text("x_m,y_m\n0,zero\n")
    code, err = _main(["park", "generate", "--layout", str(lay), *EW, "-o", str(out)], capsys)
    assert code == 2 and "row 2" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "args",
    [
        ["park", "generate", "--substation", "1,2"],
        ["park", "generate", "--turbine-model", "iea-10mw"],
        ["park", "import", "SRC.json", "--electrical", "SRC.json"],
        ["park", "import", "SRC.json", "--turbine-model", "iea-10mw"],
    ],
)
def test_windio_options_are_refused_without_what_they_need(
    args: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "net.json"
    src.write_text("{}")
    argv = [str(src) if a == "SRC.json" else a for a in args] + ["-o", str(tmp_path / "o.toml")]
    code, err = _main(argv, capsys)
    assert code == 2 and "only with" in err
    assert not (tmp_path / "o.toml").exists()


def test_bounds_of_the_side_file_and_of_routing(tmp_path: Path) -> None:
    from windcli.network import routing
    from windcli.network.windio import electrical_from_file

    side = tmp_path / "el.toml"
    side.write_text("substation_transformers = 100000000\n")  # would build 1e8 branches
    with pytest.raises(InputError, match="1 to 20"):
        electrical_from_file(side)
    side.write_text("grid_kv = 1e300\n")
    with pytest.raises(InputError, match="at most 1e6"):
        electrical_from_file(side)
    n = routing.MAX_ROUTED_TURBINES + 1
    with pytest.raises(InputError, match="at most 1000 turbines"):
        routing.esau_williams(np.zeros(n), np.arange(n), np.zeros(1), np.zeros(1), np.ones(n), 9.0)


def test_the_router_is_said_and_optiwindnet_is_asked_for_where_missing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from windcli.network import routing

    plant = str(EXAMPLES / "IEA37_case_study_3_wind_farm.yaml")
    out = str(tmp_path / "p.toml")
    code, err = _main(["park", "import", plant, "--router", "esau-williams", "-o", out], capsys)
    assert code == 0 and "Esau-Williams" in err
    if routing.optiwindnet_installed():
        return  # the optiwindnet test below
    code, err = _main(["park", "import", plant, "--router", "optiwindnet", "-o", out], capsys)
    assert code == 2 and "windcli[route]" in err
    code, err = _main(["park", "import", plant, "-o", out], capsys)  # auto: Esau-Williams
    assert code == 0 and "Esau-Williams" in err


@pytest.mark.slow  # optiwindnet's HGS router: 5 s of search and its compilation (~15 s)
def test_optiwindnet_routes_the_rowp_near_its_published_tree() -> None:
    pytest.importorskip("optiwindnet")
    from windcli.network import routing
    from windcli.network.windio import read_layout

    plant = read_layout(ROWP / "ROWP_Regular.yaml")
    w = plant.rated_power_mw()
    sx, sy = plant.substation_x_m, plant.substation_y_m
    up, how = routing.route_tree(plant.x_m, plant.y_m, sx, sy, w, 70.0, "optiwindnet")
    assert "optiwindnet" in how
    assert routing.downstream_mw(up, w)[up < 0].max() <= 70.0  # 7 turbines a string
    km = sum(
        math.hypot(plant.x_m[i] - (plant.x_m[u] if u >= 0 else sx[0]),
                   plant.y_m[i] - (plant.y_m[u] if u >= 0 else sy[0]))
        for i, u in enumerate(up.tolist())
    ) / 1e3  # fmt: skip
    # within 1 % of the published 139.48 km (measured 139.58 km; the HGS search is stochastic)
    assert km == pytest.approx(139.48, rel=0.01)


def test_turbine_model_curve_writes_each_types_curve_beside_the_park(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from windcli.core.validate import parse_toml
    from windcli.turbine.model import curve_model_from_dict

    out = tmp_path / "mt.toml"
    argv = ["park", "import", str(EXAMPLES / "multiple_types.yaml"), "--turbine-model", "curve"]
    argv += [*EW, "-o", str(out)]
    code, err = _main(argv, capsys)
    assert code == 0, err
    park = load_park(str(out))
    files = sorted(tmp_path.glob("mt-turbine-*.toml"))
    assert [f.name for f in files] == ["mt-turbine-0.toml", "mt-turbine-1.toml"]
    assert {Path(m).name for m in park.turbine_model} == {f.name for f in files}
    models = [curve_model_from_dict(parse_toml(f.read_text(), f.name), f.name) for f in files]
    assert models[0].rated_power_mw == pytest.approx(10.0)
    assert models[1].rated_power_mw > 15.0  # the 15 MW type's Cp curve's highest power
    # each turbine takes its type's file (the layout's turbine_types: positions 0 and 1 differ)
    assert Path(park.turbine_model[0]).name == "mt-turbine-1.toml"
    assert Path(park.turbine_model[1]).name == "mt-turbine-0.toml"


SYSTEMS = EXAMPLES.parent / "wind_energy_system"


@pytest.mark.parametrize("name", sorted(p.name for p in SYSTEMS.glob("*.yaml")))
def test_every_windio_system_example_imports_its_wind_farm(name: str) -> None:
    from windcli.network.windio import import_plant, read_yaml

    farm = read_yaml(SYSTEMS / name)["wind_farm"]  # the !include'd wind_farm file, read
    n = len(farm["layouts"][0]["coordinates"]["x"])
    doc, plant = import_plant(SYSTEMS / name, turbine_model="iea-10mw", router="esau-williams")
    assert plant.n_turbine == n == park_from_dict(doc).n_turbine
    assert plant.n_turbine in EXAMPLE_COUNTS.values()  # one of the wind_farm examples


def test_hostile_yaml_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = str(tmp_path / "o.toml")
    cases = {
        # nested aliases: exponentially large once walked
        "laughs.yaml": "a: &a [1, 1]\nb: &b [*a, *a]\nc: [*b, *b]\n",
        "self.yaml": "name: x\nlayouts: !include self.yaml\n",  # includes itself
        "missing.yaml": "name: x\nturbines: !include nowhere.yaml\n",
        "broken.yaml": "name: [x\n",
    }
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
        code, err = _main(["park", "import", str(tmp_path / name), "-o", out], capsys)
        assert code == 2, (name, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, (name, err)


def test_a_fractional_edge_index_is_refused(tmp_path: Path) -> None:
    text = (ROWP / "ROWP_Regular.yaml").read_text(encoding="utf-8")
    assert "[0, 2, 0]" in text
    (tmp_path / "IEA37_10MW_turbine.yaml").write_text(
        (ROWP / "IEA37_10MW_turbine.yaml").read_text(encoding="utf-8"), encoding="utf-8"
    )
    path = tmp_path / "plant.yaml"
    path.write_text(text.replace("[0, 2, 0]", "[0, 2.5, 0]", 1), encoding="utf-8")
    with pytest.raises(InputError, match="whole numbers"):  # not truncated to turbine 2
        read_plant(path)


def test_turbine_identifiers_name_the_turbines_and_come_back(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import yaml

    from windcli.network.windio import read_yaml

    doc = read_yaml(EXAMPLES / "IEA37_case_study_1_2_wind_farm.yaml")
    names = [f"N{i:02d}" for i in range(16)][::-1]  # not in file order
    doc["layouts"][0]["turbine_identifiers"] = names
    plant = tmp_path / "named.yaml"
    plant.write_text(yaml.safe_dump(doc))
    first, back, second = tmp_path / "a.toml", tmp_path / "a.yaml", tmp_path / "b.toml"
    args = ["--turbine-model", "iea-10mw", *EW]
    assert _main(["park", "import", str(plant), *args, "-o", str(first)], capsys)[0] == 0
    a = load_park(str(first))
    assert sorted(a.turbine_names) == sorted(names)
    # the file's first position is turbine N15's
    k = a.turbine_names.index("N15")
    assert a.turbine_x_m is not None and a.turbine_x_m[k] == pytest.approx(
        -min(doc["layouts"][0]["coordinates"]["x"]), abs=1e-3
    )
    assert (
        _main(["park", "export", str(first), "--format", "windio", "-o", str(back)], capsys)[0] == 0
    )
    assert _main(["park", "import", str(back), *args, "-o", str(second)], capsys)[0] == 0
    b = load_park(str(second))
    assert a.turbine_names == b.turbine_names
    assert _branches(a).keys() == _branches(b).keys()
    doc["layouts"][0]["turbine_identifiers"] = ["same"] * 16
    plant.write_text(yaml.safe_dump(doc))
    code, err = _main(["park", "import", str(plant), *args, "-o", str(first)], capsys)
    assert code == 2 and "turbine_identifiers" in err
