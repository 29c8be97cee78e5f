import json
import math
import re
import subprocess
import sys

import pandas as pd
import pytest
import torch

import deltaloco.train as train_module
from deltaloco.config import UsageError, compose
from deltaloco.provenance import machine_id
from deltaloco.rundir import CheckpointError, RunDir, write_status
from deltaloco.train import Interrupted, rsl_rl_config, run_name, train, unique_run_dir


def test_run_name_and_unique_dirs(tmp_path):
    cfg = compose(["encoder=ame", "map=high", "curriculum=fine", "seed=3"])
    assert run_name(cfg, {"encoder": "ame"}) == "ame-41x25-fine-s3"
    assert run_name(compose(["train.run_name=mine"])) == "mine"
    (tmp_path / "x").mkdir()
    (tmp_path / "x-1").mkdir()
    assert unique_run_dir(tmp_path, "x") == tmp_path / "x-2"
    assert unique_run_dir(tmp_path, "y") == tmp_path / "y"


def test_rsl_rl_config_is_a_plain_private_copy():
    cfg = compose(["encoder=mlp"])
    a, b = rsl_rl_config(cfg), rsl_rl_config(cfg)
    assert isinstance(a["actor"]["encoder_cfg"], dict)
    assert a["actor"]["encoder_cfg"]["_target_"].endswith("MlpEncoder")
    assert a["logger"]["class_name"].endswith("NullWriter")
    a["algorithm"].pop("class_name")
    assert "class_name" in b["algorithm"]


def test_finished_run_is_never_resumed(tmp_path):
    cfg = compose([f"resume={tmp_path}"])
    with pytest.raises(UsageError, match="not a run directory"):
        train(cfg)
    (tmp_path / "config.yaml").write_text("seed: 0\n")
    write_status(tmp_path / "status.json", {"state": "interrupted"})
    with pytest.raises(UsageError, match="no checkpoints/model_<it>.pt in .*never checkpointed"):
        train(cfg)
    write_status(tmp_path / "status.json", {"state": "finished"})
    with pytest.raises(UsageError, match="finished"):
        train(cfg)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.yaml", "status.json"]


def test_cli_prints_a_usage_error_without_traceback(tmp_path):
    """A single run's bad value is one line on stderr and exit status 2 (a sweep job's goes to Hydra)."""
    missing = tmp_path / "nothing-here"
    done = subprocess.run(
        [sys.executable, "-m", "deltaloco.train", f"resume={missing}", f"hydra.run.dir={tmp_path / 'hydra'}"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines()[-1] == (
        f"python -m deltaloco.train: error: resume={missing}: not a run directory (no config.yaml)"
    )
    assert not missing.exists()


def _no_simulator(*args, **kwargs):
    raise AssertionError("the simulator was built")


@pytest.mark.parametrize(
    "override,message",
    [
        ("env.num_envs=0", "env.num_envs=0: must be an int >= 1 or null"),
        ("env.num_envs=1.5", "env.num_envs=1.5: must be an int >= 1 or null"),
        ("map.rows=0", "map.rows=0: must be an int >= 2"),
        ("map.length_x=0.5", "encoder=delta cannot take map.rows=26 map.cols=16 map.length_x=0.5"),
        ("train.max_iterations=abc", "train.max_iterations='abc': must be an int >= 1"),
        ("train.eval_interval=0", "train.eval_interval=0: must be an int >= 1"),
        ("train.runner.save_interval=-5", "train.runner.save_interval=-5: must be an int >= 1"),
        ("train.max_wall_s=-1", "train.max_wall_s=-1: must be a number >= 0 [s] or null"),
        ("env.cuda_graph=yes", "env.cuda_graph='yes': valid values: auto, off, physics, step"),
        ("device=mps", "device='mps': deltaloco trains on cpu or cuda"),
    ],
)
def test_bad_values_fail_before_the_simulator_is_built(tmp_path, monkeypatch, override, message):
    monkeypatch.setattr(train_module, "build_env", _no_simulator)
    runs = tmp_path / "runs"
    with pytest.raises(UsageError, match=re.escape(message)) as err:
        train(compose([f"train.runs_dir={runs}", override]), choices={"encoder": "delta"})
    assert "\n" not in str(err.value)
    assert not runs.exists()  # no run folder


def test_cli_bad_value_is_one_line_exit_2_and_writes_nothing(tmp_path):
    """No run folder, and no Hydra outputs/<date>/<time>/ either (the run folder holds Hydra's record)."""
    done = subprocess.run(
        [sys.executable, "-m", "deltaloco.train", "env.num_envs=0", f"train.runs_dir={tmp_path / 'runs'}"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines()[-1] == (
        "python -m deltaloco.train: error: env.num_envs=0: must be an int >= 1 or null "
        "(null: env.num_envs_cpu / env.num_envs_cuda)"
    )
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_while_the_scene_is_built_leaves_nothing(tmp_path, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(train_module, "build_env", interrupted)
    with pytest.raises(Interrupted, match="interrupted before training started: nothing was written"):
        train(compose([f"train.runs_dir={tmp_path / 'runs'}", "encoder=mlp"]))
    assert not (tmp_path / "runs").exists()


def test_resume_with_no_checkpoint_that_loads_is_one_line_and_changes_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(train_module, "build_env", _no_simulator)
    run = RunDir(tmp_path / "run")
    status = run.create(compose(["encoder=mlp"]))
    run.mark(status, "stopped")
    run.checkpoint_dir.mkdir()
    run.checkpoint_path(0).write_bytes(b"PK\x03\x04 truncated")
    before = run.status_path.read_bytes()
    with pytest.raises(
        CheckpointError, match=r"resume=.*no checkpoint of .* loads: checkpoint .*model_0\.pt"
    ):
        train(compose([f"resume={run.path}"]))
    assert run.status_path.read_bytes() == before


def _env_ready() -> bool:
    try:
        from deltaloco import envs
    except ImportError:
        return False
    return hasattr(envs, "make_env")


needs_env = pytest.mark.skipif(not _env_ready(), reason="deltaloco.envs.make_env is not available")


# two stages at 5 cm cells: the default grid (3 tiles per type and stage) takes newton ~40 s and 5 GB to build
SMALL_TERRAIN = ["terrain.grid.stages=[1,10]", "terrain.resolution=0.05"]


def _smoke(tmp_path, *extra):
    return compose(
        [
            "train=smoke",
            f"train.runs_dir={tmp_path}",
            "train.runner.num_steps_per_env=4",
            *SMALL_TERRAIN,
            *extra,
        ]
    )


def _check_metrics(run_dir, iterations):
    df = pd.read_csv(run_dir / "metrics.csv")
    assert df["iteration"].tolist() == list(range(iterations))
    for col in (
        "time_iter_s",
        "time_collect_s",
        "time_learn_s",
        "reward_per_step",
        "loss/value",
        "env_steps",
        "Host/load_1min",  # deltaloco.rl.logging.ResourceProbe (the Memory/ columns are cuda's)
    ):
        assert df[col].map(math.isfinite).all(), col
    stage_cols = [c for c in df.columns if c.startswith("curriculum/stage/")]
    assert stage_cols and df[stage_cols].ge(1).all().all()
    numeric = df.select_dtypes("number")
    assert not numeric.isin([math.inf, -math.inf]).any().any()
    return df


@needs_env
@pytest.mark.slow
@pytest.mark.parametrize("encoder", ["mlp", "ame", "delta"])
def test_two_iteration_training(tmp_path, encoder, capsys):
    run_dir = train(_smoke(tmp_path, f"encoder={encoder}"), choices={"encoder": encoder})
    out = capsys.readouterr().out
    assert "Actor Model:" not in out and "Module " not in out  # rsl-rl's model printout, warp's loads
    assert f"finished: {run_dir}: finished, 2 iterations, checkpoints/model_1.pt" in out
    assert f"python -m deltaloco.evaluate run={run_dir}" in out.splitlines()[-3]  # the last lines: what next
    assert run_dir.name == f"{encoder}-26x16-standard-s0"
    _check_metrics(run_dir, 2)
    assert sorted(p.name for p in (run_dir / "checkpoints").glob("*.pt")) == ["model_0.pt", "model_1.pt"]
    status = json.loads((run_dir / "status.json").read_text())
    assert status["state"] == "finished" and status["iteration"] == 1


@needs_env
@pytest.mark.slow
def test_same_seed_trains_the_same_run_on_the_cpu(tmp_path):
    """Two CPU runs of one config and seed log the same numbers (every column but the timings and the
    host's load) and save the same weights; another seed does not. (The 402-iteration flat-ground DELTA
    arm repeated at another commit matched it exactly through iteration 213: docs/experiments.md.)"""
    dirs = [
        train(_smoke(tmp_path, "encoder=mlp", f"seed={seed}", f"train.run_name={name}"))
        for name, seed in (("a", 0), ("b", 0), ("c", 1))
    ]
    frames = [pd.read_csv(d / "metrics.csv") for d in dirs]
    # timings and the machine's state (ResourceProbe's Host/ and Memory/ columns) are not the run's numbers
    timing = [
        c for c in frames[0].columns if c.startswith(("time_", "Host/", "Memory/")) or c == "steps_per_s"
    ]
    a, b, c = (f.drop(columns=timing) for f in frames)
    pd.testing.assert_frame_equal(a, b)
    assert not a.equals(c)
    ckpts = [torch.load(d / "checkpoints" / "model_1.pt", weights_only=False) for d in dirs]
    for part in ("actor_state_dict", "critic_state_dict"):
        w = [ck[part] for ck in ckpts]
        assert w[0].keys() == w[1].keys()
        assert all(torch.equal(w[0][k], w[1][k]) for k in w[0]), part
        assert not all(torch.equal(w[0][k], w[2][k]) for k in w[0]), part


@needs_env
@pytest.mark.slow
def test_resume_continues_after_the_newest_checkpoint_that_loads(tmp_path, monkeypatch, capsys):
    from deltaloco.envs.locomotion_env import LocomotionEnv

    phases = []
    original = LocomotionEnv.randomize_episode_phase
    monkeypatch.setattr(
        LocomotionEnv, "randomize_episode_phase", lambda self: phases.append(1) or original(self)
    )
    run_dir = train(_smoke(tmp_path, "encoder=mlp", "train.max_iterations=3"))
    assert phases == []  # a new run with init_at_random_ep_len=false starts every episode at step 0
    # emulate a crash while iteration 2's checkpoint was written: it is truncated, the final state lost
    last = run_dir / "checkpoints" / "model_2.pt"
    last.write_bytes(last.read_bytes()[:1000])
    status = json.loads((run_dir / "status.json").read_text())
    write_status(run_dir / "status.json", {**status, "state": "running"})
    # Ctrl-C while the resume builds its scene: nothing is recorded (no new segment, metrics kept)
    before = {name: (run_dir / name).read_bytes() for name in ("status.json", "metrics.csv")}
    real_build = train_module.build_env

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(train_module, "build_env", interrupted)
    with pytest.raises(Interrupted, match=f"{run_dir} is unchanged"):
        train(compose([f"resume={run_dir}"]))
    assert {name: (run_dir / name).read_bytes() for name in before} == before
    monkeypatch.setattr(train_module, "build_env", real_build)
    resumed = train(compose([f"resume={run_dir}"]))
    assert resumed == run_dir
    out = capsys.readouterr().out
    assert re.search(r"skipping checkpoints/model_2.pt of .*: checkpoint .*model_2.pt cannot be loaded", out)
    assert "resuming from checkpoints/model_1.pt, the newest checkpoint that loads" in out
    assert phases == [1]  # the resumed envs' episodes are desynchronised, as in the run it continues
    df = _check_metrics(run_dir, 3)
    assert df["env_steps"].is_monotonic_increasing
    final = json.loads((run_dir / "status.json").read_text())
    assert final["state"] == "finished" and final["resumed_from"] == "checkpoints/model_1.pt"
    assert [s["file"] for s in final["skipped_checkpoints"]] == ["checkpoints/model_2.pt"]
    torch.load(run_dir / "checkpoints" / "model_2.pt", weights_only=False)  # written again, whole
    # both processes are on record: the first trained 0..1 (its iteration 2 was lost), the resume 2..
    segments = final["segments"]
    assert [(seg["first_iteration"], seg.get("last_iteration")) for seg in segments] == [(0, 1), (2, None)]
    assert all(seg["device"] == "cpu" and seg["commit"] == final["commit"] for seg in segments)
    assert {seg["machine"] for seg in segments} == {machine_id()}  # one machine, one boot: times compare


def test_segments_keep_every_machine_and_drop_discarded_stretches():
    from deltaloco.rundir import record_segment

    # a status.json from before segments existed: its fields become segment 0
    status = {"commit": "aaa", "device_name": "H200", "device": "cuda", "started": "t0", "iteration": 15}
    record_segment(status, first_iteration=16, fields={"commit": "bbb", "device_name": "H100"})
    record_segment(status, first_iteration=57, fields={"commit": "bbb", "device_name": "H100"})
    got = [
        (s["first_iteration"], s.get("last_iteration"), s["commit"], s["device_name"])
        for s in status["segments"]
    ]
    assert got == [(0, 15, "aaa", "H200"), (16, 56, "bbb", "H100"), (57, None, "bbb", "H100")]
    assert [s.get("reconstructed", False) for s in status["segments"]] == [True, False, False]
    # resuming from an older checkpoint (iteration 30) drops the segment whose iterations were discarded
    record_segment(status, first_iteration=31, fields={"commit": "ccc", "device_name": "cpu"})
    got = [(s["first_iteration"], s.get("last_iteration"), s["commit"]) for s in status["segments"]]
    assert got == [(0, 15, "aaa"), (16, 30, "bbb"), (31, None, "ccc")]
    # a new run starts with one segment and invents none
    fresh = {}
    record_segment(fresh, first_iteration=0, fields={"commit": "ddd"})
    assert [(s["first_iteration"], s["commit"]) for s in fresh["segments"]] == [(0, "ddd")]


@pytest.mark.parametrize(
    "override,valid",
    [
        ("train.compile=fast", "reduce-overhead"),
        ("train.compile_scope=everything", "encoder"),
        ("train.matmul_precision=tf32", "highest"),
        ("encoder.sampler=fast", "fused"),
        ("encoder.attention=flash", "fused"),
    ],
)
def test_bad_speed_options_are_refused_before_any_write(tmp_path, override, valid):
    runs = tmp_path / "runs"
    with pytest.raises(ValueError, match=f"valid values.*{valid}"):
        encoder = "encoder=ame" if "attention" in override else "encoder=delta"
        train(compose([f"train.runs_dir={runs}", encoder, override]))
    assert not runs.exists() or not any(runs.iterdir())


def test_a_resumed_run_takes_the_sampler_of_the_resuming_command():
    from omegaconf import OmegaConf

    from deltaloco.train import config_diff, with_invocation_options

    stored = OmegaConf.create(OmegaConf.to_container(compose(["encoder=delta_no_scout"]), resolve=True))
    command = compose(["encoder.sampler=fused"])
    resumed = with_invocation_options(stored, command)
    assert resumed.encoder.sampler == "fused" and stored.encoder.sampler == "auto"  # stored untouched
    for model in ("actor", "critic"):
        assert resumed.train.runner[model].encoder_cfg.sampler == "fused"
    assert resumed.encoder.scout_refinement is False  # everything else stays the run's
    assert config_diff(stored, resumed) == []  # a sampler change is not another experiment
    # a run of another encoder class keeps its config; AME takes its own execution option
    ame = OmegaConf.create(OmegaConf.to_container(compose(["encoder=ame"]), resolve=True))
    assert with_invocation_options(ame, command) == ame
    ame_resumed = with_invocation_options(ame, compose(["encoder=ame", "encoder.attention=fused"]))
    assert (
        ame_resumed.train.runner.critic.encoder_cfg.attention == "fused"
        and config_diff(ame, ame_resumed) == []
    )


def test_paper_envs_preset_sets_the_papers_parallelism_and_stays_overridable():
    cfg = compose(["train=paper_envs"])
    assert cfg.env.num_envs == 200 and cfg.train.runner.num_steps_per_env == 400
    assert compose(["train=paper_envs", "env.num_envs=8"]).env.num_envs == 8
    assert compose([]).env.num_envs is None  # default: per device (num_envs_cuda / num_envs_cpu)


@needs_env
@pytest.mark.slow
def test_ctrl_c_checkpoints_the_iteration_and_the_run_resumes(tmp_path, monkeypatch):
    import os
    import signal

    from deltaloco.rl.runner import RunLogger

    original = RunLogger.log

    def log(self, it, *args, **kwargs):
        if it == 1:  # Ctrl-C arrives while iteration 1 is being logged
            os.kill(os.getpid(), signal.SIGINT)
        return original(self, it, *args, **kwargs)

    monkeypatch.setattr(RunLogger, "log", log)
    with pytest.raises(SystemExit) as stopped:
        train(_smoke(tmp_path, "encoder=mlp", "train.max_iterations=4", "train.runner.save_interval=100"))
    assert stopped.value.code == 130
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handler restored
    (run_dir,) = tmp_path.iterdir()
    status = json.loads((run_dir / "status.json").read_text())
    assert status["state"] == "stopped" and "SIGINT" in status["reason"]
    # iteration 1 finished, was checkpointed and logged as such; nothing after it ran
    assert sorted(p.name for p in (run_dir / "checkpoints").glob("*.pt")) == ["model_0.pt", "model_1.pt"]
    df = _check_metrics(run_dir, 2)
    assert df["checkpointed"].tolist() == [True, True]
    monkeypatch.setattr(RunLogger, "log", original)
    assert train(compose([f"resume={run_dir}"])) == run_dir
    _check_metrics(run_dir, 4)
    assert json.loads((run_dir / "status.json").read_text())["state"] == "finished"


@needs_env
@pytest.mark.slow
def test_a_run_that_fails_leaves_a_truthful_folder(tmp_path, monkeypatch):
    """Before its first iteration a new run leaves nothing behind; after it, the folder says failed."""
    from deltaloco.rl.runner import RunLogger

    original = RunLogger.log

    def log(self, it, *args, **kwargs):
        if it == fail_at:
            raise RuntimeError(f"boom at {it}")
        return original(self, it, *args, **kwargs)

    monkeypatch.setattr(RunLogger, "log", log)
    fail_at = 0
    with pytest.raises(RuntimeError, match="boom at 0"):
        train(_smoke(tmp_path, "encoder=mlp", "train.run_name=early"))
    assert not (tmp_path / "early").exists()
    fail_at = 1
    with pytest.raises(RuntimeError, match="boom at 1"):
        train(_smoke(tmp_path, "encoder=mlp", "train.run_name=late"))
    status = json.loads((tmp_path / "late" / "status.json").read_text())
    assert status["state"] == "failed" and status["error"] == "RuntimeError: boom at 1"
    assert status["iteration"] == 0 and (tmp_path / "late" / "checkpoints" / "model_0.pt").is_file()
