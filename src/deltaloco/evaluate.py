"""``python -m deltaloco.evaluate <run dir | checkpoint>``: the paper's evaluations of one checkpoint.

Writes ``<run>/evals/<UTC stamp>-<checkpoint iteration>.csv`` (schema: docs/tables.md) and a ``.json``
beside it (seeds, counts, commit, card, notes); an existing file is never overwritten. ``figures`` draws
the attention figure and the terrain gallery. See docs/evaluation.md.

    python -m deltaloco.evaluate runs/delta-26x16-standard-s0
    python -m deltaloco.evaluate runs/x/checkpoints/model_29999.pt --suites training --episodes 4 --seeds 0 1
    python -m deltaloco.evaluate figures runs/delta-41x25-fine-s0 --out results/figures
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from deltaloco.analysis.runs import EVALS_OPTIONAL, EVALS_REQUIRED
from deltaloco.config import load_eval_config, resolve_device
from deltaloco.rundir import load_run_config, read_checkpoint

__all__ = ["evaluate", "load_eval_config", "load_run_config", "main"]

# The evals CSV schema belongs to the tables (deltaloco.analysis.runs); written in this order.
EVAL_COLUMNS = EVALS_REQUIRED + EVALS_OPTIONAL


def new_output_path(out_dir: Path, iteration: int, suffix: str = ".csv") -> Path:
    """``out_dir/<UTC stamp>-<iteration><suffix>``; if taken, ``..._1``, ``_2``... (they sort after it)."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    path, k = out_dir / f"{stamp}-{iteration}{suffix}", 1
    while path.exists():
        path, k = out_dir / f"{stamp}-{iteration}_{k}{suffix}", k + 1
    return path


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def write_rows(path: Path, rows: Sequence[dict]) -> Path:
    """Write evals rows (docs/tables.md columns) to a *new* file; FileExistsError if it exists."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(EVAL_COLUMNS)
    for r in rows:
        w.writerow([_cell(r[c]) for c in EVAL_COLUMNS])
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "x") as f:  # exclusive: an earlier evaluation is never overwritten
        f.write(buf.getvalue())
    return path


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
) -> Path:
    """Evaluate a checkpoint and write the evals CSV (+ JSON); returns the CSV path.

    ``None`` arguments take their value from ``conf/evaluate/default.yaml``. Raises FileNotFoundError
    for a missing run directory / checkpoint and ValueError for bad options.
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
    ctx = EvalContext(
        cfg=cfg,
        checkpoint=ref,
        device=dev,
        seeds=list(seeds) if seeds is not None else list(ecfg.seeds),
        episodes=int(episodes if episodes is not None else ecfg.episodes),
        max_envs=int(max_envs if max_envs is not None else ecfg.max_envs),
        print_every=int(ecfg.print_every),
    )
    out_dir = Path(out) if out is not None else ref.run_dir / "evals"
    print(
        f"[evaluate] {ref.path} (iteration {ref.iteration}) on {dev}: suites {names}, seeds {ctx.seeds}, "
        f"{ctx.episodes} episodes per item and seed",
        flush=True,
    )
    start = time.time()
    rows = run_suites(ctx, suite_objs)
    path = write_rows(new_output_path(out_dir, ref.iteration), rows)
    meta = {
        "checkpoint": str(ref.path),
        "checkpoint_iteration": ref.iteration,
        "run_dir": str(ref.run_dir),
        "suites": names,
        "seeds": ctx.seeds,
        "episodes_per_seed": ctx.episodes,
        "device": dev,
        "device_name": device_name(dev),
        "commit": git_commit(),
        "date": utc_now(),
        "wall_s": round(time.time() - start, 3),
        "run_overrides": list(run_overrides),
        "eval_overrides": list(eval_overrides),
        "suite_config": {n: OmegaConf.to_container(ecfg.suites[n], resolve=True) for n in names},
        "notes": ctx.notes,
    }
    with open(path.with_suffix(".json"), "x") as f:
        json.dump(meta, f, indent=2)
    print(f"[evaluate] wrote {path} ({len(rows)} rows) in {meta['wall_s']:.1f} s", flush=True)
    return path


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
    p.add_argument("--out", default=None, help="output folder (default: <run>/evals)")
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
        )
        return 0
    except (FileNotFoundError, ValueError) as e:
        print(f"python -m deltaloco.evaluate: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
