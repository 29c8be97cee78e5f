"""Learning curves, one line per encoder (mean over seeds, band ± one sample std where >= 2 seeds have that
iteration; the mean is solid where every seed has the iteration and dashed where fewer do, so a mean that
is one long seed's curve is not read as n seeds'), one PNG per (map size, curriculum) group of runs:

- ``learning_curves_<map>_<curriculum>.png``: the in-training evaluations' mean stage-10 SR over the
  training terrains (the paper's success rate) vs iteration and, in a second panel, vs env steps (runs of
  other env counts or rollouts compare there; the paper's iterations to 90 % marked as env steps under
  :data:`~deltaloco.analysis.paper.PAPER_ENV_STEPS_PER_ITERATION`), with the numbers of each panel in
  ``.csv`` and ``_env_steps.csv``;
- ``training_curves_<map>_<curriculum>.{png,csv}``: what the training itself logs every iteration, the
  curriculum's mean stage and the success EMA (mean over terrains), which move long before a policy
  passes any stage-10 course.

A line whose seeds differ in more than their seed (a mixed config, as the tables footnote it) is marked
``[k]`` in the legend, with the differences written under the figure and in the CSV's ``note`` column.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import pandas as pd

from deltaloco.analysis import aggregate as agg
from deltaloco.analysis import compare, paper
from deltaloco.analysis.catalog import label_order
from deltaloco.analysis.runs import Run, RunSet, describe_differences
from deltaloco.plotting import pyplot, save

# The per-iteration training curves drawn by training_curves: (compare.curves column, axis label, the
# curve's range, to which the ± std band is clipped).
TRAINING_PANELS = (
    ("mean_stage", "curriculum stage", (1.0, 10.0)),
    ("success_ema", "training success rate (EMA)", (0.0, 1.0)),
)


def _seed_stats(frames: list[pd.DataFrame], column: str, x: str = "iteration") -> pd.DataFrame:
    """Per value of ``x`` over one frame per seed: ``mean``, ``std`` (sample, NaN below 2 seeds) and ``n``
    of the finite values of ``column``. Columns ``<x>, mean, std, n``; sorted by ``x``."""
    frames = [f[[x, column]].dropna() for f in frames]
    frames = [f for f in frames if not f.empty]
    if not frames:
        return pd.DataFrame(columns=[x, "mean", "std", "n"])
    g = pd.concat(frames, ignore_index=True).groupby(x)[column]
    out = pd.DataFrame({"mean": g.mean(), "std": g.std(ddof=1), "n": g.count()}).reset_index()
    return out.sort_values(x).reset_index(drop=True)


def _eval_curves(runs: list[Run]) -> list[pd.DataFrame]:
    """One frame per run: its in-training evaluations' ``iteration, mean_sr`` with ``mean_sr`` in %."""
    return [agg.eval_curve(run.metrics).assign(mean_sr=lambda d: d["mean_sr"] * 100.0) for run in runs]


def _with_env_steps(run: Run, curve: pd.DataFrame) -> pd.DataFrame:
    """``curve`` (iterations trained) with ``env_steps_M``: the env steps [M] logged with each iteration
    (NaN where not logged)."""
    steps = agg.env_steps_by_iteration(run.metrics) / 1e6
    return curve.assign(env_steps_M=curve["iteration"].map(steps).astype(float))


def curve_stats(runs: list[Run]) -> pd.DataFrame:
    """Per iteration: ``mean``, ``std`` (sample, NaN below 2 seeds) and ``n`` of the seeds' mean
    stage-10 SR [%]. Columns ``iteration, mean, std, n``; iterations sorted."""
    return _seed_stats(_eval_curves(runs), "mean_sr")


def training_stats(runs: list[Run], column: str) -> pd.DataFrame:
    """:func:`curve_stats` of a per-iteration training curve: ``column`` is one of
    :data:`compare.CURVES` (``mean_stage``: stage 1..10; ``success_ema``: a fraction)."""
    if column not in compare.CURVES:
        raise ValueError(f"unknown training curve {column!r}; valid: {', '.join(compare.CURVES)}")
    return _seed_stats([compare.curves(run.metrics) for run in runs], column)


def _group(runset: RunSet) -> dict[tuple[str, str], dict[str, list[Run]]]:
    groups: dict[tuple[str, str], dict[str, list[Run]]] = defaultdict(lambda: defaultdict(list))
    for r in runset.runs:
        groups[(r.map_tag, r.curriculum)][r.encoder].append(r)
    return groups


def _order_key(label: str) -> tuple[int, str]:
    """The tables' encoder order first (:func:`~deltaloco.analysis.catalog.label_order`); any other
    label after, alphabetically."""
    order = label_order()
    return (order.index(label), "") if label in order else (len(order), label)


def _color(encoder: str) -> str:
    """A fixed colour per encoder, so the same encoder looks the same in every figure."""
    return f"C{_order_key(encoder)[0] % 10}"


def seed_coverage(st: pd.DataFrame, seeds: int) -> tuple[pd.Series, pd.Series]:
    """Split a :func:`_seed_stats` ``mean`` into the part over all ``seeds`` and the part over fewer (where
    some seed's run has ended or not yet logged), NaN elsewhere. The partial part also keeps the
    full-coverage points next to it, so the two lines join. Returns ``(full, partial)``, indexed as ``st``."""
    full_mask = st["n"] >= seeds
    near = full_mask & (~full_mask.shift(1, fill_value=True) | ~full_mask.shift(-1, fill_value=True))
    return st["mean"].where(full_mask), st["mean"].where(~full_mask | near)


def _band(
    ax, st: pd.DataFrame, color: str, label: str, lo: float, hi: float, seeds: int, x: str = "iteration"
) -> bool:
    """One encoder's mean line and ± std band (clipped to [lo, hi]) on ``ax``: solid where all ``seeds``
    have the ``x`` value, dashed where fewer do. Returns whether a dashed part was drawn."""
    full, partial = seed_coverage(st, seeds)
    dashed = bool((st["n"] < seeds).any())
    if full.notna().any():
        ax.plot(st[x], full, color=color, label=label)
        label = None
    if dashed:
        ax.plot(st[x], partial, color=color, linestyle="--", label=label)
    band = st.dropna(subset=["std"])
    ax.fill_between(
        band[x],
        (band["mean"] - band["std"]).clip(lower=lo),
        (band["mean"] + band["std"]).clip(upper=hi),
        color=color,
        alpha=0.2,
        linewidth=0,
    )
    return dashed


def _thin(ax, frames: list[pd.DataFrame], column: str, color: str, x: str = "iteration") -> None:
    """Each seed's ``column`` as a thin line when there are several, so a seed that ends early shows."""
    if len(frames) > 1:
        for f in frames:
            ax.plot(f[x], f[column], color=color, linewidth=0.5, alpha=0.4)


def _write_csv(table: pd.DataFrame, stem: Path) -> Path:
    path = stem.with_suffix(".csv")
    table.to_csv(path, index=False, float_format="%.6g")
    return path


def _legend(ax, dashed: bool, loc: str) -> None:
    """The encoders' legend, with a grey dashed entry explaining the dashed parts when there are any."""
    handles, labels = ax.get_legend_handles_labels()
    if dashed:
        (proxy,) = ax.plot([], [], color="grey", linestyle="--")
        handles.append(proxy)
        labels.append("dashed: over fewer seeds than n")
    ax.legend(handles, labels, loc=loc, fontsize="small")


class _Notes:
    """Numbered notes of one figure: the mixed-config differences of each line that has them."""

    def __init__(self) -> None:
        self.texts: list[str] = []  # numbered from 1, in the order the lines are labelled
        self.note: dict[str, str] = {}  # encoder -> its seeds' mixed-config description, "" if none

    def label(self, encoder: str, runs: list[Run]) -> str:
        """Legend label ``"<encoder> (n=<seeds>)"``, with `` [k]`` when the seeds are a mixed config
        (whose description is then numbered and kept in :attr:`note`)."""
        text = self.note[encoder] = describe_differences(runs) or ""
        if text and text not in self.texts:
            self.texts.append(text)
        mark = f" [{self.texts.index(text) + 1}]" if text else ""
        return f"{encoder} (n={len(runs)}){mark}"

    def draw(self, fig) -> None:
        """Write the notes under the figure, keeping room for them below the axes."""
        if not self.texts:
            return
        lines = [f"[{i}] {t}" for i, t in enumerate(self.texts, 1)]
        frac = min(0.4, 0.045 * len(lines) + 0.02)
        fig.get_layout_engine().set(rect=(0.0, frac, 1.0, 1.0 - frac))
        fig.text(0.01, 0.01, "\n".join(lines), fontsize=5.5, va="bottom", ha="left", wrap=True)


def learning_curves(runset: RunSet, out_dir: Path) -> list[Path]:
    """Write ``learning_curves_<map>_<curriculum>.png`` (SR vs iteration, and vs env steps [M]) and the
    plotted numbers beside it as ``.csv`` (``encoder, iteration, mean, std, n, note``) and
    ``_env_steps.csv`` (``encoder, env_steps_M, mean, std, n, note``) into ``out_dir``; returns the paths.
    As in :func:`training_curves`, several seeds are each drawn thin and the mean is dashed where fewer
    than all of them have the iteration (on the env-step axis: the same env-step count, so seeds of other
    env counts or rollouts show as separate dashed points). The env-step panel marks, per encoder the paper
    reports, its iterations to 90 % as env steps (:data:`paper.PAPER_ENV_STEPS_PER_ITERATION`, assumed)
    where that lies within 3x the panel's range."""
    plt = pyplot()
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for (map_tag, curriculum), by_enc in sorted(_group(runset).items()):
        fig, (ax, ax_steps) = plt.subplots(1, 2, figsize=(10.0, 3.8), dpi=150, layout="constrained")
        notes = _Notes()
        rows, step_rows, dashed = [], [], False
        for enc in sorted(by_enc, key=_order_key):
            runs, frames = by_enc[enc], _eval_curves(by_enc[enc])
            st = _seed_stats(frames, "mean_sr")
            if st.empty:
                continue
            color, label = _color(enc), notes.label(enc, runs)
            dashed |= _band(ax, st, color, label, 0.0, 100.0, len(runs))
            _thin(ax, frames, "mean_sr", color)
            rows.append(st.assign(encoder=enc, note=notes.note[enc]))
            by_steps = [_with_env_steps(r, f) for r, f in zip(runs, frames, strict=True)]
            st_steps = _seed_stats(by_steps, "mean_sr", x="env_steps_M")
            if not st_steps.empty:
                dashed |= _band(ax_steps, st_steps, color, label, 0.0, 100.0, len(runs), x="env_steps_M")
                _thin(ax_steps, by_steps, "mean_sr", color, x="env_steps_M")
                step_rows.append(st_steps.assign(encoder=enc, note=notes.note[enc]))
        if not rows:
            plt.close(fig)
            continue
        reach = max((float(r["env_steps_M"].max()) for r in step_rows), default=0.0)
        for enc, value in paper.SIM_STEPS_TO_90.items():
            if value.mean is not None and enc in by_enc and value.mean <= 3 * reach:
                ax_steps.axvline(value.mean, color=_color(enc), linestyle=":", linewidth=0.8)
        for a, xlabel in ((ax, "iteration"), (ax_steps, "env steps (M)")):
            a.axhline(paper.SR_THRESHOLD * 100, color="grey", linestyle=":", linewidth=0.8)
            a.set_xlabel(xlabel)
            a.set_ylabel("mean stage-10 SR (%)")
            a.set_ylim(0, 100)
            a.grid(alpha=0.3)
        marks = ", ".join(
            f"{enc} {v.mean:,.0f} M" for enc, v in paper.SIM_STEPS_TO_90.items() if v.mean is not None
        )
        ax_steps.set_title(
            f"paper's 90 % at {marks} (assumed {paper.PAPER_ENV_STEPS_PER_ITERATION:,} steps/iteration)",
            fontsize="small",
        )
        fig.suptitle(f"Learning curves, map {map_tag}, curriculum {curriculum}")
        _legend(ax, dashed, "upper left")
        notes.draw(fig)
        stem = out_dir / f"learning_curves_{map_tag}_{curriculum}"
        paths.append(save(fig, stem.with_suffix(".png")))
        table = pd.concat(rows, ignore_index=True)[["encoder", "iteration", "mean", "std", "n", "note"]]
        paths.append(_write_csv(table, stem))
        if step_rows:
            steps = pd.concat(step_rows, ignore_index=True)
            columns = ["encoder", "env_steps_M", "mean", "std", "n", "note"]
            paths.append(_write_csv(steps[columns], stem.with_name(stem.name + "_env_steps")))
    return paths


def training_curves(runset: RunSet, out_dir: Path) -> list[Path]:
    """Write ``training_curves_<map>_<curriculum>.png`` (one panel per :data:`TRAINING_PANELS` curve) and
    the plotted numbers beside it as ``.csv`` (``encoder, curve, iteration, mean, std, n, note``; ``note``
    is the line's mixed-config description, empty when its seeds differ only in seed) into
    ``out_dir``; returns the paths. Where an encoder has several seeds each is also drawn as a thin line
    (the mean is over the seeds present, so it jumps where one ends, and is dashed from there). A group
    none of whose runs logged the curriculum is skipped."""
    plt = pyplot()
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for (map_tag, curriculum), by_enc in sorted(_group(runset).items()):
        per_run = {
            enc: [compare.curves(r.metrics) for r in by_enc[enc]] for enc in sorted(by_enc, key=_order_key)
        }
        stats = {
            enc: [_seed_stats(curves, col) for col, _, _ in TRAINING_PANELS]
            for enc, curves in per_run.items()
        }
        if all(st.empty for per_enc in stats.values() for st in per_enc):
            continue
        fig, axes = plt.subplots(1, len(TRAINING_PANELS), figsize=(10.0, 3.8), dpi=150, layout="constrained")
        notes = _Notes()
        labels = {enc: notes.label(enc, by_enc[enc]) for enc in stats}
        dashed = False
        for k, ((col, label, (lo, hi)), ax) in enumerate(zip(TRAINING_PANELS, axes, strict=True)):
            for enc, per_enc in stats.items():
                if per_enc[k].empty:
                    continue
                dashed |= _band(ax, per_enc[k], _color(enc), labels[enc], lo, hi, len(per_run[enc]))
                _thin(ax, per_run[enc], col, _color(enc))
            ax.ticklabel_format(axis="y", useOffset=False)
            ax.set_xlabel("iteration")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        _legend(axes[0], dashed, "upper left")
        fig.suptitle(f"Training curves (mean over terrains), map {map_tag}, curriculum {curriculum}")
        notes.draw(fig)
        stem = out_dir / f"training_curves_{map_tag}_{curriculum}"
        paths.append(save(fig, stem.with_suffix(".png")))
        rows = [
            st.assign(encoder=enc, curve=col, note=notes.note[enc])
            for enc, per_enc in stats.items()
            for (col, _, _), st in zip(TRAINING_PANELS, per_enc, strict=True)
            if not st.empty
        ]
        table = pd.concat(rows, ignore_index=True)[
            ["encoder", "curve", "iteration", "mean", "std", "n", "note"]
        ]
        paths.append(_write_csv(table, stem))
    return paths
