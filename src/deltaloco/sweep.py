"""``python -m deltaloco.sweep <name> [--dry-run] [--seeds N] [overrides...]``: the paper's sweeps.

Each sweep is a plain Hydra multirun config, ``sweeps/<name>.yaml`` (the ``sweep`` config group: the
committed symlink ``conf/sweep -> ../sweeps`` puts it on Hydra's search path). This command is a thin
front end to

    python -m deltaloco.train -m +sweep=<name> ['seed=range(0,N)'] [overrides...]

which it runs as a subprocess (so launching here and typing that command are the same thing).
``--dry-run`` expands the sweep as Hydra's basic sweeper does (compose, Hydra's public override parser,
the cartesian product of the discrete sweeps in order of first appearance) and prints one line per job: its overrides, its run directory and
whether it is ``done`` (finished: will be skipped), ``partial`` (cut off: will resume from its latest
checkpoint), ``new`` or ``conflict`` (the directory holds something the sweep must not touch; the
line says what). Details: docs/sweeps.md.
"""

from __future__ import annotations

import argparse
import copy
import itertools
import shlex
import subprocess
import sys
from collections import Counter
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Override
from omegaconf import DictConfig, open_dict, read_write

from deltaloco.config import conf_dir
from deltaloco.rl.plan import RunConflict, plan_run

SWEEP_GROUP = "sweep"
BASIC_SWEEPER = "BasicSweeper"
"""Class name of Hydra's default sweeper (``hydra/sweeper: basic``), the only one :func:`expand` imitates."""
STATES = {"new": "new", "restart": "new", "resume": "partial", "skip": "done"}
"""``RunPlan.action`` -> the state a dry run prints."""


def sweep_names() -> list[str]:
    """The sweeps: ``sweeps/*.yaml`` (subfolders hold shared parts and presets, not sweeps)."""
    return sorted(p.stem for p in (conf_dir() / SWEEP_GROUP).glob("*.yaml"))


def _check_name(name: str) -> None:
    valid = sweep_names()
    if name not in valid:
        raise ValueError(f"unknown sweep {name!r}; valid: {', '.join(valid)}")


def sweep_arguments(name: str, *, seeds: int | None = None, overrides: Sequence[str] = ()) -> list[str]:
    """The command-line overrides of ``python -m deltaloco.train -m`` for this sweep.

    ``seeds`` replaces the sweep's seeds by ``0 .. seeds-1`` (a command-line sweep of a key wins over
    the file's ``hydra.sweeper.params`` entry for it, as in any Hydra multirun).
    """
    _check_name(name)
    if seeds is not None and seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    seed_arg = [] if seeds is None else [f"seed=range(0,{seeds})"]
    return [f"+{SWEEP_GROUP}={name}", *seed_arg, *overrides]


def train_command(name: str, *, seeds: int | None = None, overrides: Sequence[str] = ()) -> list[str]:
    """The ``deltaloco.train`` multirun command (argv) equivalent to ``deltaloco.sweep <name>``."""
    return [
        sys.executable,
        "-m",
        "deltaloco.train",
        "-m",
        *sweep_arguments(name, seeds=seeds, overrides=overrides),
    ]


def shell_command(name: str, *, seeds: int | None = None, overrides: Sequence[str] = ()) -> str:
    """:func:`train_command` as one would type it (``python -m deltaloco.train -m ...``, shell-quoted)."""
    args = sweep_arguments(name, seeds=seeds, overrides=overrides)
    return "python -m deltaloco.train -m " + " ".join(shlex.quote(a) for a in args)


@contextmanager
def _hydra() -> Iterator[None]:
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            yield
    finally:
        GlobalHydra.instance().clear()


def _compose(overrides: Sequence[str]) -> DictConfig:
    from hydra import compose

    return compose(config_name="config", overrides=list(overrides), return_hydra_config=True)


def _product(overrides: Sequence[Override]) -> list[list[str]]:
    """The jobs of Hydra's basic sweeper for these overrides: one ``key=value`` list per element of the
    cartesian product of the keys' value lists, keys in order of first appearance (a later override of a
    key replaces its values), the last key varying fastest. Only discrete sweeps (``a,b``, ``range``,
    ``choice``) expand, as in the basic sweeper."""
    values: dict[str, list[str]] = {}
    for o in overrides:
        key = o.get_key_element()
        if not o.is_sweep_override():
            values[key] = [f"{key}={o.get_value_element_as_str()}"]
        elif o.is_discrete_sweep():
            values[key] = [f"{key}={v}" for v in o.sweep_string_iterator()]
        else:
            raise ValueError(f"{o.input_line}: the basic sweeper expands discrete sweeps only (a,b / range)")
    return [list(job) for job in itertools.product(*values.values())]


def _expand(arguments: Sequence[str]) -> tuple[list[list[str]], list[str]]:
    """Inside :func:`_hydra`: (job override lists, hydra overrides) as Hydra's multirun would make them:
    the sweeper's ``params`` (``key=value`` each) then the task overrides, expanded by :func:`_product`;
    ``hydra.*`` overrides configure the sweep, not the jobs' keys."""
    parser = OverridesParser.create()
    parsed = parser.parse_overrides(list(arguments))
    hydra_args = [o.input_line for o in parsed if o.is_hydra_override()]
    task_args = [o.input_line for o in parsed if not o.is_hydra_override()]
    # The sweep-level config is composed from the non-sweeping overrides, as Hydra's multirun does.
    fixed = [o.input_line for o in parsed if not o.is_hydra_override() and not o.is_sweep_override()]
    base = _compose([*fixed, *hydra_args])
    target = str(base.hydra.sweeper.get("_target_"))
    if target.rsplit(".", 1)[-1] != BASIC_SWEEPER:
        raise ValueError(f"only Hydra's basic sweeper can be expanded here, the sweep uses {target}")
    params = [f"{k}={v}" for k, v in (base.hydra.sweeper.get("params") or {}).items()]
    return _product(parser.parse_overrides([*params, *task_args])), hydra_args


def expand(name: str, *, seeds: int | None = None, overrides: Sequence[str] = ()) -> list[list[str]]:
    """The override list of every job of the sweep, in launch order (what ``-m`` would run)."""
    with _hydra():
        jobs, _ = _expand(sweep_arguments(name, seeds=seeds, overrides=overrides))
    return jobs


@dataclass(frozen=True)
class Job:
    """One job of a sweep: its overrides, run directory, ``state`` (done, partial, new, conflict) and why."""

    overrides: tuple[str, ...]
    run_dir: Path | None
    state: str
    detail: str


def job_config(composed: DictConfig) -> tuple[DictConfig, dict[str, str]]:
    """The task config a job sees (``hydra`` node removed) and its group choices."""
    choices = {k: str(v) for k, v in composed.hydra.runtime.choices.items() if v is not None}
    cfg = copy.deepcopy(composed)
    # As Hydra does before it calls the task function.
    with read_write(cfg), open_dict(cfg):
        del cfg["hydra"]
    return cfg, choices


def jobs(name: str, *, seeds: int | None = None, overrides: Sequence[str] = ()) -> list[Job]:
    """Expand the sweep and say for each job what ``deltaloco.train`` will do (reads the disk only)."""
    out = []
    with _hydra():
        expanded, hydra_args = _expand(sweep_arguments(name, seeds=seeds, overrides=overrides))
        for job in expanded:
            cfg, choices = job_config(_compose([*job, *hydra_args]))
            try:
                plan = plan_run(cfg, choices)
            except RunConflict as e:
                out.append(Job(tuple(job), None, "conflict", str(e)))
                continue
            out.append(Job(tuple(job), plan.run_dir, STATES[plan.action], plan.reason))
    return out


def _shown_path(path: Path) -> str:
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def format_jobs(name: str, items: Sequence[Job]) -> str:
    """The dry-run report: one line per job, then a count per state."""
    width = len(str(len(items)))
    shown = f"+{SWEEP_GROUP}={name}"
    lines = []
    for i, job in enumerate(items):
        args = " ".join(o for o in job.overrides if o != shown)
        where = "" if job.run_dir is None else f" -> {_shown_path(job.run_dir)}"
        lines.append(f"[{i + 1:>{width}}/{len(items)}] {job.state:<8} {args}{where} ({job.detail})")
    counts = Counter(j.state for j in items)
    lines.append(
        f"{len(items)} jobs: " + ", ".join(f"{counts[s]} {s}" for s in ("done", "partial", "new", "conflict"))
    )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m deltaloco.sweep",
        description="Run (or preview) one of the paper's sweeps: "
        "python -m deltaloco.train -m +sweep=<name> [overrides]",
    )
    parser.add_argument("name", help=f"sweep name: {', '.join(sweep_names())}")
    parser.add_argument(
        "--dry-run", action="store_true", help="print the jobs and their state; launch nothing"
    )
    parser.add_argument(
        "--seeds", type=int, default=None, help="train seeds 0..N-1 (default: the sweep's, 5)"
    )
    parser.add_argument(
        "overrides", nargs="*", help="extra Hydra overrides, e.g. train.runs_dir=... hydra/launcher=slurm"
    )
    args = parser.parse_intermixed_args(argv)
    try:
        command = train_command(args.name, seeds=args.seeds, overrides=args.overrides)
    except ValueError as e:
        parser.error(str(e))
    if args.dry_run:
        print("equivalent to: " + shell_command(args.name, seeds=args.seeds, overrides=args.overrides))
        print(format_jobs(args.name, jobs(args.name, seeds=args.seeds, overrides=args.overrides)))
        return 0
    print("running: " + " ".join(command), flush=True)
    return subprocess.run(command, check=False).returncode


if __name__ == "__main__":
    sys.exit(main())
