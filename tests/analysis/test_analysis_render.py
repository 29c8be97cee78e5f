"""Writers: the CSV reads back into the same frame; Markdown/LaTeX/JSON carry every cell."""

from __future__ import annotations

import json

import pandas as pd

from deltaloco.analysis import render
from deltaloco.analysis.paper import NC, PaperValue
from deltaloco.analysis.render import Cell, Column, Table
from deltaloco.analysis.runs import load_runs
from deltaloco.analysis.tables import build_all


def _table() -> Table:
    t = Table(
        "demo", "Demo & 100% | test", "Policy", ["A_1", "B"], [Column("x", "X", "%"), Column("it", "Iters")]
    )
    t.cells[("A_1", "x")] = Cell(mean=96.25, std=1.5, n=3, paper=PaperValue(96.3))
    t.cells[("A_1", "it")] = Cell(text="N/C", extra=" (n=2)", paper=NC, decimals=0)
    missing = Cell(paper=PaperValue(1.0, 0.5))
    missing.notes.append(t.note("no finished run for B"))
    t.cells[("B", "x")] = missing
    return t  # ("B", "it") left out on purpose: renders as "—"


def test_csv_round_trip(tmp_path):
    t = _table()
    path = tmp_path / "t.csv"
    render.write_csv(t, path)
    back = render.read_csv(path)
    pd.testing.assert_frame_equal(back, render.long_frame(t))
    row = back[(back["row"] == "A_1") & (back["column"] == "x")].iloc[0]
    assert (row["mean"], row["std"], row["n"], row["paper_mean"]) == (96.25, 1.5, 3, 96.3)
    assert back[(back["row"] == "A_1") & (back["column"] == "it")].iloc[0]["paper_text"] == "N/C"


def test_csv_round_trip_of_built_tables(runs_root, tmp_path):
    for t in build_all(load_runs(runs_root), flops_fn=lambda *a: None):
        path = tmp_path / f"{t.key}.csv"
        render.write_csv(t, path)
        pd.testing.assert_frame_equal(render.read_csv(path), render.long_frame(t))


def test_markdown_and_latex_show_values_dashes_and_footnotes():
    t = _table()
    md = render.to_markdown(t)
    assert "| A_1 | 96.2 ± 1.5 (n=3) | 96.3 | N/C (n=2) | N/C |" in md
    assert "| B | —[1] | 1.0 ± 0.5 | — | n/r |" in md
    assert "[1] no finished run for B" in md
    assert md.startswith("### Demo & 100% | test\n")
    tex = render.to_latex(t)
    assert r"96.2 $\pm$ 1.5 (n=3)" in tex and "A\\_1" in tex and "---[1]" in tex
    assert tex.count(r"\\") == 4  # two header rows + two body rows
    assert r"\begin{tabular}{@{}lcccc@{}}" in tex


def test_json_is_plain_and_complete():
    d = render.to_json_dict(_table())
    text = json.dumps(d, allow_nan=False)  # no NaN leaks into the JSON
    back = json.loads(text)
    assert len(back["cells"]) == 4 and back["footnotes"] == ["no finished run for B"]
    b = next(c for c in back["cells"] if c["row"] == "B" and c["column"] == "x")
    assert b["mean"] is None and b["display"] == "—[1]" and b["paper_mean"] == 1.0
