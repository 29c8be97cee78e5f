"""Learning-curve statistics (hand-computed) and the PNG writer."""

from __future__ import annotations

import math

import pytest
from analysis_runs import make_run, metrics_frame

from deltaloco.analysis.figures import curve_stats, learning_curves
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
        "learning_curves_26x16_standard.png",
        "learning_curves_41x25_fine.png",
    ]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in paths)
