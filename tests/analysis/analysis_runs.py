"""Builders of small constructed run directories (the schema of docs/tables.md) for the analysis tests.

The numbers written here are hand-picked test inputs for the aggregation rules, not results.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd
from omegaconf import OmegaConf

from deltaloco.analysis import paper
from deltaloco.config import compose


@functools.cache
def _composed(encoder: str, map_option: str) -> str:
    return OmegaConf.to_yaml(compose([f"encoder={encoder}", f"map={map_option}"]), resolve=True)


def write_config(run_dir: Path, *, encoder: str, map_option: str, curriculum: str, seed: int) -> None:
    base = OmegaConf.create(_composed(encoder, map_option))
    extra = OmegaConf.create({"seed": seed, "curriculum": {"name": curriculum}})
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.merge(base, extra)))


def metrics_frame(
    eval_sr: Sequence[float],
    *,
    interval: int = 50,
    plain_time: float = 2.0,
    terrains: Sequence[str] = paper.TRAINING_TERRAINS,
) -> pd.DataFrame:
    """0-based iterations 0..interval*len(eval_sr)-1 as deltaloco.train logs them: iteration ``it``
    evaluates when ``(it + 1) % interval == 0`` (the given SR on every terrain) and checkpoints when
    ``it % (2 * interval) == 0``. Plain iterations take ``plain_time`` [s]."""
    n = interval * len(eval_sr)
    it = pd.RangeIndex(0, n)
    evaluated = ((it + 1) % interval == 0).astype(int)
    checkpointed = (it % (2 * interval) == 0).astype(int)
    time_iter = [plain_time if not e else plain_time + 30.0 for e in evaluated]
    df = pd.DataFrame(
        {
            "iteration": it,
            "env_steps": it * 4096,
            "time_iter_s": time_iter,
            "time_collect_s": [0.6 * plain_time] * n,
            "time_learn_s": [0.4 * plain_time] * n,
            "evaluated": evaluated,
            "checkpointed": checkpointed,
            "mean_reward": 0.0,
        }
    )
    sr = [float("nan")] * n
    for k, v in enumerate(eval_sr):
        sr[(k + 1) * interval - 1] = v
    for t in terrains:
        df[f"eval_sr/{t}"] = sr
    return df


def eval_rows(suite: str, item: str, srs: Sequence[float], episodes: int = 200, **cols) -> list[dict]:
    """One evals row per eval seed with the given success rates (+ constant extra columns), on held-out
    layouts unless ``layouts`` says otherwise."""
    cols = {"layouts": "heldout", **cols}
    return [
        {"suite": suite, "item": item, "eval_seed": s, "episodes": episodes, "success_rate": v, **cols}
        for s, v in enumerate(srs)
    ]


def make_run(
    root: Path,
    name: str,
    *,
    encoder: str,
    map_option: str = "std",
    curriculum: str = "standard",
    seed: int = 0,
    metrics: pd.DataFrame,
    evals: Sequence[Mapping] = (),
    state: str = "finished",
    status: Mapping | None = None,
) -> Path:
    d = root / name
    d.mkdir(parents=True)
    write_config(d, encoder=encoder, map_option=map_option, curriculum=curriculum, seed=seed)
    metrics.to_csv(d / "metrics.csv", index=False)
    if evals:
        (d / "evals").mkdir()
        pd.DataFrame(list(evals)).assign(checkpoint_iteration=int(metrics["iteration"].max())).to_csv(
            d / "evals" / "20250101-000000.csv", index=False
        )
    st = {"state": state, "iteration": int(metrics["iteration"].max()), **(status or {})}
    (d / "status.json").write_text(json.dumps(st))
    return d


def training_evals(sr_by_terrain: Mapping[str, Sequence[float]]) -> list[dict]:
    return [r for t, srs in sr_by_terrain.items() for r in eval_rows("training", t, srs)]


def build_runs_root(root: Path) -> Path:
    """DELTA 26x16 standard x2 seeds (full evals), AME 26x16 standard x1 (metrics only), nothing else."""
    all_terrains = {t: [0.9, 0.9] for t in paper.TRAINING_TERRAINS}
    d0 = {**all_terrains, "stepping_stones": [0.99, 0.97]}
    d1 = {**all_terrains, "stepping_stones": [0.96, 0.94]}
    courses0 = [r for c in paper.COURSES for r in eval_rows("courses", c, [0.8, 1.0], mean_progress=0.9)]
    make_run(
        root,
        "delta-26x16-standard-s0",
        encoder="delta",
        seed=0,
        metrics=metrics_frame([0.5, 0.92, 0.95, 0.97, 0.97, 0.98], plain_time=2.0),
        evals=training_evals(d0) + courses0,
        status={"commit": "abc1234", "device_name": "cpu"},
    )
    make_run(
        root,
        "delta-26x16-standard-s1",
        encoder="delta",
        seed=1,
        metrics=metrics_frame([0.5, 0.6, 0.91, 0.93, 0.95, 0.96], plain_time=4.0),
        evals=training_evals(d1),
    )
    make_run(
        root,
        "ame-26x16-standard-s0",
        encoder="ame",
        seed=0,
        metrics=metrics_frame([0.1, 0.2, 0.3, 0.4, 0.5, 0.6], plain_time=8.0),
    )
    return root
