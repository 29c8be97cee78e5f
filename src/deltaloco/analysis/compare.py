"""Overlay the learning curves of several runs (an experiment's arms) in one PNG and one table.

    python -m deltaloco.analysis.compare RUN [RUN ...] [--label NAME ...] --out compare.png
        [--x iteration|env_steps] [--smooth 10] [--window 50]

A RUN is a run directory or a published results directory (anything holding ``metrics.csv``). Per run
and iteration the curves are: the curriculum's mean stage, the mean over terrains of the success EMA and
of the travel ratio (displacement / commanded distance), the mean episode length [policy steps] and the
base/thigh-contact failure rate (failures per env step). ``--smooth`` is a trailing rolling mean over that
many iterations (plotting only). The table beside the PNG (``<out>.md`` and ``<out>.csv``) gives every
curve's unsmoothed mean over consecutive ``--window``-iteration windows, so that arms are compared at the
same iterations.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

CURVES = {
    "mean_stage": "curriculum stage (mean over terrains)",
    "success_ema": "success rate (EMA, mean over terrains)",
    "travel_ratio": "travel ratio (mean over terrains)",
    "episode_length": "episode length [policy steps]",
    "contact_failures": "base/thigh-contact failures per env step",
}
X_AXES = ("iteration", "env_steps")


def _mean_of(metrics: pd.DataFrame, prefix: str) -> pd.Series | None:
    cols = [c for c in metrics.columns if c.startswith(prefix)]
    return metrics[cols].mean(axis=1, skipna=True) if cols else None


def curves(metrics: pd.DataFrame) -> pd.DataFrame:
    """The :data:`CURVES` of one run's ``metrics.csv`` rows, with ``iteration`` and ``env_steps``; a curve
    the run did not log is NaN throughout."""
    out = pd.DataFrame({x: metrics[x] for x in X_AXES if x in metrics.columns})
    stage = metrics.get("curriculum/mean_stage")
    out["mean_stage"] = stage if stage is not None else _mean_of(metrics, "curriculum/stage/")
    out["success_ema"] = _mean_of(metrics, "curriculum/success_ema/")
    out["travel_ratio"] = _mean_of(metrics, "curriculum/travel_ratio/")
    out["episode_length"] = metrics.get("episode_length")
    out["contact_failures"] = metrics.get("Termination/base_or_thigh_contact")
    return out.astype(float)


def load(run: Path) -> pd.DataFrame:
    """:func:`curves` of ``run/metrics.csv``; a clear error if the run has none."""
    path = Path(run) / "metrics.csv"
    if not path.is_file():
        raise FileNotFoundError(f"no metrics.csv in {run} (give run directories or published results dirs)")
    return curves(pd.read_csv(path))


def window_table(runs: dict[str, pd.DataFrame], window: int) -> pd.DataFrame:
    """Rows ``(run, first_iteration)``: each curve's mean over iterations ``[k*window, (k+1)*window)``."""
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    rows = []
    for label, df in runs.items():
        grouped = df.groupby((df["iteration"] // window) * window)
        means = grouped[list(CURVES)].mean()
        for start, row in means.iterrows():
            rows.append({"run": label, "first_iteration": int(start), **row.to_dict()})
    return pd.DataFrame(rows)


def to_markdown(table: pd.DataFrame) -> str:
    """A pipe table of :func:`window_table` (3 decimals; a curve the run did not log shows "—")."""
    head = "| " + " | ".join(table.columns) + " |"
    rule = "| " + " | ".join("---" for _ in table.columns) + " |"
    lines = [head, rule]
    for row in table.itertuples(index=False):
        cells = []
        for v in row:
            if isinstance(v, float):
                cells.append("—" if v != v else f"{v:.3f}")
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(runs: dict[str, pd.DataFrame], out: Path, *, x: str = "iteration", smooth: int = 1) -> Path:
    """One panel per curve, one line per run; writes ``out`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if x not in X_AXES:
        raise ValueError(f"unknown x axis {x!r}; valid: {list(X_AXES)}")
    if smooth < 1:
        raise ValueError(f"smooth must be >= 1, got {smooth}")
    fig, axes = plt.subplots(len(CURVES), 1, figsize=(8, 2.4 * len(CURVES)), sharex=True)
    for ax, (key, title) in zip(axes, CURVES.items()):
        for label, df in runs.items():
            ax.plot(df[x], df[key].rolling(smooth, min_periods=1).mean(), label=label, lw=1.2)
        ax.set_ylabel(title, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel(x.replace("_", " "))
    if smooth > 1:
        fig.suptitle(f"trailing mean over {smooth} iterations", fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m deltaloco.analysis.compare", description=__doc__.split("\n")[0]
    )
    p.add_argument("runs", nargs="+", type=Path, help="run directories (or results dirs with metrics.csv)")
    p.add_argument("--label", action="append", default=None, help="one per run (default: directory names)")
    p.add_argument("--out", type=Path, required=True, help="PNG to write (a .md and .csv go beside it)")
    p.add_argument("--x", choices=X_AXES, default="iteration")
    p.add_argument("--smooth", type=int, default=10)
    p.add_argument("--window", type=int, default=50)
    args = p.parse_args(argv)
    labels = args.label or [r.name for r in args.runs]
    if len(labels) != len(args.runs):
        p.error(f"{len(labels)} --label for {len(args.runs)} runs: give one per run or none")
    if len(set(labels)) != len(labels):
        p.error(f"labels must differ, got {labels}")
    try:
        runs = {label: load(run) for label, run in zip(labels, args.runs)}
    except FileNotFoundError as e:  # load's message names the run: a usage error, not a traceback
        p.error(str(e))
    png = plot(runs, args.out, x=args.x, smooth=args.smooth)
    table = window_table(runs, args.window)
    table.to_csv(args.out.with_suffix(".csv"), index=False)
    args.out.with_suffix(".md").write_text(to_markdown(table))
    print(f"compare: wrote {png}, {args.out.with_suffix('.md')}, {args.out.with_suffix('.csv')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
