"""The run directory: the one owner of its layout and of every file in it (docs/architecture.md).

::

    <train.runs_dir>/<name>/
      config.yaml                 the composed, resolved config of the run
      status.json                 state (STATES), iteration, provenance, segments (one per process)
      metrics.csv                 one row per PPO iteration
      checkpoints/model_<it>.pt   rsl-rl checkpoints (+ the curriculum state)
      evals/<stamp>-<it>.csv      deltaloco.evaluate outputs (+ a .json beside each; never overwritten)
      .hydra/                     Hydra's record of the command (choices, overrides), when Hydra launched it

:class:`RunDir` finds, reads and writes these files; :class:`MetricsTable` appends to ``metrics.csv``;
:func:`record_segment` keeps the provenance of every process that trained the run; :func:`load_policy` is
the one way to get a trained actor out of a checkpoint. Nothing else in the package parses these files.

A checkpoint that cannot be loaded (a truncated file of an interrupted run) raises :class:`CheckpointError`
naming the file and the reason; :meth:`RunDir.newest_loadable` skips such files and says which it skipped.
"""

from __future__ import annotations

import csv
import json
import re
import shutil
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from omegaconf import DictConfig, OmegaConf

from deltaloco.config import UsageError
from deltaloco.obs_layout import NUM_JOINTS

if TYPE_CHECKING:
    import pandas as pd

    from deltaloco.models.terrain_model import TerrainModel

CONFIG = "config.yaml"
STATUS = "status.json"
METRICS = "metrics.csv"
CHECKPOINTS = "checkpoints"
EVALS = "evals"
HYDRA = ".hydra"
RECORD_FILES = (CONFIG, METRICS, STATUS)
"""The files that describe a run (without its checkpoints): what a published copy of a run holds."""

STATES = ("running", "stopped", "interrupted", "failed", "finished")
"""``status.json`` ``state``: ``running`` (a process is training it, or was killed without a word),
``stopped`` (stopped after a checkpointed iteration: budget or Ctrl-C; resumable), ``interrupted``
(aborted mid-iteration: resumable from the last checkpoint), ``failed`` (an error; ``error`` says which;
resumable from the last checkpoint if it has one), ``finished`` (never written to again)."""

_CKPT = re.compile(r"^model_(\d+)\.pt$")


def now() -> str:
    """Local time to the second, the stamp format of ``status.json``."""
    return time.strftime("%Y-%m-%dT%H:%M:%S")


class CheckpointError(UsageError):
    """A checkpoint file that cannot be used; the message is one line naming the file and the reason."""

    @classmethod
    def mismatch(cls, path: Path, err: BaseException) -> CheckpointError:
        """The checkpoint loads but its weights do not fit the model (``load_state_dict`` failed)."""
        return cls(f"checkpoint {path} does not fit the run's actor ({_reason(err)})")


@dataclass(frozen=True, order=True)
class Checkpoint:
    """``<run>/checkpoints/model_<iteration>.pt``."""

    iteration: int
    path: Path

    @property
    def run_dir(self) -> Path:
        return self.path.parent.parent if self.path.parent.name == CHECKPOINTS else self.path.parent

    @property
    def name(self) -> str:
        """``checkpoints/model_<it>.pt`` (relative to the run directory)."""
        return f"{CHECKPOINTS}/{self.path.name}"


def _reason(err: BaseException, lines: int = 2) -> str:
    """The first ``lines`` non-empty lines of an exception's message, joined (at most 240 characters)."""
    text = [line.strip() for line in str(err).splitlines() if line.strip()]
    reason = " ".join(text[:lines]) or type(err).__name__
    return reason if len(reason) <= 240 else reason[:237] + "..."


def checkpoints_in(folder: Path) -> list[Checkpoint]:
    """The ``model_<it>.pt`` files directly in ``folder`` (a run's ``checkpoints/``), oldest first."""
    found = []
    for p in Path(folder).glob("model_*.pt"):
        m = _CKPT.match(p.name)
        if m is not None:
            found.append(Checkpoint(int(m.group(1)), p))
    return sorted(found)


def read_checkpoint(path: Path, *, map_location: str = "cpu") -> dict[str, Any]:
    """The content of an rsl-rl checkpoint file.

    Raises:
        CheckpointError: the file does not load (truncated, not a torch file) or is not an rsl-rl
            checkpoint (no ``actor_state_dict``); the message is one line naming the file and the reason.
    """
    import torch

    path = Path(path)
    try:
        state = torch.load(path, map_location=map_location, weights_only=False)
    except Exception as err:  # noqa: BLE001 - torch raises RuntimeError, EOFError, UnpicklingError...
        raise CheckpointError(f"checkpoint {path} cannot be loaded ({_reason(err, 1)})") from None
    if not isinstance(state, dict) or "actor_state_dict" not in state:
        raise CheckpointError(f"checkpoint {path} is not an rsl-rl checkpoint (no 'actor_state_dict')")
    return state


def write_status(path: Path, status: Mapping[str, Any]) -> None:
    """Atomically write ``status.json``."""
    tmp = Path(path).with_suffix(".json.tmp")
    tmp.write_text(json.dumps(dict(status), indent=2, sort_keys=True) + "\n")
    tmp.replace(path)


def read_status(path: Path) -> dict[str, Any]:
    """``status.json`` as a dict; ``{}`` when the file does not exist.

    Raises:
        UsageError: the file is not valid JSON (names the file).
    """
    path = Path(path)
    if not path.is_file():
        return {}
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise UsageError(f"{path} is not valid JSON ({err})") from None


class RunDir:
    """One run directory (it may not exist yet). See the module docstring for the layout.

    Args:
        path: the run directory.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunDir({str(self.path)!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, RunDir) and self.path == other.path

    def __hash__(self) -> int:
        return hash(self.path)

    @property
    def name(self) -> str:
        return self.path.name

    # ---- where things are ------------------------------------------------------------------------------
    @property
    def config_path(self) -> Path:
        return self.path / CONFIG

    @property
    def status_path(self) -> Path:
        return self.path / STATUS

    @property
    def metrics_path(self) -> Path:
        return self.path / METRICS

    @property
    def checkpoint_dir(self) -> Path:
        return self.path / CHECKPOINTS

    @property
    def evals_dir(self) -> Path:
        return self.path / EVALS

    @property
    def hydra_dir(self) -> Path:
        return self.path / HYDRA

    def checkpoint_path(self, iteration: int) -> Path:
        return self.checkpoint_dir / f"model_{int(iteration)}.pt"

    # ---- finding a run ---------------------------------------------------------------------------------
    def is_run(self) -> bool:
        """Whether the directory holds a run (its ``config.yaml``)."""
        return self.config_path.is_file()

    def has_metrics(self) -> bool:
        return self.metrics_path.is_file()

    def require(self) -> RunDir:
        """``self``; FileNotFoundError when the directory is not a run directory."""
        if not self.path.exists():
            raise FileNotFoundError(f"{self.path}: no such run directory")
        if not self.is_run():
            raise FileNotFoundError(f"{self.path}: not a run directory (no {CONFIG})")
        return self

    @classmethod
    def locate(cls, target: str | Path, *, iteration: int | None = None) -> tuple[RunDir, Checkpoint]:
        """A run directory (its latest checkpoint, or ``iteration``'s) or a ``model_<it>.pt`` file of one.

        Raises:
            FileNotFoundError: no such path, not a run directory, no (such) checkpoint.
            ValueError: a file that is not named ``model_<it>.pt``.
        """
        p = Path(target).expanduser().resolve()
        if not p.exists():
            raise FileNotFoundError(f"{target}: no such run directory or checkpoint file")
        if p.is_file():
            m = _CKPT.match(p.name)
            if m is None:
                raise ValueError(f"{target}: a checkpoint file must be named model_<iteration>.pt")
            ckpt = Checkpoint(int(m.group(1)), p)
            return cls(ckpt.run_dir).require(), ckpt
        run = cls(p).require()
        return run, run.checkpoint(iteration)

    # ---- config ----------------------------------------------------------------------------------------
    def config(self, overrides: Sequence[str] = ()) -> DictConfig:
        """The run's ``config.yaml``, with ``key=value`` overrides merged into a new config."""
        self.require()
        cfg = OmegaConf.load(self.config_path)
        if overrides:
            cfg = OmegaConf.merge(cfg, OmegaConf.from_dotlist(list(overrides)))
        return cfg  # type: ignore[return-value]

    def save_config(self, cfg: DictConfig) -> None:
        OmegaConf.save(cfg, self.config_path, resolve=True)

    def save_hydra(self, hydra_cfg: DictConfig, task_cfg: DictConfig, overrides: Sequence[str]) -> None:
        """``.hydra/{config,hydra,overrides}.yaml``: what Hydra keeps of a command, in the run directory."""
        self.hydra_dir.mkdir(parents=True, exist_ok=True)
        OmegaConf.save(task_cfg, self.hydra_dir / "config.yaml")
        OmegaConf.save(OmegaConf.create({"hydra": hydra_cfg}), self.hydra_dir / "hydra.yaml")
        OmegaConf.save(OmegaConf.create(list(overrides)), self.hydra_dir / "overrides.yaml")

    def hydra_choice(self, group: str) -> str | None:
        """The option Hydra chose for config ``group`` (``.hydra/hydra.yaml``), None if not recorded."""
        path = self.hydra_dir / "hydra.yaml"
        if not path.is_file():
            return None
        val = OmegaConf.select(OmegaConf.load(path), f"hydra.runtime.choices.{group}", default=None)
        return None if val is None else str(val)

    # ---- status ----------------------------------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        """``status.json`` (``{}`` if absent)."""
        return read_status(self.status_path)

    def write_status(self, status: Mapping[str, Any]) -> None:
        write_status(self.status_path, status)

    @property
    def state(self) -> str:
        """``status.json`` ``state`` (:data:`STATES`), ``unknown`` without one."""
        return str(self.status().get("state", "unknown"))

    def mark(self, status: dict[str, Any], state: str, **fields: Any) -> None:
        """Set ``status["state"]`` (one of :data:`STATES`), stamp it (``status[<state>] = now``, e.g.
        ``stopped``) with ``fields``, and write ``status.json``."""
        if state not in STATES:
            raise ValueError(f"unknown run state {state!r}; valid: {list(STATES)}")
        status.update(state=state, **fields)
        if state != "running":
            status["finished" if state == "finished" else "stopped"] = now()
        self.write_status(status)

    def create(self, cfg: DictConfig, *, exist_ok: bool = False) -> dict[str, Any]:
        """Start a new run here: the directory, ``config.yaml`` and a fresh ``status.json``; returns the
        status dict (state ``running``, iteration -1)."""
        self.path.mkdir(parents=True, exist_ok=exist_ok)
        self.save_config(cfg)
        status = {"state": "running", "iteration": -1, "started": now()}
        self.write_status(status)
        return status

    def abandon(self, status: dict[str, Any], error: str) -> bool:
        """A run this process created failed before it logged an iteration: remove the directory when it
        holds nothing trained (no metrics row, no checkpoint) and return True; else mark it ``failed``."""
        trained = int(status.get("iteration", -1)) >= 0 or bool(self.checkpoints())
        if not trained:
            shutil.rmtree(self.path, ignore_errors=True)
            return True
        self.mark(status, "failed", error=error)
        return False

    # ---- metrics ---------------------------------------------------------------------------------------
    def metrics_table(self, *, keep_upto: int | None = None) -> MetricsTable:
        """The writer of ``metrics.csv`` (see :class:`MetricsTable`)."""
        return MetricsTable(self.metrics_path, keep_upto=keep_upto)

    def read_metrics(self) -> pd.DataFrame:
        """``metrics.csv`` as a pandas frame (as written; FileNotFoundError if absent)."""
        import pandas as pd

        if not self.has_metrics():
            raise FileNotFoundError(f"{self.path}: no {METRICS}")
        return pd.read_csv(self.metrics_path)

    # ---- checkpoints -----------------------------------------------------------------------------------
    def checkpoints(self) -> list[Checkpoint]:
        """Every ``checkpoints/model_<it>.pt``, oldest first."""
        return checkpoints_in(self.checkpoint_dir)

    def checkpoint(self, iteration: int | None = None) -> Checkpoint:
        """The latest checkpoint, or that of ``iteration``; FileNotFoundError naming the valid ones."""
        found = self.checkpoints()
        if not found:
            raise FileNotFoundError(f"no {CHECKPOINTS}/model_<it>.pt in {self.path}")
        if iteration is None:
            return found[-1]
        for c in found:
            if c.iteration == iteration:
                return c
        raise FileNotFoundError(
            f"{self.path}: no checkpoint of iteration {iteration}; valid: {[c.iteration for c in found]}"
        )

    def newest_loadable(self) -> tuple[Checkpoint, list[tuple[Checkpoint, str]]]:
        """The newest checkpoint that loads, and ``(checkpoint, reason)`` for each newer one that does not.

        Raises:
            FileNotFoundError: the run has no checkpoint.
            CheckpointError: none of them loads (the message lists each file with its reason).
        """
        found = self.checkpoints()
        if not found:
            raise FileNotFoundError(f"no {CHECKPOINTS}/model_<it>.pt in {self.path}")
        rejected: list[tuple[Checkpoint, str]] = []
        for ckpt in reversed(found):
            try:
                read_checkpoint(ckpt.path)
            except CheckpointError as err:
                rejected.append((ckpt, str(err)))
                continue
            return ckpt, rejected
        raise CheckpointError(f"no checkpoint of {self.path} loads: " + "; ".join(r for _, r in rejected))

    # ---- evaluations -----------------------------------------------------------------------------------
    def eval_files(self) -> list[Path]:
        """``evals/*.csv``, sorted by name (their names are time stamps)."""
        return sorted(self.evals_dir.glob("*.csv"))

    # ---- what to tell the user ---------------------------------------------------------------------------
    def describe(self) -> str:
        """One line: name, state, iterations, where the latest checkpoint is."""
        status = self.status()
        ckpts = self.checkpoints()
        latest = ckpts[-1].name if ckpts else "no checkpoint"
        return (
            f"{self.path}: {status.get('state', 'unknown')}, {int(status.get('iteration', -1)) + 1} "
            f"iterations, {latest}"
        )

    def next_steps(self) -> list[str]:
        """Where the run's files are and the commands that use it (the last lines of a training run)."""
        p = str(self.path)
        ckpts = self.checkpoints()
        status = self.status()
        lines = [
            f"  metrics      {self.metrics_path}",
            f"  checkpoint   {ckpts[-1].path if ckpts else '(none yet)'}",
        ]
        writer = status.get("log_writer")
        if isinstance(writer, Mapping) and writer.get("sync"):
            lines.append(f"  wandb        {writer.get('dir')} (offline; upload with: {writer['sync']})")
        elif isinstance(writer, Mapping) and writer.get("url"):
            lines.append(f"  wandb        {writer['url']}")
        lines += [
            "next:",
            f"  python -m deltaloco.analysis.run_summary run={p} out={p}/summary   # learning-curve PNG",
        ]
        if ckpts:
            lines += [
                f"  python -m deltaloco.evaluate run={p}",
                f"  python -m deltaloco.play run={p}",
                f"  python -m deltaloco.export run={p}",
            ]
        if status.get("state") != "finished" and ckpts:
            lines.append(f"  python -m deltaloco.train resume={p}   # continue it")
        return lines


def load_run_config(run_dir: str | Path, overrides: Sequence[str] = ()) -> DictConfig:
    """The config of the run in ``run_dir`` with ``key=value`` overrides merged in (:meth:`RunDir.config`)."""
    return RunDir(run_dir).config(overrides)


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, float):
        return "" if value != value else repr(value)  # NaN -> empty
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

    def last_env_steps(self) -> int:
        """``env_steps`` of the last kept row (0 without one): where a resumed run's step count goes on."""
        steps = [r.get("env_steps") for r in self.rows if r.get("env_steps")]
        return int(float(steps[-1])) if steps else 0

    def _rewrite(self) -> None:
        tmp = self.path.with_suffix(".csv.tmp")
        with tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=self.columns, restval="")
            if self.columns:
                writer.writeheader()
            writer.writerows(self.rows)
        tmp.replace(self.path)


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
    segments.append({"first_iteration": int(first_iteration), "started": now(), **fields})
    status["segments"] = segments


# ---- the policy of a checkpoint ------------------------------------------------------------------------
NUM_ACTIONS = NUM_JOINTS
"""Actions of a deltaloco actor: one joint target per joint."""


def _actor_cfg(cfg: DictConfig) -> tuple[dict, dict[str, list[str]]]:
    from deltaloco.config import rsl_rl_config

    runner = rsl_rl_config(cfg)
    if "actor" not in runner:
        raise ValueError("the config has no train.runner.actor section; not a deltaloco training config")
    groups = {str(k): [str(g) for g in v] for k, v in runner.get("obs_groups", {}).items()}
    groups.setdefault("actor", ["policy"])
    groups.setdefault("critic", groups["actor"])
    return runner["actor"], groups


def build_actor(cfg: DictConfig) -> TerrainModel:
    """A freshly initialised actor of the composed (or a run's stored) config, on the CPU, eval mode.

    Mirrors rsl-rl's ``PPO.construct_algorithm``: the class from ``train.runner.actor.class_name``,
    called with a zero observation ``TensorDict`` of every group (width ``48 + H*W*3``), the resolved
    observation groups, the set ``"actor"`` and 12 outputs. No env is needed.
    """
    import torch
    from rsl_rl.utils import resolve_class
    from tensordict import TensorDict

    from deltaloco.models.terrain_model import TerrainModel
    from deltaloco.obs_layout import MapSpec

    actor_cfg, groups = _actor_cfg(cfg)
    width = MapSpec.from_config(cfg.map).obs_dim
    names = sorted({g for v in groups.values() for g in v})
    obs = TensorDict({g: torch.zeros(1, width) for g in names}, batch_size=[1])
    actor_class, kwargs = resolve_class(actor_cfg)
    actor = actor_class(obs, groups, "actor", NUM_ACTIONS, **kwargs)
    if not isinstance(actor, TerrainModel):
        raise ValueError(
            f"train.runner.actor.class_name builds {type(actor).__name__}; a deltaloco policy needs "
            "deltaloco.models.terrain_model:TerrainModel"
        )
    return actor.eval()


@dataclass(frozen=True)
class Policy:
    """A trained actor and where it comes from (:func:`load_policy`)."""

    run: RunDir
    ckpt: Checkpoint
    cfg: DictConfig
    actor: TerrainModel

    @property
    def run_dir(self) -> Path:
        return self.run.path

    @property
    def checkpoint(self) -> Path:
        return self.ckpt.path

    @property
    def iteration(self) -> int:
        return self.ckpt.iteration


def load_policy(target: str | Path, *, iteration: int | None = None, device: str = "cpu") -> Policy:
    """The actor of a run directory's latest checkpoint (or ``iteration``'s), or of a checkpoint file:
    built from the run's ``config.yaml`` (:func:`build_actor`), the checkpoint's ``actor_state_dict``
    loaded strictly, eval mode, on ``device``.

    Raises:
        FileNotFoundError: no such run directory / checkpoint.
        CheckpointError: the checkpoint does not load, or its weights do not fit the run's actor.
    """
    run, ckpt = RunDir.locate(target, iteration=iteration)
    cfg = run.config()
    state = read_checkpoint(ckpt.path)
    actor = build_actor(cfg)
    try:
        actor.load_state_dict(state["actor_state_dict"], strict=True)
    except RuntimeError as err:
        raise CheckpointError.mismatch(ckpt.path, err) from None
    return Policy(run=run, ckpt=ckpt, cfg=cfg, actor=actor.to(device).eval())
