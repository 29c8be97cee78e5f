"""Learning- and training-curve statistics (hand-computed) and the PNG writers."""

from __future__ import annotations

import math

import pandas as pd
import pytest
from analysis_runs import make_run, metrics_frame
from omegaconf import OmegaConf

from deltaloco.analysis.figures import (
    curve_stats,
    learning_curves,
    seed_coverage,
    training_curves,
    training_stats,
)
from deltaloco.analysis.runs import load_runs


def test_curve_stats_mean_and_band(tmp_path):
    root = tmp_path / "runs"
    make_run(root, "a", encoder="delta", seed=0, metrics=metrics_frame([0.2, 0.6]))
    make_run(root, "b", encoder="delta", seed=1, metrics=metrics_frame([0.4, 0.8, 0.9]))
    st = curve_stats(load_runs(root).runs)
    assert st["iteration"].tolist() == [50, 100, 150]
    assert st["mean"].tolist() == pytest.approx([30.0, 70.0, 90.0])
    assert st["std"].iloc[0] == pytest.approx(10.0 * math.sqrt(2))
    assert st["n"].tolist() == [2, 2, 1] and math.isnan(st["std"].iloc[2])


def test_learning_curves_one_png_per_group(tmp_path):
    root = tmp_path / "runs"
    make_run(root, "a", encoder="delta", metrics=metrics_frame([0.2, 0.6]))
    make_run(root, "b", encoder="ame", map_option="high", curriculum="fine", metrics=metrics_frame([0.1]))
    paths = learning_curves(load_runs(root), tmp_path / "fig")
    assert sorted(p.name for p in paths) == [
        "learning_curves_26x16_standard.csv",
        "learning_curves_26x16_standard.png",
        "learning_curves_26x16_standard_env_steps.csv",
        "learning_curves_41x25_fine.csv",
        "learning_curves_41x25_fine.png",
        "learning_curves_41x25_fine_env_steps.csv",
    ]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in paths if p.suffix == ".png")


def test_learning_curves_by_env_steps_pool_seeds_at_equal_env_steps_only(tmp_path):
    root = tmp_path / "runs"
    # two seeds on the same grid, and a third whose iterations collect twice the env steps
    make_run(root, "a", encoder="delta", seed=0, metrics=metrics_frame([0.2, 0.6]))
    make_run(root, "b", encoder="delta", seed=1, metrics=metrics_frame([0.4, 0.8]))
    wide = metrics_frame([0.5])
    make_run(root, "c", encoder="delta", seed=2, metrics=wide.assign(env_steps=wide["env_steps"] * 2))
    learning_curves(load_runs(root), tmp_path / "fig")
    steps = pd.read_csv(tmp_path / "fig" / "learning_curves_26x16_standard_env_steps.csv")
    # the fixture logs 4096 env steps per 0-based iteration index: evaluations after 50 and 100 iterations
    at = {round(x * 1e6): (m, n) for x, m, n in zip(steps["env_steps_M"], steps["mean"], steps["n"])}
    assert at == {49 * 4096: (30.0, 2), 99 * 4096: (70.0, 2), 2 * 49 * 4096: (50.0, 1)}
    by_iteration = pd.read_csv(tmp_path / "fig" / "learning_curves_26x16_standard.csv")
    assert by_iteration.loc[by_iteration["iteration"] == 50, "n"].item() == 3  # pooled by iteration


def _with_curriculum(stages, emas_a, emas_b):
    """A metrics table whose iterations log the mean stage and two terrains' success EMAs."""
    df = metrics_frame([0.0], interval=len(stages))
    return df.assign(
        **{
            "curriculum/mean_stage": stages,
            "curriculum/success_ema/hills": emas_a,
            "curriculum/success_ema/slope": emas_b,
        }
    )


def test_training_stats_mean_band_over_seeds(tmp_path):
    root = tmp_path / "runs"
    seeds = [([1.0, 1.5, 2.0], [0.0, 0.2, 0.4], [0.2] * 3), ([1.0, 2.5, 3.0], [0.0, 0.6, 0.8], [0.4] * 3)]
    for seed, curves in enumerate(seeds):
        make_run(root, f"s{seed}", encoder="mlp", seed=seed, metrics=_with_curriculum(*curves))
    runs = load_runs(root).runs
    stage = training_stats(runs, "mean_stage")
    assert stage["iteration"].tolist() == [0, 1, 2] and stage["n"].tolist() == [2, 2, 2]
    assert stage["mean"].tolist() == pytest.approx([1.0, 2.0, 2.5])
    assert stage["std"].tolist() == pytest.approx([0.0, math.sqrt(0.5), math.sqrt(0.5)])
    # the success EMA is first averaged over terrains within a run, then over seeds
    ema = training_stats(runs, "success_ema")
    assert ema["mean"].tolist() == pytest.approx([0.15, 0.35, 0.45])
    with pytest.raises(ValueError, match="valid: mean_stage, success_ema"):
        training_stats(runs, "stage")


def test_training_curves_skip_groups_without_a_curriculum(tmp_path):
    root = tmp_path / "runs"
    make_run(root, "a", encoder="delta", metrics=_with_curriculum([1.0, 1.2], [0.1, 0.2], [0.0, 0.1]))
    # "b" logs no curriculum columns
    make_run(root, "b", encoder="ame", map_option="high", metrics=metrics_frame([0.1]))
    paths = training_curves(load_runs(root), tmp_path / "fig")
    assert [p.name for p in paths] == [
        "training_curves_26x16_standard.png",
        "training_curves_26x16_standard.csv",
    ]
    assert paths[0].read_bytes()[:4] == b"\x89PNG"
    table = pd.read_csv(paths[1])
    stage = table[(table["encoder"] == "DELTA") & (table["curve"] == "mean_stage")]
    assert stage["mean"].tolist() == pytest.approx([1.0, 1.2]) and stage["n"].tolist() == [1, 1]


def test_training_curves_note_seeds_of_a_mixed_config(tmp_path):
    root = tmp_path / "runs"
    curves = ([1.0, 1.2], [0.1, 0.2], [0.0, 0.1])
    for seed in (0, 1):
        make_run(root, f"delta-s{seed}", encoder="delta", seed=seed, metrics=_with_curriculum(*curves))
    make_run(root, "mlp-s0", encoder="mlp", metrics=_with_curriculum(*curves))
    cfg_path = root / "delta-s1" / "config.yaml"
    cfg = OmegaConf.load(cfg_path)
    cfg.env.num_envs = 7
    cfg_path.write_text(OmegaConf.to_yaml(cfg))
    table = pd.read_csv(training_curves(load_runs(root), tmp_path / "fig")[1], keep_default_na=False)
    notes = table.groupby("encoder")["note"].unique()
    (delta,) = notes["DELTA"]
    assert "differ" in delta and "delta-s0, delta-s1" in delta and "env.num_envs" in delta
    assert notes["MLP"].tolist() == [""]  # one seed: nothing pooled, nothing to note


def test_seed_coverage_splits_the_mean_where_a_seed_ends(tmp_path):
    root = tmp_path / "runs"
    make_run(root, "a", encoder="delta", seed=0, metrics=metrics_frame([0.2, 0.6]))
    make_run(root, "b", encoder="delta", seed=1, metrics=metrics_frame([0.4, 0.8, 0.9, 1.0]))
    st = curve_stats(load_runs(root).runs)
    full, partial = seed_coverage(st, seeds=2)
    assert full.tolist()[:2] == pytest.approx([30.0, 70.0]) and full.iloc[2:].isna().all()
    # the dashed part starts at the last iteration both seeds have, so the two lines join
    assert partial.isna().tolist() == [True, False, False, False]
    assert partial.iloc[1:].tolist() == pytest.approx([70.0, 90.0, 100.0])
    # every seed present everywhere: no dashed part
    full, partial = seed_coverage(st.iloc[:2], seeds=2)
    assert full.notna().all() and partial.isna().all()


def test_learning_curves_csv_counts_the_seeds_behind_each_point(tmp_path):
    root = tmp_path / "runs"
    make_run(root, "a", encoder="delta", seed=0, metrics=metrics_frame([0.2, 0.6]))
    make_run(root, "b", encoder="delta", seed=1, metrics=metrics_frame([0.4, 0.8, 0.9]))
    paths = learning_curves(load_runs(root), tmp_path / "fig")
    assert [p.name for p in paths] == [
        "learning_curves_26x16_standard.png",
        "learning_curves_26x16_standard.csv",
        "learning_curves_26x16_standard_env_steps.csv",
    ]
    table = pd.read_csv(paths[1])
    assert table["n"].tolist() == [2, 2, 1] and table["mean"].tolist() == pytest.approx([30.0, 70.0, 90.0])
