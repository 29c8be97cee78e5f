"""Progress lines, the per-iteration resource columns and the external log writers (the run's own files:
:mod:`deltaloco.rundir`).

Log writers are chosen by ``conf/logger/<name>.yaml`` (rsl-rl's ``cfg["logger"]``): ``none``
(:class:`NullWriter`), ``tensorboard`` (rsl-rl's SummaryWriter) or ``wandb`` (:class:`WandbWriter`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from datetime import timedelta
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf
from rsl_rl.utils.log_writer import LogWriter
from rsl_rl.utils.wandb_log_writer import WandbLogWriter
from torch.utils.tensorboard import SummaryWriter

from deltaloco.nvml import GpuTelemetry


class NullWriter(LogWriter):
    """Writes nothing (``logger=none``); metrics.csv is still written by the training logger."""

    def __init__(self, log_dir: str) -> None:
        self.log_dir = log_dir

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        pass


WANDB_MODES = ("auto", "online", "offline")


def wandb_logged_in() -> bool:
    """Whether W&B credentials are configured (``WANDB_API_KEY``, ``wandb login``'s netrc entry or a W&B
    settings file), asked without a prompt and without the network."""
    if os.environ.get("WANDB_API_KEY"):
        return True
    import wandb

    try:
        return bool(wandb.login(prompt=False, verify=False))
    except TypeError:  # a wandb without login(prompt=): its netrc entry is what `wandb login` writes
        import netrc

        try:
            return netrc.netrc().authenticators("api.wandb.ai") is not None
        except (OSError, netrc.NetrcParseError):
            return False
    except Exception:  # noqa: BLE001 - a wandb that cannot tell means "not logged in": stay offline
        return False


def wandb_mode(mode: str) -> str:
    """``online`` or ``offline`` for ``logger.mode`` (``auto``: online only when :func:`wandb_logged_in`)."""
    if mode not in WANDB_MODES:
        raise ValueError(f"logger.mode={mode!r}; valid values: {', '.join(WANDB_MODES)}")
    if mode == "auto":
        return "online" if wandb_logged_in() else "offline"
    return mode


class WandbWriter(WandbLogWriter):
    """rsl-rl's W&B writer (scalars to W&B and to TensorBoard files) with a ``mode``: ``online``,
    ``offline`` or ``auto`` (online only when logged in, see :func:`wandb_logged_in`). Offline, nothing
    goes over the network and no login is asked for: the run is kept under ``<run>/wandb/offline-run-*``
    and uploaded later with ``wandb sync <that folder>`` (:meth:`record` says which). The mode is handed
    to ``wandb.init`` itself, not through the environment, so one process can train several runs."""

    def __init__(self, log_dir: str, project_name: str, mode: str = "auto") -> None:
        import wandb

        self.mode = wandb_mode(mode)
        SummaryWriter.__init__(self, log_dir, flush_secs=10)
        self.run = wandb.init(
            project=project_name,
            entity=os.environ.get("WANDB_USERNAME"),
            name=os.path.split(log_dir)[-1],
            dir=log_dir,
            mode=self.mode,
            config={"log_dir": log_dir},
        )
        self.logged_videos: set[str] = set()

    def store_config(self, env_cfg: Any, train_cfg: dict) -> None:
        """Both configs into the W&B run (rsl-rl's version accepts only dataclasses or ``to_dict()``
        objects as ``env_cfg``; ours is a mapping)."""
        import dataclasses

        if isinstance(env_cfg, Mapping):
            env = (
                OmegaConf.to_container(env_cfg, resolve=True)
                if OmegaConf.is_config(env_cfg)
                else dict(env_cfg)
            )
        elif hasattr(env_cfg, "to_dict"):
            env = env_cfg.to_dict()
        elif dataclasses.is_dataclass(env_cfg) and not isinstance(env_cfg, type):
            env = dataclasses.asdict(env_cfg)
        else:
            env = str(env_cfg)
        self.run.config.update({"train_cfg": train_cfg, "env_cfg": env}, allow_val_change=True)

    def record(self) -> dict[str, Any]:
        """Where the W&B run is (``status.json`` ``log_writer``): its mode, and offline the folder and the
        command that uploads it; online its URL."""
        out: dict[str, Any] = {"writer": "wandb", "mode": self.mode}
        if self.mode == "offline":
            folder = str(Path(self.run.settings.sync_dir).resolve())
            out.update(dir=folder, sync=f"wandb sync {folder}")
            out["message"] = f"W&B offline (not logged in): {folder}; upload it later with: {out['sync']}"
        else:
            out.update(url=self.run.url)
            out["message"] = f"W&B run: {self.run.url}"
        return out


def _cpu_ticks() -> tuple[int, int] | None:
    """(steal, total) jiffies of all CPUs since boot from ``/proc/stat`` (None where there is none)."""
    try:
        with open("/proc/stat") as f:
            fields = [int(v) for v in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    # user nice system idle iowait irq softirq steal [guest guest_nice: already counted in user/nice]
    return (fields[7] if len(fields) > 7 else 0), sum(fields[:8])


class ResourceProbe:
    """What else shaped an iteration's time, for ``metrics.csv``: where the host's CPUs went and, on
    cuda, the device memory. Read on the host without a device sync, once per iteration (:meth:`row`).

    - ``Host/load_1min``: the machine's 1-minute load average (other processes on the host);
      ``Host/cpu_steal``: the fraction of CPU time since the last row that the hypervisor gave to other
      machines (Linux; a noisy neighbour slows a step that is bound by kernel launches).
    - ``Memory/reserved_gib``: what torch's caching allocator holds; ``Memory/peak_allocated_gib``: the
      most torch tensors held at once since the last row; ``Memory/device_used_gib``: the whole device's
      use (torch, warp/newton, the CUDA context and any other process); ``Memory/alloc_retries``: times
      since the last row that the allocator freed its cache and retried a ``cudaMalloc`` (each one waits
      for the device: a step near the memory limit slows down this way without failing).
    - ``GPU/sm_clock_mhz``, ``GPU/throttle_reasons``, ``GPU/temperature_c``, ``GPU/power_w``,
      ``GPU/processes``: NVML's reading at the end of the iteration (:class:`deltaloco.nvml.GpuTelemetry`;
      a throttled clock, or another process on the device, slows a step without any change of ours).
    """

    def __init__(self, device: str | torch.device) -> None:
        self.device = torch.device(device)
        self.cuda = self.device.type == "cuda" and torch.cuda.is_available()
        self._ticks = _cpu_ticks()
        self._retries = self._alloc_retries()
        self.gpu = GpuTelemetry.open(self.device)  # None without cuda or NVML

    def _alloc_retries(self) -> int:
        if not self.cuda:
            return 0
        return int(torch.cuda.memory_stats(self.device).get("num_alloc_retries", 0))

    def row(self) -> dict[str, float]:
        """The columns above for the iteration since the previous call (or since construction)."""
        out: dict[str, float] = {}
        if hasattr(os, "getloadavg"):
            out["Host/load_1min"] = os.getloadavg()[0]
        ticks = _cpu_ticks()
        if ticks is not None and self._ticks is not None and ticks[1] > self._ticks[1]:
            out["Host/cpu_steal"] = (ticks[0] - self._ticks[0]) / (ticks[1] - self._ticks[1])
        self._ticks = ticks
        if self.cuda:
            gib = float(1 << 30)
            free, total = torch.cuda.mem_get_info(self.device)
            retries = self._alloc_retries()
            out.update(
                {
                    "Memory/reserved_gib": torch.cuda.memory_reserved(self.device) / gib,
                    "Memory/peak_allocated_gib": torch.cuda.max_memory_allocated(self.device) / gib,
                    "Memory/device_used_gib": (total - free) / gib,
                    "Memory/alloc_retries": float(retries - self._retries),
                }
            )
            self._retries = retries
            torch.cuda.reset_peak_memory_stats(self.device)
        if self.gpu is not None:
            out.update(self.gpu.read())
        return out


class Progress:
    """ETA from the mean time of plain iterations (neither evaluated nor checkpointed), leaving out the
    first iteration of the process (``first``), which compiles kernels and captures graphs (2-27 s where
    a plain iteration takes 1.5-2.5 s on an H100; minutes on a CPU)."""

    def __init__(self, total: int, *, first: int | None = None) -> None:
        self.total = total
        self.first = first
        self.plain_time = 0.0
        self.plain_count = 0
        self.other_time = 0.0
        self.other_count = 0
        self.start = time.time()

    def add(self, seconds: float, plain: bool, iteration: int | None = None) -> None:
        if iteration is not None and iteration == self.first:
            return  # the warm-up iteration says nothing about the others
        if plain:
            self.plain_time += seconds
            self.plain_count += 1
        else:
            self.other_time += seconds
            self.other_count += 1

    def mean_iteration_s(self) -> float | None:
        """Mean seconds per iteration (None before any iteration but the warm-up one)."""
        if self.plain_count:
            return self.plain_time / self.plain_count
        if self.other_count:
            return self.other_time / self.other_count
        return None

    def eta(self, it: int) -> timedelta | None:
        mean = self.mean_iteration_s()
        if mean is None:
            return None
        return timedelta(seconds=int(mean * max(self.total - it - 1, 0)))


def progress_line(row: Mapping[str, Any], total: int, eta: timedelta | None, terrain_types: list[str]) -> str:
    """One console line: iteration, env-steps/s, times, reward, mean stage per terrain, ETA."""
    parts = [
        f"it {row['iteration']}/{total}",
        f"{row['steps_per_s']:,.0f} steps/s",
        f"coll {row['time_collect_s']:.2f}s learn {row['time_learn_s']:.2f}s",
        f"rew/step {row['reward_per_step']:+.4f}",
    ]
    stages = [
        f"{t} {row[f'curriculum/stage/{t}']:.2f}" for t in terrain_types if f"curriculum/stage/{t}" in row
    ]
    if stages:
        parts.append("stage " + " ".join(stages))
    if row.get("evaluated") and "eval_mean_sr" in row:
        parts.append(f"eval SR {row['eval_mean_sr']:.3f}")
    parts.append(
        f"ETA {eta}" if eta is not None else "ETA after the next iteration (this one compiled kernels)"
    )
    return " | ".join(parts)
