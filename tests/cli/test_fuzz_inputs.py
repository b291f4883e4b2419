"""Fuzzing the inputs (issue 8, sec. 4): park files, study files, option values and CSV inputs
mutated at random. Every case must end in a correct result or in one clear line (an
:class:`InputError`, exit status 2), never a traceback or a hang.

Budgets: the examples run derandomised (the same cases every run, no example database), so the
suite stays reproducible and fast (the whole module takes ~20 s): the loader fuzz runs 300
examples (a park is parsed in ~2 ms), the CLI fuzz 25-60 (each command is 0.05-1 s). Set
WINDCLI_FUZZ_EXAMPLES=N to multiply every budget by N and WINDCLI_FUZZ_RANDOM=1 to explore new
cases (how the corpus under tests/data/fuzz was found; a case that found a bug is kept there and
replayed by test_fuzz_corpus.py).
"""

from __future__ import annotations

import copy
import math
import os
import tomllib
from pathlib import Path
from typing import Any

import click
import pytest
from click.testing import CliRunner, Result
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from windcli.cli import main
from windcli.core.errors import InputError
from windcli.network.generate import dumps_park
from windcli.network.park import Park, paper_park_path, park_from_dict

PAPER_TEXT = paper_park_path().read_text(encoding="utf-8")
PAPER_DOC = tomllib.loads(PAPER_TEXT)
SCALE = int(os.environ.get("WINDCLI_FUZZ_EXAMPLES", "1"))
RANDOM = os.environ.get("WINDCLI_FUZZ_RANDOM") == "1"


def budget(n: int) -> Any:
    return settings(
        max_examples=n * SCALE,
        deadline=None,
        derandomize=not RANDOM,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    )


@click.command(context_settings={"ignore_unknown_options": True}, add_help_option=False)
@click.argument("args", nargs=-1, type=click.UNPROCESSED)
def entry(args: tuple[str, ...]) -> None:
    main(list(args))


def run(args: list[str]) -> Result:
    result = CliRunner().invoke(entry, args)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        import traceback

        trace = "".join(traceback.format_exception(*result.exc_info))  # type: ignore[misc]
        pytest.fail(f"windcli {args!r}: traceback\n{trace}")
    return result


def assert_clean(result: Result, allowed: tuple[int, ...] = (0, 2)) -> None:
    """A correct result, or bad input said on one line; never a traceback."""
    assert result.exit_code in allowed, (result.exit_code, result.output)
    if result.exit_code == 2:
        lines = result.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("error:"), result.stderr
    if result.exit_code == 1:  # a solver that did not converge says so, one clear error line
        assert "error:" in result.stderr, result.stderr


# ---- strategies over the park schema -------------------------------------------------------------

MARKUP = ["[/]", "[/bold]", "[bold]", "[link=http://x]", "\x1b[2J", "$\\frac{a}{b}$", 'a,b"c']
NUMBER_TEXT = ["nan", "inf", "-inf", "1e308", "-1e308", "1e-310", "0", "-0", "", " 1 "]

hostile_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e-300, max_value=1e-300),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.sampled_from([0, -1, 1, 2**63, -(2**63), 1e308, -1e308, 5e-324, 1e-9, -1e-9]),
    st.text(max_size=12),
    st.sampled_from(MARKUP + NUMBER_TEXT),
    st.booleans(),
    st.lists(st.integers(0, 3), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(0, 3), max_size=2),
)
key_text = st.one_of(
    st.sampled_from(["R_pu", "vmax_pu", "X_PU", "kv ", "Name", "q_max", "model_", "tap_"]),
    st.text(min_size=1, max_size=10),
)


def _paths(doc: dict[str, Any]) -> list[tuple[Any, ...]]:
    """Every (table, [index,] key) of the document that holds a value."""
    out: list[tuple[Any, ...]] = []
    for table, value in doc.items():
        if isinstance(value, dict):
            out += [(table, key) for key in value]
        elif isinstance(value, list):
            for i, entry in enumerate(value):
                if isinstance(entry, dict):
                    out += [(table, i, key) for key in entry]
    return out


PATHS = _paths(PAPER_DOC)


def _container(doc: dict[str, Any], path: tuple[Any, ...]) -> Any:
    target: Any = doc
    for step in path[:-1]:
        target = target[step]
    return target


@st.composite
def mutated_parks(draw: st.DrawFn) -> dict[str, Any]:
    """The paper park's document with 1-3 hostile mutations."""
    doc = copy.deepcopy(PAPER_DOC)
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(
            st.sampled_from(["set", "set", "set", "delete", "add-key", "duplicate", "drop-table"])
        )
        paths = _paths(doc)
        if kind == "set" and paths:
            path = draw(st.sampled_from(paths))
            _container(doc, path)[path[-1]] = draw(hostile_values)
        elif kind == "delete" and paths:
            path = draw(st.sampled_from(paths))
            del _container(doc, path)[path[-1]]
        elif kind == "add-key":
            tables = [k for k, v in doc.items() if isinstance(v, dict | list)] + [None]
            table = draw(st.sampled_from(tables))
            key, value = draw(key_text), draw(hostile_values)
            if table is None:
                doc[key] = value
            elif isinstance(doc[table], dict):
                doc[table][key] = value
            elif doc[table]:
                doc[table][draw(st.integers(0, len(doc[table]) - 1))][key] = value
        elif kind == "duplicate":
            table = draw(st.sampled_from(["bus", "branch", "turbine"]))
            if isinstance(doc.get(table), list) and doc[table]:
                doc[table].append(copy.deepcopy(draw(st.sampled_from(doc[table]))))
        elif kind == "drop-table":
            doc.pop(draw(st.sampled_from(sorted(doc))), None)
    return doc


NUMERIC_PATHS = [p for p in PATHS if isinstance(_container(PAPER_DOC, p)[p[-1]], int | float)]


@st.composite
def perturbed_parks(draw: st.DrawFn) -> dict[str, Any]:
    """The paper park with 1-4 numbers scaled by 1e-2..1e2 or set to a boundary of their
    documented range: parks that mostly load, so that the solvers see odd but valid data."""
    doc = copy.deepcopy(PAPER_DOC)
    for _ in range(draw(st.integers(1, 4))):
        path = draw(st.sampled_from(NUMERIC_PATHS))
        box = _container(doc, path)
        if draw(st.booleans()):
            box[path[-1]] = box[path[-1]] * draw(st.floats(1e-2, 1e2))
        else:
            box[path[-1]] = draw(
                st.sampled_from([0.0, 1e-6, 0.1, 0.5, 0.9, 1.0, 1.1, 1.5, 2.0, 100.0, -0.28])
            )
    return doc


def _check_loaded(park: Park) -> None:
    """What a loaded park promises: finite per-unit data within the documented bounds."""
    for arr in (park.branch_r_pu, park.branch_x_pu, park.turbine_q_min_pu, park.turbine_q_max_pu):
        assert all(math.isfinite(v) for v in arr)
    assert all(
        math.hypot(r, x) >= 1e-6 for r, x in zip(park.branch_r_pu, park.branch_x_pu, strict=True)
    )
    assert 0.5 <= park.grid_v_pu <= 1.5


@budget(300)
@given(mutated_parks())
def test_park_loader_fuzz(doc: dict[str, Any]) -> None:
    """park_from_dict: a valid Park or one InputError naming the source, never anything else."""
    try:
        park = park_from_dict(doc, source="fuzz.toml")
    except InputError as exc:
        text = str(exc)
        assert text.startswith("fuzz.toml: ") and "\n" not in text, text
    else:
        _check_loaded(park)


def _toml_or_none(doc: dict[str, Any]) -> str | None:
    try:
        return dumps_park(doc)
    except (TypeError, ValueError):  # not representable as TOML (e.g. a NaN in a list)
        return None


@budget(40)
@given(mutated_parks())
def test_park_check_fuzz(tmp_path_factory: pytest.TempPathFactory, doc: dict[str, Any]) -> None:
    text = _toml_or_none(doc)
    if text is None:
        return
    path = tmp_path_factory.mktemp("p") / "park.toml"
    path.write_text(text, encoding="utf-8")
    assert_clean(run(["park", "check", str(path)]))


@budget(20)
@given(perturbed_parks())
def test_dispatch_fuzz(tmp_path_factory: pytest.TempPathFactory, doc: dict[str, Any]) -> None:
    """A perturbed park is dispatched: optimal (0), said not to converge (1), or bad input."""
    text = _toml_or_none(doc)
    if text is None:
        return
    path = tmp_path_factory.mktemp("d") / "park.toml"
    path.write_text(text, encoding="utf-8")
    assert_clean(run(["dispatch", "--park", str(path), "--max-iter", "60"]), (0, 1, 2))


@budget(60)
@given(
    cut=st.integers(0, len(PAPER_TEXT.encode())), flips=st.lists(st.integers(0, 10**6), max_size=3)
)
def test_truncated_and_corrupted_park_file(
    tmp_path_factory: pytest.TempPathFactory, cut: int, flips: list[int]
) -> None:
    """A park file cut anywhere, with a few bytes changed: loads or is one line."""
    data = bytearray(PAPER_TEXT.encode()[:cut])
    for f in flips:
        if data:
            data[f % len(data)] = (data[f % len(data)] + 1 + f % 254) % 256
    path = tmp_path_factory.mktemp("t") / "park.toml"
    path.write_bytes(bytes(data))
    assert_clean(run(["park", "check", str(path)]))


# ---- option values -------------------------------------------------------------------------------

option_text = st.one_of(
    st.sampled_from(NUMBER_TEXT + MARKUP + ["1,2", "1,,2", ",", "1e300,1,1", "-1", "0,0,0"]),
    st.text(max_size=15),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)


@budget(60)
@given(
    option=st.sampled_from(
        [
            "--p-request",
            "--q-request",
            "--weights",
            "--available",
            "--wind",
            "--tol",
            "--max-iter",
            "--case",
            "--solver",
        ]
    ),
    value=option_text,
)
def test_dispatch_option_fuzz(option: str, value: str) -> None:
    value = value.replace("\x00", "")  # a process's arguments cannot hold NUL
    if value.startswith("-") and value not in ("-1", "-inf", "-0", "-1e308"):
        value = " " + value  # a value, not an option
    assert_clean(run(["dispatch", option, value, "--max-iter", "60"]), (0, 1, 2))


@budget(25)
@given(
    option=st.sampled_from(["--wind", "--p-set", "--deload", "--model"]),
    value=option_text,
)
def test_turbine_option_fuzz(option: str, value: str) -> None:
    value = value.replace("\x00", "")  # a process's arguments cannot hold NUL
    args = ["turbine", "operating-point", "--wind", "12", option, value]
    if option == "--wind":
        args = ["turbine", "operating-point", "--wind", value]
    assert_clean(run(args))


@budget(25)
@given(
    # no NUL: a process's arguments are C strings and cannot hold one
    name=st.one_of(
        st.text(max_size=40), st.sampled_from(["", ".", "..", "/", "a" * 300, "x/../../y"])
    ).filter(lambda s: "\x00" not in s)
)
def test_output_name_fuzz(tmp_path_factory: pytest.TempPathFactory, name: str) -> None:
    """Any --json name: written, or refused on one line before the solve."""
    folder = tmp_path_factory.mktemp("o")
    result = run(["dispatch", "--json", str(folder / name) if name else ""])
    assert_clean(result)


# ---- CSV inputs ----------------------------------------------------------------------------------

csv_cell = st.one_of(
    st.sampled_from(NUMBER_TEXT + MARKUP + ["12", "0", "3", "-1", "1e6", "WT02", '"12"']),
    st.text(max_size=6),
)


@st.composite
def wind_files(draw: st.DrawFn) -> str:
    header = draw(
        st.sampled_from(
            ["t_s,wind_ms", "t_s,WT02,WT04,WT06,WT08,WT10", "t_s,a,b", "wind_ms", "t_s,wind_ms,x"]
        )
    )
    rows = draw(
        st.lists(st.lists(csv_cell, min_size=1, max_size=7).map(",".join), min_size=0, max_size=4)
    )
    return "\n".join([header, *rows]) + draw(st.sampled_from(["", "\n", "\r\n"]))


@budget(80)
@given(wind_files())
def test_wind_file_reader_fuzz(tmp_path_factory: pytest.TempPathFactory, text: str) -> None:
    from windcli.dynamics.inputs import read_requests_file, read_wind_file
    from windcli.network.park import load_park

    path = tmp_path_factory.mktemp("w") / "wind.csv"
    path.write_text(text, encoding="utf-8")
    park = load_park(None)
    for read in (lambda: read_wind_file(path, park), lambda: read_requests_file(path)):
        try:
            read()
        except InputError as exc:
            assert "\n" not in str(exc)


# ---- study files ---------------------------------------------------------------------------------

STUDY_DOC = tomllib.loads(
    (Path(__file__).parents[2] / "studies" / "table2.toml").read_text(encoding="utf-8")
)


@budget(80)
@given(data=st.data())
def test_study_check_fuzz(data: st.DataObject) -> None:
    """check_study: accepts, or one InputError naming the file."""
    from windcli.studies.runner import check_study

    doc = copy.deepcopy(STUDY_DOC)
    for _ in range(data.draw(st.integers(1, 3))):
        paths = _paths(doc)
        for i, case in enumerate(doc.get("case") if isinstance(doc.get("case"), list) else []):
            if isinstance(case, dict) and isinstance(case.get("paper"), dict):
                paths += [("case", i, "paper", k) for k in case["paper"]]
        if not paths:
            break
        path = data.draw(st.sampled_from(paths))
        try:
            container = _container(doc, path)
        except (KeyError, IndexError, TypeError):
            continue
        if data.draw(st.booleans()):
            container[path[-1]] = data.draw(hostile_values)
        else:
            container.pop(path[-1], None)
    try:
        check_study(doc, "fuzz-study.toml")
    except InputError as exc:
        assert str(exc).startswith("fuzz-study.toml: ") and "\n" not in str(exc)
