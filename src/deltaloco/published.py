"""The repository's published ``results/``: who may write there.

Everything under ``results/`` comes from a run that was made, with its command, commit, card and date.
Commands that can write there (``deltaloco.tables``, ``deltaloco.bench encoders``) never do so by
default, and refuse when asked to unless the result stays true to what is published:

- :func:`check_published_inputs`: output built from runs (the tables) goes into ``results/`` only from
  runs that are themselves published under ``results/`` (e.g. ``runs=results/runs out=results/tables``);
- :func:`check_published_rows`: a benchmark file under ``results/`` is never rewritten with rows measured
  on another kind of device (a GPU row is never replaced by a CPU one).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from pathlib import Path

from deltaloco.config import UsageError, conf_dir


def results_dir() -> Path:
    """``<repository>/results`` (beside ``conf/``)."""
    return conf_dir().parent / "results"


def is_published(path: str | Path) -> bool:
    """Whether ``path`` is ``results/`` or lies below it (symlinks resolved)."""
    p, root = Path(path).resolve(), results_dir().resolve()
    return p == root or root in p.parents


def check_published_inputs(out: str | Path, inputs: Sequence[tuple[str, str | Path]]) -> None:
    """Refuse to write ``out`` inside ``results/`` from inputs that are not published there.

    Args:
        out: the output folder.
        inputs: ``(key, path)`` of every input, e.g. ``[("runs", "runs/main")]``.

    Raises:
        UsageError: ``out`` is under ``results/`` and an input is not.
    """
    if not is_published(out):
        return
    for option, path in inputs:
        if not is_published(path):
            raise UsageError(
                f"out={out} is in the repository's published results/, but {option}={path} is not: "
                "published output is built from published runs only. Write it elsewhere (leave out "
                "unset to write next to the runs) or publish the runs first (analysis.run_summary)"
            )


def _device_kinds(rows: Iterable[dict]) -> set[str]:
    return {"cpu" if str(r.get("device", "")).upper().startswith("CPU") else "gpu" for r in rows}


def check_published_rows(path: str | Path, device_name: str) -> None:
    """Refuse to rewrite the benchmark JSON ``path`` under ``results/`` with rows of another device kind.

    Args:
        path: the JSON file about to be rewritten (a list of rows with a ``device`` field).
        device_name: the card or CPU the new rows are measured on (``provenance.device_name``).

    Raises:
        UsageError: ``path`` is published and holds GPU rows while this run is on a CPU, or CPU rows while
            this one is on a GPU.
    """
    path = Path(path)
    if not (is_published(path) and path.is_file()):
        return
    try:
        rows = json.loads(path.read_text())
    except json.JSONDecodeError:
        return
    if not isinstance(rows, list):
        return
    kinds = _device_kinds(r for r in rows if isinstance(r, dict))
    mine = "cpu" if device_name.upper().startswith("CPU") else "gpu"
    if kinds and mine not in kinds:
        cards = sorted({str(r.get("device")) for r in rows if isinstance(r, dict)})
        raise UsageError(
            f"{path} is published and holds rows measured on {', '.join(cards)}; this run is on "
            f"{device_name} and would replace them. Write it elsewhere with --out"
        )
