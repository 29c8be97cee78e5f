"""Copies of run directories between the GPU machine's output, runs/ and the published results/.

Every file name and layout comes from :class:`deltaloco.rundir.RunDir` (the shell scripts beside this one
call it instead of naming files):

    python tools/gpu/runs.py ingest SRC RUN         # a session's copy (records + checkpoints) into RUN
    python tools/gpu/runs.py publish-checkpoint RUN DEST   # DEST/checkpoints/ = RUN's latest checkpoint
    python tools/gpu/runs.py restore SRC RUN        # a published copy back into a new run directory
    python tools/gpu/runs.py copy-records SRC DEST  # config, metrics, status only, into a new DEST
    python tools/gpu/runs.py session-copy RUN OUT   # (GPU machine) records + latest checkpoint into OUT
    python tools/gpu/runs.py describe RUN           # one line: iterations, state, card, machine, commit

A session's copy (``$OUT/run`` of tools/gpu/session.sh) may hold its checkpoint beside the records
instead of under ``checkpoints/``; ``ingest`` takes both. Nothing is deleted except what
``publish-checkpoint`` replaces (older checkpoints of the published copy: git keeps them).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from deltaloco.rundir import RECORD_FILES, Checkpoint, RunDir, checkpoints_in


def _session_checkpoints(src: RunDir) -> list[Checkpoint]:
    """Checkpoints under ``checkpoints/`` and (the layout session.sh used to write) beside the records."""
    return sorted(set(src.checkpoints()) | set(checkpoints_in(src.path)))


def _copy_records(src: RunDir, dest: RunDir, *, require: bool) -> list[str]:
    dest.path.mkdir(parents=True, exist_ok=True)
    copied = []
    for name in RECORD_FILES:
        if (src.path / name).is_file():
            shutil.copyfile(src.path / name, dest.path / name)
            copied.append(name)
        elif require:
            raise FileNotFoundError(f"{src.path / name} missing: not a complete run record")
    return copied


def ingest(src: Path, run: Path) -> str:
    s, r = RunDir(src), RunDir(run)
    if not s.path.is_dir():
        raise FileNotFoundError(f"{src}: no such directory")
    names = _copy_records(s, r, require=False)
    ckpts = _session_checkpoints(s)
    for c in ckpts:
        target = r.checkpoint_path(c.iteration)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(c.path, target)
    return f"ingest: {run} <- {src}: {', '.join(names) or 'no records'}, {len(ckpts)} checkpoint(s)"


def publish_checkpoint(run: Path, dest: Path) -> str:
    ckpts = RunDir(run).checkpoints()
    if not ckpts:
        return f"ingest: {run} has no checkpoint to publish"
    latest, d = ckpts[-1], RunDir(dest)
    d.checkpoint_dir.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(latest.path, d.checkpoint_path(latest.iteration))
    for old in d.checkpoints():
        if old.iteration != latest.iteration:
            old.path.unlink()
    size = latest.path.stat().st_size / 2**20
    return f"ingest: published {latest.path.name} ({size:.1f} MiB) in {d.checkpoint_dir}"


def restore(src: Path, run: Path) -> str:
    s, r = RunDir(src), RunDir(run)
    if r.path.exists():
        raise FileExistsError(f"{run} exists; resume it as it is, or move it away first")
    ckpts = s.checkpoints()
    for name in RECORD_FILES:
        if not (s.path / name).is_file():
            raise FileNotFoundError(f"{s.path / name} missing: not a published run")
    if not ckpts:
        raise FileNotFoundError(f"no checkpoint in {s.checkpoint_dir}")
    _copy_records(s, r, require=True)
    r.checkpoint_dir.mkdir(parents=True)
    for c in ckpts:
        shutil.copyfile(c.path, r.checkpoint_path(c.iteration))
    return f"restore: {run} rebuilt from {src} ({', '.join(c.path.name for c in ckpts)})"


def copy_records(src: Path, dest: Path) -> str:
    if Path(dest).exists():
        raise FileExistsError(f"{dest} exists; refusing to overwrite it")
    _copy_records(RunDir(src), RunDir(dest), require=True)
    return f"{dest} <- {src}"


def session_copy(run: Path, out: Path) -> str:
    """Records and the latest checkpoint of ``run`` into ``out``, laid out as a run directory."""
    r, o = RunDir(run), RunDir(out)
    names = _copy_records(r, o, require=False)
    ckpts = r.checkpoints()
    if ckpts:
        o.checkpoint_dir.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(ckpts[-1].path, o.checkpoint_path(ckpts[-1].iteration))
    return f"{out} <- {run}: {', '.join(names)}" + (f", {ckpts[-1].name}" if ckpts else "")


def describe(run: Path) -> str:
    r = RunDir(run)
    st = r.status()
    seg = (st.get("segments") or [{}])[-1]
    return (
        f"{int(st.get('iteration', -1)) + 1} iterations, {st.get('state')}, on {seg.get('device_name')} "
        f"(machine {str(seg.get('machine'))[:8]}), commit {seg.get('commit')}, started {seg.get('started')}"
    )


COMMANDS = {
    "ingest": (ingest, ("src", "run")),
    "publish-checkpoint": (publish_checkpoint, ("run", "dest")),
    "restore": (restore, ("src", "run")),
    "copy-records": (copy_records, ("src", "dest")),
    "session-copy": (session_copy, ("run", "out")),
    "describe": (describe, ("run",)),
}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tools/gpu/runs.py", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    for name, (_, params) in COMMANDS.items():
        p = sub.add_parser(name)
        for param in params:
            p.add_argument(param, type=Path)
    args = ap.parse_args(argv)
    fn, params = COMMANDS[args.command]
    try:
        print(fn(*(getattr(args, p) for p in params)))
    except (FileNotFoundError, FileExistsError, ValueError) as err:
        print(f"{ap.prog} {args.command}: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
