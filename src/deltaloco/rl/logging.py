"""Run-directory bookkeeping: ``metrics.csv``, ``status.json``, progress lines and the log writers.

Log writers are chosen by ``conf/logger/<name>.yaml`` (rsl-rl's ``cfg["logger"]``): ``none``
(:class:`NullWriter`), ``tensorboard`` (rsl-rl's SummaryWriter) or ``wandb`` (:class:`WandbWriter`).
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from collections.abc import Mapping
from datetime import timedelta
from pathlib import Path
from typing import Any

from rsl_rl.utils.log_writer import LogWriter
from rsl_rl.utils.wandb_log_writer import WandbLogWriter


class NullWriter(LogWriter):
    """Writes nothing (``logger=none``); metrics.csv is still written by the training logger."""

    def __init__(self, log_dir: str) -> None:
        self.log_dir = log_dir

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        pass


class WandbWriter(WandbLogWriter):
    """rsl-rl's W&B writer with a ``mode``: ``online``, ``offline`` or ``auto`` (online only when a W&B
    API key is configured, i.e. ``WANDB_API_KEY`` is set or ``wandb login`` was run)."""

    def __init__(self, log_dir: str, project_name: str, mode: str = "auto") -> None:
        valid = ("auto", "online", "offline")
        if mode not in valid:
            raise ValueError(f"wandb mode must be one of {list(valid)}, got {mode!r}")
        if mode == "auto":
            mode = "online" if _wandb_logged_in() else "offline"
        os.environ.setdefault("WANDB_MODE", mode)
        os.environ.setdefault("WANDB_DIR", log_dir)
        super().__init__(log_dir, project_name)


def _wandb_logged_in() -> bool:
    if os.environ.get("WANDB_API_KEY"):
        return True
    try:
        import wandb

        return bool(wandb.api.api_key)
    except Exception:  # noqa: BLE001 - any failure to ask wandb means "not logged in"
        return False


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


class MetricsTable:
    """``metrics.csv``: one row per iteration; new columns rewrite the file with the widened header.

    Args:
        path: the CSV file.
        keep_upto: on resume, keep the existing rows with ``iteration <= keep_upto`` (rows after the
            checkpoint belong to lost progress) and continue after them; None starts a new file.
    """

    def __init__(self, path: Path, *, keep_upto: int | None = None) -> None:
        self.path = Path(path)
        self.columns: list[str] = []
        self.rows: list[dict[str, str]] = []
        if keep_upto is not None and self.path.is_file():
            with self.path.open(newline="") as f:
                reader = csv.DictReader(f)
                self.columns = list(reader.fieldnames or [])
                self.rows = [r for r in reader if int(float(r["iteration"])) <= keep_upto]
        self._rewrite()

    def append(self, row: Mapping[str, Any]) -> None:
        cells = {k: _cell(v) for k, v in row.items()}
        new = [k for k in cells if k not in self.columns]
        self.rows.append(cells)
        if new:
            self.columns.extend(new)
            self._rewrite()
            return
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, fieldnames=self.columns, restval="").writerow(cells)

    def _rewrite(self) -> None:
        tmp = self.path.with_suffix(".csv.tmp")
        with tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=self.columns, restval="")
            if self.columns:
                writer.writeheader()
            writer.writerows(self.rows)
        tmp.replace(self.path)


def write_status(path: Path, status: Mapping[str, Any]) -> None:
    """Atomically write ``status.json``."""
    tmp = Path(path).with_suffix(".json.tmp")
    tmp.write_text(json.dumps(dict(status), indent=2, sort_keys=True) + "\n")
    tmp.replace(path)


def read_status(path: Path) -> dict[str, Any]:
    return json.loads(Path(path).read_text()) if Path(path).is_file() else {}


class Progress:
    """ETA from the mean time of plain iterations (neither evaluated nor checkpointed)."""

    def __init__(self, total: int) -> None:
        self.total = total
        self.plain_time = 0.0
        self.plain_count = 0
        self.other_time = 0.0
        self.other_count = 0
        self.start = time.time()

    def add(self, seconds: float, plain: bool) -> None:
        if plain:
            self.plain_time += seconds
            self.plain_count += 1
        else:
            self.other_time += seconds
            self.other_count += 1

    def mean_iteration_s(self) -> float:
        if self.plain_count:
            return self.plain_time / self.plain_count
        return self.other_time / max(self.other_count, 1)

    def eta(self, it: int) -> timedelta:
        return timedelta(seconds=int(self.mean_iteration_s() * max(self.total - it - 1, 0)))


def progress_line(row: Mapping[str, Any], total: int, eta: timedelta, terrain_types: list[str]) -> str:
    """One console line: iteration, env-steps/s, times, reward, mean stage per terrain, ETA."""
    parts = [
        f"it {row['iteration']}/{total}",
        f"{row['steps_per_s']:,.0f} steps/s",
        f"coll {row['time_collect_s']:.2f}s learn {row['time_learn_s']:.2f}s",
        f"rew/step {row['reward_per_step']:+.4f}",
    ]
    stages = [
        f"{t} {row[f'curriculum/stage/{t}']:.2f}" for t in terrain_types if f"curriculum/stage/{t}" in row
    ]
    if stages:
        parts.append("stage " + " ".join(stages))
    if row.get("evaluated") and "eval_mean_sr" in row:
        parts.append(f"eval SR {row['eval_mean_sr']:.3f}")
    parts.append(f"ETA {eta}")
    return " | ".join(parts)


SEGMENT_KEYS = ("device", "device_name", "commit", "host", "machine", "world_size", "cuda_graph")
"""What ``status.json`` records per process that trained a run (its top-level copies are the latest's)."""


def record_segment(status: dict[str, Any], *, first_iteration: int, fields: Mapping[str, Any]) -> None:
    """Append this process to ``status["segments"]``, the provenance of every stretch of a run.

    A run resumed on other machines or at other commits keeps, per segment, ``first_iteration``,
    ``last_iteration`` (set when the next segment starts; the last segment's end is ``status["iteration"]``),
    ``started`` and the :data:`SEGMENT_KEYS`. Segments whose iterations a resume from an older checkpoint
    discarded are dropped, an overlapping one is cut at ``first_iteration - 1``. A ``status.json`` written
    before segments existed gets its one earlier segment from the top-level fields about to be replaced,
    marked ``reconstructed: true``: those fields are the last earlier process's, so iterations that an
    even earlier process trained (on another card, at another commit) are attributed to it too.
    """
    segments = [dict(seg) for seg in status.get("segments", [])]
    if not segments and first_iteration > 0 and status.get("commit") is not None:
        old = {k: status[k] for k in SEGMENT_KEYS if k in status}
        segments.append(
            {"first_iteration": 0, "started": status.get("started"), **old, "reconstructed": True}
        )
    segments = [seg for seg in segments if int(seg.get("first_iteration", 0)) < first_iteration]
    if segments:
        segments[-1]["last_iteration"] = first_iteration - 1
    now = time.strftime("%Y-%m-%dT%H:%M:%S")
    segments.append({"first_iteration": int(first_iteration), "started": now, **fields})
    status["segments"] = segments
