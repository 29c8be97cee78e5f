"""Every command-line tool answers a run directory that does not exist, or one whose checkpoint does not
load (a truncated ``model_<it>.pt`` of an interrupted run), the same way: one line
``python -m <module>: error: <message naming the path>`` on stderr and exit status 2, no traceback.
A GPU-only tool run without CUDA answers the same way (exit status 2, no traceback)."""

from __future__ import annotations

import importlib
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest
import torch

TOOLS = {
    "deltaloco.evaluate": lambda missing: [f"run={missing}"],
    "deltaloco.export": lambda missing: [f"run={missing}"],
    "deltaloco.play": lambda missing: [f"run={missing}"],
    "deltaloco.tables": lambda missing: [f"runs={missing}"],
    "deltaloco.analysis.episodes": lambda missing: [f"run={missing}"],
    "deltaloco.analysis.gradients": lambda missing: [f"run={missing}"],
    "deltaloco.analysis.compare": lambda missing: [f"runs=[{missing}]", f"out={missing}-compare"],
    "deltaloco.analysis.run_summary": lambda missing: [f"run={missing}", f"out={missing}-published"],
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


# The tools that load a checkpoint (tables and compare read no checkpoint).
LOADERS = {
    "deltaloco.evaluate": lambda run, out: [f"run={run}", f"out={out}"],
    "deltaloco.export": lambda run, out: [f"run={run}", f"out={out}"],
    "deltaloco.play": lambda run, out: [f"run={run}", f"out={out}"],
    "deltaloco.analysis.episodes": lambda run, out: [f"run={run}", f"out={out}"],
    "deltaloco.analysis.gradients": lambda run, out: [f"run={run}", f"out={out}"],
    "deltaloco.analysis.run_summary": lambda run, out: [f"run={run}", f"out={out}"],
}


@pytest.fixture(scope="module")
def truncated_run(tmp_path_factory) -> Path:
    """A run directory whose only checkpoint was cut off while it was written."""
    from deltaloco.config import compose
    from deltaloco.rundir import RunDir, build_actor

    cfg = compose(["encoder=mlp"])
    run = RunDir(tmp_path_factory.mktemp("truncated") / "run")
    status = run.create(cfg)
    row = {"iteration": 0, "env_steps": 96, "time_iter_s": 1.0, "evaluated": False, "checkpointed": True}
    run.metrics_table().append(row)
    status["iteration"] = 0
    run.mark(status, "interrupted")
    run.checkpoint_dir.mkdir()
    torch.save({"actor_state_dict": build_actor(cfg).state_dict(), "iter": 0}, run.checkpoint_path(0))
    data = run.checkpoint_path(0).read_bytes()
    run.checkpoint_path(0).write_bytes(data[: len(data) // 2])
    return run.path


@pytest.mark.parametrize("module", sorted(LOADERS))
def test_a_checkpoint_that_does_not_load_is_one_line(module, truncated_run, tmp_path, capsys):
    out = str(tmp_path / "out")
    status = _status(importlib.import_module(module).main, LOADERS[module](str(truncated_run), out))
    err = capsys.readouterr().err
    assert status == 2, err
    lines = err.strip().splitlines()
    assert lines[-1].startswith(f"python -m {module}: error: checkpoint ")
    assert "model_0.pt cannot be loaded (" in lines[-1] and "Traceback" not in err
    assert not any(tmp_path.iterdir())  # nothing written


def test_fall_probe_answers_the_same_way(truncated_run, tmp_path, capsys):
    spec = importlib.util.spec_from_file_location(
        "fall_probe", Path(__file__).parents[1] / "tools" / "fall_probe.py"
    )
    probe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(probe)
    for target, expected in (
        (tmp_path / "no-such-run", "no such run directory"),
        (truncated_run, "cannot be loaded"),
    ):
        assert _status(probe.main, [str(target)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("tools/fall_probe.py: error: ") and expected in err and "Traceback" not in err
