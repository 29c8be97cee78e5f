"""``python -m deltaloco.evaluate`` on a real tiny CPU run (untrained policy; slow: physics + PPO)."""

import json
import subprocess
import sys

import pandas as pd
import pytest

from deltaloco.analysis.runs import load_evals, load_runs
from deltaloco.analysis.tables import build_sim
from deltaloco.evaluate import EVAL_COLUMNS, main
from deltaloco.terrain.catalog import HELDOUT_SEED_OFFSET

TINY = [
    "terrain.grid.stages=[1,10]",
    "terrain.grid.tile_length=3.0",
    "terrain.grid.tile_width=2.0",
    "terrain.grid.border=0.5",
    "terrain.resolution=0.035",  # the fine stones (radius 0.04 m) need cells below their radius
]
# short episodes and courses: the untrained policy only has to produce valid rows
SHORT = ["set.env.episode_length_s=0.2", "set.terrain.courses.time_factor=0.01"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("evaluate")
    cmd = [
        sys.executable,
        "-m",
        "deltaloco.train",
        "train=smoke",
        "train.max_iterations=1",
        "train.runner.num_steps_per_env=4",
        f"train.runs_dir={root / 'runs'}",
        f"hydra.run.dir={root / 'hydra'}",
        *TINY,
    ]
    subprocess.run(cmd, check=True, capture_output=True, timeout=600)
    (run,) = (root / "runs").iterdir()
    return run


@pytest.mark.slow
def test_evaluate_writes_an_evals_csv_the_tables_read(run_dir, capsys):
    args = [f"run={run_dir}", "episodes=2", "seeds=[0,1]", *SHORT]
    args += ["evaluate.suites.attention.field_start=-2.0", "evaluate.print_every=10"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "[evaluate] training seed 1 batch" in out and "ETA" in out
    (csv,) = (run_dir / "evals").glob("*.csv")
    assert csv.stem.endswith("-0") and csv.with_suffix(".json").is_file()
    df = pd.read_csv(csv)
    assert tuple(df.columns) == EVAL_COLUMNS
    assert set(df["suite"]) == {"training", "fine", "courses", "attention"}
    assert set(df["eval_seed"]) == {0, 1} and (df["episodes"] == 2).all()
    assert df["success_rate"].between(0, 1).all() and (df["checkpoint_iteration"] == 0).all()
    # held-out layouts: eval seed e's own terrain seed (courses too), recorded per row
    assert (df["layouts"] == "heldout").all()
    assert (df["layout_seed"] == HELDOUT_SEED_OFFSET + df["eval_seed"]).all()
    assert not list((run_dir / "evals").glob("*.partial"))
    training = df[df.suite == "training"]
    assert sorted(training["item"]) == sorted(
        ["hills", "slope", "stairs", "steps", "rough", "gaps", "stepping_stones", "grid_stones"] * 2
    )
    assert sorted(df[df.suite == "fine"]["item"].unique()) == ["fine_stepping_stones", "stepping_stones"]
    courses = df[df.suite == "courses"]
    assert sorted(courses["item"].unique()) == ["course_1", "course_2", "course_3", "course_4"]
    assert courses["mean_progress"].between(0, 1).all()
    att = df[df.suite == "attention"]
    assert att["gt_steppable_ratio_mean"].between(0, 1).all()
    # analysis reads it back
    evals = load_evals(run_dir)
    assert len(evals) == len(df)
    runset = load_runs(run_dir.parent)
    assert len(runset.runs[0].latest_evals) == len(df)
    cell = build_sim(runset).cell("DELTA", "overall_avg")
    assert cell.n == 1 and cell.mean == pytest.approx(100 * training["success_rate"].mean(), abs=1e-6)


@pytest.mark.slow
def test_rerun_never_overwrites(run_dir):
    before = {p: p.read_bytes() for p in (run_dir / "evals").glob("*") if p.is_file()}
    for _ in range(2):
        args = [f"run={run_dir}", "suites=[training]", "episodes=1", "seeds=[3]"]
        assert main(args + ["set.env.episode_length_s=0.03"]) == 0
    after = sorted((run_dir / "evals").glob("*.csv"))
    assert len(after) == len([p for p in before if p.suffix == ".csv"]) + 2
    assert all(p.read_bytes() == b for p, b in before.items())
    assert set(pd.read_csv(after[-1])["eval_seed"]) == {3}


@pytest.mark.slow
def test_interrupted_evaluation_resumes_where_it_stopped(run_dir, tmp_path, monkeypatch, capsys):
    from deltaloco.evaluation.output import EvalOutput

    out = tmp_path / "evals"
    args = [f"run={run_dir}", "suites=[training,courses]", "episodes=1", "seeds=[0,1]"]
    args += [f"out={out}", "set.env.episode_length_s=0.05", "set.terrain.courses.time_factor=0.01"]
    add = EvalOutput.add
    calls = []

    def add_then_stop(self, rows):  # Ctrl-C right after the 3rd of 4 (suite, seed) parts was written
        add(self, rows)
        calls.append(rows[0]["suite"])
        if len(calls) == 3:
            raise KeyboardInterrupt

    monkeypatch.setattr(EvalOutput, "add", add_then_stop)
    assert main(args) == 130
    assert "the same command resumes it" in capsys.readouterr().err
    assert not list(out.glob("*.csv"))  # nothing finished, so nothing the tables would read
    (partial,) = out.glob("*.csv.partial")
    first = pd.read_csv(partial)
    assert sorted(set(zip(first.suite, first.eval_seed))) == [
        ("courses", 0),
        ("training", 0),
        ("training", 1),
    ]
    monkeypatch.setattr(EvalOutput, "add", add)
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "resuming" in text and "3 (suite, seed) parts done, 1 to run" in text
    assert "training seed 0" not in text and "courses seed 1" in text  # only the missing part ran
    (csv,) = out.glob("*.csv")
    assert csv.name == partial.name.removesuffix(".partial") and not list(out.glob("*.partial"))
    df = pd.read_csv(csv)
    assert len(df) == len(first) + 4  # + course_1..4 of eval seed 1
    pd.testing.assert_frame_equal(df.iloc[: len(first)], first)
    meta = json.loads(csv.with_suffix(".json").read_text())
    assert len(meta["segments"]) == 2 and meta["segments"][1]["first_part"] == 3
    # the finished evaluation is never resumed nor overwritten: the same command starts a new one
    before = csv.read_bytes()
    assert main(args) == 0
    assert len(list(out.glob("*.csv"))) == 2 and csv.read_bytes() == before


@pytest.mark.slow
def test_quick_mode_writes_beside_the_evaluations_the_tables_read(run_dir):
    args = [f"run={run_dir}", "quick=true", "suites=[training]", "episodes=1"]
    assert main(args + ["set.env.episode_length_s=0.03"]) == 0
    (csv,) = (run_dir / "evals" / "quick").glob("*.csv")
    df = pd.read_csv(csv)
    assert set(df["eval_seed"]) == {0} and (df["episodes"] == 1).all()
    assert json.loads(csv.with_suffix(".json").read_text())["quick"] is True
    assert csv.name not in {p.name for p in (run_dir / "evals").glob("*.csv")}


@pytest.mark.slow
def test_training_layouts_give_the_same_fields_geometry(run_dir):
    # evaluate.layouts=training: the run's own tiles in the same fields, recorded as such
    args = [f"run={run_dir}", "suites=[training]", "episodes=1", "seeds=[0]", f"out={run_dir / 'own'}"]
    args += ["evaluate.layouts=training", "set.env.episode_length_s=0.03"]
    assert main(args) == 0
    (csv,) = (run_dir / "own").glob("*.csv")
    df = pd.read_csv(csv)
    assert (df["layouts"] == "training").all() and (df["layout_seed"] == 0).all()


@pytest.mark.slow
def test_figures(run_dir, tmp_path):
    args = ["figures", f"run={run_dir}", f"out={tmp_path}", *SHORT]
    args += ["evaluate.figures.attention.step=5", "evaluate.figures.attention.touchdown_steps=10"]
    assert main(args) == 0
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == [f"attention_{run_dir.name}-0.png", "terrain_gallery.png"]
    assert all(p.stat().st_size > 10_000 for p in tmp_path.glob("*.png"))


@pytest.mark.slow
def test_attention_recorder_counts_touchdowns(run_dir):
    import torch
    from omegaconf import OmegaConf

    from deltaloco.envs import make_env
    from deltaloco.evaluation.protocol import AttentionRecorder, StageRule, load_actor, run_first_episodes

    cfg = OmegaConf.merge(OmegaConf.load(run_dir / "config.yaml"), {"env": {"episode_length_s": 0.4}})
    env = make_env(cfg, "cpu", num_envs=2)
    actor = load_actor(cfg, run_dir / "checkpoints" / "model_0.pt", env, "cpu")
    tiles = torch.full((2,), env.terrain_map.tile_index("stepping_stones", 10))
    rec = AttentionRecorder(
        actor=actor,
        num_envs=2,
        rows=26,
        cols=16,
        length_x=2.0,
        length_y=1.2,
        window_steps=10,
        start_x=torch.full((2,), -1e3),
    )
    torch.manual_seed(0)
    # large random actions make the feet step, so there are touchdowns to score
    res = run_first_episodes(
        env,
        lambda o: actor(o) + 3.0 * torch.randn(2, 12),
        tiles=tiles,
        rule=StageRule(distance=3.2),
        max_steps=40,
        observers=[rec],
    )
    assert res.steps.tolist() == [40, 40] or bool(res.failed.any())
    gt, ft = rec.per_episode()
    assert rec.ft_n.sum() > 0 and torch.isfinite(ft[rec.ft_n > 0]).all() and (ft[rec.ft_n > 0] >= 0).all()
    assert ((gt >= 0) & (gt <= 1)).all()
