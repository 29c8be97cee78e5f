"""The table model (:class:`Cell`, :class:`Table`) and its Markdown, LaTeX, CSV and JSON writers.

Every column of a table is rendered as a pair: our value and the paper's value beside it. A cell
with no runs behind it renders as "—" with a footnote, never as a number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from deltaloco.analysis.paper import PaperValue

MISSING = "—"
# A cell the paper has no value for (distinct from MISSING, which means "no runs of ours").
NOT_REPORTED = "n/r"


@dataclass(frozen=True)
class Column:
    key: str
    label: str
    unit: str = ""


@dataclass
class Cell:
    """One table cell: our statistic over ``n`` seeds and the paper's value.

    ``text`` replaces the number (e.g. "N/C", or a settings value); ``exact`` marks a value that is
    not a statistic over seeds (FLOPs), shown without ± and n. ``extra`` is appended verbatim.
    """

    mean: float = float("nan")
    std: float = float("nan")
    n: int = 0
    paper: PaperValue | None = None
    decimals: int = 1
    text: str | None = None
    exact: bool = False
    extra: str = ""
    notes: list[int] = field(default_factory=list)

    def _marks(self) -> str:
        return "".join(f"[{i}]" for i in self.notes)

    def display(self) -> str:
        if self.text is not None:
            body = self.text
        elif not math.isfinite(self.mean):
            body = MISSING
        else:
            body = f"{self.mean:,.{self.decimals}f}"
            if not self.exact:
                if math.isfinite(self.std):
                    body += f" ± {self.std:,.{self.decimals}f}"
                body += f" (n={self.n})"
        return body + self.extra + self._marks()

    def paper_display(self) -> str:
        return NOT_REPORTED if self.paper is None else self.paper.display(self.decimals)


@dataclass
class Table:
    """A paper table: ``cells[(row, column_key)]``; a missing entry renders as "—"."""

    key: str
    title: str
    row_header: str
    rows: list[str]
    columns: list[Column]
    cells: dict[tuple[str, str], Cell] = field(default_factory=dict)
    footnotes: list[str] = field(default_factory=list)

    def note(self, text: str) -> int:
        """Footnote number for ``text`` (1-based), adding it once."""
        if text not in self.footnotes:
            self.footnotes.append(text)
        return self.footnotes.index(text) + 1

    def cell(self, row: str, col: str) -> Cell:
        return self.cells.get((row, col), Cell())

    def display_frame(self) -> pd.DataFrame:
        data: dict[str, list[str]] = {self.row_header: list(self.rows)}
        for c in self.columns:
            label = f"{c.label} ({c.unit})" if c.unit else c.label
            data[label] = [self.cell(r, c.key).display() for r in self.rows]
            data[f"{label} [paper]"] = [self.cell(r, c.key).paper_display() for r in self.rows]
        return pd.DataFrame(data)


LONG_COLUMNS = (
    "table",
    "row",
    "column",
    "unit",
    "mean",
    "std",
    "n",
    "text",
    "paper_mean",
    "paper_std",
    "paper_text",
    "display",
    "paper_display",
    "notes",
)
_FLOAT_COLS = ("mean", "std", "paper_mean", "paper_std")
_STR_COLS = ("table", "row", "column", "unit", "text", "paper_text", "display", "paper_display", "notes")


def long_frame(table: Table) -> pd.DataFrame:
    """Machine-readable form: one row per (row, column) cell; NaN where there is no value."""
    recs = []
    for r in table.rows:
        for c in table.columns:
            cell = table.cell(r, c.key)
            p = cell.paper
            recs.append(
                {
                    "table": table.key,
                    "row": r,
                    "column": c.key,
                    "unit": c.unit or None,
                    "mean": cell.mean,
                    "std": cell.std,
                    "n": cell.n,
                    "text": cell.text,
                    "paper_mean": None if p is None or p.mean is None else p.mean,
                    "paper_std": None if p is None or p.std is None else p.std,
                    "paper_text": None if p is None else p.text,
                    "display": cell.display(),
                    "paper_display": cell.paper_display(),
                    "notes": ",".join(str(i) for i in cell.notes) or None,
                }
            )
    return _normalise(pd.DataFrame.from_records(recs, columns=list(LONG_COLUMNS)))


def _normalise(df: pd.DataFrame) -> pd.DataFrame:
    df = df.copy()
    for c in _FLOAT_COLS:
        df[c] = pd.to_numeric(df[c], errors="coerce").astype("float64")
    df["n"] = df["n"].astype("int64")
    for c in _STR_COLS:
        df[c] = df[c].astype("object").where(df[c].notna(), None)
    return df


def write_csv(table: Table, path: Path) -> None:
    long_frame(table).to_csv(path, index=False)


def read_csv(path: Path) -> pd.DataFrame:
    """Inverse of :func:`write_csv`: the long frame back, with the same dtypes."""
    df = pd.read_csv(path, dtype={c: "object" for c in _STR_COLS}, keep_default_na=False, na_values=[""])
    return _normalise(df)


def md_escape(s: str) -> str:
    return s.replace("|", "\\|")


def to_markdown(table: Table) -> str:
    df = table.display_frame()
    lines = [f"### {table.title}", ""]
    lines.append("| " + " | ".join(md_escape(c) for c in df.columns) + " |")
    lines.append("|" + "|".join([" --- "] * len(df.columns)) + "|")
    for rec in df.itertuples(index=False):
        lines.append("| " + " | ".join(md_escape(str(v)) for v in rec) + " |")
    if table.footnotes:
        lines.append("")
        lines += [f"[{i}] {md_escape(t)}  " for i, t in enumerate(table.footnotes, 1)]
    return "\n".join(lines) + "\n"


_LATEX_SUBS = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "±": r"$\pm$",
    "×": r"$\times$",
    "—": "---",
    "γ": r"$\gamma$",
    "α": r"$\alpha$",
    "τ": r"$\tau$",
    "·": r"$\cdot$",
}


def latex_escape(s: str) -> str:
    return "".join(_LATEX_SUBS.get(ch, ch) for ch in s)


def to_latex(table: Table) -> str:
    """A booktabs ``tabular`` (no float wrapper) with ours / paper column pairs."""
    n_cols = len(table.columns)
    head1 = [latex_escape(table.row_header)]
    head2 = [""]
    rules = []
    for i, c in enumerate(table.columns):
        label = f"{c.label} ({c.unit})" if c.unit else c.label
        head1.append(rf"\multicolumn{{2}}{{c}}{{{latex_escape(label)}}}")
        head2 += ["ours", "paper"]
        rules.append(rf"\cmidrule(lr){{{2 + 2 * i}-{3 + 2 * i}}}")
    lines = [
        f"% {table.title} (generated by python -m deltaloco.tables; paper values from delta-paper.tex)",
        r"\begin{tabular}{@{}l" + "cc" * n_cols + "@{}}",
        r"\toprule",
        " & ".join(head1) + r" \\",
        " ".join(rules),
        " & ".join(head2) + r" \\",
        r"\midrule",
    ]
    for r in table.rows:
        vals = [latex_escape(r)]
        for c in table.columns:
            cell = table.cell(r, c.key)
            vals += [latex_escape(cell.display()), latex_escape(cell.paper_display())]
        lines.append(" & ".join(vals) + r" \\")
    lines.append(r"\bottomrule")
    lines.append(r"\end{tabular}")
    for i, t in enumerate(table.footnotes, 1):
        lines.append(f"% [{i}] {t}")
        lines.append(rf"\par\noindent{{\scriptsize [{i}] {latex_escape(t)}}}")
    return "\n".join(lines) + "\n"


def _json_float(x: Any) -> Any:
    return None if isinstance(x, float) and not math.isfinite(x) else x


def to_json_dict(table: Table) -> dict[str, Any]:
    recs = long_frame(table).to_dict(orient="records")
    cells = [{k: _json_float(v) for k, v in rec.items()} for rec in recs]
    return {
        "key": table.key,
        "title": table.title,
        "rows": table.rows,
        "columns": [{"key": c.key, "label": c.label, "unit": c.unit} for c in table.columns],
        "cells": cells,
        "footnotes": table.footnotes,
    }


WRITERS = {"md": (".md", to_markdown), "latex": (".tex", to_latex)}


def write_table(table: Table, out_dir: Path, fmt: str) -> Path:
    """Write ``table`` as ``<out_dir>/table_<key>.<ext>`` for ``fmt`` in md, latex, csv."""
    if fmt == "csv":
        path = out_dir / f"table_{table.key}.csv"
        write_csv(table, path)
        return path
    if fmt not in WRITERS:
        raise ValueError(f"unknown format {fmt!r}; valid: md, latex, csv")
    ext, fn = WRITERS[fmt]
    path = out_dir / f"table_{table.key}{ext}"
    path.write_text(fn(table), encoding="utf-8")
    return path
