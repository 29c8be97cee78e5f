from datetime import timedelta

import pytest
import torch

from deltaloco.rl.logging import Progress, progress_line


def test_progress_excludes_evaluated_and_checkpointed_iterations():
    p = Progress(total=10)
    p.add(1.0, plain=True)
    p.add(100.0, plain=False)
    p.add(3.0, plain=True)
    assert p.mean_iteration_s() == 2.0
    assert p.eta(3) == timedelta(seconds=12)
    row = {
        "iteration": 3,
        "steps_per_s": 1234.0,
        "time_collect_s": 0.5,
        "time_learn_s": 0.25,
        "reward_per_step": 0.01,
        "curriculum/stage/hills": 2.5,
        "evaluated": False,
    }
    line = progress_line(row, 10, p.eta(3), ["hills"])
    assert "it 3/10" in line and "1,234 steps/s" in line and "hills 2.50" in line and "ETA 0:00:12" in line


def test_the_eta_leaves_out_the_first_iteration_of_the_process():
    """The first iteration compiles kernels (1:27:04 was the first ETA of a 100-iteration CPU run)."""
    p = Progress(total=100, first=40)  # a resumed run's first iteration is 40
    p.add(600.0, plain=False, iteration=40)
    assert p.eta(40) is None and "ETA after the next iteration" in progress_line(
        {
            "iteration": 40,
            "steps_per_s": 1.0,
            "time_collect_s": 1.0,
            "time_learn_s": 1.0,
            "reward_per_step": 0.0,
        },
        100,
        p.eta(40),
        [],
    )
    p.add(2.0, plain=True, iteration=41)
    p.add(4.0, plain=True, iteration=42)
    assert p.mean_iteration_s() == 3.0 and p.eta(42) == timedelta(seconds=3 * 57)


def test_wandb_mode_is_online_only_with_credentials(monkeypatch):
    from deltaloco.rl.logging import wandb_mode

    monkeypatch.setenv("WANDB_API_KEY", "x" * 40)
    assert wandb_mode("auto") == "online"
    assert wandb_mode("offline") == "offline" and wandb_mode("online") == "online"
    with pytest.raises(ValueError, match="logger.mode='cloud'; valid values: auto, online, offline"):
        wandb_mode("cloud")


def _no_wandb_credentials(tmp_path) -> dict:
    """This process's environment without any W&B credentials, and with W&B's server unreachable."""
    import os

    env = {k: v for k, v in os.environ.items() if not k.startswith("WANDB_")}
    env.update(
        NETRC=str(tmp_path / "no-netrc"),  # not `wandb login`-ed
        WANDB_CONFIG_DIR=str(tmp_path / "wandb-config"),  # no settings file with a key
        WANDB_BASE_URL="http://127.0.0.1:9",  # nothing listens: any network use would fail
    )
    return env


@pytest.mark.slow
def test_logger_wandb_trains_offline_without_login_or_network(tmp_path):
    """``python -m deltaloco.train train=smoke logger=wandb`` with the installed wandb, not logged in and
    without a network: it trains, keeps the W&B run offline in the run folder and says how to upload it."""
    import json
    import subprocess
    import sys

    runs = tmp_path / "runs"
    cmd = [sys.executable, "-m", "deltaloco.train", "train=smoke", "encoder=mlp", "logger=wandb"]
    cmd += [f"train.runs_dir={runs}", "train.runner.num_steps_per_env=4"]
    done = subprocess.run(
        cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path, env=_no_wandb_credentials(tmp_path)
    )
    assert done.returncode == 0, done.stderr[-3000:]
    (run,) = runs.iterdir()
    status = json.loads((run / "status.json").read_text())
    assert status["state"] == "finished"
    writer = status["log_writer"]
    assert writer["mode"] == "offline" and writer["sync"] == f"wandb sync {writer['dir']}"
    offline = run / "wandb" / writer["dir"].rsplit("/", 1)[-1]
    assert offline.name.startswith("offline-run-") and list(offline.glob("*.wandb"))
    assert f"upload it later with: wandb sync {writer['dir']}" in done.stdout  # said during the run
    assert f"upload with: wandb sync {writer['dir']}" in done.stdout  # and in its last lines


def test_the_run_logger_sums_ended_episodes_on_the_device_like_a_per_episode_account():
    """``process_env_step`` keeps no host sync; the ended episodes' mean return and length it reports
    at the end of an iteration equal those counted episode by episode in Python."""
    from deltaloco.rl.runner import RunLogger

    n, steps = 5, 40
    logger = RunLogger(
        runner=None,
        log_dir=None,
        cfg={"algorithm": {}},
        env_cfg={},
        num_envs=n,
        is_distributed=False,
        gpu_world_size=1,
        gpu_global_rank=0,
        device="cpu",
    )
    gen = torch.Generator().manual_seed(3)
    returns, lengths, ended = [0.0] * n, [0] * n, []
    for _ in range(steps):
        rewards = torch.randn(n, generator=gen)
        dones = (torch.rand(n, generator=gen) < 0.2).float()
        logger.process_env_step(rewards, dones, {"log": {"x": rewards.mean()}})
        for i in range(n):
            returns[i] += float(rewards[i])
            lengths[i] += 1
            if dones[i] > 0:
                ended.append((returns[i], lengths[i]))
                returns[i], lengths[i] = 0.0, 0
    assert len(ended) > 5
    total_return, total_length, count = logger._ended.tolist()
    assert count == len(ended)
    assert total_return / count == pytest.approx(sum(r for r, _ in ended) / len(ended), rel=1e-5)
    assert total_length / count == pytest.approx(sum(k for _, k in ended) / len(ended))
    # the episodes still running carry over to the next iteration
    assert logger.cur_reward_sum.tolist() == pytest.approx(returns, rel=1e-5, abs=1e-5)
    assert logger.cur_episode_length.tolist() == lengths
    assert len(logger.ep_extras) == steps


def test_the_resource_probe_reports_host_load_and_steal_and_no_device_memory_on_the_cpu():
    from deltaloco.rl.logging import ResourceProbe

    probe = ResourceProbe("cpu")
    sum(i * i for i in range(200_000))  # some CPU time between the two readings
    row = probe.row()
    assert not any(k.startswith("Memory/") for k in row)  # cuda only
    assert row["Host/load_1min"] >= 0.0
    assert 0.0 <= row["Host/cpu_steal"] <= 1.0
    again = probe.row()  # each row covers the time since the previous one
    assert set(again) <= set(row)


def test_gpu_telemetry_is_absent_without_cuda_and_decodes_what_nvml_answers():
    import ctypes

    from deltaloco.nvml import NVML_ERROR_INSUFFICIENT_SIZE, GpuTelemetry
    from deltaloco.rl.logging import ResourceProbe

    assert GpuTelemetry.open("cpu") is None and ResourceProbe("cpu").gpu is None
    if not torch.cuda.is_available():
        assert GpuTelemetry.open("cuda") is None

    class Driver:
        """NVML's C calling convention for the five readings: status code, value through a pointer.
        This one exports only the older throttle-reasons name and refuses the power reading."""

        def nvmlDeviceGetClockInfo(self, handle, clock_type, out):  # noqa: N802 - NVML's names
            assert clock_type == 1  # NVML_CLOCK_SM
            out._obj.value = 1755
            return 0

        def nvmlDeviceGetCurrentClocksThrottleReasons(self, handle, out):  # noqa: N802
            out._obj.value = 0x4 | 0x40  # SW power cap | HW thermal slowdown
            return 0

        def nvmlDeviceGetTemperature(self, handle, sensor, out):  # noqa: N802
            out._obj.value = 71
            return 0

        def nvmlDeviceGetPowerUsage(self, handle, out):  # noqa: N802
            return 3  # NVML_ERROR_NOT_SUPPORTED

        def nvmlDeviceGetComputeRunningProcesses_v3(self, handle, count, infos):  # noqa: N802
            assert infos is None
            count._obj.value = 2
            return NVML_ERROR_INSUFFICIENT_SIZE

    row = GpuTelemetry(Driver(), ctypes.c_void_p()).read()
    assert row == {
        "GPU/sm_clock_mhz": 1755.0,
        "GPU/throttle_reasons": float(0x44),
        "GPU/temperature_c": 71.0,
        "GPU/processes": 2.0,
    }
