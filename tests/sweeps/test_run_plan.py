"""train.if_exists=skip_or_resume decisions (disk only, no training) and the torchrun device rules."""

from __future__ import annotations

import os
import socket

import pytest
import torch
from omegaconf import OmegaConf

from deltaloco.config import UsageError, compose
from deltaloco.rundir import write_status
from deltaloco.train import DistEnv, RunConflict, config_diff, learner_device, train
from deltaloco.train import plan_run as _plan_run

CHOICES = {"encoder": "mlp"}


def plan_run(cfg):
    return _plan_run(cfg, CHOICES)


def _cfg(tmp_path, *extra):
    return compose(["encoder=mlp", f"train.runs_dir={tmp_path}", "train.if_exists=skip_or_resume", *extra])


def _fake_run(tmp_path, cfg, *, state, checkpoints=(), **status):
    """A run directory as deltaloco.train leaves it (config, status, checkpoint files)."""
    run = tmp_path / "mlp-26x16-standard-s0"
    (run / "checkpoints").mkdir(parents=True)
    OmegaConf.save(cfg, run / "config.yaml", resolve=True)
    (run / "metrics.csv").write_text("iteration\n0\n")
    for it in checkpoints:  # loadable rsl-rl checkpoints (weights do not matter for planning)
        torch.save({"actor_state_dict": {}, "iter": it}, run / "checkpoints" / f"model_{it}.pt")
    write_status(run / "status.json", {"state": state, "iteration": 3, **status})
    return run


def test_new_mode_keeps_the_unique_suffix(tmp_path):
    cfg = compose(["encoder=mlp", f"train.runs_dir={tmp_path}"])
    assert cfg.train.if_exists == "new"
    _fake_run(tmp_path, cfg, state="finished")
    plan = plan_run(cfg)
    assert (plan.action, plan.run_dir.name) == ("new", "mlp-26x16-standard-s0-1")


def test_skip_resume_restart_and_new(tmp_path):
    cfg = _cfg(tmp_path)
    assert plan_run(cfg).action == "new" and not any(tmp_path.iterdir())
    run = _fake_run(tmp_path, cfg, state="stopped", checkpoints=(0, 2, 10))
    plan = plan_run(cfg)
    assert (plan.action, plan.run_dir, plan.checkpoint_iteration) == ("resume", run, 10)
    assert plan.checkpoint.path == run / "checkpoints" / "model_10.pt" and plan.rejected == ()
    # a truncated newest checkpoint is named and skipped: the run resumes from the one before
    (run / "checkpoints" / "model_10.pt").write_bytes(b"PK\x03\x04")
    plan = plan_run(cfg)
    assert (plan.action, plan.checkpoint_iteration) == ("resume", 2)
    assert [(c.iteration, "cannot be loaded" in why) for c, why in plan.rejected] == [(10, True)]
    write_status(run / "status.json", {"state": "finished", "iteration": 10})
    assert plan_run(cfg).action == "skip"
    # a crash before the first checkpoint leaves nothing to resume: it starts over in place
    for p in (run / "checkpoints").iterdir():
        p.unlink()
    write_status(run / "status.json", {"state": "running", "iteration": -1})
    assert plan_run(cfg).action == "restart"
    # so does one whose every checkpoint is truncated
    (run / "checkpoints" / "model_0.pt").write_bytes(b"PK")
    plan = plan_run(cfg)
    assert plan.action == "restart" and "no checkpoint of" in plan.reason


def test_invocation_keys_do_not_make_a_different_run(tmp_path):
    cfg = _cfg(tmp_path)
    same = _cfg(tmp_path, "train.max_wall_s=60", "device=cpu", "train.print_every=10", "train.if_exists=new")
    assert config_diff(cfg, same) == []
    other = _cfg(tmp_path, "train.max_iterations=7", "train.runner.algorithm.gamma=0.9")
    assert config_diff(cfg, other) == [
        f"train.max_iterations: {cfg.train.max_iterations} -> 7",
        "train.runner.algorithm.gamma: 0.99 -> 0.9",
    ]
    # a run made before the encoder options had a display label is the same experiment
    old = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    for node in (old.encoder, old.train.runner.actor.encoder_cfg, old.train.runner.critic.encoder_cfg):
        del node["label"]
    assert config_diff(old, cfg) == []


def test_conflicts_are_refused_never_overwritten(tmp_path):
    cfg = _cfg(tmp_path)
    run = _fake_run(tmp_path, cfg, state="finished", checkpoints=(3,))
    # same name, different experiment (e.g. an extra swept key that is not in the run name)
    with pytest.raises(RunConflict, match=r"different config \(train.runner.algorithm.gamma: 0.99 -> 0.9\)"):
        plan_run(_cfg(tmp_path, "train.runner.algorithm.gamma=0.9"))
    # an unfinished run whose trainer is alive in another process of this host
    write_status(run / "status.json", {"state": "running", "pid": os.getppid(), "host": socket.gethostname()})
    with pytest.raises(RunConflict, match="being trained by process"):
        plan_run(cfg)
    # a directory of that name that is not a run
    (run / "config.yaml").unlink()
    with pytest.raises(RunConflict, match="not a run directory"):
        plan_run(cfg)
    with pytest.raises(ValueError, match="valid: new, skip_or_resume"):
        plan_run(_cfg(tmp_path, "train.if_exists=overwrite"))


def test_learner_device_under_torchrun():
    one = DistEnv()
    assert learner_device("cpu", one) == "cpu"
    two = DistEnv(world_size=2, rank=1, local_rank=1)
    assert learner_device("auto", two, cuda_devices=2) == "cuda:1"
    assert learner_device("cuda", two, cuda_devices=2) == "cuda:1"
    with pytest.raises(ValueError, match="valid: auto, cuda or cuda:1"):
        learner_device("cuda:0", two, cuda_devices=2)
    with pytest.raises(RuntimeError, match="only 1 CUDA device"):
        learner_device("auto", two, cuda_devices=1)
    with pytest.raises(RuntimeError, match="needs CUDA.*nccl"):
        learner_device("cpu", two, cuda_devices=0)


def test_single_process_device_is_checked():
    one = DistEnv()
    assert learner_device("cuda:1", one, cuda_devices=2) == "cuda:1"
    assert learner_device("cpu", one, cuda_devices=0) == "cpu"
    for device, message in {
        "gpu": "'gpu' is not a torch device; valid: auto, cpu, cuda, cuda:<i>",
        "mps": "trains on cpu or cuda; valid: auto, cpu, cuda",
    }.items():
        with pytest.raises(UsageError, match=message):
            learner_device(device, one, cuda_devices=1)
    with pytest.raises(UsageError, match="no CUDA device is visible; valid here: auto, cpu"):
        learner_device("cuda", one, cuda_devices=0)
    with pytest.raises(UsageError, match=r"2 CUDA device\(s\) are visible; valid: cuda:0..cuda:1"):
        learner_device("cuda:2", one, cuda_devices=2)


def test_multi_process_on_the_cpu_fails_clearly_before_writing(tmp_path, monkeypatch):
    if learner_device("auto", DistEnv()) != "cpu":
        pytest.skip("this machine has CUDA")
    for key, value in {"WORLD_SIZE": "2", "RANK": "0", "LOCAL_RANK": "0"}.items():
        monkeypatch.setenv(key, value)
    with pytest.raises(
        RuntimeError, match="needs CUDA: rsl-rl joins the process group with the nccl backend"
    ):
        train(_cfg(tmp_path))
    assert not any(tmp_path.iterdir())
