"""The run directory's owner: layout, status, metrics, checkpoints (a truncated one is named and skipped),
and the one policy loader."""

from __future__ import annotations

import csv
import json

import pytest
import torch
from omegaconf import OmegaConf

from deltaloco.config import compose
from deltaloco.rundir import (
    CheckpointError,
    MetricsTable,
    RunDir,
    build_actor,
    load_policy,
    read_checkpoint,
    read_status,
    write_status,
)


def _run(tmp_path, iterations=(3, 4), encoder="mlp"):
    """A run directory with a real actor checkpoint per iteration (weights differ per iteration)."""
    cfg = compose([f"encoder={encoder}"])
    run = RunDir(tmp_path / "run")
    status = run.create(cfg)
    for it in iterations:
        torch.manual_seed(it)
        actor = build_actor(cfg)
        torch.save({"actor_state_dict": actor.state_dict(), "iter": it}, _mkparents(run.checkpoint_path(it)))
    run.mark(status, "stopped")
    return run


def _mkparents(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # what a process killed while saving leaves


def test_layout_locate_and_latest(tmp_path):
    run = _run(tmp_path)
    assert [c.iteration for c in run.checkpoints()] == [3, 4]
    found, ckpt = RunDir.locate(run.path)
    assert (
        found == RunDir(run.path.resolve()) and ckpt.iteration == 4 and ckpt.name == "checkpoints/model_4.pt"
    )
    assert RunDir.locate(run.path, iteration=3)[1].iteration == 3
    assert RunDir.locate(run.checkpoint_path(3))[1].path == run.checkpoint_path(3).resolve()
    with pytest.raises(FileNotFoundError, match=r"no checkpoint of iteration 9; valid: \[3, 4\]"):
        RunDir.locate(run.path, iteration=9)
    with pytest.raises(FileNotFoundError, match="no such run directory"):
        RunDir.locate(tmp_path / "nothing")
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(ValueError, match="model_<iteration>.pt"):
        RunDir.locate(tmp_path / "notes.txt")
    with pytest.raises(FileNotFoundError, match="not a run directory"):
        RunDir.locate(tmp_path)
    assert run.state == "stopped" and run.status()["stopped"]
    assert run.config(["seed=7"]).seed == 7 and run.config().seed == 0  # overrides make a new config


def test_a_truncated_checkpoint_is_named_and_the_newest_that_loads_is_used(tmp_path):
    run = _run(tmp_path)
    _truncate(run.checkpoint_path(4))
    with pytest.raises(CheckpointError, match=r"checkpoint .*model_4\.pt cannot be loaded \(.+\)"):
        read_checkpoint(run.checkpoint_path(4))
    ckpt, rejected = run.newest_loadable()
    assert ckpt.iteration == 3
    assert [(c.iteration, "model_4.pt" in why) for c, why in rejected] == [(4, True)]
    # the one policy loader: the latest is refused in one line, the older one loads with its own weights
    with pytest.raises(CheckpointError) as err:
        load_policy(run.path)
    assert "\n" not in str(err.value) and "model_4.pt" in str(err.value)
    policy = load_policy(run.path, iteration=3)
    torch.manual_seed(3)
    expected = build_actor(policy.cfg).state_dict()
    assert all(torch.equal(v, expected[k]) for k, v in policy.actor.state_dict().items())
    assert policy.iteration == 3 and not policy.actor.training
    _truncate(run.checkpoint_path(3))
    with pytest.raises(CheckpointError, match="no checkpoint of .* loads: .*model_4.pt.*model_3.pt"):
        run.newest_loadable()


def test_a_file_that_is_not_an_rsl_rl_checkpoint_is_refused(tmp_path):
    path = tmp_path / "model_0.pt"
    torch.save({"weights": torch.zeros(2)}, path)
    with pytest.raises(CheckpointError, match="not an rsl-rl checkpoint"):
        read_checkpoint(path)


def test_abandon_removes_an_empty_new_run_and_marks_a_trained_one_failed(tmp_path):
    cfg = compose(["encoder=mlp"])
    empty = RunDir(tmp_path / "empty")
    status = empty.create(cfg)
    assert empty.abandon(status, "RuntimeError: boom") and not empty.path.exists()
    trained = RunDir(tmp_path / "trained")
    status = trained.create(cfg)
    status["iteration"] = 0
    assert not trained.abandon(status, "RuntimeError: boom")
    assert trained.status()["state"] == "failed" and trained.status()["error"] == "RuntimeError: boom"


def test_next_steps_name_the_files_and_commands(tmp_path):
    run = _run(tmp_path)
    text = "\n".join(run.next_steps())
    assert str(run.metrics_path) in text and str(run.checkpoint_path(4)) in text
    assert f"python -m deltaloco.analysis.run_summary run={run.path}" in text
    for command in ("evaluate", "play", "export"):
        assert f"python -m deltaloco.{command} run={run.path}" in text
    assert f"resume={run.path}" in text  # stopped, not finished


def test_hydra_record_and_choice(tmp_path):
    run = RunDir(tmp_path / "run")
    run.path.mkdir()
    hydra_cfg = OmegaConf.create({"runtime": {"choices": {"encoder": "ame"}}, "job": {"name": "train"}})
    run.save_hydra(hydra_cfg, compose(["encoder=ame"]), ["encoder=ame"])
    assert run.hydra_choice("encoder") == "ame" and run.hydra_choice("map") is None
    assert OmegaConf.load(run.hydra_dir / "overrides.yaml") == ["encoder=ame"]


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_metrics_table_widens_header_and_truncates_on_resume(tmp_path):
    path = tmp_path / "metrics.csv"
    table = MetricsTable(path)
    table.append({"iteration": 0, "a": 1.5, "evaluated": False})
    table.append({"iteration": 1, "a": 2.0, "evaluated": True, "eval_sr/hills": 0.5, "env_steps": 96})
    table.append({"iteration": 2, "a": float("nan"), "evaluated": False})
    got = _rows(path)
    assert [r["iteration"] for r in got] == ["0", "1", "2"]
    assert got[0]["eval_sr/hills"] == "" and got[1]["eval_sr/hills"] == "0.5"
    assert got[1]["evaluated"] == "1" and got[2]["a"] == ""
    resumed = MetricsTable(path, keep_upto=1)
    assert resumed.last_env_steps() == 96
    resumed.append({"iteration": 2, "a": 3.0, "evaluated": False})
    assert [r["a"] for r in _rows(path)] == ["1.5", "2.0", "3.0"]


def test_status_round_trip(tmp_path):
    write_status(tmp_path / "status.json", {"state": "running", "iteration": 3})
    assert read_status(tmp_path / "status.json") == {"state": "running", "iteration": 3}
    assert json.loads((tmp_path / "status.json").read_text())["state"] == "running"
    assert read_status(tmp_path / "missing.json") == {}
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ValueError, match="bad.json is not valid JSON"):
        read_status(tmp_path / "bad.json")
