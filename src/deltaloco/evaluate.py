"""``python -m deltaloco.evaluate run=<run dir | checkpoint>``: the paper's evaluations of one checkpoint.

Overrides are Hydra's, of ``conf/evaluate.yaml`` (``deltaloco.cli``): the command's own keys (``suites``,
``episodes``, ``seeds``, ``quick`` ...), the protocol under ``evaluate.*`` (``conf/evaluate/default.yaml``)
and the run's stored config under ``set.*``. Writes ``<run>/evals/<UTC stamp>-<checkpoint iteration>.csv``
(schema: docs/tables.md) and a ``.json`` beside it (seeds, counts, layouts, commit, card, notes), part by
part: each finished (suite, eval seed) goes into ``<stem>.csv.partial`` at once, the same command resumes
an interrupted evaluation, and a finished file is never overwritten (:mod:`deltaloco.evaluation.output`).
``quick=true`` is a one-seed check into ``<run>/evals/quick/``. ``figures`` draws the attention figure
and the terrain gallery (``conf/evaluate_figures.yaml``). See docs/evaluation.md.

    python -m deltaloco.evaluate run=runs/delta-26x16-standard-s0
    python -m deltaloco.evaluate run=runs/x quick=true device=cpu
    python -m deltaloco.evaluate run=runs/x/checkpoints/model_29999.pt suites=[training] episodes=4 seeds=[0,1]
    python -m deltaloco.evaluate run=runs/x evaluate.layouts=training set.env.episode_length_s=2.0
    python -m deltaloco.evaluate figures run=runs/delta-41x25-fine-s0 out=results/figures
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from deltaloco.cli import run_overrides, run_tool
from deltaloco.config import UsageError, load_eval_config, resolve_device
from deltaloco.evaluation.output import EVAL_COLUMNS, EvalOutput, new_output_path, write_rows
from deltaloco.rundir import load_run_config, read_checkpoint

__all__ = [
    "EVAL_COLUMNS",
    "evaluate",
    "load_eval_config",
    "load_run_config",
    "main",
    "new_output_path",
    "write_rows",
]


def _suites(ecfg: DictConfig, names: Sequence[str]) -> list[Any]:
    import hydra.utils

    valid = list(ecfg.suites)
    bad = [n for n in names if n not in valid]
    if bad or not names:
        raise ValueError(f"unknown suite(s) {bad or names}; valid: {valid}")
    return [hydra.utils.instantiate(ecfg.suites[n]) for n in names]


def evaluate(
    target: str | Path,
    *,
    suites: Sequence[str] | None = None,
    episodes: int | None = None,
    seeds: Sequence[int] | None = None,
    max_envs: int | None = None,
    device: str | None = None,
    out: str | Path | None = None,
    iteration: int | None = None,
    run_overrides: Sequence[str] = (),
    eval_overrides: Sequence[str] = (),
    quick: bool = False,
    resume: bool = True,
) -> Path:
    """Evaluate a checkpoint and write the evals CSV (+ JSON) part by part; returns the CSV path.

    ``None`` arguments take their value from ``conf/evaluate/default.yaml`` (``quick``: from its
    ``quick`` block, into ``<run>/evals/quick/``). With ``resume`` an unfinished evaluation with the same
    settings in the output folder is continued (only its missing (suite, seed) parts run). Raises
    FileNotFoundError for a missing run directory / checkpoint and ValueError for bad options.
    """
    from deltaloco.evaluation.protocol import resolve_checkpoint
    from deltaloco.evaluation.suites import EvalContext, run_suites
    from deltaloco.provenance import device_name, git_commit, utc_now

    ref = resolve_checkpoint(target, iteration=iteration)
    read_checkpoint(ref.path)  # a checkpoint that does not load: one line (CheckpointError), in seconds
    ecfg = load_eval_config(eval_overrides)
    cfg = load_run_config(ref.run_dir, run_overrides)
    names = list(suites) if suites is not None else [str(s) for s in ecfg.run]
    suite_objs = _suites(ecfg, names)
    dev = resolve_device(str(device or ecfg.device))
    base = ecfg.quick if quick else ecfg
    field = OmegaConf.to_container(ecfg.field, resolve=True)
    ctx = EvalContext(
        cfg=cfg,
        checkpoint=ref,
        device=dev,
        seeds=list(seeds) if seeds is not None else list(base.seeds),
        episodes=int(episodes if episodes is not None else base.episodes),
        max_envs=int(max_envs if max_envs is not None else ecfg.max_envs),
        print_every=int(ecfg.print_every),
        layouts=str(ecfg.layouts),
        layouts_per_seed=int(base.layouts_per_seed),
        flank_fraction=float(field["flank_fraction"]),
        margin=float(field["margin"]),
        spawn=field.get("spawn"),
    )
    out_dir = Path(out) if out is not None else ref.run_dir / "evals" / ("quick" if quick else "")
    settings = {
        "checkpoint": str(ref.path),
        "checkpoint_iteration": ref.iteration,
        "suites": names,
        "seeds": ctx.seeds,
        "episodes_per_seed": ctx.episodes,
        "layouts": ctx.layouts,
        "layouts_per_seed": ctx.layouts_per_seed,
        "field": field,
        "max_envs": ctx.max_envs,
        "run_overrides": list(run_overrides),
        "eval_overrides": list(eval_overrides),
        "suite_config": {n: OmegaConf.to_container(ecfg.suites[n], resolve=True) for n in names},
    }
    segment = {"commit": git_commit(), "date": utc_now(), "device": dev, "device_name": device_name(dev)}
    output = EvalOutput.resume(out_dir, settings, segment) if resume else None
    if output is not None:
        print(
            f"[evaluate] resuming {output.partial_csv}: {len(output.done)} (suite, seed) parts done, "
            f"{_parts(ctx, names) - len(output.done)} to run",
            flush=True,
        )
        ctx.notes += output.state.get("notes", [])
    else:
        output = EvalOutput.start(out_dir, ref.iteration, settings, segment)
    print(
        f"[evaluate] {ref.path} (iteration {ref.iteration}) on {dev}: suites {names}, seeds {ctx.seeds}, "
        f"{ctx.episodes} episodes per item and seed on {ctx.layouts} layouts ({ctx.layouts_per_seed} per "
        f"type and seed){' (quick)' if quick else ''}; writing {output.partial_csv}",
        flush=True,
    )
    start = time.time()
    try:
        run_suites(ctx, suite_objs, done=output.done, emit=output.add)
    except BaseException as e:
        if not output.done and not isinstance(e, KeyboardInterrupt):
            output.discard()  # failed before any part finished: nothing to keep
            raise
        output.state["notes"] = ctx.notes
        output.interrupted()
        print(
            f"[evaluate] stopped: {len(output.done)} finished (suite, seed) parts kept in "
            f"{output.partial_csv}; the same command resumes it",
            file=sys.stderr,
            flush=True,
        )
        raise
    meta = {
        **settings,
        "run_dir": str(ref.run_dir),
        "quick": bool(quick),
        "device": dev,
        "device_name": device_name(dev),
        "commit": segment["commit"],
        "date": utc_now(),
        "wall_s": round(time.time() - start, 3),
        "notes": list(dict.fromkeys(ctx.notes)),
    }
    rows = output.rows_written()
    path = output.finish(meta)
    print(f"[evaluate] wrote {path} ({rows} rows) in {meta['wall_s']:.1f} s", flush=True)
    return path


def _parts(ctx: Any, names: Sequence[str]) -> int:
    """(suite, seed) parts of an evaluation."""
    return len(names) * len(ctx.seeds)


PROG = "python -m deltaloco.evaluate"


def eval_overrides(argv: Sequence[str]) -> list[str]:
    """The overrides of the ``evaluate`` node (the protocol) among command-line ``argv``, relative to it."""
    out = []
    for o in argv:
        key = o.split("=", 1)[0].lstrip("+~")
        if key.startswith("evaluate."):
            out.append(o.replace("evaluate.", "", 1))
    return out


def _evaluate(cfg: DictConfig, argv: Sequence[str]) -> None:
    evaluate(
        cfg.run,
        suites=None if cfg.suites is None else [str(s) for s in cfg.suites],
        episodes=cfg.episodes,
        seeds=None if cfg.seeds is None else [int(s) for s in cfg.seeds],
        max_envs=cfg.max_envs,
        device=cfg.device,
        out=cfg.out,
        iteration=cfg.iteration,
        run_overrides=run_overrides(cfg.set),
        eval_overrides=eval_overrides(argv),
        quick=bool(cfg.quick),
        resume=bool(cfg.resume),
    )


def _figures(cfg: DictConfig, argv: Sequence[str]) -> None:
    from deltaloco.evaluation.figures import FIGURES, make_figures

    only = [str(o) for o in cfg.only]
    bad = [o for o in only if o not in FIGURES]
    if bad or not only:
        raise UsageError(f"only={only}: unknown figure(s) {bad}; valid: {list(FIGURES)}")
    paths = make_figures(
        cfg.run,
        only=only,
        out=cfg.out,
        device=cfg.device,
        iteration=cfg.iteration,
        run_overrides=run_overrides(cfg.set),
        eval_overrides=eval_overrides(argv),
    )
    for p in paths:
        print(f"[evaluate] wrote {p}")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m deltaloco.evaluate run=... [key=value ...]`` (conf/evaluate.yaml) or
    ``python -m deltaloco.evaluate figures [run=...] [key=value ...]`` (conf/evaluate_figures.yaml)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["figures"]:
        rest = argv[1:]
        return run_tool(f"{PROG} figures", "evaluate_figures", lambda c: _figures(c, rest), rest, doc=__doc__)
    return run_tool(PROG, "evaluate", lambda c: _evaluate(c, argv), argv, doc=__doc__)


if __name__ == "__main__":
    sys.exit(main())
