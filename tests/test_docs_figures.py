"""The committed pictures and the README's table agree, and come from one recorded run (no run needed).

``python -m benchmarks.docs_figures`` makes ``docs/report-tracking.png``, ``docs/tab-learning.png``, the README's
default-study table and ``docs/figures.json`` (the record) from one run. The tracking figure writes its titles
into the PNG's ``Description`` text chunk, so the numbers it shows are read from the committed PNG itself;
the learning tab is a screenshot without text, so the record's SHA-256 ties it to the same run. A picture
replaced by hand, a table edited by hand, or a table from another run than the figure fails here.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from benchmarks.docs_figures import LEARNING_TAB, RECORD, TRACKING, error_titles, png_description, readme_table, sha256
from cosim.outputs.metrics import ModeMetrics, format_markdown_table, format_table

ROOT = Path(__file__).resolve().parents[1]
DOCS, README = ROOT / "docs", ROOT / "README.md"


def _record() -> dict:
    return json.loads((DOCS / RECORD).read_text(encoding="utf-8"))


def _cells(table: list[str]) -> dict[str, list[str]]:
    rows = [[c.strip() for c in line.strip().strip("|").split("|")] for line in table]
    return {row[0]: row[1:] for row in rows[2:]} | {"Metric": rows[0][1:]}


def test_the_pictures_are_the_recorded_ones():
    record = _record()
    assert set(record["pictures"]) == {f"docs/{TRACKING}", f"docs/{LEARNING_TAB}"}
    for name, entry in record["pictures"].items():
        assert sha256(ROOT / name) == entry["sha256"], f"{name} is not the picture {record['command']} made"
    # the titles are the committed PNG's own, not only the record's
    assert png_description(DOCS / TRACKING) == record["pictures"][f"docs/{TRACKING}"]["titles"]


def test_the_readme_table_is_the_recorded_run_and_matches_the_figure_title():
    record = _record()
    table = readme_table(README.read_text(encoding="utf-8"))
    assert table == record["table"], f"the README's table is not the one {record['command']} recorded"
    cells = _cells(table)
    modes = cells["Metric"]
    shown = error_titles(png_description(DOCS / TRACKING))
    assert set(shown) == set(modes), (shown, modes)
    for i, mode in enumerate(modes):
        mean, peak = shown[mode]
        assert cells["Mean pos. error after approach [m]"][i] == mean, mode
        assert cells["Max pos. error after approach [m]"][i] == peak, mode


def _metrics(mode: str) -> ModeMetrics:
    """A complete ModeMetrics with a value of its type in every field (the rows, not the numbers, matter)."""
    values = {"int": 0, "float": 1.0, "dict": {}, "list": [], "str": "", "bool": True, "bool | None": True}
    fields = dataclasses.fields(ModeMetrics)
    return ModeMetrics(**{f.name: values[str(f.type)] for f in fields if f.name != "mode"}, mode=mode)


def test_the_readme_has_the_console_rows_in_the_console_order():
    """The README's table is the console's: the same row names in the same order (format_table's rows)."""
    table = readme_table(README.read_text(encoding="utf-8"))
    readme_rows = [row for row in _cells(table) if row != "Metric"]
    modes = _cells(table)["Metric"]
    example = {m: _metrics(m) for m in modes}
    head, _, *console = format_table(example).split("\n\n")[0].splitlines()
    width = len(head) - max(12, *(len(m) + 2 for m in modes)) * len(modes)
    console_rows = [line[:width].strip() for line in console]
    markdown_rows = [row for row in _cells(format_markdown_table(example).splitlines()) if row != "Metric"]
    assert console_rows == markdown_rows  # the console's and the Markdown table's rows: one list
    assert readme_rows == markdown_rows
