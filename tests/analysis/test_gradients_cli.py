"""``python -m deltaloco.analysis.gradients`` on a real tiny CPU training run (slow: physics + PPO)."""

from __future__ import annotations

import json

import pytest
from smoke_runs import smoke_run

from deltaloco.analysis import gradients


@pytest.mark.slow
def test_gradient_split_of_a_real_run(tmp_path, capsys):
    runs = smoke_run(tmp_path, "train.max_iterations=1", "encoder=mlp")
    (run,) = runs.iterdir()
    out = tmp_path / "split.json"
    assert gradients.main([f"run={run}", "envs=3", "lr=[1e-3]", f"out={out}"]) == 0
    text = capsys.readouterr().out
    assert "share_encoder=True" in text and "encoder" in text
    report = json.loads(out.read_text())
    assert report["envs"] == 3 and report["steps"] == 8 and report["share_encoder"] is True
    norms = report["norms"]
    assert norms["value"]["encoder"] > 0 and norms["value"]["actor_head"] == 0
    assert norms["surrogate"]["critic_head"] == 0
    assert set(report["step_kl"]) == {f"{report['checkpoint_learning_rate']:g}", "0.001"}
    # per group: no step (lr 0) moves nothing; a step of the encoder alone moves the policy (it feeds the actor)
    group = report["group_step_kl"]
    assert group["0"] == {"encoder": 0.0, "actor_head": 0.0}
    assert group["0.001"]["encoder"] > 0 and group["0.001"]["actor_head"] > 0
    # an existing report is never overwritten; a missing run directory is a clear error
    assert gradients.main([f"run={run}", "envs=3", f"out={out}"]) == 2
    assert "never overwritten" in capsys.readouterr().err
    assert gradients.main([f"run={tmp_path / 'nope'}"]) == 2
    assert "no such run directory" in capsys.readouterr().err
