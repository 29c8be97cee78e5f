"""Overlay the learning curves of several runs (an experiment's arms) in one PNG and one table.

    python -m deltaloco.analysis.compare runs=[RUN,...] [labels=[NAME,...]] out=compare.png
        [x=iteration|env_steps] [smooth=10] [window=50] [at=START:END [arms=[ARM,...]]]

A RUN is a run directory or a published results directory (anything holding ``metrics.csv``). Per run
and iteration the curves are: the curriculum's mean stage, the mean over terrains of the success EMA and
of the travel ratio (displacement / commanded distance), the mean episode length [policy steps] and the
base/thigh-contact failure rate (failures per env step). ``smooth`` is a trailing rolling mean over that
many iterations (plotting only). The table beside the PNG (``<out>.md`` and ``<out>.csv``) gives every
curve's unsmoothed mean over consecutive ``window``-iteration windows, so that arms are compared at the
same iterations.

``at=START:END`` compares the runs over iterations ``START <= iteration < END`` (every run must have
logged all of them): ``<out>_at_START-END.md``/``.csv`` give each run's mean of every curve there, then
per arm (``arms``, one per run, e.g. the encoder; default: one arm per run) the mean ± sample std over its
runs (seeds), and with exactly two arms Welch's t, its degrees of freedom and the two-sided p per curve.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd
from omegaconf import DictConfig, ListConfig

from deltaloco.analysis.aggregate import seed_stats, welch
from deltaloco.cli import run_tool
from deltaloco.config import UsageError
from deltaloco.plotting import pyplot, save
from deltaloco.rundir import RunDir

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
    rd = RunDir(run)
    if not rd.has_metrics():
        raise FileNotFoundError(f"no metrics.csv in {run} (give run directories or published results dirs)")
    return curves(rd.read_metrics())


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


def fmt(v: float) -> str:
    """3 decimals, or 3 significant digits below 0.01 (failure rates per env step are ~1e-3)."""
    return f"{v:.3g}" if 0 < abs(v) < 0.01 else f"{v:.3f}"


def to_markdown(table: pd.DataFrame) -> str:
    """A pipe table of :func:`window_table` (:func:`fmt`; a curve the run did not log shows "—")."""
    head = "| " + " | ".join(table.columns) + " |"
    rule = "| " + " | ".join("---" for _ in table.columns) + " |"
    lines = [head, rule]
    for row in table.itertuples(index=False):
        cells = []
        for v in row:
            if isinstance(v, float):
                cells.append("—" if v != v else fmt(v))
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def parse_span(text: str) -> tuple[int, int]:
    """``"START:END"`` -> ``(START, END)`` with ``0 <= START < END`` (iterations, END exclusive)."""
    try:
        start, end = (int(v) for v in text.split(":"))
    except ValueError:
        raise ValueError(f"--at takes START:END (iterations, END exclusive), got {text!r}") from None
    if not 0 <= start < end:
        raise ValueError(f"--at needs 0 <= START < END, got {start}:{end}")
    return start, end


def span_means(runs: dict[str, pd.DataFrame], arms: Sequence[str], start: int, end: int) -> pd.DataFrame:
    """Rows ``run, arm`` (one arm per run): each curve's mean over iterations ``[start, end)``; a run that
    did not log every one of them is an error naming the run and the iterations it has."""
    if len(arms) != len(runs):
        raise ValueError(f"{len(arms)} arms for {len(runs)} runs: give one per run")
    rows = []
    for (label, df), arm in zip(runs.items(), arms):
        part = df[(df["iteration"] >= start) & (df["iteration"] < end)]
        if part["iteration"].nunique() != end - start:
            have = f"{int(df['iteration'].min())}..{int(df['iteration'].max())}" if len(df) else "none"
            raise ValueError(
                f"run {label!r} logged {part['iteration'].nunique()} of the {end - start} iterations "
                f"{start}..{end - 1} (it has iterations {have}): choose a span every run covers"
            )
        rows.append({"run": label, "arm": arm, **part[list(CURVES)].mean().to_dict()})
    return pd.DataFrame(rows)


def arm_table(means: pd.DataFrame) -> pd.DataFrame:
    """From :func:`span_means` rows: rows per arm (first-seen order) then, with exactly two arms, ``welch t``/
    ``welch df``/``welch p``:
    columns ``n`` and, per curve, ``mean ± std`` over the arm's runs (std with ddof=1, "—" for n=1)."""
    by_arm = {a: means[means["arm"] == a] for a in dict.fromkeys(means["arm"])}
    rows = []
    for arm, part in by_arm.items():
        row = {"arm": arm, "n": str(len(part))}
        for key in CURVES:
            st = seed_stats(part[key])
            row[key] = "—" if st.n == 0 else fmt(st.mean) + ("" if st.n < 2 else f" ± {fmt(st.std)}")
        rows.append(row)
    if len(by_arm) == 2:
        (na, a), (nb, b) = by_arm.items()
        tests = {key: welch(a[key], b[key]) for key in CURVES}
        for field, spec in (("t", "{:.2f}"), ("df", "{:.1f}"), ("p", "{:.3f}")):
            row = {"arm": f"welch {field} ({na} - {nb})" if field == "t" else f"welch {field}", "n": ""}
            for key, w in tests.items():
                v = getattr(w, field)
                row[key] = "—" if v != v else spec.format(v)
            rows.append(row)
    return pd.DataFrame(rows)


def plot(runs: dict[str, pd.DataFrame], out: Path, *, x: str = "iteration", smooth: int = 1) -> Path:
    """One panel per curve, one line per run; writes ``out`` (PNG)."""
    plt = pyplot()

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
    return save(fig, out, dpi=110)


PROG = "python -m deltaloco.analysis.compare"


def _names(value: object, key: str) -> list[str] | None:
    if value is None:
        return None
    if isinstance(value, str) or not isinstance(value, Sequence | ListConfig):
        raise UsageError(f"{key} must be a list, e.g. {key}=[a,b], got {value!r}")
    return [str(v) for v in value]


def _compare(cfg: DictConfig) -> None:
    paths = [Path(r) for r in _names(cfg.runs, "runs") or []]
    if not paths:
        raise UsageError("runs=[...] names no run")
    labels = _names(cfg.labels, "labels") or [r.name for r in paths]
    if len(labels) != len(paths):
        raise UsageError(f"{len(labels)} labels for {len(paths)} runs: give one per run or none")
    if len(set(labels)) != len(labels):
        raise UsageError(f"labels must differ, got {labels}")
    arms = _names(cfg.arms, "arms") or labels
    if len(arms) != len(paths):
        raise UsageError(f"{len(arms)} arms for {len(paths)} runs: give one per run or none")
    span = parse_span(str(cfg.at)) if cfg.at is not None else None
    runs = {label: load(run) for label, run in zip(labels, paths)}  # FileNotFoundError names the run
    out = Path(cfg.out)
    png = plot(runs, out, x=str(cfg.x), smooth=int(cfg.smooth))
    table = window_table(runs, int(cfg.window))
    table.to_csv(out.with_suffix(".csv"), index=False)
    out.with_suffix(".md").write_text(to_markdown(table))
    print(f"compare: wrote {png}, {out.with_suffix('.md')}, {out.with_suffix('.csv')}")
    if span is not None:
        means = span_means(runs, arms, *span)
        stem = out.with_name(f"{out.stem}_at_{span[0]}-{span[1]}")
        means.to_csv(stem.with_suffix(".csv"), index=False)
        arms_md = to_markdown(arm_table(means))
        head = f"Iterations {span[0]}..{span[1] - 1}: mean per run, then mean ± std over each arm's runs.\n\n"
        stem.with_suffix(".md").write_text(head + to_markdown(means) + "\n" + arms_md)
        print(arms_md, end="")
        print(f"compare: wrote {stem.with_suffix('.md')}, {stem.with_suffix('.csv')}")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m deltaloco.analysis.compare runs=[...] out=... [key=value ...]`` (conf/analysis/compare.yaml)."""
    return run_tool(PROG, "analysis/compare", _compare, argv, doc=__doc__)


if __name__ == "__main__":
    raise SystemExit(main())
