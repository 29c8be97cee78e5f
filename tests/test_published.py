"""Nothing writes into the repository's published results/ by default, and what may write there keeps it
true: outputs built from published runs only, benchmark rows never replaced by another kind of device's."""

from __future__ import annotations

import json

import pytest

from deltaloco.config import UsageError
from deltaloco.published import check_published_inputs, check_published_rows, is_published, results_dir


def _snapshot(folder):
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_only_published_runs_make_published_output(tmp_path):
    published = results_dir() / "tables"
    assert is_published(published) and not is_published(tmp_path)
    check_published_inputs(published, [("runs", results_dir() / "runs")])  # the published tables
    check_published_inputs(tmp_path / "out", [("runs", tmp_path / "runs")])  # anything outside results/
    with pytest.raises(
        UsageError, match=r"out=.*tables is in the repository's published results/, but runs="
    ):
        check_published_inputs(published, [("runs", tmp_path / "runs")])


def test_a_published_gpu_benchmark_is_never_replaced_by_cpu_rows(tmp_path):
    published = results_dir() / "bench" / "encoders.json"
    rows = json.loads(published.read_text())
    assert rows and all("CPU" not in r["device"] for r in rows)  # what is published: GPU rows
    with pytest.raises(UsageError, match="is published and holds rows measured on NVIDIA"):
        check_published_rows(published, "CPU x86_64 (2 threads)")
    check_published_rows(published, rows[0]["device"])  # the same kind of device may refresh it
    mine = tmp_path / "encoders.json"
    mine.write_text(json.dumps(rows))
    check_published_rows(mine, "CPU x86_64 (2 threads)")  # outside results/: the user's own file


def test_the_encoder_benchmark_refuses_before_measuring(capsys):
    from deltaloco.bench import encoders

    before = _snapshot(results_dir() / "bench")
    argv = ["--device", "cpu", "--maps", "26x16", "--encoders", "mlp", "--batch", "2", "--iters", "1"]
    with pytest.raises(SystemExit) as stop:
        encoders.main([*argv, "--out", str(results_dir() / "bench")])
    assert stop.value.code == 2
    err = capsys.readouterr()
    assert "would replace them" in err.err and "samples/s" not in err.out  # nothing was measured
    assert _snapshot(results_dir() / "bench") == before
