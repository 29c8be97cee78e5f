"""The tables from a real tiny CPU training run of deltaloco.train (slow: physics + PPO)."""

from __future__ import annotations

import json
import math

import pytest
from smoke_runs import smoke_run

from deltaloco import tables as cli
from deltaloco.analysis import run_summary
from deltaloco.analysis.runs import load_runs
from deltaloco.analysis.settings import build_settings
from deltaloco.analysis.tables import build_efficiency, build_sim
from deltaloco.obs_layout import PROPRIO_TERMS


@pytest.mark.slow
def test_tables_from_a_real_smoke_run(tmp_path):
    runs = smoke_run(
        tmp_path,
        "train.max_iterations=3",
        "train.runner.save_interval=10",  # iteration 1 neither evaluates nor checkpoints: it is timed
    )
    runset = load_runs(runs)
    (run,) = runset.runs
    assert (run.encoder, run.map_tag, run.curriculum, run.state) == ("DELTA", "26x16", "standard", "finished")
    eff = build_efficiency(runset)
    it = eff.cell("DELTA 26x16", "iter_time_s")
    assert it.n == 1 and math.isfinite(it.mean) and it.mean > 0
    assert eff.cell("DELTA 26x16", "flops_m").mean == pytest.approx(eff.cell("DELTA 41x25", "flops_m").mean)
    # The smoke run does not evaluate: SR cells are "—" with a footnote, never a number.
    sr = build_sim(runset).cell("DELTA", "overall_avg")
    assert sr.n == 0 and sr.display().startswith("—") and sr.notes
    assert build_settings(runset).cell("L / D", "value").text == "3 / 64"
    out = tmp_path / "out"
    assert cli.main([f"runs={runs}", f"out={out}"]) == 0
    assert run.name in (out / "README.md").read_text()
    # publishing the run: summary.json + learning curve from the run dir alone, never overwritten
    pub = tmp_path / "published"
    assert run_summary.main([f"run={run.path}", f"out={pub}", "command='train=smoke'"]) == 0
    summary = json.loads((pub / "summary.json").read_text())
    assert summary["iterations"] == 3 and summary["env_steps"] > 0 and summary["command"] == "train=smoke"
    assert set(summary["final_stage"]) == set(run_set_terrains(run))
    # logged every iteration (NaN while no episode of that terrain ended), summarised per terrain
    assert {f"curriculum/travel_ratio/{t}" for t in run_set_terrains(run)} <= set(run.metrics.columns)
    assert set(summary["final_travel_ratio"]) == set(run_set_terrains(run))
    # the latest checkpoint's observation normaliser, per proprioceptive term: sane after 3 small iterations
    std = summary["obs_normaliser_std"]
    assert list(std) == [name for name, _ in PROPRIO_TERMS] and all(0.0 <= v < 100.0 for v in std.values())
    assert (pub / "learning_curve.png").stat().st_size > 0
    assert run_summary.main([f"run={run.path}", f"out={pub}"]) == 2


def run_set_terrains(run):
    return [c.split("/", 2)[2] for c in run.metrics.columns if c.startswith("curriculum/stage/")]
