"""Every command-line tool answers a run directory that does not exist the same way: one line
``python -m <module>: error: <message naming the path>`` on stderr and exit status 2, no traceback.
A GPU-only tool run without CUDA answers the same way (exit status 2, no traceback)."""

from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import pytest
import torch

TOOLS = {
    "deltaloco.evaluate": lambda missing: [missing],
    "deltaloco.export": lambda missing: [missing],
    "deltaloco.play": lambda missing: [missing],
    "deltaloco.tables": lambda missing: ["--runs", missing],
    "deltaloco.analysis.episodes": lambda missing: [missing],
    "deltaloco.analysis.gradients": lambda missing: [missing],
    "deltaloco.analysis.compare": lambda missing: [missing, "--out", missing + "-compare"],
    "deltaloco.analysis.run_summary": lambda missing: [missing, "--out", missing + "-published"],
}


def _status(main, argv: list[str]) -> int | None:
    try:
        return main(argv)
    except SystemExit as stop:
        return stop.code


@pytest.mark.parametrize("module", sorted(TOOLS))
def test_missing_run_is_a_usage_error(module, tmp_path, capsys):
    missing = str(tmp_path / "no-such-run")
    status = _status(importlib.import_module(module).main, TOOLS[module](missing))
    err = capsys.readouterr().err
    assert status == 2, err
    assert f"python -m {module}: error: " in err and missing in err
    assert "Traceback" not in err
    assert not any(tmp_path.iterdir())  # nothing written


@pytest.mark.skipif(torch.cuda.is_available(), reason="the CPU-only answer of a GPU-only tool")
def test_gpu_profiler_on_a_cpu_says_it_needs_cuda():
    script = Path(__file__).parents[1] / "tools" / "gpu" / "profile_encoder.py"
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert "needs a CUDA device" in done.stderr and "Traceback" not in done.stderr
