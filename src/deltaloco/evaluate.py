"""``python -m deltaloco.evaluate <run dir | checkpoint>``: the paper's evaluations of one checkpoint.

Writes ``<run>/evals/<UTC stamp>-<checkpoint iteration>.csv`` (schema: docs/tables.md) and a ``.json``
beside it (seeds, counts, layouts, commit, card, notes), part by part: each finished (suite, eval seed)
goes into ``<stem>.csv.partial`` at once, the same command resumes an interrupted evaluation, and a
finished file is never overwritten (:mod:`deltaloco.evaluation.output`). ``--quick`` is a one-seed check
into ``<run>/evals/quick/``. ``figures`` draws the attention figure and the terrain gallery. See
docs/evaluation.md.

    python -m deltaloco.evaluate runs/delta-26x16-standard-s0
    python -m deltaloco.evaluate runs/x --quick --device cpu
    python -m deltaloco.evaluate runs/x/checkpoints/model_29999.pt --suites training --episodes 4 --seeds 0 1
    python -m deltaloco.evaluate figures runs/delta-41x25-fine-s0 --out results/figures
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from deltaloco.config import load_eval_config, resolve_device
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


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--device", default=None, help="cpu | cuda[:k] | auto (default: conf/evaluate)")
    p.add_argument(
        "--iteration", type=int, default=None, help="checkpoint iteration of a run dir (default: latest)"
    )
    p.add_argument(
        "--set",
        dest="run_overrides",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="overrides of the run's config for the evaluation, e.g. env.episode_length_s=1.0",
    )
    p.add_argument(
        "--eval-set",
        dest="eval_overrides",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="overrides of conf/evaluate/default.yaml, e.g. suites.attention.field_start=0.5",
    )


def _eval_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m deltaloco.evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument("target", help="run directory (latest checkpoint) or checkpoints/model_<it>.pt")
    p.add_argument("--suites", nargs="+", default=None, help="training fine courses attention (default: all)")
    p.add_argument("--episodes", type=int, default=None, help="episodes per item and seed (paper: 200)")
    p.add_argument("--seeds", type=int, nargs="+", default=None, help="evaluation seeds (paper: 0 1 2 3 4)")
    p.add_argument("--max-envs", type=int, default=None, help="parallel envs per batch")
    p.add_argument(
        "--out", default=None, help="output folder (default: <run>/evals, --quick: <run>/evals/quick)"
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="a quick check: conf/evaluate quick block (1 seed x 8 episodes, 1 layout), into <run>/evals/quick",
    )
    p.add_argument(
        "--no-resume",
        dest="resume",
        action="store_false",
        help="start a new evaluation even if an unfinished one with the same settings is in the output folder",
    )
    _common(p)
    return p


def _figures_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m deltaloco.evaluate figures", description="attention figure and terrain gallery (PNG)"
    )
    p.add_argument("target", nargs="?", default=None, help="run dir or checkpoint (gallery alone: optional)")
    p.add_argument("--only", nargs="+", choices=["attention", "gallery"], default=["attention", "gallery"])
    p.add_argument("--out", default=None, help="output folder (default: results/figures)")
    _common(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv[:1] == ["figures"]:
            from deltaloco.evaluation.figures import make_figures

            a = _figures_parser().parse_args(argv[1:])
            paths = make_figures(
                a.target,
                only=a.only,
                out=a.out,
                device=a.device,
                iteration=a.iteration,
                run_overrides=a.run_overrides,
                eval_overrides=a.eval_overrides,
            )
            for p in paths:
                print(f"[evaluate] wrote {p}")
            return 0
        a = _eval_parser().parse_args(argv)
        evaluate(
            a.target,
            suites=a.suites,
            episodes=a.episodes,
            seeds=a.seeds,
            max_envs=a.max_envs,
            device=a.device,
            out=a.out,
            iteration=a.iteration,
            run_overrides=a.run_overrides,
            eval_overrides=a.eval_overrides,
            quick=a.quick,
            resume=a.resume,
        )
        return 0
    except (FileNotFoundError, ValueError) as e:
        print(f"python -m deltaloco.evaluate: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
