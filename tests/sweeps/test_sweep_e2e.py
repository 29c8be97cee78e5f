"""A real tiny CPU multirun of two jobs through the paper sweep `main` (slow: physics + PPO): cut off,
re-run (both resume), re-run again (both skipped), and deltaloco.tables reads both runs."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd
import pytest

from deltaloco import sweep
from deltaloco.analysis import load_runs

TINY = [
    "encoder=mlp",
    "train=smoke",
    "terrain.grid.stages=[1,10]",
    "terrain.resolution=0.05",
    "train.runner.num_steps_per_env=4",
]


def _states(runs):
    return [j.state for j in sweep.jobs("main", seeds=2, overrides=[*TINY, f"train.runs_dir={runs}"])]


@pytest.mark.slow
def test_sweep_resumes_cut_off_runs_and_skips_finished_ones(tmp_path):
    runs = tmp_path / "runs"
    args = ["main", "--seeds", "2", *TINY, f"train.runs_dir={runs}"]
    assert _states(runs) == ["new", "new"]
    # 1) a zero wall-clock budget cuts both runs off after their first iteration (checkpointed)
    assert sweep.main([*args, "train.max_wall_s=0"]) == 0
    names = ["mlp-26x16-standard-s0", "mlp-26x16-standard-s1"]
    assert sorted(p.name for p in runs.iterdir()) == [".multirun", *names]
    for name in names:
        assert json.loads((runs / name / "status.json").read_text())["state"] == "stopped"
        assert pd.read_csv(runs / name / "metrics.csv")["iteration"].tolist() == [0]
        assert (runs / name / ".hydra" / "hydra.yaml").is_file()
    assert _states(runs) == ["partial", "partial"]
    # 2) the same sweep again: both resume after iteration 0 and finish
    assert sweep.main(args) == 0
    for name in names:
        status = json.loads((runs / name / "status.json").read_text())
        assert (status["state"], status["resumed_from"]) == ("finished", "checkpoints/model_0.pt")
        assert pd.read_csv(runs / name / "metrics.csv")["iteration"].tolist() == [0, 1]
    assert _states(runs) == ["done", "done"]
    # 3) once more, as the documented train command without -m (the sweep sets hydra.mode): nothing runs
    before = {n: (runs / n / "metrics.csv").stat().st_mtime_ns for n in names}
    train = [sys.executable, "-m", "deltaloco.train"]
    cmd = [*train, "+sweep=main", "seed=0,1", *TINY, f"train.runs_dir={runs}"]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=300).stdout
    assert out.count("[deltaloco.train] skip") == 2
    assert {n: (runs / n / "metrics.csv").stat().st_mtime_ns for n in names} == before
    runset = load_runs(runs)
    assert sorted((r.encoder, r.map_tag, r.curriculum, r.seed) for r in runset.runs) == [
        ("MLP", "26x16", "standard", 0),
        ("MLP", "26x16", "standard", 1),
    ]
    assert runset.skipped == []
