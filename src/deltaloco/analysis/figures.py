"""Learning curves: mean stage-10 SR over the training terrains vs iteration, one line per encoder
(mean over seeds, band ± one sample std where >= 2 seeds evaluated that iteration), one PNG per
(map size, curriculum) group of runs."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import pandas as pd

from deltaloco.analysis import aggregate as agg
from deltaloco.analysis import paper
from deltaloco.analysis.runs import Run, RunSet

# Paper row order first; anything else after, alphabetically.
_ORDER = ("MLP", "AME", "DELTA", "w/o Scout", "w/o Adapt. Patch", "Fixed Sampling")


def curve_stats(runs: list[Run]) -> pd.DataFrame:
    """Per iteration: ``mean``, ``std`` (sample, NaN below 2 seeds) and ``n`` of the seeds' mean
    stage-10 SR [%]. Columns ``iteration, mean, std, n``; iterations sorted."""
    frames = []
    for i, run in enumerate(runs):
        c = agg.eval_curve(run.metrics)
        frames.append(c.assign(seed=i))
    if not frames:
        return pd.DataFrame(columns=["iteration", "mean", "std", "n"])
    df = pd.concat(frames, ignore_index=True)
    df["mean_sr"] *= 100.0
    g = df.groupby("iteration")["mean_sr"]
    out = pd.DataFrame({"mean": g.mean(), "std": g.std(ddof=1), "n": g.count()}).reset_index()
    return out.sort_values("iteration").reset_index(drop=True)


def _group(runset: RunSet) -> dict[tuple[str, str], dict[str, list[Run]]]:
    groups: dict[tuple[str, str], dict[str, list[Run]]] = defaultdict(lambda: defaultdict(list))
    for r in runset.runs:
        groups[(r.map_tag, r.curriculum)][r.encoder].append(r)
    return groups


def _order_key(label: str) -> tuple[int, str]:
    return (_ORDER.index(label), "") if label in _ORDER else (len(_ORDER), label)


def learning_curves(runset: RunSet, out_dir: Path) -> list[Path]:
    """Write ``learning_curves_<map>_<curriculum>.png`` into ``out_dir``; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for (map_tag, curriculum), by_enc in sorted(_group(runset).items()):
        fig, ax = plt.subplots(figsize=(6.0, 3.6), dpi=150)
        drawn = 0
        for enc in sorted(by_enc, key=_order_key):
            st = curve_stats(by_enc[enc])
            if st.empty:
                continue
            # A fixed colour per encoder, so the same encoder looks the same in every figure.
            color = f"C{_order_key(enc)[0] % 10}"
            ax.plot(st["iteration"], st["mean"], color=color, label=f"{enc} (n={len(by_enc[enc])})")
            band = st.dropna(subset=["std"])
            ax.fill_between(
                band["iteration"],
                (band["mean"] - band["std"]).clip(lower=0.0),
                (band["mean"] + band["std"]).clip(upper=100.0),
                color=color,
                alpha=0.2,
                linewidth=0,
            )
            drawn += 1
        if not drawn:
            plt.close(fig)
            continue
        ax.axhline(paper.SR_THRESHOLD * 100, color="grey", linestyle="--", linewidth=0.8)
        ax.set_xlabel("iteration")
        ax.set_ylabel("mean stage-10 SR (%)")
        ax.set_ylim(0, 100)
        ax.set_title(f"Learning curves, map {map_tag}, curriculum {curriculum}")
        ax.legend(loc="lower right", fontsize="small")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        path = out_dir / f"learning_curves_{map_tag}_{curriculum}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths
