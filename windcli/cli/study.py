"""``windcli study NAME``: run a study under studies/ and write its tables."""

from __future__ import annotations

import sys
from pathlib import Path

import click


@click.command()
@click.argument("name", default="table2")
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("results"),
    show_default=True,
    help="Folder for the CSV and Markdown files (created if missing).",
)
def study(name: str, out_dir: Path) -> None:
    """Run study NAME (default: table2, the paper's Table II) or a study file path.

    Prints the table beside the paper's published numbers with the deviations and footnotes,
    and writes NAME.csv, NAME-readings.csv and NAME.md to --out.
    """
    from windcli.cli import render
    from windcli.io import write_text_atomic
    from windcli.studies import (
        load_study,
        readings_rows,
        run_table2,
        table2_rows,
        to_csv,
        to_markdown,
    )

    if out_dir.exists() and not out_dir.is_dir():
        raise click.UsageError(f"--out {out_dir} is a file, not a folder")
    doc, source = load_study(name)
    kind = str(doc.get("study", {}).get("name", name))
    if kind == "shunts":
        _run_shunts(doc, source, out_dir)
        return
    if kind != "table2":
        raise click.UsageError(f"study kind {kind!r} is not known (known: table2, shunts)")
    result = run_table2(doc, source)
    if not result.success:
        for rd in result.readings:
            for c in rd.cases:
                if not c.ours.success:
                    render.err.print(
                        f"[{rd.park_name}, case {c.name}] " + render.failure_report(c.ours),
                        soft_wrap=True,
                    )
        sys.exit(1)
    render.out.print(render.table2(result))
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = out_dir / kind
    write_text_atomic(stem.with_suffix(".csv"), to_csv(table2_rows(result)))
    write_text_atomic(out_dir / f"{kind}-readings.csv", to_csv(readings_rows(result)))
    write_text_atomic(stem.with_suffix(".md"), to_markdown(result))
    render.err.print(f"wrote {stem}.csv, {out_dir / (kind + '-readings.csv')}, {stem}.md")


def _run_shunts(doc: dict[str, object], source: str, out_dir: Path) -> None:
    from windcli.cli import render
    from windcli.io import write_text_atomic
    from windcli.studies import run_shunts, shunts_markdown, to_csv

    result = run_shunts(doc, source)
    if not result.success:
        for c in result.cases:
            if not c.dispatch.success:
                render.err.print(f"[case {c.name}] " + render.failure_report(c.dispatch))
        sys.exit(1)
    for c in result.cases:
        render.out.print(f"case {c.name}")
        render.out.print(render.shunt_table(c.plan))
    out_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out_dir / "shunts.csv", to_csv(result.rows()))
    write_text_atomic(out_dir / "shunts.md", shunts_markdown(result))
    render.err.print(f"wrote {out_dir / 'shunts.csv'}, {out_dir / 'shunts.md'}")
