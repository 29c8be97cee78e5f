"""Real tiny CPU training runs for the analysis tests (``python -m deltaloco.train train=smoke ...``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

# a small terrain keeps the physics build short; the run is still a real one
SMALL_TERRAIN = ("terrain.grid.stages=[1,10]", "terrain.resolution=0.05")


def smoke_run(root: Path, *overrides: str) -> Path:
    """Trains ``train=smoke`` with ``overrides`` into ``root/runs``; returns ``root/runs`` (one run in it)."""
    runs = root / "runs"
    cmd = [
        sys.executable,
        "-m",
        "deltaloco.train",
        "train=smoke",
        *overrides,
        f"train.runs_dir={runs}",
        *SMALL_TERRAIN,
        f"hydra.run.dir={root / 'hydra'}",
    ]
    subprocess.run(cmd, check=True, capture_output=True, timeout=600)
    return runs
