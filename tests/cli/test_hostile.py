"""Hostile input, one regression test per traceback or hang found (issue 8, sec. 4).

Every case goes through the entry point ``windcli.cli.main`` under click's CliRunner (the same
path as the installed ``windcli`` command), so that what is asserted is what a user sees: exit
status 2 and one ``error:`` line for bad input, 0 with a correct result otherwise, never a
traceback. A few cases need a real process (a locale, a FIFO) and use subprocess.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from cli_runs import assert_bad_input, run

from windcli.network.park import paper_park_path

PAPER = paper_park_path().read_text(encoding="utf-8")


def park_text(*edits: tuple[str, str]) -> str:
    text = PAPER
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    return text


def write(path: Path, text: str | bytes) -> Path:
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


# ---- names with rich markup (the lead escapes them in windcli/cli/render.py) --------------------

MARKUP_NAMES = ["[/]", "[/bold]", "[bold]WT[/bold]", "[link=x]WT"]


def markup_park(tmp_path: Path, name: str) -> Path:
    text = park_text(('name = "WT02"', f"name = {json.dumps(name)}"))
    text = text.replace('name = "paper"', f"name = {json.dumps('park ' + name)}")
    return write(tmp_path / "markup.toml", text)


@pytest.mark.parametrize("name", MARKUP_NAMES)
@pytest.mark.parametrize(
    "command",
    [
        ["park", "check"],
        ["dispatch", "--park"],
        ["compare", "--solvers", "ipm,socp", "--park"],
        ["simulate", "--t-end", "6", "--step", "0.05", "--no-figures", "--park"],
    ],
    ids=["park-check", "dispatch", "compare", "simulate"],
)
def test_markup_in_names_is_shown_as_text(
    name: str, command: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    path = markup_park(tmp_path, name)
    args = [*command, str(path)]
    if command[0] == "simulate":
        args += ["--out", str(tmp_path / "sim")]
    result = run(args)
    assert result.exit_code == 0, result.output
    if command[0] != "park":  # park check names the park, the others the turbines
        assert name in result.stdout


# ---- the network ---------------------------------------------------------------------------------


def test_park_of_transformers_only_dispatches(tmp_path: Path) -> None:
    """No branch is a line: eq. (1)'s loss term is empty (was a TypeError)."""
    path = write(tmp_path / "tr.toml", PAPER.replace('kind = "line"', 'kind = "transformer"'))
    out = tmp_path / "out.json"
    result = run(["dispatch", "--park", str(path), "--json", str(out)])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text(encoding="utf-8"))
    # the resistive "transformers" still lose power (losses_kw is measured), but no branch
    # enters the loss term of eq. (1): the request is met exactly as in case a
    assert data["status"] == "optimal"
    assert data["losses_kw"] > 0


@pytest.mark.parametrize(
    ("r_pu", "x_pu"),
    [("1e-310", "1e-310"), ("0.0", "-1e-9"), ("0.0", "5e-324"), ("1e-7", "1e-7")],
    ids=["subnormal", "tiny-negative-x", "smallest-subnormal", "below-1e-6"],
)
def test_near_zero_impedance_is_bad_input(r_pu: str, x_pu: str, tmp_path: Path) -> None:
    """|r + jx| below 1e-6 pu is refused (was LinAlgError, or power_flow_mismatch = inf)."""
    path = write(
        tmp_path / "z.toml",
        park_text(("r_pu = 0.769\nx_pu = 0.0603", f"r_pu = {r_pu}\nx_pu = {x_pu}")),
    )
    assert_bad_input(run(["dispatch", "--park", str(path)]), "branch[1].x_pu", "1e-06")


def test_negative_reactance_above_the_bound_is_accepted(tmp_path: Path) -> None:
    """A series capacitor (x < 0) of a sensible size is a valid branch."""
    path = write(
        tmp_path / "c.toml",
        park_text(("r_pu = 0.769\nx_pu = 0.0603", "r_pu = 0.769\nx_pu = -0.01")),
    )
    result = run(["park", "check", str(path)])
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize(
    ("edit", "needles"),
    [
        (("r_pu = 0.769", "R_pu = 0.769"), ["branch[1].R_pu", "'r_pu'"]),
        (("v_max_pu = 1.1", "vmax_pu = 1.1"), ["limits.vmax_pu", "'v_max_pu'"]),
        (("[limits]", "[limit]"), ["[limit]", "'limits'"]),
        (("[park]", "[foo]\nbar = 1\n[park]"), ["[foo]"]),
        (("kv = 63.0", "kv = 63.0\nKV = 1"), ["bus[0].KV", "'kv'"]),
        (('bus = "02"', 'bus = "02"\nq_max = 1'), ["turbine[0].q_max", "'q_max_mvar'"]),
        (("s_mva = 100.0", "s_mva = 100.0\nf_hz = 50"), ["base.f_hz", "'s_mva'"]),
        (("v_pu = 1.0", "v_pu = 1.0\nvpu = 1"), ["grid.vpu", "'v_pu'"]),
        (('name = "paper"', 'name = "paper"\nauthor = "x"'), ["park.author"]),
    ],
    ids=[
        "R_pu",
        "vmax_pu",
        "limit-table",
        "unknown-table",
        "bus-KV",
        "q_max",
        "base",
        "grid",
        "park-table",
    ],
)
def test_unknown_park_key_names_the_nearest_known_key(
    edit: tuple[str, str], needles: list[str], tmp_path: Path
) -> None:
    path = write(tmp_path / "k.toml", park_text(edit))
    assert_bad_input(run(["park", "check", str(path)]), *needles)


def test_positions_are_known_turbine_keys(tmp_path: Path) -> None:
    """x_m, y_m (park draw's positions) are part of the format."""
    # the paper park gives x_m, y_m for every turbine (data/paper_park.toml, docs/wake.md)
    path = write(tmp_path / "xy.toml", park_text(("x_m = 0.0\ny_m = 0.0", "x_m = 10.0\ny_m = -5")))
    assert run(["park", "check", str(path)]).exit_code == 0
    bad = write(tmp_path / "xyb.toml", park_text(("x_m = 0.0\n", 'x_m = "east"\n')))
    assert_bad_input(run(["park", "check", str(bad)]), "turbine[0].x_m")


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (("s_mva = 100.0", "s_mva = 1e-300"), "base.s_mva"),
        (("s_mva = 100.0", "s_mva = 1e300"), "base.s_mva"),
        (("v_pu = 1.0", "v_pu = 1e300"), "grid.v_pu"),
        (("v_max_pu = 1.1", "v_max_pu = 1e300"), "limits.v_max_pu"),
        (("theta_min_rad = -3.141592653589793", "theta_min_rad = -1e300"), "limits.theta_min_rad"),
        (("r_pu = 0.769", "r_pu = 1e300"), "branch[1].r_pu"),
        (("q_max_mvar = 0.28", "q_max_mvar = 1e300"), "turbine[0].q_max_mvar"),
        (('name = "WT02"', 'name = "WT\\u001b[2J"'), "turbine[0].name"),
        (('name = "WT02"', 'name = "WT\\n02"'), "turbine[0].name"),
        (('name = "paper"', "name = 7"), "park.name"),
        (("x_pu = 0.0603", "x_pu = nan"), "branch[1].x_pu"),
        (("x_pu = 0.0603", "x_pu = inf"), "branch[1].x_pu"),
        (("x_pu = 0.0603", 'x_pu = "inf"'), "branch[1].x_pu"),
    ],
    ids=[
        "s_mva-tiny",
        "s_mva-huge",
        "grid-v",
        "v_max",
        "theta",
        "r",
        "q",
        "ansi-name",
        "newline-name",
        "park-name",
        "nan",
        "inf",
        "inf-string",
    ],
)
def test_out_of_range_park_numbers_are_bad_input(
    edit: tuple[str, str], field: str, tmp_path: Path
) -> None:
    path = write(
        tmp_path / "n.toml",
        park_text(
            edit,
        ),
    )
    assert_bad_input(run(["park", "check", str(path)]), field)


def test_relative_model_path_is_found_beside_the_park(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the paper's model file (its text is edited below)
    model_src = Path(__file__).parents[2] / "data" / "turbines" / "paper-660kW.toml"
    folder = tmp_path / "parks"
    folder.mkdir()
    (folder / "mine.toml").write_text(
        model_src.read_text(encoding="utf-8").replace('name = "paper-660kW"', 'name = "mine"'),
        encoding="utf-8",
    )
    park = write(folder / "park.toml", park_text(('model = "paper-660kW"', 'model = "mine.toml"')))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    result = run(["dispatch", "--park", str(park), "--wind", "12"])
    assert result.exit_code == 0, result.output
    missing = write(folder / "p2.toml", park_text(('model = "paper-660kW"', 'model = "no.toml"')))
    assert_bad_input(run(["park", "check", str(missing)]), "turbine[0].model", "'no.toml'")


# ---- options ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--p-request", "1e308"], "--p-request"),
        (["--q-request", "-1e308"], "--q-request"),
        (["--weights", "1e300,1,1"], "--weights"),
        (["--weights", "1e-300,0,0"], "--weights"),
        (["--available", "1e308"], "--available"),
        (["--wind", "1e308"], "--wind"),
        (["--solver", "scp", "--qp-solver", "no-such-solver"], "--qp-solver"),
    ],
    ids=["p-1e308", "q-1e308", "weights-1e300", "weights-1e-300", "available", "wind", "qp"],
)
def test_extreme_option_values_are_bad_input(args: list[str], needle: str) -> None:
    """(were OverflowError; an unknown --qp-solver was exit 0 with a failed solve)"""
    assert_bad_input(run(["dispatch", *args]), needle)


# ---- output paths -----------------------------------------------------------------------------


def test_json_name_longer_than_the_file_system_allows(tmp_path: Path) -> None:
    target = tmp_path / ("a" * 300 + ".json")
    assert_bad_input(run(["dispatch", "--json", str(target)]), "--json", "255")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "command",
    [
        ["simulate", "--t-end", "6"],
        ["turbine", "curves"],
        ["study", "table2"],
    ],
    ids=["simulate", "turbine-curves", "study"],
)
def test_out_under_a_file_is_refused_at_once(command: list[str], tmp_path: Path) -> None:
    """(was NotADirectoryError after the whole run)"""
    (tmp_path / "afile").write_text("x")
    assert_bad_input(run([*command, "--out", str(tmp_path / "afile" / "sub")]), "--out", "afile")


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--park", "{p}", "--json", "{p}"], "--park"),
        (["--json", "{d}/x", "--csv", "{d}/x"], "--json"),
        (["--json", "{d}", "--csv", "{d}/y"], "directory"),
        (["--json", "/dev/null"], "regular file"),
    ],
    ids=["json-is-park", "json-is-csv", "json-is-folder", "device"],
)
def test_output_that_is_an_input_or_another_output_is_refused(
    args: list[str], needle: str, tmp_path: Path
) -> None:
    park = write(tmp_path / "p.toml", PAPER)
    args = [a.format(p=park, d=tmp_path) for a in args]
    assert_bad_input(run(["dispatch", *args]), needle)
    assert park.read_text(encoding="utf-8") == PAPER
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.toml"]


def test_symlinked_output_is_followed_not_replaced(tmp_path: Path) -> None:
    real = tmp_path / "real.json"
    real.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(real)
    result = run(["dispatch", "--json", str(link)])
    assert result.exit_code == 0, result.output
    assert link.is_symlink()
    assert json.loads(real.read_text(encoding="utf-8"))["status"] == "optimal"


def test_full_disk_is_exit_1_not_bad_input(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real_replace = os.replace

    def full(src: Any, dst: Any) -> None:
        if Path(dst).parent == tmp_path:
            raise OSError(28, "No space left on device")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", full)
    result = run(["dispatch", "--json", str(tmp_path / "o.json")])
    assert result.exit_code == 1
    assert result.stderr.splitlines() == [result.stderr.strip()]
    assert "No space left on device" in result.stderr and "could not write" in result.stderr
    assert list(tmp_path.iterdir()) == []


def test_failed_solve_json_is_standard_json(tmp_path: Path) -> None:
    """RFC 8259: no NaN or Infinity, also for a failed solve."""
    out = tmp_path / "f.json"
    result = run(["dispatch", "--max-iter", "1", "--json", str(out)])
    assert result.exit_code == 1

    def refuse(name: str) -> None:
        raise AssertionError(f"non-standard JSON constant {name}")

    json.loads(out.read_text(encoding="utf-8"), parse_constant=refuse)


def test_json_writer_turns_non_finite_numbers_into_null(tmp_path: Path) -> None:
    import numpy as np

    from windcli.core.io import write_json_atomic

    path = write_json_atomic(
        tmp_path / "n.json", {"a": float("nan"), "b": [np.inf, np.float64(1.5)], "c": np.int64(3)}
    )
    assert json.loads(path.read_text(encoding="utf-8")) == {"a": None, "b": [None, 1.5], "c": 3}


def test_rerun_with_fewer_outputs_keeps_no_stale_file(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    common = ["simulate", "--t-end", "6", "--step", "0.05", "--out", str(out)]
    assert run(common).exit_code == 0
    assert any(p.suffix == ".png" for p in out.iterdir())
    (out / "my-notes.txt").write_text("mine")  # not windcli's: kept
    assert run([*common, "--no-figures"]).exit_code == 0
    names = sorted(p.name for p in out.iterdir())
    assert not any(n.endswith(".png") for n in names), names
    assert "simulate.csv" in names and "my-notes.txt" in names
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging left


def test_out_folder_with_a_foreign_subfolder_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "o"
    (out / "keep").mkdir(parents=True)
    assert_bad_input(run(["turbine", "curves", "--out", str(out)]), "--out", "'keep'")


# ---- files that are not what they say -----------------------------------------------------------


def test_turbine_model_not_utf8(tmp_path: Path) -> None:
    bad = write(tmp_path / "m.toml", b'[turbine]\nname = "\xff\xfe"\n')
    assert_bad_input(
        run(["turbine", "curves", "--model", str(bad), "--out", str(tmp_path / "o")]), "UTF-8"
    )


def test_study_not_utf8(tmp_path: Path) -> None:
    bad = write(tmp_path / "s.toml", b'[study]\nname = "\xff"\n')
    assert_bad_input(run(["study", str(bad), "--out", str(tmp_path / "o")]), "UTF-8")


def test_unknown_turbine_model_key(tmp_path: Path) -> None:
    src = Path(__file__).parents[2] / "data" / "turbines" / "paper-660kW.toml"  # has rs_pu 0.067
    text = src.read_text(encoding="utf-8").replace("rs_pu = 0.067", "Rs_pu = 0.067")
    bad = write(tmp_path / "m.toml", text)
    result = run(["turbine", "operating-point", "--model", str(bad), "--wind", "12"])
    assert_bad_input(result, "generator.Rs_pu", "'rs_pu'")


def test_park_generate_with_huge_feeders(tmp_path: Path) -> None:
    """(was SystemError / minutes of work)"""
    out = tmp_path / "g.toml"
    args = ["park", "generate", "--feeders", "99999999999999999999", "-o", str(out)]
    assert_bad_input(run(args), "100000")
    assert not out.exists()


# ---- study files ------------------------------------------------------------------------------

STUDY = (Path(__file__).parents[2] / "studies" / "table2.toml").read_text(encoding="utf-8")


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ("p_request_mw = 2.5", "", "study.p_request_mw"),
        ("p_request_mw = 2.5", 'p_request_mw = "2.5"', "study.p_request_mw"),
        ("p_request_mw = 2.5", "p_request_mw = 1e308", "study.p_request_mw"),
        ('park = "paper_park.toml"', "park = 3", "study.park"),
        ('park = "paper_park.toml"', 'park = "nowhere.toml"', "study.park"),
        ('name = "table2"', 'name = "tabel2"', "study.name"),
        ("weights = [1.0, 0.5, 0.0]", "weights = [1.0, 0.5]", "case[0].weights"),
        ("weights = [1.0, 0.5, 0.0]", 'weights = "1,0.5,0"', "case[0].weights"),
        ("weights = [1.0, 0.5, 0.0]", "wieghts = [1.0, 0.5, 0.0]", "'weights'"),
        ("[case.paper]", "[case.papers]", "case[0].papers"),
        ("total_p_mw = 2.5729", "", "case[0].paper.total_p_mw"),
        ("p_mw = [0.5142, 0.5164, 0.5144, 0.5140, 0.5139]", "p_mw = [0.5]", "case[0].paper.p_mw"),
        ('mark = "1"', "mark = 1", "footnote[0].mark"),
        ("[study]", "[studies]", "[studies]"),
        ('name = "table2"', "name = []", "study.name"),  # found by the fuzz: TypeError
    ],
    ids=[
        "missing",
        "string",
        "huge",
        "park-type",
        "park-missing",
        "kind",
        "weights-2",
        "weights-str",
        "weights-misspelt",
        "paper-misspelt",
        "paper-missing",
        "p-len",
        "mark-type",
        "study-misspelt",
        "kind-list",
    ],
)
def test_bad_study_file_is_one_line_naming_the_key(
    old: str, new: str, needle: str, tmp_path: Path
) -> None:
    """(were KeyError, AttributeError, TypeError)"""
    assert old in STUDY
    path = write(tmp_path / "s.toml", STUDY.replace(old, new, 1))
    assert_bad_input(run(["study", str(path), "--out", str(tmp_path / "o")]), needle)


def test_study_file_with_its_park_beside_it(tmp_path: Path) -> None:
    write(tmp_path / "mypark.toml", PAPER)
    text = STUDY.replace('park = "paper_park.toml"', 'park = "mypark.toml"').replace(
        'variants = ["paper_park_printed_z.toml"]', "variants = []"
    )
    path = write(tmp_path / "s.toml", text)
    result = run(["study", str(path), "--out", str(tmp_path / "o")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "o" / "table2.md").exists()


# ---- the process: locale and FIFO (subprocess) ------------------------------------------------


def _windcli(args: list[str], env: dict[str, str] | None = None, timeout: float = 120) -> Any:
    return subprocess.run(
        [sys.executable, "-c", "from windcli.cli import main; main()", *args],
        capture_output=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
        check=False,
    )


def test_ascii_only_locale(tmp_path: Path) -> None:
    """LANG=C, PYTHONIOENCODING=ascii: tables and non-ASCII names print (replaced), no
    UnicodeEncodeError."""
    park = write(tmp_path / "u.toml", park_text(('name = "WT02"', 'name = "WT-é→µ"')))
    env = {"LANG": "C", "LC_ALL": "C", "PYTHONIOENCODING": "ascii"}
    for args in (["dispatch", "--park", str(park), "--case", "b"], ["park", "check", str(park)]):
        proc = _windcli(args, env)
        assert proc.returncode == 0, proc.stderr.decode(errors="replace")
        assert b"Traceback" not in proc.stderr
        proc.stdout.decode("ascii")  # only ASCII reached the stream


def test_fifo_as_park_file_is_refused(tmp_path: Path) -> None:
    """(hung forever)"""
    fifo = tmp_path / "park.toml"
    os.mkfifo(fifo)
    proc = _windcli(["park", "check", str(fifo)], timeout=60)
    assert proc.returncode == 2
    assert b"not a pipe" in proc.stderr


@pytest.mark.parametrize("name", ["$x^$", "a$b", "$\\frac{a}{b}$"])
def test_mathtext_in_names_does_not_break_the_figures(name: str, tmp_path: Path) -> None:
    """matplotlib reads $...$ in a legend as mathtext: a turbine named '$x^$' made simulate's
    figures raise ParseSyntaxException (fix in windcli/dynamics/summary.py: escape '$')."""
    path = write(tmp_path / "d.toml", park_text(('name = "WT02"', f"name = {json.dumps(name)}")))
    args = ["simulate", "--park", str(path), "--t-end", "6", "--step", "0.05"]
    result = run([*args, "--out", str(tmp_path / "sim")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "sim" / "simulate-pcc.png").exists()
