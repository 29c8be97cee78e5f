"""Where a training run goes: :func:`plan_run` decides, from the composed config and the disk only
(nothing is written), whether ``deltaloco.train`` starts a new run directory, resumes one, restarts one
in place or skips a finished one (``train.if_exists``, docs/sweeps.md); :func:`resume_plan` is
``resume=<run dir>``. The run directory itself is :class:`deltaloco.rundir.RunDir`.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from deltaloco.config import NOT_THE_EXPERIMENT, UsageError, flatten, under
from deltaloco.rundir import Checkpoint, CheckpointError, RunDir

IF_EXISTS = ("new", "skip_or_resume")
"""Valid ``train.if_exists`` values."""


def run_name(cfg: DictConfig, choices: Mapping[str, str] | None = None) -> str:
    """``train.run_name`` or ``<encoder option>-<map.tag>-<curriculum.name>-s<seed>``."""
    if cfg.train.get("run_name"):
        return str(cfg.train.run_name)
    encoder = (choices or {}).get("encoder") or str(cfg.encoder._target_).rsplit(".", 1)[-1].lower()
    return f"{encoder}-{cfg.map.tag}-{cfg.curriculum.name}-s{cfg.seed}"


def unique_run_dir(root: Path, name: str) -> Path:
    """``root/name`` or, if that exists (finished or not), the first free ``root/name-<k>``."""
    path, k = root / name, 1
    while path.exists():
        path, k = root / f"{name}-{k}", k + 1
    return path


class RunConflict(UsageError):
    """``train.if_exists=skip_or_resume`` found a directory it must not touch (another experiment's run,
    a run alive in another process, or not a run directory at all)."""


@dataclass(frozen=True)
class RunPlan:
    """What :func:`train` will do with a run directory.

    ``action``: ``new`` (create ``run_dir``), ``restart`` (an unfinished run without a checkpoint that
    loads: start over in place), ``resume`` (continue from ``checkpoint``) or ``skip`` (finished: left
    alone). ``rejected``: ``(checkpoint, reason)`` of every newer checkpoint that does not load.
    """

    action: str
    run_dir: Path
    reason: str
    checkpoint: Checkpoint | None = None
    rejected: tuple[tuple[Checkpoint, str], ...] = ()

    @property
    def checkpoint_iteration(self) -> int:
        return -1 if self.checkpoint is None else self.checkpoint.iteration


def config_diff(stored: DictConfig, current: DictConfig, *, limit: int = 8) -> list[str]:
    """Resolved keys whose values differ between two run configs, ignoring :data:`NOT_THE_EXPERIMENT`;
    each entry ``"key: stored -> current"`` (at most ``limit``, then a count)."""
    a = flatten(OmegaConf.to_container(stored, resolve=True))
    b = flatten(OmegaConf.to_container(current, resolve=True))

    missing = object()
    keys = sorted(
        k
        for k in set(a) | set(b)
        if not under(k, NOT_THE_EXPERIMENT) and a.get(k, missing) != b.get(k, missing)
    )
    out = [f"{k}: {a.get(k, '<absent>')!r} -> {b.get(k, '<absent>')!r}" for k in keys[:limit]]
    if len(keys) > limit:
        out.append(f"... and {len(keys) - limit} more")
    return out


def _alive_elsewhere(status: Mapping[str, Any]) -> bool:
    """True if ``status`` names a live process on this host other than ours (a concurrent trainer)."""
    pid, host = status.get("pid"), status.get("host")
    if not isinstance(pid, int) or host != socket.gethostname() or pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def _loadable(run: RunDir) -> tuple[Checkpoint | None, tuple[tuple[Checkpoint, str], ...], str]:
    """``(newest checkpoint that loads or None, rejected newer ones, why None)``."""
    try:
        ckpt, rejected = run.newest_loadable()
    except FileNotFoundError:
        return None, (), "no checkpoint"
    except CheckpointError as err:
        return None, tuple((c, "does not load") for c in run.checkpoints()), str(err)
    return ckpt, tuple(rejected), ""


def plan_run(cfg: DictConfig, choices: Mapping[str, str] | None = None) -> RunPlan:
    """Decide, from the composed ``cfg`` and the disk only (nothing is written), what to do with the
    run named :func:`run_name` under ``train.runs_dir`` according to ``train.if_exists``.

    Raises:
        UsageError: unknown ``train.if_exists``.
        RunConflict: ``skip_or_resume`` found a directory that is not a run, a run with a different
            config (:func:`config_diff`), or an unfinished run alive in another process on this host.
    """
    mode = str(cfg.train.get("if_exists") or "new")
    if mode not in IF_EXISTS:
        raise UsageError(f"train.if_exists={mode!r}; valid: {', '.join(IF_EXISTS)}")
    root = Path(str(cfg.train.runs_dir)).resolve()
    name = run_name(cfg, choices)
    if mode == "new":
        return RunPlan("new", unique_run_dir(root, name), "a new run directory")
    run = RunDir(root / name)
    if not run.path.exists():
        return RunPlan("new", run.path, "no run directory yet")
    if not run.is_run():
        raise RunConflict(f"{run.path} exists but is not a run directory (no config.yaml); move it away")
    diff = config_diff(run.config(), cfg)
    if diff:
        raise RunConflict(
            f"{run.path} holds a run with a different config ({'; '.join(diff)}). Pick another "
            "train.runs_dir or train.run_name, or continue it as it was with resume=<run dir>"
        )
    status = run.status()
    state = status.get("state", "unknown")
    if state == "finished":
        return RunPlan("skip", run.path, f"finished after {int(status.get('iteration', -1)) + 1} iterations")
    if state == "running" and _alive_elsewhere(status):
        raise RunConflict(
            f"{run.path} is being trained by process {status['pid']} on this host; wait for it, or if that "
            "process is not a trainer, resume with resume=<run dir>"
        )
    ckpt, rejected, why = _loadable(run)
    if ckpt is None:
        return RunPlan("restart", run.path, f"state {state!r} with {why}: starts over", rejected=rejected)
    return RunPlan(
        "resume", run.path, f"state {state!r}, resumes after iteration {ckpt.iteration}", ckpt, rejected
    )


def resume_plan(resume: str) -> tuple[RunPlan, DictConfig]:
    """``resume=<run dir>``: the plan (its newest checkpoint that loads) and the run's stored config.

    Raises:
        UsageError: not a run directory, finished, never checkpointed.
        CheckpointError: no checkpoint of it loads (each file named with its reason).
    """
    run = RunDir(Path(resume).resolve())
    if not run.is_run():
        raise UsageError(f"resume={resume}: not a run directory (no config.yaml)")
    if run.state == "finished":
        raise UsageError(f"resume={resume}: the run is finished and is never overwritten; start a new run")
    try:
        ckpt, rejected = run.newest_loadable()
    except FileNotFoundError as err:
        raise UsageError(
            f"resume={resume}: {err}; it never checkpointed, so start it again as a new run"
        ) from None
    except CheckpointError as err:
        raise CheckpointError(f"resume={resume}: {err}") from None
    return RunPlan("resume", run.path, "resume=", ckpt, tuple(rejected)), run.config()


def follower_plan(cfg: DictConfig, choices: Mapping[str, str] | None) -> RunPlan:
    """A rank > 0's view of :func:`plan_run`: only what it needs (skip, or which checkpoint), without
    the checks that rank 0's own writes could trip. Rank 0 cannot write a checkpoint before every rank
    joined the process group, so the checkpoint seen here is the one rank 0 resumes from (verified)."""
    run = RunDir(Path(str(cfg.train.runs_dir)).resolve() / run_name(cfg, choices))
    if str(cfg.train.get("if_exists") or "new") == "new":
        return RunPlan("new", run.path, "follower")
    if run.state == "finished":
        return RunPlan("skip", run.path, "finished")
    ckpt, rejected, _ = _loadable(run)
    if ckpt is None:
        return RunPlan("new", run.path, "follower")
    return RunPlan("resume", run.path, "follower", ckpt, rejected)
