"""tools/gpu/runs.py: the copies of run directories behind ingest.sh, restore.sh and ingest_timing.sh."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from deltaloco.config import compose
from deltaloco.rundir import RunDir

TOOL = Path(__file__).parents[1] / "tools" / "gpu" / "runs.py"


@pytest.fixture(scope="module")
def runs():
    spec = importlib.util.spec_from_file_location("gpu_runs", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(path: Path, iterations=(0, 5)) -> RunDir:
    run = RunDir(path)
    status = run.create(compose(["encoder=mlp"]))
    run.metrics_table().append({"iteration": 5})
    run.checkpoint_dir.mkdir()
    for it in iterations:
        run.checkpoint_path(it).write_bytes(f"weights {it}".encode())
    status.update(
        iteration=5, segments=[{"device_name": "NVIDIA H100", "machine": "abcdef123", "commit": "c1"}]
    )
    run.mark(status, "stopped")
    return run


def test_session_copy_ingest_publish_and_restore(runs, tmp_path):
    gpu = _run(tmp_path / "gpu" / "run")
    out = tmp_path / "out" / "run"
    assert runs.main(["session-copy", str(gpu.path), str(out)]) == 0
    assert [c.iteration for c in RunDir(out).checkpoints()] == [5]  # the latest only, in checkpoints/
    # the layout session.sh used to write: the checkpoint beside the records
    flat = tmp_path / "flat"
    runs.main(["session-copy", str(gpu.path), str(flat)])
    (flat / "checkpoints" / "model_5.pt").rename(flat / "model_5.pt")
    local = tmp_path / "runs" / "run"
    for src in (out, flat):
        assert runs.main(["ingest", str(src), str(local)]) == 0
        assert RunDir(local).state == "stopped" and [c.iteration for c in RunDir(local).checkpoints()] == [5]
    published = tmp_path / "results" / "run"
    RunDir(published).checkpoint_dir.mkdir(parents=True)
    RunDir(published).checkpoint_path(2).write_bytes(b"older")
    assert runs.main(["publish-checkpoint", str(local), str(published)]) == 0
    assert [c.iteration for c in RunDir(published).checkpoints()] == [5]
    runs.main(["copy-records", str(local), str(tmp_path / "copy")])
    assert runs.main(["restore", str(tmp_path / "copy"), str(tmp_path / "again")]) == 2  # no checkpoint
    for name in ("config.yaml", "metrics.csv", "status.json"):
        (published / name).write_bytes((local / name).read_bytes())
    assert runs.main(["restore", str(published), str(tmp_path / "restored")]) == 0
    assert RunDir(tmp_path / "restored").checkpoint().path.read_bytes() == b"weights 5"
    assert runs.main(["restore", str(published), str(tmp_path / "restored")]) == 2  # never over a run


def test_describe_and_copy_records_refuse_to_overwrite(runs, tmp_path, capsys):
    gpu = _run(tmp_path / "gpu")
    assert runs.main(["describe", str(gpu.path)]) == 0
    assert capsys.readouterr().out.startswith(
        "6 iterations, stopped, on NVIDIA H100 (machine abcdef12), commit c1"
    )
    assert runs.main(["copy-records", str(gpu.path), str(tmp_path / "t")]) == 0
    assert runs.main(["copy-records", str(gpu.path), str(tmp_path / "t")]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err
