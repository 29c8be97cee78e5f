"""Discover run directories and load them into pandas.

A run directory (written by ``deltaloco.train``, see docs/architecture.md "Run directory" and
docs/tables.md for the exact schema read here) looks like::

    <root>/<name>/config.yaml       composed, resolved Hydra config
    <root>/<name>/metrics.csv       one row per PPO iteration
    <root>/<name>/evals/*.csv       deltaloco.evaluate outputs (optional)
    <root>/<name>/status.json       {"state": "running" | "finished", ...}

Runs may sit at any depth below the root (a sweep folder of run folders works too); a directory
is a run when it holds both ``config.yaml`` and ``metrics.csv``. The files are read through
:class:`deltaloco.rundir.RunDir`; this module checks their columns and values. Nothing here writes to disk.
"""

from __future__ import annotations

import functools
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import pandas as pd
from omegaconf import DictConfig, OmegaConf

from deltaloco.analysis.catalog import curriculum_name, encoder_label, map_tag
from deltaloco.config import NOT_THE_EXPERIMENT, flatten, under
from deltaloco.rundir import CONFIG, RunDir

# Columns of metrics.csv this package reads; eval_sr/<terrain> columns are found by prefix.
METRICS_REQUIRED = ("iteration", "time_iter_s", "evaluated", "checkpointed")
EVAL_SR_PREFIX = "eval_sr/"
# Columns of evals/*.csv. Fractions in [0, 1] except ft_attention_ratio (multiple of uniform).
EVALS_REQUIRED = ("suite", "item", "eval_seed", "episodes", "success_rate")
EVALS_OPTIONAL = (
    "layouts",  # heldout | training (the run's own tiles); empty in CSVs written before it: training
    "layout_seed",  # terrain seed of the row's layouts
    "checkpoint_iteration",
    "mean_progress",
    "gt_steppable_ratio_mean",
    "gt_steppable_ratio_std",
    "ft_attention_ratio_mean",
    "ft_attention_ratio_std",
)
EVAL_SUITES = ("training", "fine", "courses", "attention")
_FRACTION_COLUMNS = ("success_rate", "mean_progress", "gt_steppable_ratio_mean")


def _select(cfg: DictConfig, key: str) -> Any:
    return OmegaConf.select(cfg, key, default=None, throw_on_missing=False)


class Timed(NamedTuple):
    """:attr:`Run.timed`: metrics rows whose ``time_iter_s`` compare, where they ran, and a note."""

    rows: pd.DataFrame
    card: str | None
    note: str | None  # how many iterations were kept, when some were left out
    machine: str | None  # the boot they ran in (provenance.machine_id), None when not recorded


@dataclass
class Run:
    """One loaded run directory."""

    name: str
    path: Path
    config: DictConfig
    encoder: str
    map_tag: str
    curriculum: str
    seed: int | None
    state: str
    status: dict[str, Any]
    metrics: pd.DataFrame
    evals: pd.DataFrame  # all evals/*.csv rows, with a ``source_file`` column

    @property
    def commit(self) -> str | None:
        for key in ("commit", "git_commit"):
            if self.status.get(key):
                return str(self.status[key])
        for key in ("commit", "git_commit", "git.commit", "meta.commit"):
            val = _select(self.config, key)
            if val:
                return str(val)
        return None

    @property
    def device(self) -> str | None:
        for key in ("device_name", "gpu", "device"):
            if self.status.get(key):
                return str(self.status[key])
        val = _select(self.config, "device")
        # "auto" says nothing about the hardware the run used.
        return None if val in (None, "auto") else str(val)

    @property
    def num_envs(self) -> int | None:
        """Parallel envs the run trained with: ``env.num_envs``, or when that is null the per-device
        default it resolved to (``env.num_envs_cuda`` on a CUDA run, else ``env.num_envs_cpu``); None
        when the config says neither (hand-made or older run directories)."""
        val = _select(self.config, "env.num_envs")
        if val is None:
            on_cuda = str(self.status.get("device") or _select(self.config, "device") or "").startswith(
                "cuda"
            )
            val = _select(self.config, "env.num_envs_cuda" if on_cuda else "env.num_envs_cpu")
        return None if val is None else int(val)

    @functools.cached_property
    def timed(self) -> Timed:
        """The metrics rows whose wall-clock times compare, and the card and machine they ran on.

        Without ``status.json`` ``segments``: every row and :attr:`device`, machine unknown. With them:
        the rows trained on the card of the last segment and, when that segment names its machine (a
        boot, :func:`deltaloco.provenance.machine_id`), on that machine only; a ``reconstructed``
        segment (its card is only that of the last process before segments existed) is left out when a
        recorded one exists on that card. Each kept segment's first iteration is left out too: it
        compiles kernels and captures CUDA graphs (2-27 s where a plain iteration takes 1.5-2.5 s).
        ``note`` says which were kept when some segments were left out (else None).
        """
        segments = self.status.get("segments") or []
        if not segments or "iteration" not in self.metrics:
            return Timed(self.metrics, self.device, None, None)
        card, machine = segments[-1].get("device_name"), segments[-1].get("machine")
        on_card = [g for g in segments if g.get("device_name") == card]
        if machine:
            on_card = [g for g in on_card if g.get("machine") == machine]
        recorded = [g for g in on_card if not g.get("reconstructed")]
        keep = recorded or on_card
        end = int(self.status.get("iteration", self.metrics["iteration"].max()))
        it = self.metrics["iteration"]
        mask = pd.Series(False, index=self.metrics.index)
        for g in keep:
            last = g.get("last_iteration")
            mask |= (it > int(g["first_iteration"])) & (it <= (end if last is None else int(last)))
        rows = self.metrics[mask]
        note = None
        if len(keep) < len(segments):
            where = card + (f" (machine {machine[:8]})" if machine else "")
            note = (
                f"{self.name}: timed over {len(keep)} of its {len(segments)} processes, those trained on {where}"
                + (" in recorded segments" if recorded and len(recorded) < len(on_card) else "")
                + f" ({len(rows)} of {len(self.metrics)} iterations)"
            )
        return Timed(rows, card, note, machine)

    @functools.cached_property
    def latest_evals(self) -> pd.DataFrame:
        """:func:`latest_evals` of this run's evals (computed once)."""
        return latest_evals(self.evals)

    @property
    def last_iteration(self) -> int | None:
        if self.metrics.empty:
            return None
        return int(self.metrics["iteration"].max())


@dataclass
class RunSet:
    root: Path
    runs: list[Run] = field(default_factory=list)
    skipped: list[tuple[Path, str]] = field(default_factory=list)

    def select(self, *, encoder: str, map_tag: str | None = None, curriculum: str | None = None) -> list[Run]:
        return [
            r
            for r in self.runs
            if r.encoder == encoder
            and (map_tag is None or r.map_tag == map_tag)
            and (curriculum is None or r.curriculum == curriculum)
        ]


def _expected() -> str:
    return (
        "expected run directories <runs>/<name>/ each holding config.yaml and metrics.csv "
        "(plus evals/*.csv and status.json), as written by `python -m deltaloco.train`"
    )


def _config_files(root: Path) -> list[Path]:
    """Every ``config.yaml`` below ``root``, following symlinked folders (a folder of links to runs kept
    elsewhere is a run set too); each real folder is read once, so a link cycle ends."""
    seen: set[str] = set()
    found = []
    for top, subdirs, files in os.walk(root, followlinks=True):
        real = os.path.realpath(top)
        if real in seen:
            subdirs.clear()
            continue
        seen.add(real)
        subdirs.sort()
        if CONFIG in files:
            found.append(Path(top) / CONFIG)
    return sorted(found)


def find_run_dirs(root: Path) -> list[Path]:
    """Run directories below ``root`` (sorted), symlinked ones included; hidden folders such as
    ``.hydra`` are skipped."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"runs directory {str(root)!r} does not exist; {_expected()}")
    dirs = []
    for cfg in _config_files(root):
        rel = cfg.parent.relative_to(root)
        if any(part.startswith(".") for part in rel.parts):
            continue
        if RunDir(cfg.parent).has_metrics():
            dirs.append(cfg.parent)
    if not dirs:
        raise FileNotFoundError(f"no run directories found under {str(root)!r}; {_expected()}")
    return dirs


def load_metrics(run_dir: Path) -> pd.DataFrame:
    """The run's ``metrics.csv``, checked (:data:`METRICS_REQUIRED` columns, ``eval_sr/*`` fractions) and
    sorted by iteration."""
    run = RunDir(run_dir)
    path = run.metrics_path
    df = run.read_metrics()
    missing = [c for c in METRICS_REQUIRED if c not in df.columns]
    if missing:
        raise ValueError(f"{path}: missing columns {missing}; required {list(METRICS_REQUIRED)}")
    sr_cols = [c for c in df.columns if c.startswith(EVAL_SR_PREFIX)]
    sr = df.loc[df["evaluated"].astype(bool), sr_cols]
    if sr_cols and (sr.to_numpy(dtype=float) > 1.0 + 1e-9).any():
        raise ValueError(f"{path}: eval_sr/* must be fractions in [0, 1], found values > 1")
    return df.sort_values("iteration", kind="stable").reset_index(drop=True)


def load_evals(run_dir: Path) -> pd.DataFrame:
    """All ``evals/*.csv`` of a run concatenated, with ``source_file``; empty frame if none."""
    files = RunDir(run_dir).eval_files()
    cols = list(EVALS_REQUIRED) + list(EVALS_OPTIONAL) + ["source_file"]
    if not files:
        return pd.DataFrame(columns=cols)
    frames = []
    for f in files:
        df = pd.read_csv(f)
        missing = [c for c in EVALS_REQUIRED if c not in df.columns]
        if missing:
            raise ValueError(f"{f}: missing columns {missing}; required {list(EVALS_REQUIRED)}")
        bad = sorted(set(df["suite"]) - set(EVAL_SUITES))
        if bad:
            raise ValueError(f"{f}: unknown suite(s) {bad}; valid: {list(EVAL_SUITES)}")
        for c in _FRACTION_COLUMNS:
            if c in df.columns and (df[c].dropna() > 1.0 + 1e-9).any():
                raise ValueError(f"{f}: {c} must be a fraction in [0, 1], found values > 1")
        df["source_file"] = f.name
        frames.append(df)
    out = pd.concat(frames, ignore_index=True)
    for c in cols:
        if c not in out.columns:
            out[c] = float("nan")
    return out


def latest_evals(evals: pd.DataFrame) -> pd.DataFrame:
    """Per (suite, item): the rows of the highest ``checkpoint_iteration`` and, among those, of the
    newest file (file names are time stamps, so they sort by time)."""
    if evals.empty:
        return evals
    df = evals.copy()
    df["_ckpt"] = df["checkpoint_iteration"].fillna(-1)
    key = ["suite", "item"]
    best_ckpt = df.groupby(key)["_ckpt"].transform("max")
    df = df[df["_ckpt"] == best_ckpt]
    best_file = df.groupby(key)["source_file"].transform("max")
    return df[df["source_file"] == best_file].drop(columns="_ckpt").reset_index(drop=True)


def load_run(run_dir: Path) -> Run:
    run_dir = Path(run_dir)
    rd = RunDir(run_dir)
    cfg = rd.config()
    status = rd.status()
    seed = _select(cfg, "seed")
    return Run(
        name=run_dir.name,
        path=run_dir,
        config=cfg,
        encoder=encoder_label(cfg, rd.hydra_choice("encoder")),
        map_tag=map_tag(cfg),
        curriculum=curriculum_name(cfg),
        seed=None if seed is None else int(seed),
        state=str(status.get("state", "unknown")),
        status=status,
        metrics=load_metrics(run_dir),
        evals=load_evals(run_dir),
    )


def load_runs(root: Path, *, include_unfinished: bool = False) -> RunSet:
    """Load every run below ``root``. Runs whose status is not ``finished`` are skipped unless
    ``include_unfinished``; runs that cannot be read are skipped with the reason (and a warning)."""
    root = Path(root)
    out = RunSet(root=root)
    for d in find_run_dirs(root):
        try:
            run = load_run(d)
        except (ValueError, OSError, pd.errors.ParserError) as e:
            out.skipped.append((d, f"unreadable: {e}"))
            print(f"deltaloco.tables: skipping {d}: {e}", file=sys.stderr)
            continue
        if run.state != "finished" and not include_unfinished:
            out.skipped.append((d, f"state is {run.state!r}, not 'finished' (use include_unfinished=true)"))
            continue
        out.runs.append(run)
    _drop_duplicate_seeds(out)
    return out


def _drop_duplicate_seeds(runset: RunSet) -> None:
    """Two runs with the same (encoder, map, curriculum, seed) would count as two seeds of one cell (e.g.
    ``runs=runs`` over both the main and the efficiency sweep): keep a finished one over an unfinished
    one, then the longest (most logged iterations; the later path on a tie), and list the others as
    skipped, with a warning."""
    groups: dict[tuple, list[Run]] = {}
    for run in runset.runs:
        groups.setdefault((run.encoder, run.map_tag, run.curriculum, run.seed), []).append(run)
    keep: list[Run] = []
    for key, runs in groups.items():
        runs = sorted(runs, key=lambda r: (r.state == "finished", len(r.metrics), str(r.path)))
        keep.append(runs[-1])
        for dup in runs[:-1]:
            reason = (
                f"duplicate of {runs[-1].path} (same encoder/map/curriculum/seed {key}); kept the longer run"
            )
            runset.skipped.append((dup.path, reason))
            print(f"deltaloco.tables: skipping {dup.path}: {reason}", file=sys.stderr)
    runset.runs = [r for r in runset.runs if any(r is k for k in keep)]


# Config keys that may differ between the seeds of one cell: where and how long a run ran, not what it
# learned from (a key equal to or below one of these is ignored by :func:`config_differences`).
RUNTIME_KEYS = (*NOT_THE_EXPERIMENT, "seed", "train.max_iterations")
ABSENT = "<absent>"
MIXED_PREFIX = "pools runs whose configs differ"


def config_differences(runs: list[Run], ignore: tuple[str, ...] = RUNTIME_KEYS) -> dict[str, list[Any]]:
    """``{key: [value per run]}`` for every config leaf on which ``runs`` disagree (``ABSENT`` where a
    run's config lacks the key, e.g. a setting added after it was made), leaving out ``ignore``d keys.

    Runs pooled as seeds of one cell should differ only in their seed; anything listed here is a
    different experiment (e.g. ``train.runner.actor.distribution_cfg.init_std: [1.0, 3.0]``)."""
    if len(runs) < 2:
        return {}
    flats = [flatten(OmegaConf.to_container(r.config, resolve=False)) for r in runs]
    keys = sorted(set().union(*flats))
    out: dict[str, list[Any]] = {}
    for key in keys:
        if under(key, ignore):
            continue
        values = [f.get(key, ABSENT) for f in flats]
        if any(v != values[0] for v in values[1:]):
            out[key] = values
    return out


def describe_differences(runs: list[Run], *, limit: int = 4) -> str | None:
    """One line naming the config keys on which ``runs`` differ, with each run's value, or None."""
    diff = config_differences(runs)
    if not diff:
        return None
    names = ", ".join(r.name for r in runs)
    # keys every run sets (a changed setting) before keys some runs lack (a setting added later)
    items = sorted(diff.items(), key=lambda kv: (ABSENT in kv[1], kv[0]))
    parts = [f"{k} ({' / '.join(map(str, v))})" for k, v in items[:limit]]
    more = f" and {len(diff) - limit} more" if len(diff) > limit else ""
    return f"{MIXED_PREFIX}, not only in seed ({names}): {'; '.join(parts)}{more}"
