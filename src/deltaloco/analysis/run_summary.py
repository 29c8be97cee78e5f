"""``python -m deltaloco.analysis.run_summary run=<run dir> out=results/runs/<name>``: publish one run.

Writes, from the run directory alone (nothing is typed in): ``summary.json`` (iterations, env steps, wall
time, card, commit, final mean stage and success rate per terrain, the observation normaliser's largest
std per proprioceptive term at the latest checkpoint), a copy of ``metrics.csv`` and
``config.yaml``, and ``learning_curve.png`` (mean curriculum stage and success EMA per terrain vs
iterations and vs env steps). Refuses to overwrite an existing summary unless ``force=true``.
"""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Sequence
from pathlib import Path

import pandas as pd
from omegaconf import DictConfig

from deltaloco.analysis.runs import load_metrics
from deltaloco.cli import run_tool
from deltaloco.config import UsageError
from deltaloco.plotting import pyplot, save
from deltaloco.rundir import RECORD_FILES, RunDir, read_checkpoint


def _terrains(metrics: pd.DataFrame) -> list[str]:
    return [c.split("/", 2)[2] for c in metrics.columns if c.startswith("curriculum/stage/")]


def _last(metrics: pd.DataFrame, column: str) -> float | None:
    if column not in metrics:
        return None
    values = pd.to_numeric(metrics[column], errors="coerce").dropna()
    return None if values.empty else float(values.iloc[-1])


def normaliser_std(run_dir: Path) -> dict[str, float] | None:
    """Largest running standard deviation per proprioceptive term (``deltaloco.obs_layout``) in the actor's
    observation normaliser of the run's latest checkpoint, in the term's SI unit; None without one. A
    solver blow-up that reached the normaliser shows here as a velocity std of hundreds or thousands."""
    from deltaloco.obs_layout import PROPRIO_TERMS

    try:
        ckpt = RunDir(run_dir).checkpoint()
    except FileNotFoundError:
        return None
    state = read_checkpoint(ckpt.path)["actor_state_dict"]  # CheckpointError: one line naming the file
    var = state.get("obs_normalizer._var")
    if var is None:
        return None
    std = var.flatten().clamp(min=0.0).sqrt()
    out, start = {}, 0
    for name, n in PROPRIO_TERMS:
        out[name] = round(float(std[start : start + n].max()), 4)
        start += n
    return out


def summarise(run_dir: Path) -> dict:
    """The ``summary.json`` content of ``run_dir`` (see the module docstring)."""
    metrics = load_metrics(run_dir)
    status = RunDir(run_dir).status()
    terrains = _terrains(metrics)
    evals = [c for c in metrics.columns if c.startswith("eval_sr/")]
    wall = float(pd.to_numeric(metrics["time_iter_s"], errors="coerce").fillna(0.0).sum())
    if "time_eval_s" in metrics:
        wall += float(pd.to_numeric(metrics["time_eval_s"], errors="coerce").fillna(0.0).sum())
    return {
        "run": run_dir.name,
        "state": status.get("state"),
        "iterations": int(metrics["iteration"].max()) + 1,
        "env_steps": int(pd.to_numeric(metrics["env_steps"]).max()),
        "wall_time_s": round(wall, 1),
        "card": status.get("device_name"),
        "device": status.get("device"),
        "commit": status.get("commit"),
        "started": status.get("started"),
        "updated": status.get("updated"),
        "final_mean_stage": _last(metrics, "curriculum/mean_stage"),
        "final_stage": {t: _last(metrics, f"curriculum/stage/{t}") for t in terrains},
        "final_success_ema": {t: _last(metrics, f"curriculum/success_ema/{t}") for t in terrains},
        "final_travel_ratio": {t: _last(metrics, f"curriculum/travel_ratio/{t}") for t in terrains}
        if any(f"curriculum/travel_ratio/{t}" in metrics for t in terrains)
        else None,
        "obs_normaliser_std": normaliser_std(run_dir),
        "final_eval_sr": {c.split("/", 1)[1]: _last(metrics, c) for c in evals} or None,
        # every process that trained the run (card, commit, iterations), when status.json has them
        "segments": status.get("segments"),
        "cards": sorted({s.get("device_name") for s in status.get("segments", [])} - {None}) or None,
    }


def learning_curve(metrics: pd.DataFrame, out: Path, *, title: str, success_ratio: float = 0.8) -> Path:
    """Mean stage and success EMA per terrain vs iterations (left) and env steps (right); a third row with
    the travel ratio per terrain (displacement over expected travel of the ended episodes; the success
    rule asks for ``success_ratio`` per episode) when the run logged it, and a last row with the mean
    episode length [policy steps] and the linear-velocity tracking reward per step, which move long before
    the curriculum does."""
    plt = pyplot()

    terrains = _terrains(metrics)
    travel = [t for t in terrains if f"curriculum/travel_ratio/{t}" in metrics]
    rows = 4 if travel else 3
    fig, axes = plt.subplots(rows, 2, figsize=(13, 3.7 * rows), sharey="row")
    for col, x_key, x_label in ((0, "iteration", "iteration"), (1, "env_steps", "env steps")):
        x = pd.to_numeric(metrics[x_key])
        for t in terrains:
            axes[0, col].plot(x, metrics[f"curriculum/stage/{t}"], label=t)
            if f"curriculum/success_ema/{t}" in metrics:
                axes[1, col].plot(x, metrics[f"curriculum/success_ema/{t}"], label=t)
            if t in travel:
                ratio = pd.to_numeric(metrics[f"curriculum/travel_ratio/{t}"], errors="coerce")
                axes[2, col].plot(x, ratio, label=t)
        if travel:
            axes[2, col].axhline(success_ratio, color="k", ls=":", lw=1, label="success rule")
            # runs logged before the per-episode cap can hold solver blow-ups far above 1: off the scale
            axes[2, col].set_ylim(0.0, 1.2)
        axes[0, col].plot(x, metrics["curriculum/mean_stage"], "k--", lw=2, label="mean")
        if "episode_length" in metrics:
            axes[-1, col].plot(
                x, pd.to_numeric(metrics["episode_length"], errors="coerce"), label="episode length"
            )
        track = "Reward/lin_vel_tracking"
        if track in metrics:
            twin = axes[-1, col].twinx()
            twin.plot(x, pd.to_numeric(metrics[track], errors="coerce"), color="tab:red", label="v tracking")
            twin.set_ylabel("lin. velocity tracking reward / step", color="tab:red")
        axes[-1, col].set_xlabel(x_label)
    axes[0, 0].set_ylabel("curriculum stage (1..10)")
    axes[1, 0].set_ylabel("success rate (EMA over episodes)")
    if travel:
        axes[2, 0].set_ylabel("travel ratio (displacement / |v_cmd| t)")
    axes[-1, 0].set_ylabel("mean episode length [policy steps]")
    axes[0, 1].legend(loc="upper left", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return save(fig, out, dpi=110)


PROG = "python -m deltaloco.analysis.run_summary"


def _run_summary(cfg: DictConfig) -> None:
    run_dir, out = Path(cfg.run), Path(cfg.out)
    run = RunDir(run_dir)
    if not run.has_metrics():
        raise UsageError(f"{run_dir} is not a run directory (no metrics.csv)")
    if (out / "summary.json").exists() and not cfg.force:
        raise UsageError(f"{out}/summary.json exists; pass force=true to replace it")
    summary = summarise(run_dir)  # a checkpoint or status.json that does not load: a ValueError, one line
    out.mkdir(parents=True, exist_ok=True)
    if cfg.command:
        summary["command"] = str(cfg.command)
    for name in RECORD_FILES:
        if (run_dir / name).is_file():
            shutil.copyfile(run_dir / name, out / name)
    metrics = load_metrics(run_dir)
    title = f"{summary['run']} on {summary['card']} (commit {str(summary['commit'])[:10]})"
    ratio = 0.8
    if run.is_run():
        from omegaconf import OmegaConf

        ratio = float(OmegaConf.select(run.config(), "curriculum.success_ratio", default=0.8))
    learning_curve(metrics, out / "learning_curve.png", title=title, success_ratio=ratio)
    text = json.dumps(
        summary, indent=2, default=lambda v: None if isinstance(v, float) and math.isnan(v) else v
    )
    (out / "summary.json").write_text(text + "\n")
    print(f"run_summary: wrote {out}/summary.json, metrics.csv, learning_curve.png")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m deltaloco.analysis.run_summary run=... out=...`` (conf/analysis/run_summary.yaml)."""
    return run_tool(PROG, "analysis/run_summary", _run_summary, argv, doc=__doc__)


if __name__ == "__main__":
    raise SystemExit(main())
