"""Where a result came from: commit, card and date, written beside every benchmark and run."""

from __future__ import annotations

import os
import platform
import subprocess
from datetime import datetime, timezone
from pathlib import Path

import torch


def git_commit() -> str:
    """The commit of this checkout: ``$DELTALOCO_COMMIT`` if set (machines that get the tree without
    ``.git``, e.g. the GPU machine), else ``git rev-parse HEAD``, else ``"unknown"``."""
    env = os.environ.get("DELTALOCO_COMMIT")
    if env:
        return env
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        )
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def device_name(device: torch.device | str) -> str:
    """Human-readable name of the card (``"NVIDIA H100 80GB HBM3"``) or of the CPU."""
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    return f"CPU {platform.processor() or platform.machine()} ({torch.get_num_threads()} threads)"


BOOT_ID = Path("/proc/sys/kernel/random/boot_id")


def machine_id(path: Path = BOOT_ID) -> str | None:
    """This boot of this machine (Linux ``boot_id``), or None where the kernel does not say.

    Two processes share it only while they run on one machine between two reboots, so wall-clock
    times that carry the same id were measured on the same hardware in the same state; the card's
    name alone does not say that (two leased "NVIDIA H200" machines trained one run 1.5x apart).
    """
    try:
        return path.read_text().strip() or None
    except OSError:
        return None


def utc_now() -> str:
    """ISO-8601 UTC timestamp to the second."""
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
