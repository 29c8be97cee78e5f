"""``python -m deltaloco.analysis.episodes`` on a real tiny CPU training run (slow: physics + PPO)."""

from __future__ import annotations

import pandas as pd
import pytest
from smoke_runs import smoke_run

from deltaloco.analysis import episodes


@pytest.mark.slow
def test_episode_table_of_a_real_run(tmp_path, capsys):
    runs = smoke_run(tmp_path, "train.max_iterations=1", "encoder=mlp")
    (run,) = runs.iterdir()
    out = tmp_path / "episodes.csv"
    # 1 s episodes (instead of 4 s) keep it quick: 100 policy steps at 100 Hz, every env ends at least one
    short = ["set.env.episode_length_s=1.0"]
    assert episodes.main([f"run={run}", "envs=3", "steps=100", *short, f"out={out}"]) == 0
    text = capsys.readouterr().out
    assert "sampled actions" in text and "timeout_travel_ratio" in text
    df = pd.read_csv(out, comment="#")
    assert list(df.columns) == list(episodes.COLUMNS) and len(df) >= 3
    assert (df["travel_ratio"] - df["travelled_m"] / df["expected_m"]).abs().max() < 1e-4
    assert (df["expected_m"] - (df["v_x"] ** 2 + df["v_y"] ** 2) ** 0.5 * df["time_s"]).abs().max() < 1e-4
    # the curriculum's rule, as the training counted it
    rule = (df["travel_ratio"] >= 0.8) & ~df["failed"]
    assert (df["success"] == rule).all()
    assert (
        df["stage"].between(1, 10).all() and (df["time_s"] > 0).all() and (df["time_s"] <= 1.0 + 1e-6).all()
    )
    header = out.read_text().splitlines()[0]
    assert header.startswith("# checkpoint: ") and "model_0.pt" in header
    summary = episodes.summarise(df)
    assert summary.iloc[-1]["terrain"] == "all" and summary.iloc[-1]["episodes"] == len(df)
    # the action mean runs too; an existing table is never overwritten; a missing run is a clear error
    assert episodes.main([f"run={run}", "envs=2", "steps=5", "deterministic=true"]) == 0
    assert "action mean" in capsys.readouterr().out
    assert episodes.main([f"run={run}", "envs=3", f"out={out}"]) == 2
    assert "never overwritten" in capsys.readouterr().err
    assert episodes.main([f"run={tmp_path / 'nope'}"]) == 2
    assert "no such run directory" in capsys.readouterr().err
    # set.*: the same policy on another env setting (here a fixed command), recorded in the header
    fixed = tmp_path / "fixed.csv"
    sets = ["set.env.commands.lin_vel_x=[0.5,0.5]", "set.env.commands.lin_vel_y=[0.0,0.0]", *short]
    assert episodes.main([f"run={run}", "envs=2", "steps=100", *sets, f"out={fixed}"]) == 0
    df = pd.read_csv(fixed, comment="#")
    assert len(df) >= 2 and (df["v_x"] == 0.5).all() and (df["v_y"] == 0.0).all()
    assert (
        "# overrides: env.commands.lin_vel_x=[0.5,0.5] env.commands.lin_vel_y=[0.0,0.0] env.episode_length_s=1.0"
        in fixed.read_text()
    )
