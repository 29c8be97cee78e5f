"""The evals CSV on disk: written part by part, resumable, and never overwritten once finished.

An evaluation writes ``<stem>.csv.partial`` (the header, then the rows of each finished (suite, eval seed)
part, appended and flushed as the part ends) and ``<stem>.json.partial`` (its settings, the parts done, who
runs it). Neither matches ``evals/*.csv``, so the tables never read an unfinished evaluation. After the last
part ``<stem>.csv`` and ``<stem>.json`` are created exclusively (an existing file is never replaced) and
the partial pair is removed. A later evaluation with the same settings in the same folder finds the partial
pair and runs only the parts it lacks (:meth:`EvalOutput.resume`). ``<stem>`` is
``<UTC stamp>-<checkpoint iteration>`` (``_1``, ``_2``, ... when taken; they sort after it).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import socket
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from deltaloco.analysis.runs import EVALS_OPTIONAL, EVALS_REQUIRED

# The evals CSV schema belongs to the tables (deltaloco.analysis.runs); written in this order.
EVAL_COLUMNS = EVALS_REQUIRED + EVALS_OPTIONAL
PARTIAL = ".partial"
_SUFFIXES = (".csv", ".json", ".csv" + PARTIAL, ".json" + PARTIAL)


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def _csv_text(rows: Sequence[dict], *, header: bool) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    if header:
        w.writerow(EVAL_COLUMNS)
    for r in rows:
        w.writerow([_cell(r[c]) for c in EVAL_COLUMNS])
    return buf.getvalue()


def new_stem(out_dir: Path, iteration: int) -> Path:
    """``out_dir/<UTC stamp>-<iteration>`` with no finished or partial file of that name; if taken,
    ``..._1``, ``_2``... (they sort after it)."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    stem, k = Path(out_dir) / f"{stamp}-{iteration}", 1
    while any(stem.with_name(stem.name + s).exists() for s in _SUFFIXES):
        stem, k = Path(out_dir) / f"{stamp}-{iteration}_{k}", k + 1
    return stem


def new_output_path(out_dir: Path, iteration: int, suffix: str = ".csv") -> Path:
    """``new_stem(out_dir, iteration)`` with ``suffix``."""
    stem = new_stem(out_dir, iteration)
    return stem.with_name(stem.name + suffix)


def write_rows(path: Path, rows: Sequence[dict]) -> Path:
    """Write evals rows (docs/tables.md columns) to a *new* file; FileExistsError if it exists."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "x") as f:  # exclusive: an earlier evaluation is never overwritten
        f.write(_csv_text(rows, header=True))
    return path


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)  # atomic: a crash leaves the old or the new file, never half of one


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def same_settings(a: dict, b: dict) -> bool:
    """Two evaluation settings as JSON (lists and tuples alike)."""
    return json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True, default=str)


class EvalOutput:
    """One evaluation's files (module docstring). Make it with :meth:`start` or :meth:`resume`.

    Attributes:
        stem: the path without suffix; ``csv_path`` / ``json_path``: the finished files.
        settings: what must match for a resume (checkpoint, suites, seeds, counts, layouts, overrides).
        done: the finished ``(suite, eval seed)`` parts, in order.
    """

    def __init__(self, stem: Path, settings: dict, state: dict) -> None:
        self.stem, self.settings, self.state = Path(stem), settings, state
        self.done: list[tuple[str, int]] = [(str(s), int(e)) for s, e in state.get("done", [])]

    def _path(self, suffix: str) -> Path:
        return self.stem.with_name(self.stem.name + suffix)

    @property
    def csv_path(self) -> Path:
        return self._path(".csv")

    @property
    def json_path(self) -> Path:
        return self._path(".json")

    @property
    def partial_csv(self) -> Path:
        return self._path(".csv" + PARTIAL)

    @property
    def partial_json(self) -> Path:
        return self._path(".json" + PARTIAL)

    @classmethod
    def start(cls, out_dir: Path, iteration: int, settings: dict, segment: dict) -> EvalOutput:
        """A new evaluation: the partial CSV (header only) and JSON, created exclusively."""
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        stem = new_stem(out_dir, iteration)
        out = cls(stem, settings, {"settings": settings, "done": [], "segments": []})
        with open(out.partial_csv, "x") as f:
            f.write(_csv_text([], header=True))
        out._claim(segment)
        return out

    @classmethod
    def resume(
        cls, out_dir: Path, settings: dict, segment: dict, *, printer: Callable[[str], None] = print
    ) -> EvalOutput | None:
        """The newest unfinished evaluation in ``out_dir`` with exactly these ``settings``, claimed for
        this process; None if there is none. Partial evaluations with other settings are left alone (and
        named). Rows of a part the JSON does not list as done (a crash between the two writes) are dropped.

        Raises:
            ValueError: a matching evaluation is still running in another live process on this host.
        """
        found = None
        for p in sorted(Path(out_dir).glob("*.json" + PARTIAL)):  # a handful of files at most
            state = json.loads(p.read_text())
            if not same_settings(state.get("settings", {}), settings):
                printer(f"[evaluate] {p.name}: an unfinished evaluation with other settings, left alone")
                continue
            found = (p, state)
        if found is None:
            return None
        p, state = found
        out = cls(p.with_name(p.name[: -len(".json" + PARTIAL)]), settings, state)
        owner = state.get("owner") or {}
        if owner.get("host") == socket.gethostname() and owner.get("pid") not in (None, os.getpid()):
            if _alive(int(owner["pid"])):
                raise ValueError(
                    f"{out.partial_json} is being written by process {owner['pid']} (same settings); "
                    "wait for it or stop it, then run this again to resume"
                )
        with open(out.partial_csv, newline="") as f:
            rows = list(csv.DictReader(f))
        keep = [r for r in rows if (r["suite"], int(r["eval_seed"])) in set(out.done)]
        if len(keep) != len(rows):
            tmp = out._path(".csv.tmp")
            with open(tmp, "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(EVAL_COLUMNS), lineterminator="\n")
                w.writeheader()
                w.writerows({c: r.get(c, "") for c in EVAL_COLUMNS} for r in keep)
            os.replace(tmp, out.partial_csv)
        out._claim(segment)
        return out

    def _claim(self, segment: dict) -> None:
        self.state["owner"] = {"pid": os.getpid(), "host": socket.gethostname()}
        self.state["state"] = "running"
        self.state["segments"] = [*self.state.get("segments", []), {**segment, "first_part": len(self.done)}]
        _write_json(self.partial_json, self.state)

    def add(self, rows: Sequence[dict]) -> None:
        """Append one finished part's rows (all of one suite and eval seed) and record the part as done."""
        parts = list(dict.fromkeys((str(r["suite"]), int(r["eval_seed"])) for r in rows))
        with open(self.partial_csv, "a") as f:
            f.write(_csv_text(rows, header=False))
            f.flush()
            os.fsync(f.fileno())
        self.done += [p for p in parts if p not in self.done]
        self.state["done"] = [list(p) for p in self.done]
        _write_json(self.partial_json, self.state)

    def interrupted(self) -> None:
        """Record that this process stopped before the last part (the partial pair stays, resumable)."""
        self.state["state"] = "interrupted"
        self.state.pop("owner", None)
        _write_json(self.partial_json, self.state)

    def discard(self) -> None:
        """Remove the partial pair of an evaluation that finished no part (nothing to resume)."""
        for p in (self.partial_csv, self.partial_json):
            p.unlink(missing_ok=True)

    def rows_written(self) -> int:
        with open(self.partial_csv, newline="") as f:
            return sum(1 for _ in csv.DictReader(f))

    def finish(self, meta: dict) -> Path:
        """Create the finished ``.json`` (``meta`` plus the segments) and ``.csv`` exclusively, then remove
        the partial pair; returns the CSV path."""
        with open(self.json_path, "x") as f:
            json.dump({**meta, "segments": self.state.get("segments", [])}, f, indent=2)
        with open(self.csv_path, "x") as f:
            f.write(self.partial_csv.read_text())
        self.partial_csv.unlink()
        self.partial_json.unlink()
        return self.csv_path
